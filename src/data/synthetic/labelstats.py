"""How a set's positives are laid out: ``python -m src.data.synthetic.labelstats ROOT``.

The synthetic labeller's constants (:mod:`.plan`) were measured with this on real Cornell scenes; run it
on any Cornell-layout root (a real one, or a synthetic set) to compare. Per image it counts the positive
rectangles and groups them into *positions*: two rectangles are at one position when their centres are
closer than half the narrower opening and their angles differ by less than 20 degrees (joined
transitively). Within a position it measures the labeller's jitter: the centre's spread along the
opening and along the jaw, the angle's spread about the position's mean angle, and the opening's spread
relative to its mean. Across images it measures where the labels stand: the spread of each image's mean
label centre (its standard deviation over images, x and y pooled) over the mean opening, a ratio free of
the frame and the pixel scale, which sets what one fixed grasp scores (the fixed-grasp floor).
"""

from __future__ import annotations

import argparse
import math
from typing import Sequence

import numpy as np

from ...errors import run_or_exit
from ...grasp import corners_to_grasps
from .. import cornell


def positions(grasps: np.ndarray, reach: float = 0.5, angle_deg: float = 20.0) -> np.ndarray:
    """A position label per grasp ``(N, 5)`` (module docstring): connected components of "near" pairs."""
    n = len(grasps)
    label = -np.ones(n, dtype=int)
    k = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        label[i], stack = k, [i]
        while stack:
            a = stack.pop()
            for j in np.nonzero(label < 0)[0]:
                d = math.hypot(*(grasps[a, :2] - grasps[j, :2]))
                da = abs((grasps[a, 2] - grasps[j, 2] + math.pi / 2) % math.pi - math.pi / 2)
                if d < reach * min(grasps[a, 3], grasps[j, 3]) and da < math.radians(angle_deg):
                    label[j] = k
                    stack.append(j)
        k += 1
    return label


def label_stats(per_image: Sequence[np.ndarray]) -> dict:
    """The statistics of the module docstring over the images' positives (each ``(N, 5)``)."""
    counts, n_positions, per_position, along, across, dtheta, dwidth, ratio = [], [], [], [], [], [], [], []
    centres, openings = [], []
    for g in per_image:
        g = np.asarray(g, dtype=np.float64).reshape(-1, 5)
        g = g[np.isfinite(g).all(1) & (g[:, 3] > 0)]
        counts.append(len(g))
        if not len(g):
            continue
        ratio += list(g[:, 4] / g[:, 3])
        centres.append(g[:, :2].mean(0))
        openings += list(g[:, 3])
        lab = positions(g)
        n_positions.append(int(lab.max()) + 1)
        for m in range(int(lab.max()) + 1):
            gm = g[lab == m]
            per_position.append(len(gm))
            if len(gm) < 2:
                continue
            th = math.atan2(np.sin(2 * gm[:, 2]).mean(), np.cos(2 * gm[:, 2]).mean()) / 2
            d = gm[:, :2] - gm[:, :2].mean(0)
            along.append(float((d @ np.array([math.cos(th), math.sin(th)])).std()))
            across.append(float((d @ np.array([-math.sin(th), math.cos(th)])).std()))
            dtheta += list(np.degrees((gm[:, 2] - th + math.pi / 2) % math.pi - math.pi / 2))
            dwidth += list(gm[:, 3] / gm[:, 3].mean() - 1)
    counts = np.asarray(counts)
    spread = float(np.sqrt(np.asarray(centres).var(0).mean())) if len(centres) > 1 else math.nan
    return {
        "images": int(len(counts)),
        "positives_per_image": {"mean": float(counts.mean()), "median": float(np.median(counts)),
                                "min": int(counts.min()), "max": int(counts.max()),
                                "histogram": {int(c): int(n) for c, n in enumerate(np.bincount(counts)) if n}},
        "positions_per_image": {"mean": float(np.mean(n_positions)), "median": float(np.median(n_positions))},
        "rectangles_per_position": float(np.mean(per_position)),
        "centre_std_along_opening_px": float(np.median(along)) if along else math.nan,
        "centre_std_along_jaw_px": float(np.median(across)) if across else math.nan,
        "angle_std_deg": float(np.std(dtheta)) if dtheta else math.nan,
        "opening_relative_std": float(np.std(dwidth)) if dwidth else math.nan,
        "jaw_over_opening_median": float(np.median(ratio)),
        "placement_std_px": spread,
        "placement_over_opening": spread / float(np.mean(openings)) if openings else math.nan,
    }


def root_stats(root) -> dict:
    """:func:`label_stats` of every image's positives under a Cornell-layout ``root``."""
    samples = cornell.discover(root)
    return label_stats([corners_to_grasps(cornell.read_rectangles(s.pos).corners) for s in samples])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.data.synthetic.labelstats", description=__doc__.splitlines()[0])
    p.add_argument("root", help="a Cornell-layout folder (NN/pcdIIIIcpos.txt)")
    args = p.parse_args(argv)
    stats = run_or_exit(root_stats, args.root)
    for key, value in stats.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in value.items())
        elif isinstance(value, float):
            value = f"{value:.3g}"
        print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
