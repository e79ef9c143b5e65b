"""What the synthetic labels allow: ``python -m src.data.synthetic.ceiling [--images N] [--seed S]``.

The generator labels every graspable mode of each image's object, as Cornell's
annotators do (:func:`.plan.draw_labels`: each part cut into slots along its extent,
one jittered label in each, more repeating a slot up to a real Cornell count),
but the labels are still a finite sample of the grasps an object has. The rectangle metric then counts a prediction as
correct only when it matches one of *those* rectangles, so even a detector
that knew every valid grasp could miss. This module measures that bound on the
validation images, with the generator's own geometry:

* **a random valid grasp**: one fresh draw from the object's grasp sites, scored
  against the image's labels (and its expected score, over all ``candidates`` draws);
* **the label-aware oracle, top-1**: among ``candidates`` fresh valid grasps,
  the one that matches the most of ``label_sets`` fresh label draws (the best a
  detector can do knowing the object's geometry and the labelling process but
  not the labels), scored against the image's labels, and its expected score
  over label draws;
* **top-k**: the same with the ``k`` best candidates (greedy, by coverage).

Draws use their own random stream (``rng_seed``), not the generator's.
"""

from __future__ import annotations

import argparse
from typing import Sequence

import numpy as np

from ...grasp import corners_to_grasps, grasps_to_corners, transform_points
from ...metrics import rectangle_success
from .objects import FIRST_ID
from .plan import draw_labels, site_positive, plan_image


def _in_image(grasps: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return corners_to_grasps(transform_points(grasps_to_corners(np.atleast_2d(grasps)), matrix))


def image_ceiling(image_id: int, seed: int = 0, candidates: int = 150, label_sets: int = 40, k: int = 5,
                  rng: np.random.Generator | None = None) -> dict[str, float]:
    """The bounds of the module docstring for one image (booleans as 0/1 and expected scores)."""
    rng = rng or np.random.default_rng(0)
    plan = plan_image(image_id, seed)
    geo, m = plan.geometry, plan.matrix
    weights = np.array([s.weight for s in geo.sites], dtype=float)
    weights /= weights.sum()
    cands = _in_image(np.array([site_positive(geo.sites[int(rng.choice(len(weights), p=weights))], rng)
                                for _ in range(candidates)]), m)
    draws = [_in_image(draw_labels(geo, rng)[0], m) for _ in range(label_sets)]
    hits = np.stack([rectangle_success(cands, [d] * len(cands)) for d in draws], 1)      # candidate x draw
    actual = corners_to_grasps(plan.pos)
    on_actual = rectangle_success(cands, [actual] * len(cands))
    best = int(hits.mean(1).argmax())
    chosen, covered = [], np.zeros(label_sets, dtype=bool)
    for _ in range(k):                              # greedy top-k: each adds the most label draws not yet met
        gain = (hits & ~covered).sum(1)
        gain[chosen] = -1
        j = int(gain.argmax())
        chosen.append(j)
        covered |= hits[j]
    return {"random_valid": float(on_actual[0]), "random_valid_expected": float(on_actual.mean()),
            "oracle_top1": float(on_actual[best]),
            "oracle_top1_expected": float(hits[best].mean()), f"oracle_top{k}": float(on_actual[chosen].any()),
            f"oracle_top{k}_expected": float(covered.mean())}


def ceiling(image_ids: Sequence[int], seed: int = 0, candidates: int = 150, label_sets: int = 40, k: int = 5,
            rng_seed: int = 123) -> dict[str, float]:
    """The mean of :func:`image_ceiling` over ``image_ids``."""
    rng = np.random.default_rng(rng_seed)
    rows = [image_ceiling(i, seed, candidates, label_sets, k, rng) for i in image_ids]
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]} | {"images": len(rows)}


def validation_ids(images: int, val_fraction: float = 0.1) -> list[int]:
    """The ids of the sequential split's validation images (the last ``ceil(val_fraction * images)``)."""
    n_val = int(np.ceil(val_fraction * images))
    return list(range(FIRST_ID + images - n_val, FIRST_ID + images))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.data.synthetic.ceiling", description=__doc__.split("\n\n")[0])
    p.add_argument("--images", type=int, default=885, help="the set's size (default 885)")
    p.add_argument("--seed", type=int, default=0, help="the set's seed (default 0)")
    p.add_argument("--val-fraction", type=float, default=0.1, help="the sequential split's validation share")
    p.add_argument("--candidates", type=int, default=150)
    p.add_argument("--label-sets", type=int, default=40)
    p.add_argument("--k", type=int, default=5)
    a = p.parse_args(argv)
    ids = validation_ids(a.images, a.val_fraction)
    r = ceiling(ids, a.seed, a.candidates, a.label_sets, a.k)
    print(f"synthetic set (seed {a.seed}, {a.images} images): the {len(ids)} validation images "
          f"{ids[0]:04d}..{ids[-1]:04d} (sequential split)")
    print(f"  a random valid grasp scores             {r['random_valid']:.3f}  (expected over draws: "
          f"{r['random_valid_expected']:.3f})")
    print(f"  the label-aware oracle, top-1, scores   {r['oracle_top1']:.3f}  (expected over label draws: "
          f"{r['oracle_top1_expected']:.3f})")
    print(f"  the label-aware oracle, top-{a.k}, scores   {r[f'oracle_top{a.k}']:.3f}  (expected: "
          f"{r[f'oracle_top{a.k}_expected']:.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
