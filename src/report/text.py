"""How the report writes things: numbers (percentages, points, durations, counts), markdown tables,
crop protocols, links to jobs and the data sets behind them."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

from .results import Job

CROP_LABELS = {"gt": "GT-centred crop (literature, optimistic)", "image": "image-centred crop (no labels)",
               "depth": "depth-found object-centred crop (no labels)", "point": "given-point crop (no labels)"}


def _finite(v: float | None) -> bool:
    return v is not None and math.isfinite(v)


def pct(v: float | None) -> str:
    return f"{100.0 * v:.1f}" if _finite(v) else "–"


def pts(v: float | None, signed: bool = True) -> str:
    if not _finite(v):
        return "–"
    return f"{v:+.1f}" if signed else f"{v:.1f}"


def duration(s: float | None) -> str:
    if not _finite(s):
        return "–"
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


def count(n: float | None) -> str:
    """A parameter count: ``0.68M``, ``12.3k``, ``512``."""
    if not _finite(n):
        return "–"
    if n >= 1e5:
        return f"{n / 1e6:.3g}M"
    if n >= 1e3:
        return f"{n / 1e3:.3g}k"
    return f"{n:.0f}"


def ms(v: float | None) -> str:
    return f"{v:.2f}" if _finite(v) else "–"


def num(v: float | None) -> str:
    """A CSV number: the full float, or empty."""
    return repr(float(v)) if _finite(v) else ""


def md_cell(v: Any) -> str:
    return str(v).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ").strip()


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(md_cell(h) for h in header) + " |",
             "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(md_cell(c) for c in r) + " |" for r in rows]
    return lines


def crop_label(crop: str) -> str:
    return CROP_LABELS.get(crop, f"crop_center={crop}")


def job_link(job: Job, out: Path) -> str:
    """``[#3](<3_.../metrics.json>)``: the job number linked to its folder, relative to the report."""
    name = f"#{job.num}" if job.num is not None else job.path.name
    try:
        rel = os.path.relpath(job.path, out)
    except ValueError:
        rel = str(job.path)
    return f"[{name}](<{Path(rel).as_posix()}>)"


def _synthetic_root(root: str | None) -> bool:
    return bool(root) and (Path(root) / "synthetic.json").is_file()


def is_synthetic(jobs: Sequence[Job]) -> bool:
    return any(j.data and _synthetic_root(j.data.get("root")) for j in jobs)


def data_description(jobs: Sequence[Job]) -> list[str]:
    """One line per distinct data set behind ``jobs``: name/source, root, image counts."""
    seen: dict[tuple, int] = {}
    for j in jobs:
        if not j.data:
            continue
        imgs = j.data.get("images") or {}
        key = (j.data.get("source"), j.data.get("root"), j.data.get("split"),
               tuple(sorted(((k, int(v)) for k, v in imgs.items()),
                            key=lambda kv: (("train", "val", "test") + (kv[0],)).index(kv[0]))))
        seen[key] = seen.get(key, 0) + 1
    by_set: dict[tuple, list[tuple]] = {}
    for (source, root, split, imgs), n in seen.items():
        by_set.setdefault((source, root), []).append((split, imgs, n))
    lines = []
    for (source, root), parts in by_set.items():
        name = "synthetic tabletop scenes in Cornell's format (NOT the Cornell data set)" if _synthetic_root(root) \
            else ("Cornell Grasp Dataset" if source == "cornell" else str(source))
        total = max(sum(c for _, c in imgs) for _, imgs, _ in parts)
        splits = "; ".join((f"{split} split: " if split else "") + ", ".join(f"{k} {c}" for k, c in imgs)
                           + f" ({n} jobs)" for split, imgs, n in parts)
        lines.append(f"{name} (source `{source}`), root `{root}`, {total} images ({splits})")
    return lines
