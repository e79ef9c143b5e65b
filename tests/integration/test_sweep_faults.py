"""Faults of a sweep (issues #13, #21): a failed job (exit status 1 after the report, the switch that keeps 0),
a rerun after a kill that skips the completed jobs, and the jobs a kill stopped before they started."""

from __future__ import annotations

import json
import shutil

import pytest

from helpers import REPO, record_of, run_cli, tiny_overrides


@pytest.fixture(scope="module")
def failed_sweep(synth_root, tmp_path_factory):
    """``-m data.batch_size=8,0``: job 1 fails. (exit status, stdout, stderr, sweep folder)."""
    sweep = tmp_path_factory.mktemp("sweep") / "sweep"
    proc = run_cli(tiny_overrides(synth_root) + ["data.batch_size=8,0", "hydra.callbacks.report.plots=false",
                                                 f"hydra.sweep.dir={sweep}"], multirun=True, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr, sweep



def test_a_sweep_with_a_failed_job_exits_1_after_the_report(failed_sweep):
    rc, stdout, stderr, sweep = failed_sweep
    assert rc == 1, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    jobs = sorted(p for p in sweep.iterdir() if (p / "metrics.json").is_file())
    assert [record_of(j)["status"] for j in jobs] == ["completed", "failed"]        # both jobs ran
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
    proc = run_cli(tiny_overrides(synth_root) + ["data.batch_size=8,0", "hydra.callbacks.report.plots=false",
                                                 f"hydra.sweep.dir={sweep}"], multirun=True, timeout=300)
    stdout, stderr = proc.stdout, proc.stderr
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


def test_an_old_sweeps_report_also_gives_its_command_with_todays_keys(tmp_path):
    """A sweep run before keys moved (``backbone=unet``, ``data.input_size``): its report prints the command
    as it was, and beside it the same sweep as it would be written today."""
    from src.report.render import write_report

    sweep = tmp_path / "old"
    job = sweep / "0_seed=0"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "overrides.yaml").write_text("- seed=0\n")
    (job / "metrics.json").write_text(json.dumps({"status": "completed", "metrics": {"val/acc": 0.5}}))
    (sweep / "multirun.yaml").write_text(
        "hydra:\n  overrides:\n    hydra:\n    - hydra.mode=MULTIRUN\n    task:\n    - backbone=unet\n"
        "    - data.input_size=96\n    - seed=0\n")
    report = write_report(sweep, plots=False).read_text()
    assert "* **Sweep command:** `python -m src.train -m backbone=unet data.input_size=96 seed=0`" in report
    assert ("* **The same sweep with today's keys:** `python -m src.train -m model=dense model/net=unet "
            "view.input_size=96 seed=0`") in report
