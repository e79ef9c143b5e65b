"""Benchmarks (not tests): ``python -m src.bench <command> [options]``.

Commands
--------
``metric``
    Time :func:`src.metrics.rectangle_success` on ``--n`` random predictions,
    each against about ``--gts`` ground-truth rectangles of its image, with
    sizes typical of a 224 x 224 network input.

Each command is one ``cmd_<name>(args)`` function registered in :func:`main`.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

INPUT_SIZE = 224


def machine_info() -> dict[str, str]:
    """CPU model, thread counts and library versions, for the record next to a timing."""
    import shapely
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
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


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def time_call(fn, repeats: int) -> list[float]:
    fn()                                   # warm-up: imports, GEOS caches
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


# --------------------------------------------------------------------------
# metric
# --------------------------------------------------------------------------

def random_metric_inputs(n: int, gts: int, seed: int = 0, size: int = INPUT_SIZE):
    """``(N, 5)`` predictions and a list of ``(M_i, 5)`` ground truths, M_i uniform in [G/2, 3G/2].

    Each image has an object centre; its ground truths and the prediction lie
    around it (as on Cornell, where the labelled grasps cluster on one object),
    so most pairs overlap and the polygon intersection does real work.
    Openings 20-70 px and jaw sizes 8-30 px in a 224 x 224 input.
    """
    rng = np.random.default_rng(seed)

    def grasps(centre, k):
        g = np.empty((k, 5))
        g[:, :2] = centre + rng.normal(0.0, 0.06 * size, (k, 2))
        g[:, 2] = rng.uniform(-np.pi / 2, np.pi / 2, k)
        g[:, 3] = rng.uniform(20, 70, k) * size / INPUT_SIZE
        g[:, 4] = rng.uniform(8, 30, k) * size / INPUT_SIZE
        return g

    centres = rng.uniform(0.3 * size, 0.7 * size, (n, 2))
    lo, hi = max(1, gts // 2), max(1, (3 * gts) // 2)
    counts = rng.integers(lo, hi + 1, n)
    preds = np.concatenate([grasps(c, 1) for c in centres])
    gt_list = [grasps(c, k) for c, k in zip(centres, counts)]
    return preds, gt_list


def cmd_metric(args: argparse.Namespace) -> None:
    from .metrics import rectangle_success

    preds, gt_list = random_metric_inputs(args.n, args.gts, args.seed)
    pairs = int(sum(len(g) for g in gt_list))
    ok = rectangle_success(preds, gt_list)
    times = time_call(lambda: rectangle_success(preds, gt_list), args.repeats)
    med, best = statistics.median(times), min(times)
    print(f"rectangle_success: {args.n} predictions, about {args.gts} ground truths each "
          f"(uniform in [{max(1, args.gts // 2)}, {max(1, 3 * args.gts // 2)}]), "
          f"{args.repeats} repeats, seed {args.seed}; success rate {ok.mean():.3f}")
    print()
    print_table([dict(N=args.n, G=args.gts, pairs=pairs, median_s=med, min_s=best,
                      pairs_per_s=pairs / med if med > 0 else float("inf"))],
                [("N", "d"), ("G", "d"), ("pairs", "d"), ("median_s", ".4f"), ("min_s", ".4f"),
                 ("pairs_per_s", ",.0f")])
    print()
    print_machine()


# --------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m src.bench", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("metric", help="time rectangle_success on random grasps")
    p.add_argument("--n", type=positive_int, default=1000, help="number of predictions (images)")
    p.add_argument("--gts", type=positive_int, default=10, help="about this many ground truths per image")
    p.add_argument("--repeats", type=positive_int, default=5, help="timed repeats after one warm-up")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_metric)

    args = parser.parse_args(argv)
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
