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
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable

from .utils import atomic_write_many, json_bytes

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
    "pretrained": ("backbone.pretrained", _bool),
    "freeze": ("backbone.freeze", _bool),
    "bn": ("backbone.bn", _str),
    "pool": ("backbone.pool", _str),
    "depth": ("depth.placement", _str),
    "augmentation": ("augmentation.name", _str),
    "output_norm": ("output_norm", _bool),
    "angle": ("angle", _str),
    "out_activation": ("model.head.out_activation", _str),
    "assign": ("model.assign", _str),
    "hypotheses": ("model.head.hypotheses", _int),
    "seed": ("seed", _int),
    "split": ("data.split", _str),
    "fold": ("data.fold", _int),
    "folds": ("data.folds", _int),
    "crop_center": ("data.crop_center", _str),
    "crop_size": ("data.crop_size", _int),
    "input_size": ("data.input_size", _int),
    "eval_augment": ("eval.augment", _bool),
    "lr": ("optimizer.lr", _float),
    "max_epochs": ("trainer.max_epochs", _int),
    "batch_size": ("data.batch_size", _int),
    "batches_per_epoch": ("data.batches_per_epoch", _int),
}

#: setting name -> its dotted config path (what a sweep override names)
SETTING_PATHS: dict[str, str] = {name: path for name, (path, _) in SETTINGS.items()}


def essentials(cfg) -> dict[str, Any]:
    """The settings of :data:`SETTINGS` read from a composed config (None where a key is absent)."""
    from omegaconf import OmegaConf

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


def rank_record_name(rank: int) -> str:
    """``metrics.rank<N>.json``: what went wrong in DDP process ``rank`` (> 0) of a run, whose
    ``metrics.json`` only rank 0 writes."""
    return f"{Path(RECORD_NAME).stem}.rank{int(rank)}.json"


def attempt_record_name(started: float) -> str:
    """``metrics.attempt-<local time>.json``: the record of an attempt (started at ``started``, seconds since
    the epoch) that must not replace the folder's ``metrics.json``."""
    return f"{Path(RECORD_NAME).stem}.attempt-{time.strftime('%Y%m%d-%H%M%S', time.localtime(started))}.json"
