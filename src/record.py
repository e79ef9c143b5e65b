"""The run record: ``metrics.json``, and the one table of the settings it keeps.

:data:`SETTINGS` lists every setting a run records and a report groups and
labels by, with its path in the composed config. :func:`essentials` (what
``metrics.json`` keeps under ``config``) and the report's columns
(:mod:`src.report`) both come from it, so adding a knob to the record is one
line here.

:func:`write_record` is the one writer of ``metrics.json``: atomically (a
reader sees the old record or the new one, never half of either). A run that
fails or is interrupted before it trains, in a folder that already holds an
earlier run's record (a resume), is recorded beside it, in
:func:`attempt_record_name`, so the earlier record stays as it was.

:class:`RunRecord` is a run's lifecycle around the work (the template's ``task_wrapper``): SIGINT and
SIGTERM become an ``interrupted`` record whatever the run is doing, an exception a ``failed`` (or
``diverged``) one, and the record is written however the run ends, by rank 0 alone under DDP.
"""

from __future__ import annotations

import contextlib
import gc
import json
import logging
import os
import signal
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from omegaconf import OmegaConf

from .errors import TrainingDiverged
from .utils import atomic_write_many, git_commit, json_bytes

log = logging.getLogger("src.train")

RECORD_NAME = "metrics.json"


def _str(v):
    return None if v is None else str(v)


def _bool(v):
    return None if v is None else bool(v)


def _int(v):
    return None if v is None else int(v)


def _float(v):
    return None if v is None else float(v)


#: name in ``metrics.json`` -> (dotted path in the composed config, type)
SETTINGS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "experiment": ("experiment_name", _str),
    "detector": ("detector_name", _str),
    "source": ("data.source", _str),
    "family": ("model.family", _str),
    "backbone": ("backbone.name", _str),
    "net": ("model.net.name", _str),
    "pretrained": ("backbone.pretrained", _bool),
    "freeze": ("backbone.freeze", _bool),
    "bn": ("backbone.bn", _str),
    "pool": ("backbone.pool", _str),
    "depth": ("view.depth", _str),         # the view's placement (the depth group's unless view.depth is set)
    "augmentation": ("augmentation.name", _str),
    "flip": ("augmentation.flip", _bool),
    "shift": ("augmentation.shift", _float),
    "output_norm": ("model.output_norm", _bool),
    "angle": ("model.angle", _str),
    "out_activation": ("model.head.out_activation", _str),
    "assign": ("model.assign", _str),
    "hypotheses": ("model.head.hypotheses", _int),
    "seed": ("seed", _int),
    "split": ("data.split", _str),
    "fold": ("data.fold", _int),
    "folds": ("data.folds", _int),
    "crop_center": ("view.crop_center", _str),
    "crop_size": ("view.crop_size", _int),
    "input_size": ("view.input_size", _int),
    "eval_augment": ("eval.augment", _bool),
    "lr": ("optimizer.lr", _float),
    "max_epochs": ("trainer.max_epochs", _int),
    "batch_size": ("data.batch_size", _int),
    "batches_per_epoch": ("data.batches_per_epoch", _int),
}

#: setting name -> the path it had in configs written before the view node and model.angle / model.output_norm
#: (a report reads old run folders' .hydra/config.yaml through it)
FORMER_PATHS: dict[str, str] = {"depth": "depth.placement", "crop_center": "data.crop_center", "crop_size": "data.crop_size",
                                "input_size": "data.input_size", "angle": "angle", "output_norm": "output_norm"}

#: setting name -> its dotted config path (what a sweep override names)
SETTING_PATHS: dict[str, str] = {name: path for name, (path, _) in SETTINGS.items()}


def essentials(cfg) -> dict[str, Any]:
    """The settings of :data:`SETTINGS` read from a composed config (None where a key is absent)."""
    out = {}
    for name, (path, cast) in SETTINGS.items():
        out[name] = cast(OmegaConf.select(cfg, path, default=None))
    return out


def write_record(run_dir: str | os.PathLike, record: dict[str, Any], name: str = RECORD_NAME,
                 also: dict | None = None) -> Path:
    """Write a run's record atomically into ``run_dir / name``; the one writer of ``metrics.json``.
    ``also`` (``{path: bytes}``) are written with it, all or none (:func:`src.utils.atomic_write_many`)."""
    path = Path(run_dir) / name
    atomic_write_many({**(also or {}), path: json_bytes(record)})
    return path


def completed_record(run_dir: str | os.PathLike, cfg) -> dict[str, Any] | None:
    """The record in ``run_dir`` when it is a ``completed`` run of the same settings as ``cfg`` (the
    :data:`SETTINGS` and the data root): what a rerun of a killed sweep skips. None otherwise."""
    try:
        record = json.loads((Path(run_dir) / RECORD_NAME).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("status") != "completed":
        return None
    mine = json.loads(json.dumps(essentials(cfg), default=str))
    root = OmegaConf.select(cfg, "data.root", default=None)
    same_root = root is None or Path(str((record.get("data") or {}).get("root", ""))).resolve() == Path(str(root)).resolve()
    return record if record.get("config") == mine and same_root else None


def rank_record_name(rank: int) -> str:
    """``metrics.rank<N>.json``: what went wrong in DDP process ``rank`` (> 0) of a run, whose
    ``metrics.json`` only rank 0 writes."""
    return f"{Path(RECORD_NAME).stem}.rank{int(rank)}.json"


def attempt_record_name(started: float) -> str:
    """``metrics.attempt-<local time>.json``: the record of an attempt (started at ``started``, seconds since
    the epoch) that must not replace the folder's ``metrics.json``."""
    return f"{Path(RECORD_NAME).stem}.attempt-{time.strftime('%Y%m%d-%H%M%S', time.localtime(started))}.json"


#: the signals that interrupt a run, recorded as ``status: interrupted``
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C or SIGTERM; its record says ``interrupted``."""

    def __init__(self, reason: str, signum: int | None, record: Path):
        super().__init__(reason)
        self.reason, self.signum, self.record = reason, signum, record

    @property
    def exit_status(self) -> int:
        # the shell's convention for a process ended by a signal (130 for Ctrl-C, 143 for SIGTERM)
        return 128 + (self.signum or signal.SIGINT)


@contextlib.contextmanager
def stop_on_signals():
    """SIGINT and SIGTERM raise KeyboardInterrupt (the first one; later ones are logged) for the ``with``
    block, and the previous handlers are restored after it. Lightning turns a KeyboardInterrupt into
    ``sys.exit(1)``, stops on SIGTERM only at the end of an epoch, and before fitting a SIGTERM killed the
    process unrecorded; this way both signals reach the run at once, wherever it is, and are recorded.
    Yields a dict that gets ``signum`` when a signal came."""
    caught: dict[str, int] = {}
    if threading.current_thread() is not threading.main_thread():   # signal handlers: main thread only
        yield caught
        return

    def handler(signum, frame):
        if caught:
            log.warning("%s received again; already stopping", signal.Signals(signum).name)
            return
        caught["signum"] = signum
        raise KeyboardInterrupt

    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        if previous[s] != signal.SIG_IGN:     # a signal the launcher ignores (a background job's SIGINT) stays so
            signal.signal(s, handler)
    try:
        yield caught
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def stop_reason(exc: BaseException, signum: int | None) -> str:
    if signum is not None:
        name = signal.Signals(signum).name
        return f"interrupted by {name}" + (" (Ctrl-C)" if signum == signal.SIGINT else "")
    return type(exc).__name__ + (f": {exc}" if str(exc) else "")


@dataclass
class Progress:
    """How far a run got: whether training has started (the checkpoint, if any, restored), and the
    epochs recorded so far, for the record of a run that stops early."""

    training: bool = False
    history: list = field(default_factory=list)
    last_ckpt: str | None = None
    rank: int = 0           # the process's global rank under DDP: only rank 0 keeps the record
    result: dict | None = None      # what the work returns: the completed record's contents


class RunRecord:
    """``with RunRecord(cfg, run_dir, rank) as progress:`` around a run's work; the work stores what it
    returns in ``progress.result``. On exit the record (``metrics.json``) says how the run ended:
    ``completed`` (with the result), ``interrupted`` (raising :class:`RunInterrupted`), ``diverged`` or
    ``failed`` (the exception goes on). A failure or interrupt before training started, in a folder that
    holds an earlier record, is written beside it (:func:`attempt_record_name`); a DDP process other than
    rank 0 records only what went wrong in it (:func:`rank_record_name`)."""

    def __init__(self, cfg, run_dir: Path, rank: int = 0):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.progress = Progress(rank=rank)
        self.record: dict[str, Any] = {"status": "running", "run_dir": str(run_dir), "git_commit": git_commit()}

    def __enter__(self) -> Progress:
        self.started = time.time()
        self.earlier = (self.run_dir / RECORD_NAME).is_file()     # a resume, or a rerun into the same folder
        self._signals = stop_on_signals()
        self.caught = self._signals.__enter__()
        return self.progress

    def __exit__(self, exc_type, exc, tb) -> bool:
        record, progress, interrupted = self.record, self.progress, None
        try:
            if exc is None:
                record.update(progress.result or {})
                record["status"] = "completed"
            elif isinstance(exc, (KeyboardInterrupt, SystemExit)):
                # Ctrl-C, SIGTERM, or Lightning's sys.exit(1) after catching either
                record.update(status="interrupted", error=stop_reason(exc, self.caught.get("signum")))
                if progress.history:
                    record.update(epochs=len(progress.history), history=progress.history)
                if progress.last_ckpt and Path(progress.last_ckpt).is_file():
                    record["checkpoints"] = {"last": progress.last_ckpt}
                interrupted = RunInterrupted(record["error"], self.caught.get("signum"), self.run_dir / RECORD_NAME)
            elif isinstance(exc, Exception):
                record.update(status="diverged" if isinstance(exc, TrainingDiverged) else "failed",
                              error=f"{type(exc).__name__}: {exc}",
                              traceback="".join(traceback.format_exception(exc_type, exc, tb)))
            self._write()
        finally:
            self._signals.__exit__(None, None, None)
            gc.collect()            # the next job of a sweep starts with this one's memory returned
        if interrupted is not None:
            interrupted.record = self.path
            raise interrupted from None
        return False

    def _write(self) -> None:
        record, progress = self.record, self.progress
        record["wall_time_s"] = round(time.time() - self.started, 3)
        try:
            record["config"] = essentials(self.cfg)
        except Exception:  # noqa: BLE001 - a config so broken that even its essentials fail
            record["config"] = {}
        self.path = None
        if progress.rank != 0:
            # another DDP process of this run: rank 0 writes the one record; this one keeps only what went
            # wrong here (Lightning then stops rank 0, which may have no time to write)
            if record["status"] != "completed":
                self.path = write_record(self.run_dir, record, rank_record_name(progress.rank))
        elif self.earlier and not progress.training and record["status"] != "completed":
            # this invocation never trained: the folder's record is an earlier run's, keep it
            self.path = write_record(self.run_dir, record, attempt_record_name(self.started))
            log.warning("the earlier record %s is kept as it was; this attempt (%s) is recorded in %s",
                        self.run_dir / RECORD_NAME, record["status"], self.path)
        else:
            self.path = write_record(self.run_dir, record)
