"""The rectangle metric (src/metrics.py).

IoUs are checked against values worked out by hand (arithmetic in comments)
and against an independent rasterised IoU on a fine grid that tests points
against each rectangle's own axes (no shapely, no corner layout).
"""

import math
import warnings

import numpy as np
import pytest
import torch

from geometry_cases import KINDS, as_kind
from src.metrics import (FAILURE_KINDS, RectangleAccuracy, best_iou_and_angle, failure_kinds, pair_scores,
                         rectangle_success, success_from_pairs)

DEG = math.pi / 180
BASE = (100.0, 100.0, 0.0, 40.0, 20.0)      # a 40 x 20 axis-aligned grasp, opening along x


def g(x=100.0, y=100.0, theta=0.0, w=40.0, h=20.0):
    return [x, y, theta, w, h]


def raster_iou(a, b, step=0.1):
    """IoU of two grasps (x, y, theta, w, h) by counting cell centres of a fine grid."""
    reach = max(a[3], a[4], b[3], b[4])         # no corner is farther than this from its centre
    lo = np.minimum(a[:2], b[:2]) - reach
    hi = np.maximum(a[:2], b[:2]) + reach
    xs = np.arange(lo[0] + step / 2, hi[0], step)
    ys = np.arange(lo[1] + step / 2, hi[1], step)
    px, py = np.meshgrid(xs, ys)

    def inside(r):
        x, y, t, w, h = r
        dx, dy = px - x, py - y
        along = dx * math.cos(t) + dy * math.sin(t)        # along the opening
        across = -dx * math.sin(t) + dy * math.cos(t)      # along the jaws
        return (np.abs(along) <= w / 2) & (np.abs(across) <= h / 2)

    ia, ib = inside(a), inside(b)
    return (ia & ib).sum() / (ia | ib).sum()


def success(pred, gts, **kw):
    return rectangle_success(np.asarray([pred], float), [np.asarray(gts, float)], **kw)[0]


# --------------------------------------------------------------------------
# the two criteria
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_identical_rectangle_succeeds(kind):
    p = as_kind([g(120, 80, 0.7, 50, 25)], kind)
    s = pair_scores(p, [as_kind([g(120, 80, 0.7, 50, 25)], kind)])
    assert s.iou[0] == pytest.approx(1.0, abs=1e-9) and s.angle[0] == pytest.approx(0.0, abs=1e-12)
    assert rectangle_success(p, [as_kind([g(120, 80, 0.7, 50, 25)], kind)]).tolist() == [True]


@pytest.mark.parametrize("theta", [0.0, 0.5, -1.2])
def test_shift_by_full_width_along_opening_fails(theta):
    # moved by w = 40 along u = (cos, sin): the two rectangles only share an edge, IoU 0
    gt = g(100, 100, theta)
    pred = g(100 + 40 * math.cos(theta), 100 + 40 * math.sin(theta), theta)
    s = pair_scores(np.array([pred]), [np.array([gt])])
    assert s.iou[0] == pytest.approx(0.0, abs=1e-9) and s.angle[0] == pytest.approx(0.0, abs=1e-12)
    assert not success(pred, [gt])
    # by half the width instead: overlap 20 x 20 = 400 of union 1600 - 400 = 1200, IoU 1/3, passes
    half = g(100 + 20 * math.cos(theta), 100 + 20 * math.sin(theta), theta)
    assert pair_scores(np.array([half]), [np.array([gt])]).iou[0] == pytest.approx(1 / 3, abs=1e-9)
    assert success(half, [gt])


@pytest.mark.parametrize("kind", KINDS)
def test_29_degrees_passes_31_fails(kind):
    gt = [g()]
    p = as_kind([g(theta=29 * DEG), g(theta=31 * DEG), g(theta=-29 * DEG), g(theta=-31 * DEG)], kind)
    s = pair_scores(p, [gt] * 4)
    np.testing.assert_allclose(s.angle, [29 * DEG, 31 * DEG, 29 * DEG, 31 * DEG], atol=1e-12)
    # same centre and size: the IoU is well above 0.25 in all four, so only the angle decides
    assert np.all(s.iou > 0.4)
    assert rectangle_success(p, as_kind([gt] * 4, kind)).tolist() == [True, False, True, False]
    # the angle threshold is a parameter
    assert rectangle_success(p, [gt] * 4, angle_threshold=35).tolist() == [True] * 4
    assert rectangle_success(p, [gt] * 4, angle_threshold=20).tolist() == [False] * 4


def test_theta_and_theta_plus_pi_are_equal():
    # a half turn is the same rectangle and the same grasp: IoU 1, angle 0
    for t in (0.0, 0.4, -1.0):
        s = pair_scores(np.array([g(theta=t + math.pi), g(theta=t - math.pi)]), [[g(theta=t)], [g(theta=t)]])
        np.testing.assert_allclose(s.iou, 1.0, atol=1e-9)
        np.testing.assert_allclose(s.angle, 0.0, atol=1e-12)
        assert rectangle_success(np.array([g(theta=t + math.pi)]), [[g(theta=t)]]).tolist() == [True]


def test_179_degrees_counts_as_1():
    s = pair_scores(np.array([g(theta=179 * DEG), g(theta=-179 * DEG), g(theta=91 * DEG)]), [[g()]] * 3)
    # 179 -> 180 - 179 = 1; 91 -> 180 - 91 = 89
    np.testing.assert_allclose(s.angle, [1 * DEG, 1 * DEG, 89 * DEG], atol=1e-12)
    assert success(g(theta=179 * DEG), [g()])


# --------------------------------------------------------------------------
# IoU by hand and by rasterising
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_iou_of_shifted_rectangles_matches_formula(kind):
    # two 40 x 20 rectangles d apart along x: intersection (40 - d) 20, union 2*800 - (40 - d) 20 = 20 (40 + d),
    # IoU = (40 - d) / (40 + d); 0 once d >= 40
    ds = np.array([0, 5, 10, 23.5, 24, 24.5, 39, 40, 45])
    preds = as_kind([g(100 + d) for d in ds], kind)
    s = pair_scores(preds, [[g()]] * len(ds))
    np.testing.assert_allclose(s.iou, np.clip((40 - ds) / (40 + ds), 0, None), atol=1e-9)
    # d = 23.5: 16.5/63.5 = 0.2598 passes; d = 24: 16/64 = 0.25 exactly, not above; d = 24.5: 15.5/64.5 = 0.2403
    ok = rectangle_success(preds, as_kind([[g()]] * len(ds), kind))
    assert ok.tolist() == [True, True, True, True, False, False, False, False, False]
    # shifting along y (the jaw direction, h = 20): IoU = (20 - d) / (20 + d); 1/3 at d = 10
    s = pair_scores(np.array([g(y=110), g(y=88)]), [[g()], [g()]])
    np.testing.assert_allclose(s.iou, [10 / 30, 8 / 32], atol=1e-9)


def test_iou_threshold_is_a_parameter():
    preds = np.array([g(123.5), g(124.5)])
    gts = [[g()], [g()]]
    assert rectangle_success(preds, gts).tolist() == [True, False]
    # 0.2598 and 0.2403 against 0.2 and 0.3
    assert rectangle_success(preds, gts, iou_threshold=0.2).tolist() == [True, True]
    assert rectangle_success(preds, gts, iou_threshold=0.3).tolist() == [False, False]


def test_square_rotated_45_degrees_has_iou_one_over_root_two():
    # a 20 x 20 square and itself turned 45 deg: the overlap is the square less four corner triangles with
    # legs 20 - 10 sqrt2, area 400 - 2 (20 - 10 sqrt2)^2 = 800 (sqrt2 - 1);
    # IoU = 800 (sqrt2 - 1) / (800 - 800 (sqrt2 - 1)) = (sqrt2 - 1) / (2 - sqrt2) = 1 / sqrt2
    sq = g(w=20, h=20)
    s = pair_scores(np.array([g(theta=math.pi / 4, w=20, h=20)]), [[sq]])
    assert s.iou[0] == pytest.approx(1 / math.sqrt(2), abs=1e-9)
    assert s.angle[0] == pytest.approx(math.pi / 4, abs=1e-12)
    assert not success(g(theta=math.pi / 4, w=20, h=20), [sq])                     # 45 deg > 30
    assert success(g(theta=math.pi / 4, w=20, h=20), [sq], angle_threshold=50)
    assert raster_iou(np.array(g(theta=math.pi / 4, w=20, h=20)), np.array(sq)) == pytest.approx(1 / math.sqrt(2), rel=0.01)


@pytest.mark.parametrize("kind", KINDS)
def test_rotated_iou_matches_rasterised_iou(kind):
    cases = [(g(100, 100, 20 * DEG, 40, 20), g(105, 98, -10 * DEG, 36, 24)),
             (g(60, 70, 1.3, 50, 15), g(64, 75, 1.1, 30, 30)),
             (g(150, 40, -0.7, 25, 12), g(140, 45, 0.9, 45, 20)),
             (g(0, 0, 0.3, 40, 20), g(0, 0, 0.3 + math.pi / 2, 40, 20))]   # a cross: 400 / (1600 - 400) = 1/3
    preds = as_kind([a for a, _ in cases], kind)
    s = pair_scores(preds, [as_kind([b], kind) for _, b in cases])
    for (a, b), iou in zip(cases, s.iou):
        ref = raster_iou(np.array(a), np.array(b))
        assert ref > 0.05
        assert iou == pytest.approx(ref, rel=0.01)
    assert s.iou[3] == pytest.approx(1 / 3, abs=1e-9)


# --------------------------------------------------------------------------
# success is "any ground truth passes both"
# --------------------------------------------------------------------------

def test_one_gt_passing_iou_and_another_passing_angle_is_a_fail():
    pred = g()
    # A: 20 x 40 at 90 deg centred at x = 110 is the 40 x 20 rectangle shifted by 10: IoU 30/50 = 0.6, angle 90
    gt_a = g(110, theta=math.pi / 2, w=20, h=40)
    # B: same angle, shifted by 30: IoU 10/70 = 1/7, angle 0
    gt_b = g(130)
    s = pair_scores(np.array([pred]), [np.array([gt_a, gt_b])])
    np.testing.assert_allclose(s.iou, [0.6, 1 / 7], atol=1e-9)
    np.testing.assert_allclose(s.angle, [math.pi / 2, 0.0], atol=1e-12)
    np.testing.assert_array_equal(s.owner, [0, 0])
    assert not success(pred, [gt_a, gt_b])
    # add C passing both (shift 10, angle 0: IoU 0.6): now it succeeds, in any order
    gt_c = g(90)
    assert success(pred, [gt_a, gt_b, gt_c]) and success(pred, [gt_c, gt_a, gt_b])
    # the per-prediction bests are taken separately: best IoU 0.6 (A), best angle 0 (B)
    best_iou, best_ang = best_iou_and_angle(s)
    assert best_iou[0] == pytest.approx(0.6, abs=1e-9) and best_ang[0] == pytest.approx(0.0, abs=1e-12)


def test_best_iou_and_angle_hand_cases():
    preds = np.array([g(), g(200, 200, 10 * DEG), g(50, 50)])
    gts = [
        [g(110), g(100, 100, 25 * DEG)],     # IoU 30/50 = 0.6 and < 1; angles 0 and 25 deg
        [g(200, 205, 50 * DEG), g(250, 250, -20 * DEG), g(200, 200, 170 * DEG)],  # 40, 30, 20 deg
        [],                                  # no ground truth
    ]
    s = pair_scores(preds, gts)
    np.testing.assert_array_equal(s.owner, [0, 0, 1, 1, 1])
    best_iou, best_ang = best_iou_and_angle(s)
    # image 0: best IoU is the 25-deg copy at the same centre (> 0.6) -- its value is the raster IoU
    assert best_iou[0] == pytest.approx(raster_iou(np.array(g()), np.array(g(100, 100, 25 * DEG))), rel=0.01)
    assert best_iou[0] > 0.6 and best_ang[0] == pytest.approx(0.0, abs=1e-12)
    # image 1: angles 40, 30 and 180 - 160 = 20 deg -> 20; the far one has IoU 0
    assert best_ang[1] == pytest.approx(20 * DEG, abs=1e-12)
    assert s.iou[3] == 0.0
    assert np.isnan(best_iou[2]) and np.isnan(best_ang[2])
    # a prediction without ground truth fails
    assert rectangle_success(preds, gts)[2] == False  # noqa: E712


def test_failure_kinds_hand_cases():
    # one 40 x 20 ground truth at (100, 100), opening along x; every prediction is judged against it
    label = [g()]
    preds = np.array([
        g(),                        # the label itself: success
        g(102, 101, 10 * DEG),      # 2 px off, 10 deg: IoU > 0.25 and angle < 30: success
        g(200, 100),                # 100 px away, beyond half the label's opening (20 px): off_label
        g(100, 100, 60 * DEG),      # in place, 60 deg off: passes with the label's angle -> angle
        g(100, 100, 0.0, 120, 60),  # in place, 3x the size: IoU 800 / 7200 = 0.11; with the label's size 1 -> size
        g(100, 100, 60 * DEG, 120, 60),  # both wrong: neither fix alone passes (angle 60; IoU < 0.25) -> angle_and_size
        g(100, 113),                # 13 px across the jaws: overlap 40 x 7 = 280, IoU 280 / 1320 = 0.21 -> offset
        g(119, 100),                # 19 px along the opening (< 20: near): IoU 21 x 20 / (1600 - 420) = 0.36 -> success
    ])
    kinds = failure_kinds(preds, [label] * len(preds))
    assert list(kinds) == ["success", "success", "off_label", "angle", "size", "angle_and_size", "offset",
                           "success"]
    assert set(kinds) - {"success"} <= set(FAILURE_KINDS)
    # the failures are exactly the metric's, and an image without ground truth is off every label
    np.testing.assert_array_equal(kinds == "success", rectangle_success(preds, [label] * len(preds)))
    assert list(failure_kinds(np.array([g()]), [[]])) == ["off_label"]


def test_failure_kinds_use_the_nearest_ground_truth():
    # two labels: a 40 x 20 one at (100, 100) and a 40 x 20 one at 90 deg at (140, 100); the prediction at
    # (135, 100), 0 deg, fails both (90 deg off the second; IoU 5 x 20 / 1500 = 0.07 with the first) and is 5 px
    # from the second (nearest) and 35 from the first: with the second's angle it passes (5 px across that
    # label's jaws: IoU 15 x 40 / (1600 - 600) = 0.6)
    labels = [g(), g(140, 100, 90 * DEG)]
    pred = np.array([g(135, 100)])
    assert not rectangle_success(pred, [labels])[0]
    assert list(failure_kinds(pred, [labels])) == ["angle"]


# --------------------------------------------------------------------------
# input forms and degenerate cases
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_degenerate_predictions_fail_without_raising(kind):
    bad = [[np.nan, 100, 0, 40, 20], [100, 100, np.nan, 40, 20], [100, 100, 0, 0, 20], [100, 100, 0, 40, 0],
           [100, 100, 0, -40, 20], [np.inf, 100, 0, 40, 20], [100, 100, 0, np.inf, 20]]
    preds = as_kind(bad + [g()], kind)
    gts = [[g()]] * len(preds)
    s = pair_scores(preds, gts)
    np.testing.assert_array_equal(s.iou, [0] * len(bad) + [1])
    assert np.all(np.isfinite(s.angle))
    assert s.angle[1] == pytest.approx(math.pi / 2)        # unknown angle counts as the worst
    assert rectangle_success(preds, gts).tolist() == [False] * len(bad) + [True]
    # a zero-size ground truth cannot be matched either
    assert not success(g(), [g(w=0)])


@pytest.mark.parametrize("kind", KINDS)
def test_padded_ground_truths_equal_the_list_form(kind):
    rng = np.random.default_rng(0)
    n, m = 30, 6
    centres = rng.uniform(60, 160, (n, 2))

    def grasps(k, spread):
        out = np.empty((k, 5))
        out[:, :2] = centres[i] + rng.normal(0, spread, (k, 2))
        out[:, 2] = rng.uniform(-math.pi / 2, math.pi / 2, k)
        out[:, 3] = rng.uniform(20, 60, k)
        out[:, 4] = rng.uniform(10, 30, k)
        return out

    preds, gt_list = [], []
    padded = np.full((n, m, 5), np.nan)
    for i in range(n):
        preds.append(grasps(1, 8)[0])
        k = rng.integers(0, m + 1)
        gt_list.append(grasps(k, 8))
        padded[i, :k] = gt_list[-1]
    preds = np.array(preds)
    a = pair_scores(as_kind(preds, kind), [as_kind(x, kind) for x in gt_list])
    b = pair_scores(as_kind(preds, kind), as_kind(padded, kind))
    np.testing.assert_array_equal(a.owner, b.owner)
    np.testing.assert_array_equal(a.iou, b.iou)
    np.testing.assert_array_equal(a.angle, b.angle)
    sa = rectangle_success(preds, gt_list)
    np.testing.assert_array_equal(sa, rectangle_success(as_kind(preds, kind), as_kind(padded, kind)))
    assert 0 < sa.sum() < n          # the case is not trivial either way
    # and the IoUs agree with the raster cross-check on a few pairs
    for j in range(0, len(a.iou), max(1, len(a.iou) // 5)):
        ref = raster_iou(preds[a.owner[j]], np.concatenate(gt_list)[j], step=0.1)
        assert a.iou[j] == pytest.approx(ref, abs=0.01)


def test_mismatched_counts_and_bad_shapes_raise():
    with pytest.raises(ValueError, match="2 predictions"):
        rectangle_success(np.array([g(), g()]), [[g()]])
    with pytest.raises(ValueError):
        rectangle_success(np.array([g()]), np.full((2, 3, 5), np.nan))
    with pytest.raises(ValueError, match=r"\(N, M, 5\)"):
        rectangle_success(np.array([g()]), np.zeros((1, 5)))


def test_empty_inputs():
    s = pair_scores(np.zeros((0, 5)), [])
    assert s.n == 0 and s.iou.size == 0
    assert rectangle_success(np.zeros((0, 5)), []).shape == (0,)
    assert rectangle_success(np.array([g(), g()]), [[], []]).tolist() == [False, False]


def test_success_from_pairs_thresholds():
    s = pair_scores(np.array([g(123.5)]), [[g()]])     # IoU 16.5/63.5, angle 0
    assert success_from_pairs(s).tolist() == [True]
    assert success_from_pairs(s, iou_threshold=0.26).tolist() == [False]
    assert success_from_pairs(s, angle_threshold=0.0).tolist() == [False]     # 0 < 0 is false


# --------------------------------------------------------------------------
# torchmetrics wrapper
# --------------------------------------------------------------------------

def test_rectangle_accuracy_accumulates_and_resets():
    metric = RectangleAccuracy()
    # batch 1 (padded tensor): identical (pass), shifted 24.5 (IoU 0.24, fail), 29 deg (pass): 2 of 3
    p1 = torch.tensor([g(), g(124.5), g(theta=29 * DEG)], dtype=torch.float32)
    gt1 = torch.full((3, 2, 5), float("nan"))
    gt1[:, 0] = torch.tensor(g())
    gt1[1, 1] = torch.tensor(g(300, 300))
    metric.update(p1, gt1)
    # batch 2 (list of tensors): 31 deg (fail); 20 x 40 at 90 deg against the 40 x 20 at 0 (same rectangle,
    # angle 90: fails) and a 20 x 40 at -90 deg (the identical grasp: passes): 1 of 2
    p2 = torch.tensor([g(theta=31 * DEG), g(theta=math.pi / 2, w=20, h=40)], dtype=torch.float64)
    gt2 = [torch.tensor([g()]), torch.tensor([g(), g(theta=-math.pi / 2, w=20, h=40)])]
    metric.update(p2, gt2)
    # (2 + 1) / (3 + 2) = 0.6
    assert int(metric.correct) == 3 and int(metric.total) == 5
    assert metric.compute().item() == pytest.approx(0.6)
    metric.reset()
    assert int(metric.total) == 0
    metric.update(torch.tensor([g(124.5)]), torch.tensor([[g()]]))
    assert metric.compute().item() == 0.0
    metric.update(torch.tensor([g()]), torch.tensor([[g()]]))
    assert metric.compute().item() == pytest.approx(0.5)


def test_rectangle_accuracy_thresholds():
    # IoU 0.2403 and 31 deg both pass with looser thresholds: 2 of 2
    metric = RectangleAccuracy(iou_threshold=0.2, angle_threshold=35)
    metric.update(torch.tensor([g(124.5), g(theta=31 * DEG)]), [torch.tensor([g()])] * 2)
    assert metric.compute().item() == pytest.approx(1.0)
    with warnings.catch_warnings():            # torchmetrics warns about compute before update
        warnings.simplefilter("ignore")
        assert RectangleAccuracy().compute().item() == 0.0     # nothing seen: 0 / max(0, 1)


def test_top_k_accuracy_by_hand():
    from src.metrics import topk_success

    gt = np.array([[100.0, 100.0, 0.0, 40.0, 20.0]])
    right = gt[0]
    wrong = np.array([100.0, 100.0, math.pi / 2, 40.0, 20.0])       # the same place, turned 90 degrees
    far = np.array([300.0, 300.0, 0.0, 40.0, 20.0])
    preds = np.stack([np.stack([right, wrong, far]),                # top-1 hit
                      np.stack([wrong, right, far]),                # hit at rank 2
                      np.stack([far, wrong, right]),                # hit at rank 3
                      np.stack([far, wrong, far])])                 # never
    gts = [gt, gt, gt, gt]
    assert topk_success(preds, gts, 1).tolist() == [True, False, False, False]
    assert topk_success(preds, gts, 2).tolist() == [True, True, False, False]
    assert topk_success(preds, gts, 3).tolist() == [True, True, True, False]
    assert topk_success(preds, gts, 10).tolist() == [True, True, True, False]     # k beyond K: all K
    assert topk_success(preds[:, 0], gts, 5).tolist() == [True, False, False, False]   # (N, 5): K = 1
    for k, expect in ((1, 0.25), (2, 0.5), (3, 0.75)):
        m = RectangleAccuracy(top_k=k)
        m.update(torch.from_numpy(preds[:2]), gts[:2])
        m.update(torch.from_numpy(preds[2:]), gts[2:])
        assert float(m.compute()) == pytest.approx(expect)
