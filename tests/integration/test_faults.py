"""Faults that used to lose records or stop work (issue #13), each reproduced and checked:
Ctrl-C and SIGTERM (real signals, to ``python -m src.train``), failed resumes, unreadable
checkpoints, ``trainer.max_epochs`` < 1, cache builds killed with ``kill -9``, sweeps with a failed job,
and the data set summaries."""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from src.data import cache as C

from helpers import REPO, cli_env, compose_cfg, default_signals, tiny_overrides, train_cli, variant_set

#: the ``trainer.max_epochs`` of a run that must still be training when the signal comes
FOREVER = "trainer.max_epochs=1000"


def _record(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def _popen(args, multirun: bool = False) -> subprocess.Popen:
    return subprocess.Popen(train_cli(args, multirun), cwd=REPO, env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_signals)


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.time() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"exited ({proc.returncode}) before {path} appeared: {proc.stderr.read()[-3000:]}")
        if time.time() > deadline:
            raise AssertionError(f"{path} did not appear in {timeout} s")
        time.sleep(0.2)


@pytest.fixture(scope="module")
def completed_run(synth_root, tmp_path_factory) -> Path:
    """A completed one-epoch run (metrics.json, checkpoints/last.ckpt). Read-only: copy it to change it."""
    from src.train import train

    run_dir = tmp_path_factory.mktemp("completed") / "run"
    assert train(compose_cfg(tiny_overrides(synth_root), run_dir))["status"] == "completed"
    return run_dir


# --------------------------------------------------------------------------
# 1. Ctrl-C and SIGTERM: the record reads "interrupted"
# --------------------------------------------------------------------------

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}


@pytest.fixture(scope="module")
def signalled(synth_root, tmp_path_factory):
    """A long run per signal, side by side, each sent its signal once it is training (its first epoch's
    last.ckpt written): name -> (exit status, stderr, run folder)."""
    tmp = tmp_path_factory.mktemp("signals")
    procs = {name: _popen(tiny_overrides(synth_root) + [FOREVER, "threads=1", f"hydra.run.dir={tmp / name}"])
             for name in SIGNALS}
    out = {}
    try:
        for name, proc in procs.items():
            _wait_for(tmp / name / "checkpoints" / "last.ckpt", proc)
            proc.send_signal(SIGNALS[name])
        for name, proc in procs.items():
            _, stderr = proc.communicate(timeout=120)
            out[name] = (proc.returncode, stderr, tmp / name)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    return out


@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_signal_during_training_records_interrupted(signalled, name):
    rc, stderr, run_dir = signalled[name]
    assert rc == 128 + SIGNALS[name], stderr[-3000:]          # 130 for Ctrl-C, 143 for SIGTERM
    assert "Traceback" not in stderr, stderr[-3000:]
    rec = _record(run_dir)
    assert rec["status"] == "interrupted" and name in rec["error"], rec.get("error")
    # what it had trained is kept, and where to resume from
    assert rec["epochs"] >= 1 and len(rec["history"]) == rec["epochs"]
    assert Path(rec["checkpoints"]["last"]).is_file()
    assert stderr.strip().splitlines()[-1] == f"{rec['error']}; recorded in {run_dir / 'metrics.json'}"


@pytest.mark.parametrize("where", ["fresh", "resume"])
def test_sigterm_before_fitting_is_recorded_and_handlers_are_restored(where, synth_root, completed_run,
                                                                      tmp_path, monkeypatch):
    """SIGTERM during data set-up (before Lightning has a handler of its own) is an interrupted run; in a
    resumed run's folder it goes beside the earlier record, which stays byte for byte."""
    import src.train as T
    from src.record import STOP_SIGNALS

    run_dir = tmp_path / "run"
    overrides = tiny_overrides(synth_root)
    if where == "resume":
        shutil.copytree(completed_run, run_dir)
        overrides += ["resume=true", "trainer.max_epochs=2"]
    before = (run_dir / "metrics.json").read_bytes() if where == "resume" else None
    real = T.build_datamodule

    def build_then_terminated(cfg):
        real(cfg)
        os.kill(os.getpid(), signal.SIGTERM)      # the handler raises here, at the next instruction
        time.sleep(5)
        raise AssertionError("SIGTERM did not stop the run")

    monkeypatch.setattr(T, "build_datamodule", build_then_terminated)
    handlers = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    with pytest.raises(T.RunInterrupted) as info:
        T.train(compose_cfg(overrides, run_dir))
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == handlers
    assert info.value.signum == signal.SIGTERM and info.value.exit_status == 143
    rec = json.loads(info.value.record.read_text())
    assert rec["status"] == "interrupted" and rec["error"] == "interrupted by SIGTERM"
    if where == "fresh":
        assert info.value.record == run_dir / "metrics.json"
        assert not (run_dir / "checkpoints").exists()
    else:
        assert info.value.record.name.startswith("metrics.attempt-")
        assert (run_dir / "metrics.json").read_bytes() == before


# --------------------------------------------------------------------------
# 2-3. resumes and checkpoints checked before any data work; trainer.max_epochs < 1 refused
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def failed_resume(synth_root, completed_run, tmp_path_factory):
    """``resume=true`` in a copy of a completed run whose last.ckpt is truncated (a copy cut short, a full
    disk): (exit status, stdout, stderr, run folder, the checkpoint)."""
    resumed = tmp_path_factory.mktemp("resume") / "run"
    shutil.copytree(completed_run, resumed)
    last = resumed / "checkpoints" / "last.ckpt"
    last.write_bytes(last.read_bytes()[:1000])
    proc = _popen(tiny_overrides(synth_root) + [f"hydra.run.dir={resumed}", "resume=true", "trainer.max_epochs=2"])
    stdout, stderr = proc.communicate(timeout=240)
    return proc.returncode, stdout, stderr, resumed, last


def test_a_failed_resume_keeps_the_earlier_record(failed_resume, completed_run):
    rc, stdout, stderr, run_dir, last = failed_resume
    assert rc == 2, stderr[-3000:]
    assert "Traceback" not in stderr + stdout, stderr[-3000:]
    errors = [ln for ln in stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and f"resume=true: checkpoint {last}" in errors[0] and "truncated" in errors[0]
    # the completed record is there byte for byte; the failed attempt is recorded beside it, and the log says so
    assert (run_dir / "metrics.json").read_bytes() == (completed_run / "metrics.json").read_bytes()
    attempts = list(run_dir.glob("metrics.attempt-*.json"))
    assert len(attempts) == 1
    rec = json.loads(attempts[0].read_text())
    assert rec["status"] == "failed" and str(last) in rec["error"]
    assert f"is recorded in {attempts[0]}" in stdout


def _refused(overrides, tmp_path, error):
    """``train`` with ``overrides`` on a missing data set: the error, and the run's record. Raising
    ``error`` (not a missing ``data.root``) shows the check comes before any data work."""
    from src.train import train

    run_dir = tmp_path / "run"
    with pytest.raises(error) as info:
        train(compose_cfg(tiny_overrides(tmp_path / "no_such_data") + overrides, run_dir))
    message = str(info.value)
    assert "\n" not in message and "no_such_data" not in message
    return message, _record(run_dir)


@pytest.mark.parametrize("kind, words", [("text", ["not a readable PyTorch checkpoint"]),
                                         ("pickle", ["cannot be loaded safely", "pickled Python objects (one of them: argparse.Namespace)"])])
def test_an_unreadable_checkpoint_is_one_clear_line_before_any_data_work(kind, words, tmp_path):
    from src.errors import CheckpointError

    path = tmp_path / f"{kind}.ckpt"
    if kind == "text":
        path.write_text("not a checkpoint\n")
    else:
        # a Python object in the checkpoint: torch.load(weights_only=True) refuses to unpickle it
        torch.save({"state_dict": {}, "hyper_parameters": {}, "payload": argparse.Namespace(cmd="rm")}, path)
    message, rec = _refused([f"ckpt_path={path}"], tmp_path, CheckpointError)
    assert message.startswith(f"ckpt_path={path}: checkpoint {path}")
    for w in words:
        assert w in message
    assert "\x1b" not in message                  # torch's own message carries terminal escape codes
    assert rec["status"] == "failed"               # a run this invocation started: metrics.json says so


@pytest.mark.parametrize("value", ["-1", "0", "2.5"])
def test_max_epochs_below_one_is_refused_naming_the_key(value, tmp_path):
    from src.errors import ConfigError

    message, _ = _refused([f"trainer.max_epochs={value}"], tmp_path, ConfigError)
    assert message.startswith(f"trainer.max_epochs={value}: ") and "at least 1" in message


@pytest.mark.parametrize("overrides, words", [
    (["backbone=resnet18"], ["regressor model with backbone alexnet", "backbone resnet18"]),
    (["model.head.hidden=256"], ["does not fit the configured model", "head."]),
    (["trainer.max_epochs=1"], ["has trained 1 epoch(s)", "trainer.max_epochs=1", "above 1"]),
])
def test_a_resume_must_match_the_configured_model(overrides, words, synth_root, completed_run, tmp_path):
    from src.errors import RectgraspError
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + ["trainer.max_epochs=2", f"ckpt_path={completed_run}/checkpoints/"
                                                    "last.ckpt", "backbone.pretrained=false"] + overrides,
                      tmp_path / "run")
    with pytest.raises(RectgraspError) as info:
        train(cfg)
    for w in words:
        assert w in str(info.value)
    assert not (tmp_path / "run" / "checkpoints").exists()


# --------------------------------------------------------------------------
# 4. a cache build killed with kill -9: its folder is removed by the next build of the key
# --------------------------------------------------------------------------

SPEC = {"backbone": {"name": "x", "weights": "abc"}, "crop_size": 300}
SHAPE = (500, 1, 1000)          # 500 images x 1 variant x 1000 float16 features: 1 MB


def _get(root: Path, build):
    n, v, f = SHAPE
    return C.get_or_build(root, SPEC, n, f, [(0.0, 1.0)] * v, [str(i) for i in range(n)], build)


def _build_then_hang(root):
    def build(out):
        out[...] = 1.0
        out.flush()
        time.sleep(600)
    _get(Path(root), build)


def _disk_bytes(folder: Path) -> int:
    return sum(f.stat().st_blocks * 512 for f in folder.rglob("*"))


def _fill(out):
    out[...] = 2.0


def test_a_killed_cache_build_is_removed_by_the_next_build(tmp_path, caplog):
    root = tmp_path / "cache"
    proc = mp.get_context("fork").Process(target=_build_then_hang, args=(root,))
    proc.start()
    deadline = time.time() + 60
    while not list(root.glob(".*.building/features.npy")) and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)                                  # the features are written; it sleeps
    os.kill(proc.pid, signal.SIGKILL)
    proc.join(10)
    (stale,) = root.glob(".*.building")
    size = _disk_bytes(stale)
    assert size >= 1_000_000
    with caplog.at_level(logging.INFO, logger="src.data.cache"):
        cache = _get(root, _fill)
    assert np.all(cache.features == 2.0)
    assert not list(root.glob(".*.building"))
    msg = [r.getMessage() for r in caplog.records if "stale build" in r.getMessage()]
    assert len(msg) == 1 and str(stale) in msg[0] and f"pid {proc.pid}" in msg[0]
    assert f"freeing {size / 1e6:.1f} MB" in msg[0]


def test_only_builds_whose_owner_is_gone_are_removed(tmp_path, caplog):
    root = tmp_path / "cache"
    key = _get(root, _fill).path.name
    shutil.rmtree(root / key)                        # so that the next call builds (and cleans up) again
    dead = subprocess.Popen(["true"])
    dead.wait()
    alive = subprocess.Popen(["sleep", "60"])
    here = socket.gethostname()
    owners = {
        "dead": {"pid": dead.pid, "host": here, "started": None},
        "reused_pid": {"pid": alive.pid, "host": here, "started": -1},      # the pid now runs something else
        "no_owner": None,
        "alive": {"pid": alive.pid, "host": here, "started": C._start_time(alive.pid)},
        "other_host": {"pid": dead.pid, "host": here + "-elsewhere", "started": None},
    }
    for name, owner in owners.items():
        d = root / f".{key}.{name}.building"
        d.mkdir()
        (d / "features.npy").write_bytes(b"\1" * 10_000)
        if owner is not None:
            (d / C.OWNER_FILE).write_text(json.dumps(owner))
    try:
        with caplog.at_level(logging.INFO, logger="src.data.cache"):
            _get(root, _fill)
    finally:
        alive.kill()
    left = sorted(p.name.split(".")[2] for p in root.glob(".*.building"))
    assert left == ["alive", "other_host"]
    removed = [r.getMessage() for r in caplog.records if "stale build" in r.getMessage()]
    assert len(removed) == 3 and all("MB" in m for m in removed)
    assert any("keeping" in r.getMessage() and "alive" in r.getMessage() for r in caplog.records)
    assert not (root / key / C.OWNER_FILE).exists()    # a finished cache holds its features and index only


# --------------------------------------------------------------------------
# 5. a sweep with a failed job exits 1, after the report; the switch keeps exit status 0
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def failed_sweep(synth_root, tmp_path_factory):
    """``-m data.batch_size=8,0``: job 1 fails. (exit status, stdout, stderr, sweep folder)."""
    sweep = tmp_path_factory.mktemp("sweep") / "sweep"
    proc = _popen(tiny_overrides(synth_root) + ["data.batch_size=8,0", "hydra.callbacks.report.plots=false",
                                                f"hydra.sweep.dir={sweep}"], multirun=True)
    stdout, stderr = proc.communicate(timeout=300)
    return proc.returncode, stdout, stderr, sweep


def test_a_sweep_with_a_failed_job_exits_1_after_the_report(failed_sweep):
    rc, stdout, stderr, sweep = failed_sweep
    assert rc == 1, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    jobs = sorted(p for p in sweep.iterdir() if (p / "metrics.json").is_file())
    assert [_record(j)["status"] for j in jobs] == ["completed", "failed"]        # both jobs ran
    report = (sweep / "report.md").read_text()
    assert "data.batch_size must be a positive integer" in report
    assert stderr.strip().splitlines()[-1] == (f"1 of 2 jobs failed; sweep folder: {sweep} "
                                               f"(report: {sweep / 'report.md'})")


def test_a_rerun_sweep_skips_its_completed_jobs(failed_sweep, synth_root, tmp_path):
    """Issue #21 item 6: the rerun of a sweep (here into a copy of one whose job 1 failed) skips the job whose
    record says completed with the same settings, and runs the other again."""
    sweep = tmp_path / "sweep"
    shutil.copytree(failed_sweep[3], sweep)
    jobs = sorted(p for p in sweep.iterdir() if (p / "metrics.json").is_file())
    before = [(j / "metrics.json").read_bytes() for j in jobs]
    proc = _popen(tiny_overrides(synth_root) + ["data.batch_size=8,0", "hydra.callbacks.report.plots=false",
                                                f"hydra.sweep.dir={sweep}"], multirun=True)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr[-3000:]
    assert f"job already completed in {jobs[0]} with these settings: skipped" in stdout + stderr
    assert (jobs[0] / "metrics.json").read_bytes() == before[0]              # not retrained
    # the failed one ran again (and failed before training, so its attempt is recorded beside the record)
    attempts = list(jobs[1].glob("metrics.attempt-*.json"))
    assert len(attempts) == 1 and json.loads(attempts[0].read_text())["status"] == "failed"
    assert "1 of 2 jobs failed" in stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("switch, exits", [([], True), (["hydra.callbacks.report.exit_nonzero=false"], False)])
def test_the_switch_keeps_exit_status_0(switch, exits, tmp_path):
    """The callback as ``conf/hydra/default.yaml`` makes it, at the end of a sweep with a failed job."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from src.record import write_record

    write_record(tmp_path / "0_seed=0", {"status": "completed", "metrics": {}})
    write_record(tmp_path / "1_seed=1", {"status": "failed", "error": "ConfigError: bad", "metrics": {}})
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="train", return_hydra_config=True,
                      overrides=[f"hydra.sweep.dir={tmp_path}", "hydra.callbacks.report.plots=false", *switch])
    callback = instantiate(cfg.hydra.callbacks.report)
    if exits:
        with pytest.raises(SystemExit) as info:
            callback.on_multirun_end(config=cfg)
        assert info.value.code == 1
    else:
        callback.on_multirun_end(config=cfg)
    assert (tmp_path / "report.md").is_file()


def test_exit_status_counts_every_job_that_did_not_complete(tmp_path):
    from src.record import write_record
    from src.report.callback import exit_if_jobs_failed

    for num, status in enumerate(["completed", "interrupted", "completed"]):
        write_record(tmp_path / f"{num}_seed={num}", {"status": status, "metrics": {}})
    (tmp_path / "3_seed=3" / ".hydra").mkdir(parents=True)                # killed before it wrote a record
    (tmp_path / "3_seed=3" / ".hydra" / "overrides.yaml").write_text("- seed=3\n")
    with pytest.raises(SystemExit) as info:
        exit_if_jobs_failed(tmp_path)
    assert info.value.code == 1
    for d in ("1_seed=1", "3_seed=3"):
        shutil.rmtree(tmp_path / d)
    exit_if_jobs_failed(tmp_path)                    # all complete: returns


# --------------------------------------------------------------------------
# 6. data summaries: every NaN-dropped rectangle counted, the samples without positives named
# --------------------------------------------------------------------------

NAN_RECT = "NaN NaN\n" * 4


def test_data_summaries_count_every_dropped_rectangle_and_name_the_empty_samples(synth_root, tmp_path, caplog):
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    rel = {s: s.pos.relative_to(synth_root).as_posix() for s in samples}
    write = {rel[samples[1]]: (NAN_RECT * 3).encode(),                              # all NaN: excluded, 3 dropped
             rel[samples[2]]: (samples[2].pos.read_text().rstrip("\n") + "\n" + NAN_RECT).encode()}  # 1 dropped
    write.update({rel[s]: b"" for s in samples[20:31]})                              # 11 more without positives
    root = variant_set(synth_root, tmp_path / "set", write=write)
    dm = GraspDataModule(root=str(root), input_size=64, crop_size=300, batch_size=8, batches_per_epoch=2, seed=0)
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    empty = [samples[1]] + samples[20:31]
    names = [s.pos.name.replace("cpos.txt", "") for s in empty]
    text = caplog.text
    assert f"12 of {len(samples)} samples have no positive rectangle and are excluded: " \
           f"{', '.join(names[:10])} and 2 more" in text
    assert names[10] not in text
    # 3 + 1: the excluded sample's rectangles are counted too
    assert f"4 rectangle(s) with NaN coordinates were dropped, in 2 sample(s): {names[0]} (3), " in text
    assert sum(len(s) for s in dm.stores.values()) == len(samples) - 12


def test_a_folder_given_as_a_checkpoint_is_named_a_folder_with_the_checkpoints_in_it(tmp_path):
    """Issue #21: a run folder given as the checkpoint was reported as missing."""
    from src.errors import CheckpointError
    from src.inference import inspect_checkpoint

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    for name in ("best.ckpt", "last.ckpt"):
        (run / "checkpoints" / name).write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"is a folder, not a checkpoint file; it holds "
                                              r"checkpoints/best\.ckpt, checkpoints/last\.ckpt"):
        inspect_checkpoint(run)
    with pytest.raises(CheckpointError, match="does not exist"):
        inspect_checkpoint(run / "nope.ckpt")


@pytest.mark.parametrize("value", [-3, 0, 2.5, "two"])
def test_a_bad_thread_count_is_one_line_naming_the_key(value, tmp_path):
    """Issue #21: threads=-3 ended in a traceback; now every tool refuses it naming `threads`."""
    from src.errors import ConfigError, positive_int
    from src.train import train

    with pytest.raises(ConfigError, match=r"^threads=.*: must be a whole number, at least 1$"):
        positive_int(value, "threads")
    with pytest.raises(ConfigError, match="threads="):
        train(compose_cfg(tiny_overrides(tmp_path / "data") + [f"threads={value}"], tmp_path / "run"))
    assert positive_int(2, "threads") == 2 and positive_int("3", "threads") == 3


def test_a_diverging_training_stops_as_diverged_naming_its_samples(synth_root, tmp_path):
    """Issue #21 bug 1's last line of defence: a loss that goes non-finite (here: lr 1e30) stops the run
    at that batch with status ``diverged`` and the batch's samples named, never ``completed``, and no
    checkpoint of the poisoned weights."""
    from src.errors import TrainingDiverged
    from src.train import train

    extra = ["model=dense", "backbone=unet", "backbone.channels=8"]     # (the regressor's tanh head saturates)
    run = tmp_path / "run"
    cfg = compose_cfg(tiny_overrides(synth_root) + extra + ["optimizer.lr=1e30", "trainer.max_epochs=3",
                                                             "data.batches_per_epoch=4"], run)
    with pytest.raises(TrainingDiverged) as info:
        train(cfg)
    message = str(info.value)
    assert message.startswith("training diverged: train/loss is ") and " at epoch " in message
    assert "the batch's samples: pcd01" in message and "lower optimizer.lr" in message
    rec = _record(run)
    assert rec["status"] == "diverged" and rec["error"].startswith("TrainingDiverged: training diverged")
    assert not (run / "checkpoints" / "best.ckpt").exists()


def test_the_divergence_message_names_the_samples_with_non_finite_inputs():
    from types import SimpleNamespace

    from src.callbacks import StopOnNonFinite
    from src.errors import TrainingDiverged

    x = torch.zeros(3, 3, 4, 4)
    x[1, 2, 0, 0] = float("inf")
    trainer = SimpleNamespace(current_epoch=4, datamodule=SimpleNamespace(
        stores={"train": SimpleNamespace(names=["pcd0100", "pcd0101", "pcd0102", "pcd0103"])}))
    batch = {"x": x, "image": torch.tensor([3, 1, 3])}
    StopOnNonFinite().on_train_batch_end(trainer, None, {"loss": torch.tensor(0.5)}, batch, 6)   # finite: nothing
    with pytest.raises(TrainingDiverged) as info:
        StopOnNonFinite().on_train_batch_end(trainer, None, {"loss": torch.tensor(float("nan"))}, batch, 6)
    assert str(info.value) == (
        "training diverged: train/loss is nan at epoch 5, batch 7; the batch's samples: pcd0101, pcd0103; "
        "1 of them carry non-finite input values: pcd0101 (check their depth and labels: python -m "
        "src.data.prepare). No checkpoint of this epoch was written")


def test_labels_centred_far_outside_the_image_are_dropped_and_counted(synth_root, tmp_path, caplog):
    """Issue #21: a typo'd coordinate (1e30, 4e9) is not a grasp; with crop_center=gt it would put the crop at
    8e28. A rectangle centred beyond half the image's size outside it is dropped, per file and in the
    summary; one just past the edge (an object cut by the frame) is kept."""
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    assert cornell.png_size(sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)[0].rgb) == (640, 480)
    assert cornell.png_size(tmp_path) is None
    near_edge = "630 100\n660 100\n660 110\n630 110\n"          # centre (645, 105): 5 px past the right edge
    far = "1e30 0\n1e30 10\n1.00001e30 10\n1.00001e30 0\n" + "4e9 5\n4e9 15\n4.0001e9 15\n4.0001e9 5\n"
    label = tmp_path / "pcd0100cpos.txt"
    label.write_text(near_edge + far + "100 100\n140 100\n140 120\n100 120\n")
    r = cornell.read_rectangles(label, (640, 480))
    assert (len(r.corners), r.dropped_outside, r.dropped_nan, r.dropped_degenerate) == (2, 2, 0, 0)
    assert len(cornell.read_rectangles(label).corners) == 4          # no image size given: no range check

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    rel = samples[3].pos.relative_to(synth_root).as_posix()
    root = variant_set(synth_root, tmp_path / "set",
                       write={rel: (samples[3].pos.read_text().rstrip("\n") + "\n" + far).encode()})
    dm = GraspDataModule(root=str(root), input_size=64, crop_size=300, batch_size=8, batches_per_epoch=2, seed=0,
                         crop_center="gt")
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    name = samples[3].pos.name.replace("cpos.txt", "")
    assert f"2 rectangle(s) centred outside the image were dropped, in 1 sample(s): {name} (2)" in caplog.text
    centres = np.concatenate([np.asarray(s.centers) for s in dm.stores.values()])
    assert np.abs(centres).max() < 1000                                # no crop centred at 8e28
    from src.data.prepare import prepare

    report = prepare(root, progress=False)
    assert report.other_dropped == 2 and report.other_files == [str(root / rel)]
    assert f"degenerate or off-image rectangles dropped: 2 (in 1 file: {root / rel})" in report.summary()


def test_a_sweep_killed_before_some_jobs_counts_them_as_failed(tmp_path, capsys):
    """Issue #21 item 6: after a kill -9 only 2 of a 3-job sweep's folders exist; the report and the exit
    status count the planned 3 (Hydra's basic sweeper: 3 seeds x 1), not the 2 found."""
    from src.report.callback import exit_if_jobs_failed
    from src.report.results import planned_jobs

    sweep = tmp_path / "sweep"
    for n in (0, 1):
        job = sweep / f"{n}_seed={n + 1}"
        (job / ".hydra").mkdir(parents=True)
        (job / ".hydra" / "overrides.yaml").write_text(f"- seed={n + 1}\n")
        (job / "metrics.json").write_text(json.dumps({"status": "completed", "metrics": {"val/acc": 0.5}}))
    (sweep / "multirun.yaml").write_text(
        "hydra:\n  sweeper:\n    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper\n"
        "    params:\n      data.fold: 0,1\n  overrides:\n    task:\n    - seed=1,2,3\n    - data.fold=0\n"
        "    - lr=1e-3\n")
    assert planned_jobs(sweep) == 3                  # the command line's data.fold=0 replaces the params' 0,1
    with pytest.raises(SystemExit) as info:
        exit_if_jobs_failed(sweep)
    assert info.value.code == 1
    assert capsys.readouterr().err.strip() == f"1 of 3 jobs failed (1 never started); sweep folder: {sweep}"
    from src.report.render import write_report

    report = write_report(sweep, plots=False).read_text()
    assert "3 planned, 1 never started" in report


def test_depth_holes_are_counted_in_the_data_summary(synth_root, tmp_path, caplog):
    """Issue #21 item 1: out-of-range and non-finite depth pixels are holes, inpainted and counted."""
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    s = samples[5]
    depth = cornell.read_depth_tiff(s.depth_tiff)
    depth[240, 320], depth[0, 0], depth[1, 1] = 7e4, np.nan, -1.0     # too far, not finite, not positive
    ok, buf = cv2.imencode(".tiff", depth)
    rel = s.depth_tiff.relative_to(synth_root).as_posix()
    root = variant_set(synth_root, tmp_path / "set", write={rel: buf.tobytes()})
    before = int(cornell.depth_holes(cornell.read_depth_tiff(s.depth_tiff)).sum())
    dm = GraspDataModule(root=str(root), input_size=64, crop_size=300, batch_size=8, batches_per_epoch=2, seed=0)
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    name = s.pos.name.replace("cpos.txt", "")
    assert f"{name} ({before + 3})" in caplog.text and "hole pixel(s) inpainted" in caplog.text
    for store in dm.stores.values():
        for i in range(len(store)):
            assert np.isfinite(np.asarray(store.depth[i], dtype=np.float32)).all()
