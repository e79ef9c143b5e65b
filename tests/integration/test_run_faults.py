"""Faults of a training run, each reproduced and checked (issues #13, #21): Ctrl-C and SIGTERM (real signals
to ``python -m src.train``), failed and mismatched resumes, unreadable checkpoints, ``trainer.max_epochs`` < 1,
bad thread counts, and a loss that goes non-finite."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import time
from pathlib import Path

import pytest
import torch

from helpers import compose_cfg, popen_train, record_of, run_cli, tiny_dense_overrides, tiny_overrides, wait_for


#: the ``trainer.max_epochs`` of a run that must still be training when the signal comes
FOREVER = "trainer.max_epochs=1000"



@pytest.fixture(scope="module")
def completed_run(synth_root, tmp_path_factory) -> Path:
    """A completed one-epoch run (metrics.json, checkpoints/last.ckpt). Read-only: copy it to change it."""
    from src.train import train

    run_dir = tmp_path_factory.mktemp("completed") / "run"
    assert train(compose_cfg(tiny_overrides(synth_root), run_dir))["status"] == "completed"
    return run_dir



SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}



@pytest.fixture(scope="module")
def signalled(synth_root, tmp_path_factory):
    """A long run per signal, side by side, each sent its signal once it is training (its first epoch's
    last.ckpt written): name -> (exit status, stderr, run folder)."""
    tmp = tmp_path_factory.mktemp("signals")
    procs = {name: popen_train(tiny_overrides(synth_root) + [FOREVER, "threads=1", f"hydra.run.dir={tmp / name}"])
             for name in SIGNALS}
    out = {}
    try:
        for name, proc in procs.items():
            wait_for(tmp / name / "checkpoints" / "last.ckpt", proc)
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
    rec = record_of(run_dir)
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



@pytest.fixture(scope="module")
def failed_resume(synth_root, completed_run, tmp_path_factory):
    """``resume=true`` in a copy of a completed run whose last.ckpt is truncated (a copy cut short, a full
    disk): (exit status, stdout, stderr, run folder, the checkpoint)."""
    resumed = tmp_path_factory.mktemp("resume") / "run"
    shutil.copytree(completed_run, resumed)
    last = resumed / "checkpoints" / "last.ckpt"
    last.write_bytes(last.read_bytes()[:1000])
    proc = run_cli(tiny_overrides(synth_root) + [f"hydra.run.dir={resumed}", "resume=true", "trainer.max_epochs=2"])
    return proc.returncode, proc.stdout, proc.stderr, resumed, last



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
    return message, record_of(run_dir)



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
    (["backbone=resnet18"], ["is a model=regressor backbone=alexnet model", "as a model=regressor backbone=resnet18"]),
    (["model=dense"], ["is a model=regressor backbone=alexnet model",
                       "as a model=dense model/net=unet backbone=alexnet model"]),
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

    extra = ["model.net.channels=8"]     # the dense family (the regressor's tanh head saturates)
    run = tmp_path / "run"
    cfg = compose_cfg(tiny_dense_overrides(synth_root) + extra + ["optimizer.lr=1e30", "trainer.max_epochs=3",
                                                             "data.batches_per_epoch=4"], run)
    with pytest.raises(TrainingDiverged) as info:
        train(cfg)
    message = str(info.value)
    assert message.startswith("training diverged: train/loss is ") and " at epoch " in message
    assert "the batch's samples: pcd01" in message and "lower optimizer.lr" in message
    rec = record_of(run)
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
