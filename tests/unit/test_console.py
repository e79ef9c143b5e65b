"""A quiet, single console (src.utils.quiet_console): a short `python -m src.train` prints each line once,
no litlogger advert, and keeps its end-of-run summary line."""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter

import pytest

from helpers import REPO, cli_env, tiny_overrides, train_cli

HYDRA_PREFIX = re.compile(r"^\[\d{4}-\d\d-\d\d [\d:,.]+\]\[[^\]]*\]\[[A-Z]+\] - ")   # [time][logger][LEVEL] -
BARE_LEVEL = re.compile(r"^(DEBUG|INFO|WARNING|ERROR|CRITICAL): ")                   # logging's default format
# progress bars: tqdm's "50%|###  | 1/2 [00:01<00:01, 1.50it/s]", Rich's "Epoch 0/0 ━━━ 2/2 0:00:00 • 2.46it/s"
PROGRESS = re.compile(r"\[\d+:\d+(:\d+)?<|\d(it/s|s/it)|\d+%\||━")
RICH_METRICS = re.compile(r"^ {20,}\S")     # the metrics Rich's bar prints under itself, far indented


def console_lines(text: str) -> list[str]:
    """The messages of a console capture: prefixes removed, progress-bar updates (``\\r``-separated) left out."""
    lines = []
    for raw in re.split(r"[\r\n]+", text):
        line = BARE_LEVEL.sub("", HYDRA_PREFIX.sub("", raw.strip())).strip()
        if line and not PROGRESS.search(line) and not RICH_METRICS.match(raw):
            lines.append(line)
    return lines


def test_console_lines_normalise():
    text = ("[2026-01-02 03:04:05,678][lightning.pytorch.utilities.rank_zero][INFO] - GPU available: False\n"
            "INFO: GPU available: False\r"
            "Epoch 0:  50%|#####     | 1/2 [00:01<00:01,  1.50it/s]\rEpoch 0: 100%|##########| 2/2 [00:02<00:00]\n"
            "Epoch 0/0  ━━━━━━━━━━ 2/2 0:00:00 • 0:00:00 2.46it/s val/acc: 0.000\n"
            "                                                             val/acc_best: 0.000\n"
            "val/acc 0.5 | logs: x\n\n")
    assert console_lines(text) == ["GPU available: False", "GPU available: False", "val/acc 0.5 | logs: x"]


def test_short_training_prints_each_line_once(synth_root, tmp_path):
    args = tiny_overrides(synth_root) + ["trainer.enable_progress_bar=true", f"hydra.run.dir={tmp_path / 'run'}"]
    p = subprocess.run(train_cli(args), cwd=REPO, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True, timeout=240)
    assert p.returncode == 0, p.stdout
    lines = console_lines(p.stdout)
    twice = {line: n for line, n in Counter(lines).items() if n > 1}
    assert not twice, p.stdout
    assert "litlogger" not in p.stdout
    summary = [line for line in lines if re.match(r"val/acc \d\.\d{3} \(best .*\| logs: ", line)]
    assert len(summary) == 1 and str(tmp_path / "run") in summary[0], p.stdout
    assert any(line.startswith("GPU available") for line in lines)     # Lightning's own INFO lines still come


def test_a_run_in_a_log_file_prints_one_line_per_epoch_and_no_bar(synth_root, tmp_path):
    """trainer.enable_progress_bar=auto (the default) with the output in a file (nohup, SLURM, CI): no bar's
    carriage returns, one line per epoch with its scalars and time, in the console and in train.log."""
    args = [a for a in tiny_overrides(synth_root) if not a.startswith("trainer.enable_progress_bar")]
    args += ["trainer.max_epochs=2", f"hydra.run.dir={tmp_path / 'run'}"]
    p = subprocess.run(train_cli(args), cwd=REPO, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True, timeout=240)
    assert p.returncode == 0, p.stdout
    assert "\r" not in p.stdout and not PROGRESS.search(p.stdout), p.stdout
    epoch = re.compile(r"epoch (\d)/2 \| train/loss \d+\.\d{3} \| val/loss \d+\.\d{3} \| val/acc \d\.\d{3} "
                       r"\(best \d\.\d{3}\) \| \d+\.\d s$")
    for text in (p.stdout, (tmp_path / "run" / "train.log").read_text()):
        found = [m.group(1) for line in console_lines(text) if (m := epoch.search(line))]
        assert found == ["1", "2"], text


def test_progress_bar_setting():
    from lightning.pytorch.callbacks import TQDMProgressBar

    from src.callbacks import epoch_line
    from src.errors import ConfigError
    from src.build import progress_bar

    callbacks: list = []
    assert progress_bar(True, callbacks) is True and [type(c) for c in callbacks] == [TQDMProgressBar]
    assert progress_bar(True, callbacks) is True and len(callbacks) == 1      # one bar, never two
    assert progress_bar(False, []) is False
    assert progress_bar("auto", []) is sys.stderr.isatty()
    with pytest.raises(ConfigError, match="trainer.enable_progress_bar"):
        progress_bar("sometimes", [])
    assert epoch_line(2, 25, {"train/loss": 0.41234, "val/acc": 0.828, "val/acc_best": 0.84375}, 41.24) == \
        "epoch 3/25 | train/loss 0.412 | val/acc 0.828 (best 0.844) | 41.2 s"
