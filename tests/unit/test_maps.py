"""src.maps: rectangles rasterised into grasp maps (hand-computed pixels) and peaks decoded back."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from src.maps import decode_maps, gaussian_kernel, rasterise, smooth

NAN = [float("nan")] * 5


def _maps(grasps, size, fraction=1 / 3):
    t = rasterise(torch.tensor([grasps], dtype=torch.float32), size, fraction)
    return {k: v[0].numpy() for k, v in t.items()}


def test_one_horizontal_rectangle_by_hand():
    # centre (8, 8), theta 0, opening w = 6 along x, jaws h = 4 along y; a third of the opening:
    # |x - 8| <= 1 (columns 7..9), |y - 8| <= 2 (rows 6..10)
    t = _maps([[8.0, 8.0, 0.0, 6.0, 4.0], NAN], 16)
    expect = np.zeros((16, 16))
    expect[6:11, 7:10] = 1
    np.testing.assert_array_equal(t["quality"], expect)
    np.testing.assert_allclose(t["cos2"], expect)              # cos 2*0 = 1 on the grasp pixels
    np.testing.assert_allclose(t["sin2"], 0 * expect, atol=1e-7)
    np.testing.assert_allclose(t["width"], expect * 6 / 16)


def test_a_vertical_rectangle_and_the_whole_opening():
    # theta 90 degrees: the opening runs along y; cos 2t = -1, sin 2t = 0
    t = _maps([[5.0, 6.0, math.pi / 2, 9.0, 2.0]], 12, fraction=1.0)
    expect = np.zeros((12, 12))
    expect[2:11, 4:7] = 1                                      # |y - 6| <= 4.5 (rows 2..10), |x - 5| <= 1
    np.testing.assert_array_equal(t["quality"], expect)
    np.testing.assert_allclose(t["cos2"], -expect, atol=1e-6)
    np.testing.assert_allclose(t["sin2"], 0 * expect, atol=1e-6)
    np.testing.assert_allclose(t["width"], expect * 9 / 12)


def test_overlap_takes_the_later_rectangle_and_padding_draws_nothing():
    a = [8.0, 8.0, 0.0, 6.0, 4.0]
    b = [8.0, 8.0, math.pi / 4, 12.0, 2.0]                     # crosses a at the centre; cos 90 = 0, sin 90 = 1
    t = _maps([a, b, NAN], 16)
    assert t["quality"][8, 8] == 1
    assert t["cos2"][8, 8] == pytest.approx(0, abs=1e-6) and t["sin2"][8, 8] == pytest.approx(1)
    assert t["width"][8, 8] == pytest.approx(12 / 16)
    assert t["cos2"][6, 7] == pytest.approx(1) and t["width"][6, 7] == pytest.approx(6 / 16)   # a alone
    empty = _maps([NAN, NAN], 16)
    assert not empty["quality"].any() and not empty["width"].any()


def test_gaussian_kernel_and_smoothing():
    k = gaussian_kernel(1.0)[0, 0]
    assert k.shape == (5, 5) and float(k.sum()) == pytest.approx(1.0)
    assert float(k[2, 2]) == pytest.approx(float(k.max()))
    assert float(k[2, 3] / k[2, 2]) == pytest.approx(math.exp(-0.5), rel=1e-5)
    q = torch.zeros(1, 9, 9)
    q[0, 4, 4] = 1
    s = smooth(q, 1.0)
    assert float(s.sum()) == pytest.approx(1.0) and float(s[0, 4, 4]) == pytest.approx(float(k[2, 2]))
    assert torch.equal(smooth(q, 0.0), q)


def _as_prediction(grasps, size):
    t = rasterise(torch.tensor([grasps], dtype=torch.float32), size)
    return torch.stack([t["quality"], t["cos2"], t["sin2"], t["width"]], 1)


@pytest.mark.parametrize("deg", [30.0, -60.0, 89.0, 0.0])
def test_peak_decoding_recovers_a_known_rectangle(deg):
    g = [20.0, 25.0, math.radians(deg), 15.0, 6.0]
    grasps, scores = decode_maps(_as_prediction([g], 48), k=3, sigma=1.5, min_distance=4, jaw_value=0.4)
    x, y, theta, w, h = grasps[0, 0].tolist()
    assert math.hypot(x - 20, y - 25) <= 1.0
    assert abs(math.degrees(((theta - g[2] + math.pi / 2) % math.pi) - math.pi / 2)) < 1.0
    assert abs(w - 15) < 1.0 and h == pytest.approx(0.4 * w)
    assert scores[0, 0] > 0.1
    # only one peak: the other two are empty (NaN, score 0)
    assert torch.isnan(grasps[0, 1:]).all() and torch.all(scores[0, 1:] == 0)


def test_two_objects_two_peaks_most_quality_first():
    big = [12.0, 12.0, 0.0, 18.0, 8.0]                          # more grasp pixels: the higher smoothed peak
    small = [36.0, 36.0, math.pi / 2, 9.0, 4.0]
    grasps, scores = decode_maps(_as_prediction([small, big], 48), k=4, sigma=2.0, min_distance=4, threshold=0.05,
                                 jaw_rule="fixed", jaw_value=7.0)
    assert scores[0, 0] > scores[0, 1] > 0
    np.testing.assert_allclose(grasps[0, 0, :2].numpy(), [12, 12], atol=1.0)
    np.testing.assert_allclose(grasps[0, 1, :2].numpy(), [36, 36], atol=1.0)
    assert grasps[0, 0, 4] == 7.0 and grasps[0, 1, 4] == 7.0
    # the threshold drops weak peaks, but the best pixel always stays
    grasps, scores = decode_maps(_as_prediction([small, big], 48) * 0.01, k=2, threshold=0.5)
    assert torch.isfinite(grasps[0, 0]).all() and torch.isnan(grasps[0, 1]).all()
    with pytest.raises(ValueError, match="jaw"):
        decode_maps(_as_prediction([big], 48), jaw_rule="median")


def test_window_max_is_the_maximum_over_each_window():
    """The peak filter's maximum over (2r+1)^2 windows, against a plain loop and one case by hand."""
    from src.maps import window_max

    q = torch.zeros(1, 5, 5)
    q[0, 0, 0], q[0, 4, 2] = 3.0, 2.0
    want = torch.zeros(1, 5, 5)
    want[0, :2, :2] = 3.0               # r = 1: the 3 reaches its 3x3 neighbourhood
    want[0, 3:, 1:4] = 2.0
    assert torch.equal(window_max(q, 1), want)
    g = torch.Generator().manual_seed(0)
    q = torch.rand(2, 9, 11, generator=g)
    for r in (0, 2, 6):
        loop = torch.stack([torch.tensor([[float(q[b, max(0, i - r):i + r + 1, max(0, j - r):j + r + 1].max())
                                           for j in range(11)] for i in range(9)]) for b in range(2)])
        assert torch.equal(window_max(q, r), loop), r


def test_separable_smoothing_is_the_two_dimensional_blur():
    """The row-then-column blur equals a 2-D convolution with the full kernel, borders replicated."""
    import torch.nn.functional as F

    q = torch.rand(2, 13, 17, generator=torch.Generator().manual_seed(1))
    for sigma in (0.5, 1.0, 2.0):
        k = gaussian_kernel(sigma)
        r = k.shape[-1] // 2
        full = F.conv2d(F.pad(q[:, None], (r, r, r, r), mode="replicate"), k)[:, 0]
        assert torch.allclose(smooth(q, sigma), full, atol=1e-6), sigma


def _loop_maps(grasps, size, fraction):
    """The targets pixel by pixel, in plain Python: the independent reference for :func:`rasterise`."""
    out = {k: np.zeros((size, size)) for k in ("quality", "cos2", "sin2", "width")}
    for row in range(size):
        for col in range(size):
            for x, y, t, w, h in grasps:          # label order: a later rectangle overwrites
                if not np.isfinite([x, y, t, w, h]).all():
                    continue
                dx, dy = col - x, row - y
                along, across = dx * math.cos(t) + dy * math.sin(t), -dx * math.sin(t) + dy * math.cos(t)
                if abs(along) <= fraction * w / 2 + 1e-4 and abs(across) <= h / 2 + 1e-4:
                    out["quality"][row, col] = 1
                    out["cos2"][row, col], out["sin2"][row, col] = math.cos(2 * t), math.sin(2 * t)
                    out["width"][row, col] = w / size
    return out


def test_overlapping_rectangles_and_padding_match_a_pixel_loop():
    # a batch whose images have different counts (NaN padding rows last, as the loaders pad them), with
    # overlapping rectangles at arbitrary angles: the last one in label order sets angle and width
    rng = np.random.default_rng(3)
    size, m = 20, 6
    batch = np.full((3, m, 5), np.nan)
    for i, n in enumerate((6, 2, 0)):
        batch[i, :n] = np.c_[rng.uniform(4, 16, (n, 2)), rng.uniform(-1.5, 1.5, n), rng.uniform(4, 14, n),
                             rng.uniform(2, 8, n)]
    t = rasterise(torch.tensor(batch, dtype=torch.float32), size, 0.5)
    for i in range(3):
        ref = _loop_maps(batch[i], size, 0.5)
        for k in ref:
            np.testing.assert_allclose(t[k][i].numpy(), ref[k], atol=1e-5, err_msg=f"image {i}, map {k}")
    assert t["quality"][0].sum() > 20 and t["quality"][2].sum() == 0


def test_gaussian_quality_by_hand():
    # centre (8, 8), theta 0, opening w = 8 along x, jaws h = 4 along y, half the opening: the standard
    # deviations are 0.5 * 8 / 2 = 2 px along x and 4 / 2 = 2 px along y, so the box's edge is at one std
    t = rasterise(torch.tensor([[[8.0, 8.0, 0.0, 8.0, 4.0], NAN]]), 16, 0.5, "gaussian")
    q = t["quality"][0].numpy()
    assert q[8, 8] == pytest.approx(1.0)
    assert q[8, 10] == pytest.approx(math.exp(-0.5), rel=1e-5)            # 2 px along: one std
    assert q[10, 8] == pytest.approx(math.exp(-0.5), rel=1e-5)            # 2 px across: one std
    assert q[9, 9] == pytest.approx(math.exp(-0.25), rel=1e-5)            # half a std each way: exp(-1/8 - 1/8)
    # the cutoff is three std, exp(-4.5): 5 px along (2.5 std) is kept, 7 px (3.5 std) is background
    assert q[8, 13] == pytest.approx(math.exp(-0.5 * 2.5 ** 2), rel=1e-5) and q[8, 15] == 0
    assert q[8, 1] == 0 and q[1, 8] == 0
    support = q > 0
    np.testing.assert_allclose(t["cos2"][0].numpy(), support.astype(float))          # angle 0 where quality > 0
    np.testing.assert_allclose(t["width"][0].numpy(), support * 8 / 16, atol=1e-7)


def _loop_gaussian(grasps, size, fraction):
    """Gaussian targets pixel by pixel in plain Python: each pixel's highest rectangle (the later on a tie)."""
    out = {k: np.zeros((size, size)) for k in ("quality", "cos2", "sin2", "width")}
    for row in range(size):
        for col in range(size):
            best, arg = 0.0, None
            for x, y, t, w, h in grasps:
                if not np.isfinite([x, y, t, w, h]).all():
                    continue
                dx, dy = col - x, row - y
                along, across = dx * math.cos(t) + dy * math.sin(t), -dx * math.sin(t) + dy * math.cos(t)
                v = math.exp(-0.5 * ((along / (fraction * w / 2)) ** 2 + (across / (h / 2)) ** 2))
                if v >= best and v > 0:
                    best, arg = v, (t, w)
            if best >= math.exp(-4.5):
                out["quality"][row, col] = best
                out["cos2"][row, col], out["sin2"][row, col] = math.cos(2 * arg[0]), math.sin(2 * arg[0])
                out["width"][row, col] = arg[1] / size
    return out


def test_gaussian_overlaps_and_padding_match_a_pixel_loop():
    rng = np.random.default_rng(5)
    size, m = 20, 5
    batch = np.full((2, m, 5), np.nan)
    for i, n in enumerate((5, 2)):
        batch[i, :n] = np.c_[rng.uniform(4, 16, (n, 2)), rng.uniform(-1.5, 1.5, n), rng.uniform(4, 14, n),
                             rng.uniform(2, 8, n)]
    t = rasterise(torch.tensor(batch, dtype=torch.float32), size, 0.5, "gaussian")
    for i in range(2):
        ref = _loop_gaussian(batch[i], size, 0.5)
        # pixels within rounding of the cutoff may fall either side of it: leave them out of the comparison
        near_cutoff = np.abs(ref["quality"] - math.exp(-4.5)) < 1e-4
        for k in ref:
            np.testing.assert_allclose(np.where(near_cutoff, 0, t[k][i].numpy()), np.where(near_cutoff, 0, ref[k]),
                                       atol=1e-5, err_msg=f"image {i}, map {k}")
    with pytest.raises(ValueError, match="quality shape 'disc'"):
        rasterise(torch.tensor(batch, dtype=torch.float32), size, 0.5, "disc")


def test_quality_union_by_hand():
    """model.quality_union: each label's value times p, combined as independent chances, so a place that n labels
    mark at their centres gets 1 - (1 - p)^n; support, angle, width and the loss weight stay the maximum's."""
    a = [8.0, 8.0, 0.0, 8.0, 4.0]
    b = [8.0, 8.0, 0.0, 8.0, 4.0]                    # the same rectangle again: two annotators agree
    c = [17.0, 2.0, 0.0, 8.0, 4.0]                   # one label elsewhere, 3.5 std or more from a's pixels below
    batch = torch.tensor([[a, b, c]], dtype=torch.float32)
    plain = rasterise(batch, 20, 0.5, "gaussian")
    t = rasterise(batch, 20, 0.5, "gaussian", 0.5)
    q = t["quality"][0].numpy()
    assert q[8, 8] == pytest.approx(0.75)                                  # 1 - 0.5 ** 2
    assert q[2, 17] == pytest.approx(0.5, abs=1e-6)                        # c alone (a's tail is below the cutoff)
    v = math.exp(-0.5)                                                     # 2 px along a: one std
    assert q[8, 10] == pytest.approx(1 - (1 - 0.5 * v) ** 2, rel=1e-5)
    np.testing.assert_array_equal(q > 0, plain["quality"][0].numpy() > 0)
    for k in ("cos2", "sin2", "width"):
        np.testing.assert_array_equal(t[k].numpy(), plain[k].numpy())
    np.testing.assert_array_equal(t["weight"].numpy(), plain["quality"].numpy())
    np.testing.assert_array_equal(plain["weight"].numpy(), plain["quality"].numpy())
    # the box: 1 - (1 - p)^n over the n boxes covering a pixel
    box = rasterise(torch.tensor([[[8.0, 8.0, 0.0, 6.0, 4.0], [9.0, 8.0, 0.0, 6.0, 4.0]]]), 16, 1 / 3, "box", 0.4)
    qb = box["quality"][0].numpy()
    assert qb[8, 8] == pytest.approx(1 - 0.6 ** 2) and qb[8, 9] == pytest.approx(1 - 0.6 ** 2)
    assert qb[8, 7] == pytest.approx(0.4) and qb[8, 10] == pytest.approx(0.4) and qb[8, 11] == 0
    with pytest.raises(ValueError, match="union's per-label chance must lie in"):
        rasterise(batch, 20, 0.5, "gaussian", 1.5)


def test_angle_sigma_reads_angle_and_width_as_the_grasp_pixels_vote():
    """decode angle_sigma: the angle and width come from the quality-weighted neighbourhood of the peak, so one
    wrong pixel at the peak is outvoted, and the background (quality 0, never trained under the masked loss)
    does not count however wrong it is."""
    s, t0, t1, w0 = 32, math.radians(20.0), math.radians(60.0), 0.25
    maps = torch.zeros(1, 4, s, s)
    maps[0, 1], maps[0, 2], maps[0, 3] = math.cos(-1.0), math.sin(-1.0), 0.9     # background junk
    block = (slice(13, 20), slice(13, 20))                                         # a 7 x 7 grasp region
    maps[0, 0][block] = 0.8
    maps[0, 0, 16, 16] = 1.0                                                      # the peak
    maps[0, 1][block], maps[0, 2][block], maps[0, 3][block] = math.cos(2 * t0), math.sin(2 * t0), w0
    maps[0, 1, 16, 16], maps[0, 2, 16, 16] = math.cos(2 * t1), math.sin(2 * t1)   # a wrong angle at the peak
    raw, _ = decode_maps(maps, k=1, sigma=0.0, jaw_value=0.5)
    voted, _ = decode_maps(maps, k=1, sigma=0.0, jaw_value=0.5, angle_sigma=2.0)
    assert tuple(raw[0, 0, :2].tolist()) == tuple(voted[0, 0, :2].tolist()) == (16.0, 16.0)
    assert math.degrees(raw[0, 0, 2]) == pytest.approx(60.0, abs=1e-4)
    # the peak's own pixel keeps some weight: the vote lands between, much nearer the region's 20 degrees
    assert 20.0 < math.degrees(voted[0, 0, 2]) < 23.0
    # every grasp pixel says w0 and the background's 0.9 has no weight: exactly w0 (x the input size)
    assert float(voted[0, 0, 3]) == pytest.approx(w0 * s, rel=1e-5) and float(raw[0, 0, 3]) == pytest.approx(w0 * s)


def test_rank_raw_orders_the_peaks_by_the_networks_own_quality():
    """decode rank: a broad blob of quality 0.6 (9 x 9 px) and one sharp pixel of 0.95. Smoothed with sigma 2 the
    blob keeps about 0.57 at its centre and the lone pixel falls to 0.95 / (2 pi sigma^2) = 0.038, so rank=smoothed
    puts the blob first; rank=raw reads the unsmoothed quality at each peak pixel, 0.6 and 0.95, and puts the
    sharp pixel first. Both find the same two peak pixels."""
    s = 40
    maps = torch.zeros(1, 4, s, s)
    maps[0, 0, 6:15, 6:15] = 0.6                           # the blob, centre (10, 10)
    maps[0, 0, 30, 28] = 0.95                              # the spike at x = 28, y = 30
    maps[0, 1] = 1.0                                       # cos 2t = 1: theta 0
    maps[0, 3] = 0.25
    smoothed, s_scores = decode_maps(maps, k=2, sigma=2.0, threshold=0.01, rank="smoothed")
    raw, r_scores = decode_maps(maps, k=2, sigma=2.0, threshold=0.01, rank="raw")
    assert smoothed[0, :, :2].tolist() == [[10.0, 10.0], [28.0, 30.0]]
    assert raw[0, :, :2].tolist() == [[28.0, 30.0], [10.0, 10.0]]
    assert r_scores[0].tolist() == pytest.approx([0.95, 0.6])
    assert s_scores[0, 0] > s_scores[0, 1]
    with pytest.raises(ValueError, match="peak ranking"):
        decode_maps(maps, rank="mean")


def test_quality_at_reads_the_best_ground_truth_centre_by_hand():
    """src.evaluate's near ties: the ranking quality at each view's ground-truth centres, the highest of them.
    A 6 x 6 map whose pixel (row r, col c) holds r * 10 + c: a centre at x = 2.4, y = 3.6 reads pixel (4, 2) = 42;
    one at x = 4.5, y = 0.5 rounds half to even, pixel (0, 4) = 4; a centre whose nearest pixel is outside the
    view and NaN padding rows are ignored, so a view with no centre left gives NaN."""
    from src.maps import quality_at

    q = (torch.arange(6.0)[:, None] * 10 + torch.arange(6.0)[None, :]).expand(3, 6, 6).clone()
    nan = [math.nan] * 2
    points = torch.tensor([[[2.4, 3.6], [4.5, 0.5], nan],
                           [[-3.0, 9.0], [1.0, 5.4], nan],          # the first is outside: pixel (5, 1) = 51 counts
                           [[6.0, 2.0], nan, nan]])                 # x = 6 is past the last column (5)
    got = quality_at(q, points)
    assert got[:2].tolist() == [42.0, 51.0] and math.isnan(got[2])
    assert quality_at(q[:1], points[:1, 1:2]).tolist() == [4.0]    # half to even: x 4.5 -> column 4, y 0.5 -> row 0
    assert torch.isnan(quality_at(q, torch.zeros(3, 0, 2))).all()  # no ground truth at all


@pytest.mark.parametrize("rank", ["smoothed", "raw"])
def test_the_top_score_is_the_ranking_quality_at_the_top_peak(rank):
    """The contract near ties rest on: decode_maps's score of its top rectangle is ranking_quality's value at that
    rectangle's pixel, for either ranking, so a label centre on the top peak's pixel reads the same number."""
    from src.maps import quality_at, ranking_quality

    torch.manual_seed(0)
    maps = torch.rand(4, 4, 24, 24)
    grasps, scores = decode_maps(maps, k=3, sigma=2.0, threshold=0.0, rank=rank)
    at_top = quality_at(ranking_quality(maps, 2.0, rank), grasps[:, :1, :2])
    assert torch.allclose(at_top, scores[:, 0])
    assert torch.equal(ranking_quality(maps, 2.0, "raw"), maps[:, 0])
