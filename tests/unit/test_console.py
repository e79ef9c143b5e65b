"""A quiet, single console (src.callbacks.quiet_console): how a console capture is read, and the progress-bar
setting; the command lines that print it are in ``tests/integration/test_console_cli.py``."""

from __future__ import annotations

import sys

import pytest

from helpers import console_lines

def test_console_lines_normalise():
    text = ("[2026-01-02 03:04:05,678][lightning.pytorch.utilities.rank_zero][INFO] - GPU available: False\n"
            "INFO: GPU available: False\r"
            "Epoch 0:  50%|#####     | 1/2 [00:01<00:01,  1.50it/s]\rEpoch 0: 100%|##########| 2/2 [00:02<00:00]\n"
            "Epoch 0/0  ━━━━━━━━━━ 2/2 0:00:00 • 0:00:00 2.46it/s val/acc: 0.000\n"
            "                                                             val/acc_best: 0.000\n"
            "val/acc 0.5 | logs: x\n\n")
    assert console_lines(text) == ["GPU available: False", "GPU available: False", "val/acc 0.5 | logs: x"]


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


@pytest.mark.parametrize("terminal", [True, False])
def test_auto_gives_tqdms_bar_on_a_terminal_and_none_in_a_file_with_rich_installed_or_not(terminal, monkeypatch):
    """``auto`` on a terminal: a live tqdm bar, which the Trainer uses as its bar whether Lightning sees rich
    installed (it would pick its rich bar for a plain ``enable_progress_bar=True``, checked below) or not;
    in a file: no bar at all (EpochLine prints instead)."""
    import lightning as L
    from lightning.pytorch.callbacks import RichProgressBar, TQDMProgressBar
    from lightning.pytorch.trainer.connectors import callback_connector

    from src.build import progress_bar

    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    kw = dict(logger=False, accelerator="cpu", enable_checkpointing=False, enable_model_summary=False)
    for rich in (True, False):
        monkeypatch.setattr(callback_connector, "_RICH_AVAILABLE", rich)    # what Lightning reads to choose
        assert type(L.Trainer(enable_progress_bar=True, **kw).progress_bar_callback) is (
            RichProgressBar if rich else TQDMProgressBar)                    # Lightning's own choice
        callbacks: list = []
        enabled = progress_bar("auto", callbacks)
        assert enabled is terminal and [type(c) for c in callbacks] == ([TQDMProgressBar] if terminal else [])
        trainer = L.Trainer(callbacks=callbacks, enable_progress_bar=enabled, **kw)
        assert type(trainer.progress_bar_callback) is (TQDMProgressBar if terminal else type(None))


@pytest.mark.parametrize("terminal", [True, False])
def test_the_long_loops_bar_is_live_on_a_terminal_and_one_line_in_a_file(terminal, monkeypatch):
    """LiveBar (the synthetic set, the feature cache, prepare): on a terminal tqdm draws its bar (carriage
    returns); in a file no frame at all, and one line at the end naming what was done: 3 updates of 2 and one
    of 1 are ``7 img``; disabled, nothing either way."""
    import io

    from src.utils import LiveBar

    for enabled in (True, False):
        err = io.StringIO()
        err.isatty = lambda: terminal
        monkeypatch.setattr(sys, "stderr", err)
        with LiveBar(7, "synthetic", "img", enabled, mininterval=0) as bar:
            for n in (2, 2, 2, 1):
                bar.update(n)
            bar.set_postfix({"failed": 0}, refresh=False)
        out = err.getvalue()
        if not enabled:
            assert out == ""
        elif terminal:
            assert "\r" in out and "7/7" in out
        else:
            assert "\r" not in out and out.splitlines() == [out.strip()]
            assert out.startswith("synthetic: 7 img in ") and out.strip().endswith(" s")


def test_a_loop_stopped_by_an_error_says_so_in_a_file(monkeypatch):
    """An exception through LiveBar's ``with`` (a worker's error, Ctrl-C): the one line says how far it got."""
    import io

    from src.utils import LiveBar

    err = io.StringIO()
    err.isatty = lambda: False
    monkeypatch.setattr(sys, "stderr", err)
    with pytest.raises(KeyboardInterrupt):
        with LiveBar(10, "feature cache", "img") as bar:
            bar.update(3)
            raise KeyboardInterrupt
    assert err.getvalue().startswith("feature cache: stopped after 3/10 img in ")
