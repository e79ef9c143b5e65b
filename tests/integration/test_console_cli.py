"""A short ``python -m src.train`` prints each line once, no litlogger advert, one line per epoch in a log
file, and its end-of-run summary line (the console of src.callbacks.quiet_console)."""

from __future__ import annotations

import re
from collections import Counter

from helpers import PROGRESS, console_lines, run_module, tiny_overrides


def test_short_training_prints_each_line_once(synth_root, tmp_path):
    args = tiny_overrides(synth_root) + ["trainer.enable_progress_bar=true", f"hydra.run.dir={tmp_path / 'run'}"]
    p = run_module("src.train", args, merge_stderr=True)
    assert p.returncode == 0, p.stdout
    lines = console_lines(p.stdout)
    twice = {line: n for line, n in Counter(lines).items() if n > 1}
    assert not twice, p.stdout
    assert "litlogger" not in p.stdout
    summary = [line for line in lines if re.match(r"val/acc \d\.\d{3} \(best .*\| logs: ", line)]
    assert len(summary) == 1 and str(tmp_path / "run") in summary[0], p.stdout
    assert "at epoch 1/1;" in summary[0], summary       # counted as the epoch lines count: from 1, of max_epochs
    assert any(line.startswith("GPU available") for line in lines)     # Lightning's own INFO lines still come


def test_a_run_in_a_log_file_prints_one_line_per_epoch_and_no_bar(synth_root, tmp_path):
    """trainer.enable_progress_bar=auto (the default) with the output in a file (nohup, SLURM, CI): no bar's
    carriage returns, one line per epoch with its scalars and time, in the console and in train.log."""
    args = [a for a in tiny_overrides(synth_root) if not a.startswith("trainer.enable_progress_bar")]
    args += ["trainer.max_epochs=2", f"hydra.run.dir={tmp_path / 'run'}"]
    p = run_module("src.train", args, merge_stderr=True)
    assert p.returncode == 0, p.stdout
    assert "\r" not in p.stdout and not PROGRESS.search(p.stdout), p.stdout
    epoch = re.compile(r"epoch (\d)/2 \| train/loss \d+\.\d{3} \| val/loss \d+\.\d{3} \| val/acc \d\.\d{3} "
                       r"\(best \d\.\d{3}\) \| \d+\.\d s$")
    for text in (p.stdout, (tmp_path / "run" / "train.log").read_text()):
        found = [m.group(1) for line in console_lines(text) if (m := epoch.search(line))]
        assert found == ["1", "2"], text


def test_an_old_key_on_the_command_line_is_one_error_naming_the_new_key(tmp_path):
    """Issue #20: angle= moved to model.angle=, and backbone=unet to model=dense model/net=unet; Hydra would
    answer "Key 'angle' is not in struct" (or list the backbone files), after its imports."""
    for arg, new in (("angle=sincos2", "model.angle=sincos2"), ("backbone=unet", "model=dense model/net=unet")):
        p = run_module("src.train", ["-m", arg, f"hydra.sweep.dir={tmp_path / 'sweep'}"], merge_stderr=True)
        assert p.returncode == 2, p.stdout
        errors = [line for line in console_lines(p.stdout) if line.startswith("error:")]
        assert len(errors) == 1 and new in errors[0] and "Traceback" not in p.stdout, p.stdout
    assert not (tmp_path / "sweep").exists()
