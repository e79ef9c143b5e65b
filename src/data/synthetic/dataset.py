"""The whole set: generated atomically into a folder, recognised by its ``synthetic.json``."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
import uuid
from pathlib import Path

import cv2
import torch

from ...errors import RectgraspError
from .objects import MAX_IMAGES, image_ids
from .plan import Plan
from .scene import render
from .stats import (GENERATOR, GENERATOR_VERSION, METADATA, cornell_metadata, cornell_stats, jacquard_metadata,
                    jacquard_stats, params)
from ...utils import LiveBar, atomic_write_bytes, atomic_write_json, file_lock, process_alive
from .writers import write_jacquard_scene, write_scene, z_lines

FORMATS = ("cornell", "jacquard")  # layouts the generator writes
DEFAULT_IMAGES = 885               # as many as Cornell
DEFAULT_SEED = 0


class SyntheticError(RectgraspError, RuntimeError):
    """The output folder cannot take a synthetic set (it holds something else)."""


def read_metadata(out: str | os.PathLike) -> dict | None:
    """The ``synthetic.json`` of a finished set, or None (missing, unreadable, not ours)."""
    path = Path(out) / METADATA
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("generator") == GENERATOR else None


def is_complete(out: str | os.PathLike, images: int, seed: int, format: str = "cornell") -> bool:
    """A finished set of exactly these parameters, this layout and this generator version is at ``out``."""
    meta = read_metadata(out)
    if not meta or meta.get("version") != GENERATOR_VERSION:
        return False
    if meta.get("params") != params(images, seed, format):
        return False
    if format == "jacquard":
        return sum(1 for _ in Path(out).rglob("*_grasps.txt")) == int(images)
    return sum(1 for _ in Path(out).glob("[0-9][0-9]/pcd*cpos.txt")) == int(images)


def validate(images: int, seed: int, format: str = "cornell") -> None:
    """Refuse parameters no set can have (:class:`ValueError`, naming the parameter)."""
    if format not in FORMATS:
        raise ValueError(f"unknown synthetic format {format!r}; choose one of {', '.join(FORMATS)}")
    if not 1 <= int(images) <= MAX_IMAGES:
        raise ValueError(f"images must be between 1 and {MAX_IMAGES}, got {images}")
    if int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")


def _check_target(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SyntheticError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and read_metadata(out) is None:
        raise SyntheticError(
            f"refusing to overwrite {out}: it is not empty and holds no {METADATA} (it is not a synthetic "
            f"set made by this generator). Choose an empty or new folder, or remove it yourself")


def _clean_stale(out: Path) -> None:
    """Remove temporary siblings left by killed runs (their process is gone)."""
    for tmp in out.parent.glob(f".{out.name}.tmp-*"):
        try:
            alive = process_alive(int(tmp.name.split("-")[-2]))
        except (ValueError, IndexError, OSError):
            continue
        if not alive:
            shutil.rmtree(tmp, ignore_errors=True)


def _work(job: tuple[str, int, int, str, bool]) -> Plan:
    """Render and write one image; its plan goes back for the statistics (no second planning)."""
    root, seed, image_id, format, depth_tiffs = job
    scene = render(image_id, seed)
    if format == "jacquard":
        write_jacquard_scene(root, scene, seed)
    else:
        write_scene(root, scene, depth_tiffs)
    return scene.plan


def _init_worker() -> None:
    cv2.setNumThreads(1)
    torch.set_num_threads(1)      # the depth fill runs in torch: one thread per worker process, no oversubscription


def generate(out: str | os.PathLike, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED, progress: bool = True,
             workers: int | None = None, format: str = "cornell", replace: bool = False,
             depth_tiffs: bool = False) -> dict:
    """Write a synthetic set of ``images`` images to ``out``; returns its statistics.

    ``format``: ``cornell`` (the Cornell layout) or ``jacquard`` (the Jacquard
    layout, see :mod:`src.data.synthetic`); the scenes are the same.

    Files are written into a temporary sibling folder; ``synthetic.json`` is
    written last, and the folder is then renamed onto ``out``, so a killed run
    never leaves a set that looks complete. An existing synthetic set at
    ``out`` is replaced when it has the same parameters (an older generator's
    files); one of other parameters only with ``replace=True`` (the CLI's
    ``--force``), since it may be a set a user works with; any other non-empty
    folder is refused. ``workers``
    processes render in parallel (default: the CPU count, one for small sets);
    the files do not depend on it. ``depth_tiffs``: the point-cloud-only samples
    also get the depth tiffs ``python -m src.data.prepare`` would write (what a
    training run needs; the set is then no longer point-cloud-only there).
    """
    validate(images, seed, format)
    images, seed = int(images), int(seed)
    out = Path(out).expanduser().absolute()
    _check_target(out)
    meta = read_metadata(out) if out.is_dir() else None
    if meta is not None and not replace and meta.get("params") != params(images, seed, format):
        have = meta.get("params") or {}
        raise SyntheticError(
            f"refusing to replace the synthetic set at {out}: it holds {have.get('images')} images of seed "
            f"{have.get('seed')} ({have.get('format', 'cornell')} layout), not the {images} images of seed {seed} "
            f"({format}) asked for. Choose another folder, or pass --force (replace=True) to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    _clean_stale(out)
    if workers is None:
        workers = min(os.cpu_count() or 1, 8) if images >= 40 else 1
    start = time.perf_counter()
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        ids = list(image_ids(images))
        jobs = [(str(tmp), seed, i, format, bool(depth_tiffs)) for i in ids]
        done: dict[int, Plan] = {}
        with LiveBar(len(ids), "synthetic", "img", progress) as bar:
            if workers > 1:
                with mp.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
                    for plan in pool.imap_unordered(_work, jobs, chunksize=2):
                        done[plan.image_id] = plan
                        bar.update(1)
            else:
                for job in jobs:
                    plan = _work(job)
                    done[plan.image_id] = plan
                    bar.update(1)
        plans = [done[i] for i in ids]
        if format == "jacquard":
            stats = jacquard_stats(plans, seed)
            meta = jacquard_metadata(plans, seed, stats)
        else:
            atomic_write_bytes(tmp / "z.txt", "".join(line for p in plans for line in z_lines(p)).encode())
            stats = cornell_stats(plans)
            meta = cornell_metadata(plans, seed, stats)
        atomic_write_json(tmp / METADATA, meta)
        _replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dict(stats, seconds=round(time.perf_counter() - start, 1))


def _replace(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` onto ``out``; an old set there is moved aside first and then deleted."""
    old = None
    if out.exists():
        _check_target(out)
        if any(out.iterdir()):
            old = out.parent / f".{out.name}.old-{os.getpid()}-{uuid.uuid4().hex[:8]}"
            os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def ensure_synthetic(out: str | os.PathLike, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED,
                     progress: bool = True, workers: int | None = None, format: str = "cornell",
                     depth_tiffs: bool = False) -> Path:
    """``out`` when a complete set of these parameters and this ``format`` is there, else generate it first.

    Concurrent callers (several training processes) are serialised with a
    lock file beside ``out``, so the set is generated once. A set of another
    format at ``out`` is replaced (it is a synthetic set too).
    """
    validate(images, seed, format)
    out = Path(out).expanduser().absolute()
    if is_complete(out, images, seed, format):
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with file_lock(out.parent / f".{out.name}.lock"):
        if not is_complete(out, images, seed, format):
            generate(out, images, seed, progress=progress, workers=workers, format=format, depth_tiffs=depth_tiffs)
    return out
