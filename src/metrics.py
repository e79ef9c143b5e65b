"""The rectangle metric (Jiang et al. 2011; the paper's Section IV-C).

A predicted grasp succeeds when at least one ground-truth rectangle of the
same image has

* a Jaccard index (intersection over union of the two rectangles, computed
  exactly as polygons with shapely, not rasterised) above ``iou_threshold``
  (0.25), and
* an angle difference, taken modulo pi and folded into ``[0, 90]`` degrees,
  below ``angle_threshold`` (30 degrees).

The functional core works on whole batches at once: every (prediction,
ground truth) pair is scored in one vectorised shapely call.
:class:`RectangleAccuracy` is the thin :class:`torchmetrics.Metric` over it.
Ground truths may come as a list of ``(M_i, 5)`` arrays or as one
``(N, M, 5)`` array padded with NaN rows.

A detector may give ``K`` rectangles per image, sorted by confidence
(``(N, K, 5)``). Top-1 accuracy scores the first; top-k accuracy counts an
image as a success when any of its first ``k`` rectangles succeeds
(:func:`topk_success`).

:func:`fixed_grasp_floor` is what a detector that ignores its input scores:
one fixed grasp (the mean training target) for every image. A trained model
learns from the image only where it beats that floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
import torch
from torchmetrics import Metric

from .grasp import angle_difference, decode_grasps, encode_grasps, grasps_to_corners

IOU_THRESHOLD = 0.25
ANGLE_THRESHOLD_DEG = 30.0


def _to_numpy(a) -> np.ndarray:
    if isinstance(a, torch.Tensor):
        return a.detach().to("cpu", torch.float64).numpy()
    return np.asarray(a, dtype=np.float64)


def _split_gts(gts, n: int) -> list[np.ndarray]:
    """Ground truths as a list of ``(M_i, 5)`` arrays with NaN padding rows removed."""
    if isinstance(gts, (torch.Tensor, np.ndarray)):
        arr = _to_numpy(gts)
        if arr.ndim != 3 or arr.shape[-1] != 5:
            raise ValueError(f"padded ground truths must have shape (N, M, 5), got {arr.shape}")
        gts = list(arr)
    if len(gts) != n:
        raise ValueError(f"{n} predictions but ground truths for {len(gts)} images")
    out = []
    for g in gts:
        g = _to_numpy(g).reshape(-1, 5)
        out.append(g[np.isfinite(g).all(1)])
    return out


@dataclass(frozen=True)
class PairScores:
    """IoU and angle difference (radians) of every (prediction, ground truth) pair."""

    iou: np.ndarray        # (P,)
    angle: np.ndarray      # (P,) in [0, pi/2]
    owner: np.ndarray      # (P,) index of the prediction each pair belongs to
    n: int                 # number of predictions


def scorable(grasps) -> np.ndarray:
    """Per grasp of ``(..., 5)``: is it a rectangle the metric can match (every value finite, ``w`` and ``h``
    both > 0)? Any other has IoU 0 with everything: a negative opening is a failed prediction, not the
    rectangle of its absolute value."""
    g = _to_numpy(grasps)
    return np.isfinite(g).all(-1) & (g[..., 3] > 0) & (g[..., 4] > 0)


def pair_scores(preds, gts) -> PairScores:
    """Score every prediction against every ground truth of its image.

    ``preds`` is ``(N, 5)`` grasps ``(x, y, theta, w, h)``; ``gts`` gives each
    image's ground-truth grasps. A degenerate prediction (non-finite, or a
    side of length <= 0) has IoU 0 with everything.
    """
    p = _to_numpy(preds).reshape(-1, 5)
    g_list = _split_gts(gts, len(p))
    counts = np.array([len(g) for g in g_list], dtype=np.int64)
    owner = np.repeat(np.arange(len(p)), counts)
    if owner.size == 0:
        empty = np.zeros(0)
        return PairScores(empty, empty, owner, len(p))
    g = np.concatenate(g_list, 0)
    pp = p[owner]
    angle = angle_difference(pp[:, 2], g[:, 2])
    ok = scorable(pp) & scorable(g)
    iou = np.zeros(len(owner))
    if ok.any():
        poly_p = shapely.polygons(grasps_to_corners(pp[ok]))
        poly_g = shapely.polygons(grasps_to_corners(g[ok]))
        inter = shapely.area(shapely.intersection(poly_p, poly_g))
        union = pp[ok, 3] * pp[ok, 4] + g[ok, 3] * g[ok, 4] - inter
        iou[ok] = inter / np.maximum(union, 1e-12)
    angle = np.where(np.isfinite(angle), angle, math.pi / 2)
    return PairScores(iou, angle, owner, len(p))


def success_from_pairs(scores: PairScores, iou_threshold: float = IOU_THRESHOLD,
                       angle_threshold: float = ANGLE_THRESHOLD_DEG) -> np.ndarray:
    """Per prediction: does any ground truth pass both thresholds? ``(N,)`` bool."""
    hit = (scores.iou > iou_threshold) & (scores.angle < math.radians(angle_threshold))
    out = np.zeros(scores.n, dtype=bool)
    np.logical_or.at(out, scores.owner[hit], True)
    return out


def rectangle_success(preds, gts, iou_threshold: float = IOU_THRESHOLD,
                      angle_threshold: float = ANGLE_THRESHOLD_DEG) -> np.ndarray:
    """The rectangle metric per prediction: ``(N,)`` bool."""
    return success_from_pairs(pair_scores(preds, gts), iou_threshold, angle_threshold)


def best_iou_and_angle(scores: PairScores) -> tuple[np.ndarray, np.ndarray]:
    """Per prediction: the highest IoU with any ground truth, and the smallest
    angle difference (radians) to any ground truth. NaN where an image has none."""
    best_iou = np.full(scores.n, np.nan)
    best_ang = np.full(scores.n, np.nan)
    if scores.owner.size:
        has = np.zeros(scores.n, dtype=bool)
        has[scores.owner] = True
        best_iou[has] = -np.inf
        best_ang[has] = np.inf
        np.maximum.at(best_iou, scores.owner, scores.iou)
        np.minimum.at(best_ang, scores.owner, scores.angle)
    return best_iou, best_ang


def topk_success(preds, gts, k: int = 1, iou_threshold: float = IOU_THRESHOLD,
                 angle_threshold: float = ANGLE_THRESHOLD_DEG) -> np.ndarray:
    """Per image: does any of its first ``k`` rectangles pass the metric? ``(N,)`` bool.

    ``preds`` is ``(N, K, 5)`` sorted by confidence (or ``(N, 5)``: ``K = 1``).
    """
    p = _to_numpy(preds)
    if p.ndim == 2:
        p = p[:, None]
    if p.ndim != 3 or p.shape[-1] != 5:
        raise ValueError(f"predictions must have shape (N, 5) or (N, K, 5), got {p.shape}")
    n, kk = p.shape[:2]
    k = max(1, min(int(k), kk))
    g_list = _split_gts(gts, n)
    first = p[:, :k].reshape(-1, 5)
    ok = rectangle_success(first, [g for g in g_list for _ in range(k)], iou_threshold, angle_threshold)
    return ok.reshape(n, k).any(1)


#: what :func:`failure_kinds` calls each failure, in the order it tests them (``success`` is not a failure)
FAILURE_KINDS = ("off_label", "angle", "size", "angle_and_size", "offset")
#: the definitions ``src.evaluate`` writes beside the counts
FAILURE_KINDS_NOTE = (
    "each failed top-1 rectangle against the ground truth whose centre is nearest to its own: off_label = no "
    "ground truth's centre lies within half that ground truth's opening (w / 2) of the rectangle's centre (a grasp "
    "elsewhere: an unlabelled part, another object, the background); angle = it passes with that ground truth's "
    "angle; size = it passes with that ground truth's w and h; angle_and_size = with both; offset = near a ground "
    "truth, and fails even with its angle and size (the centre is off); recovered_by_top_k = failures that a "
    "lower-ranked rectangle of the same image's top k gets right")


def failure_kinds(preds, gts, iou_threshold: float = IOU_THRESHOLD,
                  angle_threshold: float = ANGLE_THRESHOLD_DEG) -> np.ndarray:
    """Why each prediction fails the metric: ``(N,)`` strings, ``"success"`` or one of :data:`FAILURE_KINDS`.

    A failed rectangle is compared with the ground truth whose centre is nearest to its own. If no ground
    truth's centre lies within half that ground truth's opening of it, it is ``off_label`` (it grasps
    somewhere no label is). Otherwise it is given the nearest ground truth's angle, then its size (w, h),
    then both, and the first of those that passes names the cause (``angle``, ``size``,
    ``angle_and_size``); one that still fails is ``offset``. An image without ground truth is
    ``off_label``. ``preds`` is ``(N, 5)`` grasps ``(x, y, theta, w, h)``; ``gts`` as :func:`pair_scores`.
    """
    p = _to_numpy(preds).reshape(-1, 5).astype(np.float64)
    g_list = _split_gts(gts, len(p))
    ok = rectangle_success(p, g_list, iou_threshold, angle_threshold)
    out = np.full(len(p), "success", dtype=object)
    for i in np.flatnonzero(~ok):
        g = np.asarray(g_list[i], dtype=np.float64)
        dist = np.hypot(g[:, 0] - p[i, 0], g[:, 1] - p[i, 1]) if len(g) else np.zeros(0)
        if not (dist < g[:, 3] / 2).any():
            out[i] = "off_label"
            continue
        near = g[int(np.argmin(dist))]
        tries = []
        for kind, cols in (("angle", [2]), ("size", [3, 4]), ("angle_and_size", [2, 3, 4])):
            q = p[i].copy()
            q[cols] = near[cols]
            tries.append((kind, q))
        passed = rectangle_success(np.stack([q for _, q in tries]), [g] * len(tries), iou_threshold,
                                   angle_threshold)
        out[i] = next((kind for (kind, _), hit in zip(tries, passed) if hit), "offset")
    return out


def fixed_grasp_floor(train_grasps: Sequence[np.ndarray], eval_grasps: Sequence[np.ndarray], input_size: int,
                      output_norm: bool = True, angle: str = "sincos2",
                      iou_threshold: float = IOU_THRESHOLD, angle_threshold: float = ANGLE_THRESHOLD_DEG) -> dict:
    """The rectangle metric of one fixed grasp for every evaluation image.

    The grasp is the mean training target (in the target encoding, so the
    angle is averaged on the circle), i.e. what a regression head that ignores
    its input converges to. Grasps are in view pixels of each image's
    un-augmented view; with a GT-centred crop the view is centred on the
    labels, which makes this floor strong.
    """
    train = np.concatenate([np.asarray(g, dtype=np.float64).reshape(-1, 5) for g in train_grasps])
    mean = encode_grasps(train, input_size, output_norm, angle).mean(0)
    grasp = decode_grasps(mean, input_size, output_norm, angle)
    ok = rectangle_success(np.repeat(grasp[None], len(eval_grasps), 0), list(eval_grasps),
                           iou_threshold, angle_threshold)
    return {"acc": float(ok.mean()) if len(ok) else float("nan"),
            "grasp": [round(float(v), 4) for v in grasp], "angle_encoding": angle}


class RectangleAccuracy(Metric):
    """Share of images that pass the rectangle metric, summed over batches.

    With ``top_k > 1`` and ``(N, K, 5)`` predictions, an image passes when any
    of its first ``top_k`` rectangles does; ``top_k = 1`` scores the first
    (the most confident) only.
    """

    full_state_update = False
    higher_is_better = True
    is_differentiable = False

    def __init__(self, iou_threshold: float = IOU_THRESHOLD,
                 angle_threshold: float = ANGLE_THRESHOLD_DEG, top_k: int = 1, **kwargs):
        super().__init__(**kwargs)
        self.iou_threshold = iou_threshold
        self.angle_threshold = angle_threshold
        self.top_k = int(top_k)
        self.add_state("correct", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("total", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def update(self, preds: torch.Tensor, gts: torch.Tensor | Sequence) -> None:
        ok = topk_success(preds, gts, self.top_k, self.iou_threshold, self.angle_threshold)
        self.correct += int(ok.sum())
        self.total += len(ok)

    def compute(self) -> torch.Tensor:
        return self.correct.float() / self.total.clamp(min=1)
