"""Affine transforms and the view's geometry (src/grasp.py: rotation, zoom, chains, view_matrix /
view_inverse, the mirror) and the view's warp moving an image with its rectangles.

Every expected number is worked out by hand (the arithmetic is in the comments) or by an independent
method: a rotation written out with cos/sin, a chain of elementary transforms, a filled polygon measured
in pixels.
"""

import math

import cv2
import numpy as np
import pytest
import torch

from geometry_cases import AXIS_GRASP, DEG30_GRASP, KINDS, S3, as_kind, check_kind, corners_by_edges, random_grasps, to_np
from src import grasp as G
from src.data import viewops


# --------------------------------------------------------------------------
# transforms
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_rotation_hand_points(kind):
    # y down: +90 deg takes +x to +y (clockwise on screen), (10, 0) -> (0, 10)
    p = as_kind([[10, 0], [0, 10], [1, 0]], kind)
    np.testing.assert_allclose(to_np(G.transform_points(p, G.rotation(math.pi / 2))),
                               [[0, 10], [-10, 0], [0, 1]], atol=1e-12)
    # about (80, 50) by 90 deg: (100, 50) is 20 to the right -> 20 below: (80, 70)
    out = G.transform_points(as_kind([[100, 50], [80, 50]], kind), G.rotation(math.pi / 2, (80, 50)))
    check_kind(out, kind)
    np.testing.assert_allclose(to_np(out), [[80, 70], [80, 50]], atol=1e-12)
    # 45 deg about the origin: (1, 0) -> (sqrt2/2, sqrt2/2)
    np.testing.assert_allclose(G.transform_points(np.array([1.0, 0.0]), G.rotation(math.pi / 4)),
                               [math.sqrt(0.5), math.sqrt(0.5)], atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_rotation_of_a_grasp_hand_case(kind):
    # (100, 50, 30 deg, 40, 20) rotated 90 deg about (80, 50): centre offset (20, 0) -> (0, 20),
    # so the centre goes to (80, 70); theta 30 + 90 = 120 deg -> wraps to -60 deg; w, h unchanged
    out = G.transform_grasps(as_kind(DEG30_GRASP, kind), G.rotation(math.pi / 2, (80, 50)))
    check_kind(out, kind)
    np.testing.assert_allclose(to_np(out), [80, 70, -math.pi / 3, 40, 20], atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_rotation_random_matches_hand_formula(kind):
    rng = np.random.default_rng(4)
    g = random_grasps(rng, 300)
    for alpha, centre in [(0.3, (112, 112)), (-1.2, (0, 0)), (2.9, (40, 180))]:
        out = to_np(G.transform_grasps(as_kind(g, kind), G.rotation(alpha, centre)))
        cx, cy = centre
        dx, dy = g[:, 0] - cx, g[:, 1] - cy
        # x' = cx + cos(a) dx - sin(a) dy,  y' = cy + sin(a) dx + cos(a) dy
        np.testing.assert_allclose(out[:, 0], cx + math.cos(alpha) * dx - math.sin(alpha) * dy, atol=1e-9)
        np.testing.assert_allclose(out[:, 1], cy + math.sin(alpha) * dx + math.cos(alpha) * dy, atol=1e-9)
        # theta grows by alpha, modulo pi
        d = np.abs((out[:, 2] - g[:, 2] - alpha + math.pi / 2) % math.pi - math.pi / 2)
        assert d.max() < 1e-9
        assert np.all((out[:, 2] >= -math.pi / 2) & (out[:, 2] < math.pi / 2))
        np.testing.assert_allclose(out[:, 3:], g[:, 3:], atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_zoom_doubles_sizes_and_distances(kind):
    c = (100, 100)
    m = G.zoom(0.5, c)
    # (110, 90) is (+10, -10) from c; doubled: (+20, -20) -> (120, 80)
    np.testing.assert_allclose(to_np(G.transform_points(as_kind([[110, 90], [100, 100]], kind), m)),
                               [[120, 80], [100, 100]], atol=1e-12)
    out = to_np(G.transform_grasps(as_kind([110, 90, 0.3, 40, 20], kind), m))
    np.testing.assert_allclose(out, [120, 80, 0.3, 80, 40], atol=1e-9)
    # zoom(2) keeps twice the field of view: lengths halve, (120, 80) -> (110, 90)
    np.testing.assert_allclose(G.transform_points(np.array([120.0, 80.0]), G.zoom(2.0, c)), [110, 90], atol=1e-12)
    with pytest.raises(ValueError):
        G.zoom(0.0)
    with pytest.raises(ValueError):
        G.zoom(-1.0)


@pytest.mark.parametrize("kind", KINDS)
def test_scaling_and_translation_by_hand(kind):
    # scaling(3) about (10, 10): (20, 10) is +10 in x -> +30: (40, 10); (10, 14) -> (10, 22)
    np.testing.assert_allclose(to_np(G.transform_points(as_kind([[20, 10], [10, 14]], kind), G.scaling(3, (10, 10)))),
                               [[40, 10], [10, 22]], atol=1e-12)
    # grasp (30, 25, 0, 40, 10) scaled by 0.5 about the origin -> (15, 12.5, 0, 20, 5)
    np.testing.assert_allclose(to_np(G.transform_grasps(as_kind(AXIS_GRASP, kind), G.scaling(0.5))),
                               [15, 12.5, 0, 20, 5], atol=1e-12)
    # translation(5, -3): (1, 1) -> (6, -2); a grasp only moves its centre
    np.testing.assert_allclose(to_np(G.transform_points(as_kind([1, 1], kind), G.translation(5, -3))), [6, -2])
    np.testing.assert_allclose(to_np(G.transform_grasps(as_kind(DEG30_GRASP, kind), G.translation(5, -3))),
                               [105, 47, math.pi / 6, 40, 20], atol=1e-9)


def test_chain_order_first_acts_first():
    p = np.array([1.0, 0.0])
    # translate (+10, 0) then scale 2: (11, 0) -> (22, 0)
    np.testing.assert_allclose(G.transform_points(p, G.chain(G.translation(10, 0), G.scaling(2))), [22, 0])
    # scale 2 then translate: (2, 0) -> (12, 0)
    np.testing.assert_allclose(G.transform_points(p, G.chain(G.scaling(2), G.translation(10, 0))), [12, 0])
    # rotate 90 deg then translate: (0, 1) -> (10, 1); translate then rotate: (11, 0) -> (0, 11)
    np.testing.assert_allclose(G.transform_points(p, G.chain(G.rotation(math.pi / 2), G.translation(10, 0))),
                               [10, 1], atol=1e-12)
    np.testing.assert_allclose(G.transform_points(p, G.chain(G.translation(10, 0), G.rotation(math.pi / 2))),
                               [0, 11], atol=1e-12)
    # no matrices: identity
    np.testing.assert_array_equal(G.chain(), np.eye(3)[:2])


# center (320, 240), crop 300 (half 150), out 224 (scale 224/300):
#   translation moves (320, 240) to (150, 150), i.e. p -> p - (170, 90)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("angle,zoom_factor,src,dst", [
    # (320,240) -> (150,150) -> 150*224/300 = 112; (170,90) -> (0,0); (470,390) -> (300,300) -> 224
    (0.0, 1.0, [[320, 240], [170, 90], [470, 390]], [[112, 112], [0, 0], [224, 224]]),
    # zoom 0.5 doubles about (150,150): (245,165) -> (75,75) -> 150 + 2(75-150) = 0 -> 0;
    # (395,315) -> (225,225) -> 150 + 2*75 = 300 -> 224
    (0.0, 0.5, [[320, 240], [245, 165], [395, 315]], [[112, 112], [0, 0], [224, 224]]),
    # angle pi/2 about (150,150): offset (dx, dy) -> (-dy, dx)
    # (470,240) -> (300,150), offset (150,0) -> (0,150) -> (150,300) -> (112, 224)
    # (320,90) -> (150,0), offset (0,-150) -> (150,0) -> (300,150) -> (224, 112)
    (math.pi / 2, 1.0, [[320, 240], [470, 240], [320, 90]], [[112, 112], [112, 224], [224, 112]]),
    # angle pi/2 then zoom 0.5: (470,240) -> (150,300) -> 150 + 2*150 = 450 -> 450*224/300 = 336
    # (395,240) -> (225,150) -> offset (75,0) -> (0,75) -> (150,225) -> zoom (150,300) -> (112,224)
    (math.pi / 2, 0.5, [[470, 240], [395, 240]], [[112, 336], [112, 224]]),
])
def test_view_matrix_hand_cases(kind, angle, zoom_factor, src, dst):
    m = G.view_matrix((320, 240), 300, 224, angle, zoom_factor)
    assert m.shape == (2, 3)
    out = G.transform_points(as_kind(src, kind), m)
    check_kind(out, kind)
    np.testing.assert_allclose(to_np(out), dst, atol=1e-9)


def test_view_matrix_is_the_chain_of_its_steps_and_view_inverse_its_inverse():
    """view_matrix comes from the closed-form view_inverse; the chain of elementary transforms it stands
    for, composed independently, gives the same matrix."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        c, crop, size = rng.uniform(0, 600, 2), rng.uniform(50, 400), int(rng.integers(32, 300))
        angle, z, mirror = rng.uniform(-4, 4), rng.uniform(0.3, 1.5), bool(rng.integers(2))
        half = crop / 2
        steps = [G.translation(half - c[0], half - c[1])] + ([G.mirror_x(half)] if mirror else []) + \
            [G.rotation(angle, (half, half)), G.zoom(z, (half, half)), G.scaling(size / crop)]
        m = G.view_matrix(c, crop, size, angle, z, mirror)
        np.testing.assert_allclose(m, G.chain(*steps), rtol=1e-12, atol=1e-9)
        inv = G.view_inverse(torch.tensor(c, dtype=torch.float64), crop, size, angle, z, mirror).numpy()
        np.testing.assert_allclose(inv, G.invert(G.chain(*steps)), rtol=1e-12, atol=1e-9)


def test_mirrored_view_matrix_by_hand():
    # centre (320, 240), crop 300, out 224: mirroring flips offsets along x before the rotation.
    # (370, 260) is offset (50, 20) -> mirrored (-50, 20) -> (100, 170) in the crop -> x 224/300:
    # (74.667, 126.933); with a quarter turn (dx, dy) -> (-dy, dx): (-20, -50) -> (130, 100) -> (97.067, 74.667)
    m = G.view_matrix((320, 240), 300, 224, 0.0, 1.0, mirror=True)
    np.testing.assert_allclose(G.transform_points(np.array([[370.0, 260.0]]), m), [[100 * 224 / 300, 170 * 224 / 300]])
    m = G.view_matrix((320, 240), 300, 224, math.pi / 2, 1.0, mirror=True)
    np.testing.assert_allclose(G.transform_points(np.array([[370.0, 260.0]]), m), [[130 * 224 / 300, 100 * 224 / 300]])
    # a grasp's angle: 0.3 -> mirrored -0.3 -> + pi/2
    g = G.transform_grasps(np.array([320.0, 240, 0.3, 30, 10]), m)
    assert G.angle_difference(g[2], math.pi / 2 - 0.3) == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(G.mirror_x(5.0), [[-1, 0, 10], [0, 1, 0]])


def test_view_matrix_moves_a_grasp():
    # a grasp at the crop centre, theta 0, 30 x 15; angle pi/6 and zoom 0.5:
    # centre -> (112, 112); theta -> pi/6; sizes x 2 (zoom) x 224/300: w = 44.8, h = 22.4
    m = G.view_matrix((320, 240), 300, 224, math.pi / 6, 0.5)
    np.testing.assert_allclose(G.transform_grasps(np.array([320, 240, 0, 30, 15.0]), m),
                               [112, 112, math.pi / 6, 44.8, 22.4], atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_invert_round_trips_points(kind):
    rng = np.random.default_rng(5)
    pts = rng.uniform(-50, 500, (100, 2))
    m = G.view_matrix((300, 200), 280, 224, 0.7, 0.6)
    inv = G.invert(m)
    assert inv.shape == (2, 3)
    back = G.transform_points(G.transform_points(as_kind(pts, kind), m), inv)
    check_kind(back, kind)
    np.testing.assert_allclose(to_np(back), pts, atol=1e-9)
    # hand inverses: translation(5, 7)^-1 = translation(-5, -7); rotation(a, c)^-1 = rotation(-a, c);
    # zoom(0.5, c)^-1 = zoom(2, c)
    np.testing.assert_allclose(G.invert(G.translation(5, 7)), G.translation(-5, -7), atol=1e-12)
    np.testing.assert_allclose(G.invert(G.rotation(0.4, (30, 60))), G.rotation(-0.4, (30, 60)), atol=1e-12)
    np.testing.assert_allclose(G.invert(G.zoom(0.5, (30, 60))), G.zoom(2.0, (30, 60)), atol=1e-12)


def test_transform_points_float32_torch_keeps_dtype():
    p = torch.tensor([[320.0, 240.0], [170.0, 90.0]], dtype=torch.float32)
    out = G.transform_points(p, G.view_matrix((320, 240), 300, 224))
    assert out.dtype == torch.float32
    np.testing.assert_allclose(out.numpy(), [[112, 112], [0, 0]], atol=1e-4)


def test_transform_points_integer_torch_points_are_not_truncated():
    # integer pixel coordinates: rotating (10, 0) by 30 deg gives (10 cos30, 10 sin30) = (5 sqrt3, 5),
    # as the numpy path does; the matrix must not be cast to the points' integer dtype
    m = G.rotation(math.pi / 6)
    np.testing.assert_allclose(G.transform_points(np.array([[10, 0]]), m), [[5 * S3, 5]], atol=1e-12)
    out = G.transform_points(torch.tensor([[10, 0]]), m)
    assert out.is_floating_point()
    np.testing.assert_allclose(out.double().numpy(), [[5 * S3, 5]], atol=1e-5)


def _fill(shape, corners):
    img = np.zeros(shape, np.uint8)
    # shift=4: sub-pixel corners, 1/16 px
    cv2.fillPoly(img, [np.round(np.asarray(corners) * 16).astype(np.int32)], 255, cv2.LINE_8, shift=4)
    return img


def _mass(img):
    img = img.astype(np.float64)
    ys, xs = np.mgrid[:img.shape[0], :img.shape[1]]
    m = img.sum()
    return m / 255.0, np.array([(img * xs).sum() / m, (img * ys).sum() / m])


@pytest.mark.parametrize("kind", KINDS)
def test_view_warp_moves_image_and_rectangle_together(kind):
    h, w = 240, 320
    grasp = np.array([150.0, 110.0, 0.35, 90.0, 40.0])
    corners = corners_by_edges(*grasp)
    img = _fill((h, w), corners)
    rgb = np.dstack([img, img // 2, np.zeros_like(img)])
    m = G.chain(G.rotation(0.6, (160, 120)), G.zoom(0.8, (160, 120)), G.translation(-40, -10))
    # the view's own path: pixels through the inverse matrix (viewops.warp), rectangles through the matrix
    inv = torch.from_numpy(G.invert(m))
    out = viewops.warp(torch.from_numpy(img[..., None]), inv, 224, False)[0].round().numpy().astype(np.uint8)
    out_rgb = viewops.warp(torch.from_numpy(rgb), inv, 224, False).round().permute(1, 2, 0).numpy()
    out_corners = G.transform_points(as_kind(corners, kind), m)
    check_kind(out_corners, kind)
    assert out.shape == (224, 224) and out_rgb.shape == (224, 224, 3)
    np.testing.assert_array_equal(out_rgb[..., 0], out)
    oc = to_np(out_corners)
    # the corners moved by the hand rotation/zoom formula: c' = 160 + 1.25 R(0.6)(c - 160) - (40, 10)
    r = np.array([[math.cos(0.6), -math.sin(0.6)], [math.sin(0.6), math.cos(0.6)]])
    np.testing.assert_allclose(oc, (corners - [160, 120]) @ r.T * 1.25 + [160, 120] - [40, 10], atol=1e-9)
    # the image moved the same way: mass centroid = centre of the moved corners, mass scaled by det = 1.25^2
    src_area, _ = _mass(img)
    dst_area, dst_c = _mass(out)
    np.testing.assert_allclose(dst_c, oc.mean(0), atol=0.3)
    assert dst_area == pytest.approx(src_area * 1.25 ** 2, rel=0.01)
    # and the same orientation: just inside each moved corner is white, just outside is black
    centre = oc.mean(0)
    for p in oc:
        inward = (centre - p) / np.linalg.norm(centre - p)
        xi, yi = np.round(p + 4 * inward).astype(int)
        xo, yo = np.round(p - 4 * inward).astype(int)
        assert out[yi, xi] > 200 and out[yo, xo] < 50
    # the rectangle drawn from the moved corners covers the moved image
    redraw = _fill((224, 224), oc)
    assert np.mean(np.abs(redraw.astype(int) - out.astype(int)) > 127) < 0.01
