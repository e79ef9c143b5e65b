"""Grasp-rectangle geometry (src/grasp.py).

Every expected number below is worked out by hand (the arithmetic is in the
comments) or by a method independent of the code under test: a corner layout
built edge by edge, a rotation written out with cos/sin, a filled polygon
measured in pixels.
"""

import math

import numpy as np
import pytest
import torch

from geometry_cases import (AXIS_CORNERS, AXIS_GRASP, DEG30_CORNERS, DEG30_GRASP, KINDS, S3, as_kind, check_kind,
                            corners_by_edges, random_grasps, to_np)
from src import grasp as G


# --------------------------------------------------------------------------
# corners <-> 5-D
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("corners,grasp", [(AXIS_CORNERS, AXIS_GRASP), (DEG30_CORNERS, DEG30_GRASP)])
def test_hand_cases_corners_to_grasps_and_back(kind, corners, grasp):
    g = G.corners_to_grasps(as_kind(corners, kind))
    check_kind(g, kind)
    np.testing.assert_allclose(to_np(g), grasp, atol=1e-12)
    c = G.grasps_to_corners(as_kind(grasp, kind))
    check_kind(c, kind)
    assert tuple(c.shape) == (4, 2)
    # same order, not just the same set: p0 first
    np.testing.assert_allclose(to_np(c), corners, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_edge_pointing_left_wraps_to_zero_and_shifts_corner_order_by_two(kind):
    # Cornell order starting at the other end: p0->p1 = (10-50, 30-30) = (-40, 0), 180 degrees,
    # which wraps to 0; w = 40, h = |(10,20)-(10,30)| = 10, centre (30, 25) as before.
    left = np.array(AXIS_CORNERS, float)[[2, 3, 0, 1]]
    g = G.corners_to_grasps(as_kind(left, kind))
    np.testing.assert_allclose(to_np(g), AXIS_GRASP, atol=1e-12)
    back = to_np(G.grasps_to_corners(g))
    # laid out again from theta = 0, p0 is the original p2: order shifted by two
    np.testing.assert_allclose(back, left[[2, 3, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_random_corners_round_trip_as_polygons(kind):
    rng = np.random.default_rng(1)
    n = 500
    x, y = rng.uniform(0, 224, n), rng.uniform(0, 224, n)
    phi = rng.uniform(-math.pi, math.pi, n)          # any direction of p0 -> p1
    w, h = rng.uniform(5, 80, n), rng.uniform(5, 40, n)
    corners = corners_by_edges(x, y, phi, w, h)
    g = G.corners_to_grasps(as_kind(corners, kind))
    check_kind(g, kind)
    gn = to_np(g)
    np.testing.assert_allclose(gn[:, [0, 1, 3, 4]], np.stack([x, y, w, h], -1), atol=1e-9)
    assert np.all(gn[:, 2] >= -math.pi / 2) and np.all(gn[:, 2] < math.pi / 2)
    # theta = phi, or phi -/+ pi when phi is outside [-pi/2, pi/2)
    wrapped = (phi < -math.pi / 2) | (phi >= math.pi / 2)
    expect_theta = np.where(phi >= math.pi / 2, phi - math.pi, np.where(phi < -math.pi / 2, phi + math.pi, phi))
    np.testing.assert_allclose(gn[:, 2], expect_theta, atol=1e-9)
    back = to_np(G.grasps_to_corners(g))
    shift0 = np.abs(back - corners).max((-1, -2)) < 1e-9
    shift2 = np.abs(back - corners[:, [2, 3, 0, 1]]).max((-1, -2)) < 1e-9
    assert np.all(shift0 | shift2)
    # the order shifts by two exactly when the angle wrapped
    np.testing.assert_array_equal(shift2 & ~shift0, wrapped)


@pytest.mark.parametrize("kind", KINDS)
def test_random_grasps_round_trip_exactly(kind):
    rng = np.random.default_rng(2)
    g = random_grasps(rng, 1000).reshape(10, 100, 5)       # any leading dims
    c = G.grasps_to_corners(as_kind(g, kind))
    assert tuple(c.shape) == (10, 100, 4, 2)
    # the layout is the one built edge by edge
    np.testing.assert_allclose(to_np(c), corners_by_edges(*np.moveaxis(g, -1, 0)), atol=1e-9)
    back = G.corners_to_grasps(c)
    check_kind(back, kind)
    np.testing.assert_allclose(to_np(back), g, atol=1e-9)


def test_round_trip_float32_torch():
    rng = np.random.default_rng(3)
    g = random_grasps(rng, 200, margin=1e-3)
    back = G.corners_to_grasps(G.grasps_to_corners(torch.tensor(g, dtype=torch.float32)))
    assert back.dtype == torch.float32
    np.testing.assert_allclose(back.numpy(), g, atol=2e-3)


@pytest.mark.parametrize("kind", KINDS)
def test_theta_minus_half_pi_is_kept_exactly(kind):
    # theta = -pi/2: u = (cos, sin) = (0, -1), p0 -> p1 points straight up (y down), atan2(-w, 0) = -pi/2
    g = [50, 60, -math.pi / 2, 30, 10]
    back = to_np(G.corners_to_grasps(G.grasps_to_corners(as_kind(g, kind))))
    assert back[2] == -math.pi / 2
    np.testing.assert_allclose(back, g, atol=1e-12)


# --------------------------------------------------------------------------
# theta convention and wrapping
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("d,theta", [
    ((10, 10), math.pi / 4),         # down-right (y down), atan2(10, 10) = +45 deg
    ((10, -10), -math.pi / 4),       # up-right: -45 deg
    ((-10, 0), 0.0),                 # left: 180 deg -> 180 - 180 = 0
    ((-10, 10), -math.pi / 4),       # down-left: 135 deg -> 135 - 180 = -45 deg
    ((-10, -10), math.pi / 4),       # up-left: -135 deg -> -135 + 180 = +45 deg
    ((0, -10), -math.pi / 2),        # straight up: -90 deg, the closed end, stays
    ((0, 10), -math.pi / 2),         # straight down: +90 deg, the open end, maps to -90
    ((10, 10 * S3), math.pi / 3),    # atan(sqrt3) = 60 deg
])
def test_theta_convention(kind, d, theta):
    p0 = np.array([100.0, 100.0])
    p1 = p0 + d
    n = np.array([-d[1], d[0]], float) / math.hypot(*d) * 7    # any jaw side
    corners = np.stack([p0, p1, p1 + n, p0 + n])
    g = to_np(G.corners_to_grasps(as_kind(corners, kind)))
    assert g[2] == pytest.approx(theta, abs=1e-12)
    assert g[3] == pytest.approx(math.hypot(*d), abs=1e-12)
    assert g[4] == pytest.approx(7, abs=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_wrap_angle_hand_values(kind):
    t = as_kind([-math.pi / 2, math.pi / 2, 0.0, math.pi, -math.pi, 3 * math.pi / 4,
                 -3 * math.pi / 4, 2.0, 5 * math.pi / 2 + 0.1], kind)
    # 2.0 - pi = -1.14159...; 5pi/2 + 0.1 - 3pi = -pi/2 + 0.1
    expect = [-math.pi / 2, -math.pi / 2, 0.0, 0.0, 0.0, -math.pi / 4, math.pi / 4, 2.0 - math.pi,
              -math.pi / 2 + 0.1]
    out = G.wrap_angle(t)
    check_kind(out, kind)
    np.testing.assert_allclose(to_np(out), expect, atol=1e-12)
    assert to_np(out)[0] == -math.pi / 2 and to_np(out)[1] == -math.pi / 2


@pytest.mark.parametrize("kind", KINDS)
def test_wrap_angle_is_half_open_just_below_minus_half_pi(kind):
    # one ulp below -pi/2: theta + pi/2 = -2.2e-16, and (-2.2e-16) % pi rounds to pi exactly,
    # so a bare modulo returns +pi/2, outside [-pi/2, pi/2). The right answer is the
    # nearest representable angle of the interval, -pi/2 (one ulp away, mod pi).
    t = np.nextafter(-math.pi / 2, -math.inf)
    out = to_np(G.wrap_angle(as_kind([t], kind)))[0]
    assert -math.pi / 2 <= out < math.pi / 2
    assert out == pytest.approx(-math.pi / 2, abs=1e-15)


def test_corners_with_near_vertical_edge_give_theta_in_interval():
    # p0 -> p1 points up with dx one ulp below zero: dx = -1.4e-14, dy = -80, so
    # atan2 = -pi/2 - 1.8e-16, which rounds to one ulp below -pi/2; theta must still be < pi/2.
    x1 = np.nextafter(100.0, -math.inf)
    corners = np.array([[100.0, 100.0], [x1, 20.0], [x1 + 10, 20.0], [110.0, 100.0]])
    for c in (corners, torch.tensor(corners)):
        theta = float(G.corners_to_grasps(c)[2])
        assert -math.pi / 2 <= theta < math.pi / 2
        assert theta == pytest.approx(-math.pi / 2, abs=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_angle_difference_hand_values(kind):
    deg = math.radians
    a = as_kind([deg(170), deg(10), deg(89), deg(0), deg(45), deg(0), deg(200)], kind)
    b = as_kind([deg(0), deg(-10), deg(-89), deg(180), deg(-45), deg(90), deg(-20)], kind)
    # 170 -> 10; 20; 178 -> 2; 180 -> 0; 90; 90; 220 mod 180 = 40
    expect = [deg(10), deg(20), deg(2), 0.0, deg(90), deg(90), deg(40)]
    out = G.angle_difference(a, b)
    check_kind(out, kind)
    np.testing.assert_allclose(to_np(out), expect, atol=1e-12)


# --------------------------------------------------------------------------
# regression targets
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_encode_hand_values(kind):
    g = as_kind([[112, 56, 0, 224, 22.4], [112, 56, -math.pi / 6, 224, 22.4], [0, 0, math.pi / 4, 0, 0]], kind)
    out = G.encode_grasps(g, 224, output_norm=True, angle="sincos")
    check_kind(out, kind)
    # x 112/224 = 0.5, y 56/224 = 0.25, (sin 0 + 1)/2 = 0.5, (cos 0 + 1)/2 = 1, w 224/224 = 1, h 22.4/224 = 0.1
    # sin(-30) = -0.5 -> 0.25, cos(-30) = sqrt3/2 -> (1 + sqrt3/2)/2; sin 45 = cos 45 = sqrt(1/2)
    q = (1 + math.sqrt(0.5)) / 2
    np.testing.assert_allclose(to_np(out), [[0.5, 0.25, 0.5, 1.0, 1.0, 0.1],
                                            [0.5, 0.25, 0.25, (1 + S3 / 2) / 2, 1.0, 0.1],
                                            [0, 0, q, q, 0, 0]], atol=1e-12)
    raw = G.encode_grasps(g, 224, output_norm=False, angle="sincos")
    np.testing.assert_allclose(to_np(raw)[:2], [[112, 56, 0, 1, 224, 22.4], [112, 56, -0.5, S3 / 2, 224, 22.4]],
                               atol=1e-12)
    # sincos2: 2 * 45 deg = 90: sin 1, cos 0 -> normalised (1, 0.5); 2 * -30 = -60: sin -sqrt3/2, cos 0.5
    two = to_np(G.encode_grasps(g, 224, output_norm=True, angle="sincos2"))
    np.testing.assert_allclose(two[2, 2:4], [1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(two[1, 2:4], [(1 - S3 / 2) / 2, 0.75], atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("angle", G.ANGLE_ENCODINGS)
@pytest.mark.parametrize("norm", [True, False])
def test_encode_decode_round_trip(kind, angle, norm):
    rng = np.random.default_rng(6)
    g = random_grasps(rng, 400)
    edge = np.array([[100, 80, t, 40, 20] for t in
                     (-math.pi / 2, -math.pi / 2 + 1e-7, math.pi / 2 - 1e-7, math.pi / 2 - 1e-3, 0.0)])
    g = np.concatenate([g, edge]).reshape(5, 81, 5)
    enc = G.encode_grasps(as_kind(g, kind), 224, output_norm=norm, angle=angle)
    assert tuple(enc.shape) == (5, 81, 6)
    dec = G.decode_grasps(enc, 224, output_norm=norm, angle=angle)
    check_kind(dec, kind)
    d = to_np(dec)
    np.testing.assert_allclose(d[..., [0, 1, 3, 4]], g[..., [0, 1, 3, 4]], atol=1e-9)
    assert np.all((d[..., 2] >= -math.pi / 2) & (d[..., 2] < math.pi / 2))
    # theta back to within 1e-9 modulo pi (-pi/2 and pi/2 - 1e-7 are 1e-7 apart)
    diff = np.abs((d[..., 2] - g[..., 2] + math.pi / 2) % math.pi - math.pi / 2)
    assert diff.max() < 1e-9


def test_sincos2_is_continuous_across_half_pi_and_sincos_is_not():
    # theta = pi/2 - 1e-6 and -pi/2 are the same grasp 1e-6 apart
    g = np.array([[0, 0, math.pi / 2 - 1e-6, 0, 0], [0, 0, -math.pi / 2, 0, 0]])
    two = G.encode_grasps(g, 224, output_norm=False, angle="sincos2")
    one = G.encode_grasps(g, 224, output_norm=False, angle="sincos")
    # sincos2: (sin(pi - 2e-6), cos(...)) = (2e-6, -1) vs (sin(-pi), cos(-pi)) = (0, -1): 2e-6 apart
    assert np.abs(two[0, 2:4] - two[1, 2:4]).max() < 3e-6
    # sincos: (1, 1e-6) vs (-1, 0): the sines differ by 2
    assert np.abs(one[0, 2] - one[1, 2]) == pytest.approx(2.0, abs=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_decode_off_circle_pair_uses_atan2(kind):
    # unnormalised sincos (3, 3): atan2(3, 3) = 45 deg; (-0.2, 0.2) -> -45 deg;
    # (1, -1) -> 135 deg -> wraps to -45 deg
    t = as_kind([[10, 20, 3, 3, 40, 20], [10, 20, -0.2, 0.2, 40, 20], [10, 20, 1, -1, 40, 20]], kind)
    out = to_np(G.decode_grasps(t, 224, output_norm=False, angle="sincos"))
    np.testing.assert_allclose(out, [[10, 20, math.pi / 4, 40, 20], [10, 20, -math.pi / 4, 40, 20],
                                     [10, 20, -math.pi / 4, 40, 20]], atol=1e-12)
    # normalised sincos (0.9, 0.9): 2 * 0.9 - 1 = 0.8 for both -> atan2(0.8, 0.8) = 45 deg;
    # x 0.5 * 224 = 112, w 0.25 * 224 = 56
    t = as_kind([[0.5, 0.5, 0.9, 0.9, 0.25, 0.25]], kind)
    np.testing.assert_allclose(to_np(G.decode_grasps(t, 224, output_norm=True, angle="sincos")),
                               [[112, 112, math.pi / 4, 56, 56]], atol=1e-12)
    # sincos2 (2, 0): atan2 = 90 deg -> theta 45 deg; (0, -5): atan2 = 180 -> 90 -> wraps to -90
    t = as_kind([[0, 0, 2, 0, 1, 1], [0, 0, 0, -5, 1, 1]], kind)
    out = to_np(G.decode_grasps(t, 224, output_norm=False, angle="sincos2"))
    np.testing.assert_allclose(out[:, 2], [math.pi / 4, -math.pi / 2], atol=1e-12)


def test_unknown_angle_encoding_raises_naming_the_choices():
    g = np.zeros((2, 5))
    for call in (lambda: G.encode_grasps(g, 224, angle="euler"),
                 lambda: G.decode_grasps(np.zeros((2, 6)), 224, angle="euler")):
        with pytest.raises(ValueError, match="euler") as info:
            call()
        assert "sincos" in str(info.value) and "sincos2" in str(info.value)


# --------------------------------------------------------------------------
# drawing
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_draw_rectangles_colours_edges_and_copies(kind):
    img = np.zeros((40, 60, 3), np.uint8)
    img[0, 0] = (1, 2, 3)
    before = img.copy()
    colour = (200, 100, 40)
    corners = as_kind([AXIS_CORNERS, [[np.nan, 0], [1, 1], [2, 2], [3, 3]]], kind)   # second one is skipped
    out = G.draw_rectangles(img, corners, colour=colour)
    np.testing.assert_array_equal(img, before)          # input untouched
    assert out.shape == img.shape and out.dtype == np.uint8
    assert tuple(out[0, 0]) == (1, 2, 3)
    lit = out.astype(float).sum(-1) > 0
    lit[0, 0] = False
    # every lit pixel lies within 1.5 px of the rectangle's border x in {10, 50}, y in {20, 30}
    ys, xs = np.nonzero(lit)
    near_v = (np.minimum(np.abs(xs - 10), np.abs(xs - 50)) <= 1.5) & (ys >= 18.5) & (ys <= 31.5)
    near_h = (np.minimum(np.abs(ys - 20), np.abs(ys - 30)) <= 1.5) & (xs >= 8.5) & (xs <= 51.5)
    assert np.all(near_v | near_h)
    # every lit pixel is the colour (or its half, (100, 50, 20)) scaled by a coverage a and rounded to
    # uint8: channels a*200, a*100, a*40, each within 0.5 of the truth, blended at most twice at a
    # corner, so g = r/2 and b = r/5 to within 1.5
    px = out[lit].astype(float)
    assert np.abs(px[:, 1] - px[:, 0] / 2).max() <= 1.5
    assert np.abs(px[:, 2] - px[:, 0] / 5).max() <= 1.5
    assert px[:, 0].min() > 0
    # jaw edges p1-p2 (x = 50) and p3-p0 (x = 10) carry the colour, opening edges (y = 20, 30) half of it:
    # the half-bright colour is (100, 50, 20), so a red value above 100 can only come from a jaw edge
    for x in (10, 50):
        col = out[22:29, x - 1:x + 2, 0].astype(int)     # rows off the corners
        assert np.all(col.max(1) > 100) and np.all(col.argmax(1) == 1)
    for y in (20, 30):
        row = out[y - 1:y + 2, 13:48, 0].astype(int)
        assert np.all(row.max(0) > 0) and np.all(row.max(0) <= 100) and np.all(row.argmax(0) == 1)
    # inside and far outside stay black
    assert out[25, 30].sum() == 0 and out[5, 5].sum() == 0 and out[25, 55].sum() == 0


def test_constant_border_is_black_outside_the_source_and_replicate_copies_the_edge():
    # a white 20 x 20 image, viewed through a 45-degree rotation about its centre at the same scale:
    # the view's corners fall outside the source (a point at distance 10 sqrt 2 from the centre)
    img = np.full((20, 20), 255, np.uint8)
    m = G.rotation(math.pi / 4, (9.5, 9.5))
    black = G.warp_image(img, m, 20, border="constant")
    edge = G.warp_image(img, m, 20, border="replicate")
    assert black[0, 0] == 0 and black[19, 19] == 0 and black[10, 10] == 255
    assert (edge == 255).all()
    # the black wedge is the part of the view outside the rotated square: |x'| + |y'| > 10 sqrt 2 about the centre
    ys, xs = np.mgrid[:20, :20] - 9.5
    outside = np.abs(xs) + np.abs(ys) > 10 * math.sqrt(2) + 1.0
    inside = np.abs(xs) + np.abs(ys) < 10 * math.sqrt(2) - 1.0
    assert (black[outside] == 0).all() and (black[inside] == 255).all()
