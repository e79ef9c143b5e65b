"""src.data.viewops: the view's pixel operations (hole filling, the bilinear warp, Eq. 4), by hand values,
against OpenCV's float warp, and eager against TorchScript."""

from __future__ import annotations

import math
import warnings

import cv2
import numpy as np
import pytest
import torch

from src.data import viewops
from src.data.view import View
from src.grasp import invert, view_matrix


def scripted(fn):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)       # torch.jit is deprecated, still supported
        return torch.jit.script(fn)


# --------------------------------------------------------------------------
# hole filling
# --------------------------------------------------------------------------

def test_one_hole_of_four_takes_the_mean_of_the_other_three():
    d = torch.tensor([[1.0, 2.0], [4.0, float("nan")]])
    out = viewops.fill_holes(d)
    # level 1 is one pixel, (1 + 2 + 4) / 3; the hole takes it, the valid pixels keep their values
    np.testing.assert_allclose(out.numpy(), [[1, 2], [4, 7 / 3]], rtol=1e-6)


def test_holes_blend_their_neighbourhood_by_the_coarser_level():
    # 4 x 4: the left half at 1, the right half at 3; holes at (0, 2) and (0, 3), in the right half.
    # Level 1 (2 x 2): every cell is the mean of its valid pixels: [[1, 3], [1, 3]].
    # A hole takes level 1 upsampled bilinearly (align_corners=False: source x = (j + 0.5) / 2 - 0.5):
    #   (0, 3): x = 1.25 -> clamped to 1 -> 3;   (0, 2): x = 0.75 -> 0.25 * 1 + 0.75 * 3 = 2.5
    d = torch.tensor([[1.0, 1, 3, 3]] * 4)
    d[0, 2], d[0, 3] = 0.0, float("inf")
    out = viewops.fill_holes(d).numpy()
    assert out[0, 3] == pytest.approx(3.0, abs=1e-6) and out[0, 2] == pytest.approx(2.5, abs=1e-6)
    keep = np.ones((4, 4), bool)
    keep[0, 2:] = False
    np.testing.assert_array_equal(out[keep], d.numpy()[keep])


def test_filled_depth_is_finite_within_the_valid_range_and_valid_pixels_are_untouched():
    rng = np.random.default_rng(3)
    d = rng.uniform(0.6, 1.2, (97, 131)).astype(np.float32)
    d[10:60, 20:90] = np.nan                  # a hole wider than half the image's smaller side
    d[rng.random(d.shape) < 0.2] = 0.0        # and scattered ones
    d[0, :] = 25.0                            # beyond MAX_DEPTH_M: holes too
    t = torch.from_numpy(d)
    bad = viewops.holes(t)
    out = viewops.fill_holes(t).numpy()
    valid = d[~bad.numpy()]
    assert np.isfinite(out).all() and out.min() >= valid.min() and out.max() <= valid.max()
    np.testing.assert_array_equal(out[~bad.numpy()], valid)
    # a hole far inside the big gap blends values from its rim, not 0 or the global extremes
    assert 0.7 < out[35, 55] < 1.1


def test_holes_rule_and_an_explicit_mask():
    d = torch.tensor([0.5, 0.0, -1.0, float("nan"), float("inf"), viewops.MAX_DEPTH_M, viewops.MAX_DEPTH_M * 1.01])
    assert viewops.holes(d).tolist() == [False, True, True, True, True, False, True]
    # a caller's own rule (rgbd's: no far limit) is honoured
    img = torch.tensor([[1.0, 30.0], [1.0, 1.0]])
    assert viewops.fill_holes(img, torch.zeros(2, 2, dtype=torch.bool))[0, 1] == 30.0
    assert viewops.fill_holes(img)[0, 1] == 1.0


def test_all_holes_fill_with_zeros():
    out = viewops.fill_holes(torch.full((5, 7), float("nan")))
    assert torch.equal(out, torch.zeros(5, 7))


def test_pixel_grid_is_row_major_homogeneous():
    np.testing.assert_array_equal(viewops.pixel_grid(2).numpy(), [[0, 1, 0, 1], [0, 0, 1, 1], [1, 1, 1, 1]])


@pytest.mark.parametrize("h,w", [(1, 1), (1, 9), (3, 5), (64, 64), (480, 640)])
def test_pyramid_levels_reach_one_pixel(h, w):
    n = viewops.pyramid_levels(h, w)
    side = max(h, w)
    for _ in range(n):
        side = math.ceil(side / 2)
    assert side == 1 and n == max(1, math.ceil(math.log2(max(h, w, 2))))


# --------------------------------------------------------------------------
# the warp
# --------------------------------------------------------------------------

def test_warp_hand_values_and_borders():
    img = torch.tensor([[[0.0], [1.0]], [[2.0], [3.0]]])                     # 2 x 2 x 1
    # an output pixel reads source (j * 0.5 + tx, i * 0.5 + ty): inv = [[0.5, 0, tx], [0, 0.5, ty]]
    inv = torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]], dtype=torch.float64)
    out = viewops.warp(img, inv, 3, constant=False)[0]
    # source points (0, 0), (0.5, 0), (1, 0) / (0, 0.5) ... : bilinear of [[0, 1], [2, 3]] = x + 2 y
    np.testing.assert_allclose(out.numpy(), [[0, 0.5, 1], [1, 1.5, 2], [2, 2.5, 3]], atol=1e-6)
    # half a pixel left of the image: replicate reads the edge, constant blends in a black tap
    inv = torch.tensor([[1.0, 0.0, -0.5], [0.0, 1.0, 0.0]], dtype=torch.float64)
    rep = viewops.warp(img, inv, 2, constant=False)[0].numpy()
    con = viewops.warp(img, inv, 2, constant=True)[0].numpy()
    np.testing.assert_allclose(rep, [[0, 0.5], [2, 2.5]], atol=1e-6)
    np.testing.assert_allclose(con, [[0, 0.5], [1, 2.5]], atol=1e-6)


@pytest.mark.parametrize("border", ["replicate", "constant"])
@pytest.mark.parametrize("angle,zoom,center", [(0.0, 1.0, (320, 240)), (0.7, 0.8, (300, 200)),
                                               (math.pi / 4, 1.0, (60, 50)), (2.0, 0.5, (600, 430))])
def test_warp_matches_opencvs_float_warp(border, angle, zoom, center):
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur((rng.random((480, 640, 3)) * 255).astype(np.uint8), (0, 0), 2)
    m = view_matrix(center, 224, 112, angle, zoom)
    got = viewops.warp(torch.from_numpy(img), torch.from_numpy(invert(m)), 112, border == "constant")
    ref = cv2.warpAffine(img.astype(np.float32), m, (112, 112), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT if border == "constant" else cv2.BORDER_REPLICATE)
    # grid_sample's positions are float32 in [-1, 1] (about 1e-5 px here), OpenCV's float warp quantises
    # them to 1/1024 px: on this smooth image (at most ~100 levels a pixel) within 5e-3 of an RGB level
    np.testing.assert_allclose(got.permute(1, 2, 0).numpy(), ref, atol=5e-3)


@pytest.mark.parametrize("constant", [True, False])
@pytest.mark.parametrize("center,crop,angle", [((320, 240), 400, 0.0), ((320, 240), 400, math.pi / 4),
                                               ((10, 470), 224, 0.3), ((900, -300), 224, 1.0),
                                               ((320, 240), 60, 2.5)])
def test_the_window_equals_the_whole_image(constant, center, crop, angle):
    """warp_planes' two paths: the window a view reads, converted from uint8 and float16 planes (training,
    inference), and the whole image (the ONNX graph), on views inside, across the edge, wholly outside the
    frame, downscaled 400 -> 48 and upscaled 60 -> 48."""
    rng = np.random.default_rng(3)
    rgb = torch.from_numpy((rng.random((480, 640, 3)) * 255).astype(np.uint8))
    depth = torch.from_numpy(rng.uniform(0.5, 1.5, (480, 640)).astype(np.float16))
    planes = [rgb.permute(2, 0, 1), depth.unsqueeze(0)]
    inv = torch.from_numpy(invert(view_matrix(center, crop, 48, angle)))
    grid = viewops.pixel_grid(48)
    win = viewops.warp_planes(planes, inv, grid, 48, constant, True)
    whole = viewops.warp_planes(planes, inv, grid, 48, constant, False)
    assert win.shape == whole.shape == (4, 48, 48) and win.dtype == torch.float32
    # the two normalise positions over different widths (float32, ~1e-5 px): at most ~255 levels a pixel here
    np.testing.assert_allclose(win.numpy(), whole.numpy(), atol=2e-2)
    if center == (900, -300) and constant:
        assert not win.any()                  # a view wholly outside the frame is black


def test_minmax_is_eq4_per_channel_of_each_view():
    x = torch.tensor([[[0.0, 5.0], [10.0, 2.5]], [[7.0, 7.0], [7.0, 7.0]], [[-1.0, 1.0], [0.0, 3.0]]])
    want = [[[-1, 0], [1, -0.5]], [[0, 0], [0, 0]], [[-1, 0], [-0.5, 1]]]
    np.testing.assert_allclose(viewops.minmax(x).numpy(), want, atol=1e-7)
    # a batch: every view's channels on their own
    np.testing.assert_allclose(viewops.minmax(torch.stack([x, 2 * x + 1])).numpy(), [want, want], atol=1e-6)


@pytest.mark.parametrize("angle,zoom", [(0.0, 1.0), (0.3, 0.7), (2.5, 1.3)])
def test_a_constant_channel_stays_constant_through_any_warp(angle, zoom):
    """Bilinear weights sum to 1 only to float rounding: a constant depth comes out varying by ~1e-7 of its
    value, which min-max would blow up to [-1, 1]; it must give 0, as Eq. 4 says for a constant channel."""
    rgb = np.zeros((50, 70, 3), np.uint8)
    rgb[..., 0] = np.arange(70, dtype=np.uint8)[None, :]
    rgb[..., 2] = 120
    depth = np.full((50, 70), 0.65, np.float16)
    x, _, _ = View(24, 40, "image", "blue", "replicate").make(rgb, depth, None, (35.0, 25.0), angle, zoom)
    assert np.array_equal(x[2], np.zeros((24, 24), np.float32))
    assert x[0].min() == -1 and x[0].max() == pytest.approx(1, abs=1e-6)      # R varies: scaled as usual
    assert np.array_equal(x[1], np.zeros((24, 24), np.float32))               # G is all 0: constant too


def test_a_batch_of_views_equals_each_view_made_alone():
    """View.make_batch (training) makes each view as View.make (inference) does, images of different
    sizes and jitters in one batch, each view's channels min-maxed on their own."""
    rng = np.random.default_rng(5)
    rgbs = [(rng.random(s + (3,)) * 255).astype(np.uint8) for s in ((60, 80), (90, 70), (60, 80))]
    depths = [rng.uniform(0.5, 1.0, r.shape[:2]).astype(np.float16) for r in rgbs]
    corners = [rng.uniform(10, 50, (2, 4, 2)) for _ in rgbs]
    centers = [(40.0, 30.0), (35.0, 45.0), (10.0, 5.0)]
    variants = [(0.3, 1.0, False, (0.0, 0.0)), (2.0, 0.8, True, (0.1, 0.0)), (0.0, 1.0, False, (0.0, -0.2))]
    view = View(32, 50, "image", "blue", "constant")
    x, cs, ms = view.make_batch(rgbs, depths, corners, centers, variants)
    assert x.shape == (3, 3, 32, 32)
    flat = x.flatten(2)
    np.testing.assert_allclose(flat.amin(-1).numpy(), -1, atol=1e-6)     # every channel of every view
    np.testing.assert_allclose(flat.amax(-1).numpy(), 1, atol=1e-6)
    for k in range(3):
        a, c, m = view.make(rgbs[k], depths[k], corners[k], centers[k], *variants[k])
        assert np.array_equal(x[k].numpy(), a) and np.array_equal(cs[k], c) and np.array_equal(ms[k], m)


def test_scripted_view_functions_equal_the_eager_ones_bit_for_bit():
    rng = np.random.default_rng(2)
    rgb = torch.from_numpy((rng.random((120, 160, 3)) * 255).astype(np.uint8))
    depth = torch.from_numpy(rng.uniform(0.5, 1.0, (120, 160)).astype(np.float32))
    depth[30:50, 40:90] = float("nan")
    fill, make = scripted(viewops.fill_holes), scripted(viewops.make_input)
    assert torch.equal(fill(depth), viewops.fill_holes(depth))
    inv = torch.from_numpy(invert(view_matrix((70, 66), 90, 48, 0.4, 0.9)))
    filled = viewops.fill_holes(depth)
    grid = viewops.pixel_grid(48)
    for channels, constant in (([0, 1, 3], True), ([0, 1, 2, 3], False), ([3], False)):
        for window in (True, False):
            assert torch.equal(make(rgb, filled, inv, grid, 48, channels, constant, window),
                               viewops.make_input(rgb, filled, inv, grid, 48, channels, constant, window))
        # the window changes only float rounding of the positions
        np.testing.assert_allclose(viewops.make_input(rgb, filled, inv, grid, 48, channels, constant, True).numpy(),
                                   viewops.make_input(rgb, filled, inv, grid, 48, channels, constant, False).numpy(),
                                   atol=1e-4)


def test_view_make_is_make_input_of_the_inverse_view_matrix():
    """View.make adds nothing of its own to the pixels: the same numbers as make_input called by hand."""
    rng = np.random.default_rng(4)
    rgb = (rng.random((100, 140, 3)) * 255).astype(np.uint8)
    depth = rng.uniform(0.5, 1.0, (100, 140)).astype(np.float16)
    view = View(40, 80, "image", "blue", "constant")
    x, _, m = view.make(rgb, depth, None, (66.0, 52.0), 0.9, 0.7, True, (0.05, -0.1))
    want = viewops.make_input(torch.from_numpy(rgb), torch.from_numpy(depth), torch.from_numpy(invert(m)),
                              viewops.pixel_grid(40), 40, [0, 1, 3], True)
    assert np.array_equal(x, want.numpy())
