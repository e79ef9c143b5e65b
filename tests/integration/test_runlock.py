"""One owner per run folder (issue #21, bug 2): a second run into a held folder is refused, naming the
first; a lock left by a dead run is taken over with a warning; nothing of the first run is touched."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys

import pytest

from helpers import REPO, cli_env, run_cli, tiny_overrides

HOLDER = """
import sys, time
from src import runlock
runlock.acquire(sys.argv[1])
print("held", flush=True)
time.sleep(120)
"""


@pytest.fixture
def held(tmp_path):
    """A folder whose lock another live process holds; yields (folder, that process)."""
    folder = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], cwd=REPO, env=cli_env(),
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        yield folder, proc
    finally:
        proc.kill()
        proc.wait()


def test_a_held_folder_is_refused_naming_its_owner(held):
    from src import runlock
    from src.errors import ConfigError

    folder, proc = held
    with pytest.raises(ConfigError) as info:
        runlock.acquire(folder)
    message = str(info.value)
    assert message.startswith(f"run folder {folder} is in use by another run (pid {proc.pid} on host "
                              f"{socket.gethostname()}, started ")
    assert "hydra.run.dir=" in message and "\n" not in message
    assert runlock.read_owner(folder)["pid"] == proc.pid        # the refused attempt left the owner as it was


def test_the_lock_of_a_killed_run_is_taken_over_with_a_warning(held, caplog):
    from src import runlock

    folder, proc = held
    proc.kill()                     # kill -9: the kernel drops its flock, its lock file stays
    proc.wait()
    assert runlock.read_owner(folder)["pid"] == proc.pid
    with caplog.at_level(logging.WARNING, logger="src.runlock"):
        assert runlock.acquire(folder) is True
    try:
        assert f"taking over the lock of a run that ended without releasing it (pid {proc.pid} " in caplog.text
        assert runlock.read_owner(folder)["pid"] == os.getpid()
    finally:
        runlock.release(folder)
    assert not (folder / runlock.LOCK_NAME).exists()


def test_holds_nest_in_one_process_and_the_last_release_removes_the_file(tmp_path, caplog):
    from src import runlock

    folder = tmp_path / "run"
    with caplog.at_level(logging.WARNING, logger="src.runlock"):
        assert runlock.acquire(folder) is True
        assert runlock.acquire(folder) is False        # the Hydra callback's hold, then train()'s
    assert caplog.text == ""
    runlock.release(folder)
    assert (folder / runlock.LOCK_NAME).is_file()
    runlock.release(folder)
    assert not (folder / runlock.LOCK_NAME).exists()


def test_a_ddp_rank_other_than_0_takes_no_lock(tmp_path, monkeypatch):
    from src import runlock

    monkeypatch.setenv("LOCAL_RANK", "1")
    with runlock.hold(tmp_path / "run"):
        assert not (tmp_path / "run").exists()


def test_a_second_training_into_a_busy_run_folder_is_refused_before_hydra_writes_there(held, synth_root):
    folder, proc = held
    before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
    res = run_cli(tiny_overrides(synth_root) + [f"hydra.run.dir={folder}"], timeout=120)
    assert res.returncode == 2, res.stderr[-2000:]
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: run folder {folder} is in use by another run (pid {proc.pid} ")
    assert "Traceback" not in res.stderr
    # neither .hydra/ nor train.log nor a record: the first run's folder is as it was
    assert sorted(p.relative_to(folder) for p in folder.rglob("*")) == before


def test_a_sweep_into_a_busy_sweep_folder_is_refused(held, synth_root):
    folder, proc = held
    res = run_cli(tiny_overrides(synth_root) + [f"hydra.sweep.dir={folder}", "seed=1,2"], timeout=120,
                  multirun=True)
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"error: run folder {folder} is in use by another run (pid {proc.pid} " in res.stderr
    assert not list(folder.glob("*_seed=*"))           # no job ran


def test_a_finished_training_leaves_no_lock_and_a_rerun_is_not_warned(synth_root, tmp_path):
    run = tmp_path / "run"
    for _ in range(2):
        res = run_cli(tiny_overrides(synth_root) + [f"hydra.run.dir={run}"], timeout=240)
        assert res.returncode == 0, res.stderr[-2000:]
        assert "taking over the lock" not in res.stdout + res.stderr
        assert not (run / ".rectgrasp.lock").exists()
    assert json.loads((run / "metrics.json").read_text())["status"] == "completed"
