"""What every benchmark command shares: the machine line printed beside each timing, tables, argument
types and the composed training config (``src.bench`` and its commands import it; it imports none of them)."""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import shapely
import torch
from hydra import compose, initialize_config_dir

from .. import renamed
from ..cpu import cpu_name
from ..utils import REPO


def machine_info() -> dict[str, str]:
    """CPU model, thread counts and library versions, for the record next to a timing."""
    cpu = cpu_name()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {
        "cpu": cpu,
        "threads": f"{usable} usable of {os.cpu_count()} logical (torch {torch.get_num_threads()} threads)",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "shapely": f"{shapely.__version__} (GEOS {shapely.geos_version_string})",
    }


def print_table(rows: list[dict], columns: list[tuple[str, str]]) -> None:
    """Print ``rows`` as a plain aligned table; ``columns`` is ``(key, format)``."""
    cells = [[key for key, _ in columns]] + [[format(r[key], fmt) for key, fmt in columns] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    for j, row in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths)))
        if j == 0:
            print("  ".join("-" * w for w in widths))


def print_machine() -> None:
    info = machine_info()
    width = max(map(len, info))
    for k, v in info.items():
        print(f"{k.ljust(width)}  {v}")


def median_time(fn, repeats: int, warmup: int = 1) -> float:
    """The median wall time of ``fn()`` in seconds over ``repeats`` calls, after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def compose_train(overrides: list[str]):
    """``conf/train.yaml`` composed with ``overrides`` (Hydra's compose API, no run folder); an old key is
    refused naming the new one, as ``python -m src.train`` refuses it (:mod:`src.renamed`)."""
    renamed.check_overrides(overrides)
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="train", overrides=overrides)
    renamed.check_config(cfg)
    return cfg
