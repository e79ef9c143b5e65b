"""Training draws and augmentation: the paper's sampling (images, variants, labels per epoch, by seed) and the
per-sample jitter (mirror, shift) moving pixels and labels through the view's one matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import hand_view_points
from src.data import transforms as T
from src.data.sampling import DrawBatches, EpochDraws
from src.data.view import View
from src.errors import ConfigError
from src.grasp import corners_to_grasps, grasps_to_corners

INPUT = 64         # the tiny data module's input size (conftest.tiny_dm)


def hand_jittered_points(points, center, crop, size, angle, mirror, shift):
    """The jittered view written out: the centre moved by shift x crop, x mirrored about it, then rotated."""
    c = np.asarray(center, dtype=np.float64) + np.asarray(shift) * crop
    p = np.asarray(points, dtype=np.float64) - c
    if mirror:
        p = p * [-1.0, 1.0]
    return hand_view_points(p + c, c, crop, size, angle, 1.0)


def test_mirrored_and_shifted_views_move_image_and_rectangles_together():
    """The jitter moves pixels and labels through one matrix: a bright square lands where the hand
    formula puts it, and a grasp's angle is mirrored (theta -> -theta) before the rotation adds to it."""
    h, w = 240, 320
    rgb = np.zeros((h, w, 3), np.uint8)
    cx, cy = 162, 111
    rgb[cy - 5:cy + 6, cx - 5:cx + 6] = 255
    center, crop, size = (150.0, 120.0), 128, 64
    view = View(size, crop, "image", "none")
    ys, xs = np.mgrid[0:size, 0:size]
    grasp = np.array([[cx, cy, math.radians(20), 30.0, 12.0]])
    for mirror in (False, True):
        for shift in ((0.0, 0.0), (0.1, -0.05), (-0.2, 0.15)):
            for angle in np.radians([0, 90, 225]):
                x, corners, m = view.make(rgb, None, grasps_to_corners(grasp), center, angle, 1.0, mirror, shift)
                v = (x[0] + 1) / 2
                got = np.array([(v * xs).sum() / v.sum(), (v * ys).sum() / v.sum()])
                want = hand_jittered_points([[cx, cy]], center, crop, size, angle, mirror, shift)[0]
                # 0.5 px: the mirror maps pixel i to crop - i, half a pixel from a flip of the array
                assert np.allclose(got, want, atol=0.5), (mirror, shift, math.degrees(angle), got, want)
                g = corners_to_grasps(corners)[0]
                np.testing.assert_allclose(g[:2], want, atol=1e-9)
                # theta: 20 deg, mirrored to -20, plus the rotation, modulo 180
                theta = math.degrees((-1 if mirror else 1) * math.radians(20) + angle)
                assert (math.degrees(g[2]) - theta) % 180 == pytest.approx(0, abs=1e-7) or \
                    (math.degrees(g[2]) - theta) % 180 == pytest.approx(180, abs=1e-7)
                np.testing.assert_allclose(g[3:], [30 * size / crop, 12 * size / crop], atol=1e-9)


def test_jitter_draws_half_mirrors_and_shifts_within_bounds_and_leaves_plain_sets_unchanged():
    plain = T.make_augmentation("rotate", [0, 90, 180, 270], [1.0])
    jit = T.make_augmentation("rotate", [0, 90, 180, 270], [1.0], flip=True, shift=0.1)
    assert not plain.jittered and jit.jittered
    d = EpochDraws(10, 4000, jit, seed=2).draws(0)
    mirrors = np.array([x[5] for x in d])
    shifts = np.array([x[6:8] for x in d])
    # binomial(4000, 1/2): sd 31.6, 6 sd; uniform on [-0.1, 0.1]: mean sd 0.1 / sqrt(3 * 4000) = 0.0009
    assert abs(mirrors.sum() - 2000) < 190
    assert np.all(np.abs(shifts) <= 0.1) and np.abs(shifts).max() > 0.099
    assert np.all(np.abs(shifts.mean(0)) < 0.006)
    # a set without jitter draws nothing more: its draws are those of the same set with jitter's
    # variant, label and image columns only when the jitter is off (False, 0, 0)
    p = EpochDraws(10, 500, plain, seed=2).draws(0)
    assert all(x[5:] == (False, 0.0, 0.0) for x in p)
    rng = np.random.default_rng([2, 0])
    images = rng.integers(10, size=500)
    by_hand = []
    for i in images:            # the draws written out: image, then variant, then u, nothing else
        k = int(rng.integers(4))
        by_hand.append((int(i), k, *plain.variants[k], float(rng.random())))
    assert [x[:5] for x in p] == by_hand


@pytest.mark.parametrize("kw,key", [({"shift": 0.5}, "augmentation.shift"), ({"shift": -0.1}, "augmentation.shift"),
                                    ({"shift": "far"}, "augmentation.shift"), ({"flip": "yes"}, "augmentation.flip")])
def test_bad_jitter_settings_name_the_key(kw, key):
    with pytest.raises(ConfigError, match=key):
        T.make_augmentation("rotate", [0], [1.0], **kw)


# --------------------------------------------------------------------------
# the paper's sampling
# --------------------------------------------------------------------------

def test_epoch_draws_are_a_function_of_seed_and_epoch(paper_augmentation):
    a = EpochDraws(20, 64, paper_augmentation, seed=3)
    b = EpochDraws(20, 64, paper_augmentation, seed=3)
    c = EpochDraws(20, 64, paper_augmentation, seed=4)
    assert a.draws(0) == b.draws(0) and a.draws(5) == b.draws(5)
    assert a.draws(0) != a.draws(1)
    assert a.draws(0) != c.draws(0)
    # iterating without set_epoch advances the epoch; set_epoch picks one
    assert list(iter(a)) == b.draws(0) and list(iter(a)) == b.draws(1)
    a.set_epoch(7)                              # what Lightning calls before every epoch
    assert list(iter(a)) == b.draws(7)
    for i, k, angle, zoom, u, *jitter in a.draws(0):
        assert jitter == [False, 0.0, 0.0]
        assert 0 <= i < 20 and 0 <= u < 1
        assert (angle, zoom) == paper_augmentation.variants[k]


def test_epoch_size_is_batches_times_batch_size(tiny_dm):
    draws = tiny_dm.train_draws()
    assert len(draws) == draws.n == 2 * 8
    assert len(draws.draws(0)) == 16
    loader = tiny_dm.train_dataloader()
    batches = list(loader)
    assert len(batches) == 2
    assert [b["x"].shape for b in batches] == [(8, 3, INPUT, INPUT)] * 2
    assert [b["grasp"].shape for b in batches] == [(8, 5)] * 2
    grouped = list(iter(DrawBatches(EpochDraws(5, 10, T.make_augmentation("none"), 0), 4)))
    assert [len(g) for g in grouped] == [4, 4, 2]


def test_draws_cover_images_and_variants_uniformly(paper_augmentation):
    n_images, n = 12, 24000
    d = EpochDraws(n_images, n, paper_augmentation, seed=0).draws(0)
    images = np.bincount([x[0] for x in d], minlength=n_images)
    variants = np.bincount([x[1] for x in d], minlength=48)
    # with replacement, uniform: 2000 per image (sd 43), 500 per variant (sd 22); 6 sd margins
    assert images.sum() == n and np.all(np.abs(images - 2000) < 260), images
    assert np.all(np.abs(variants - 500) < 135), variants
    u = np.array([x[4] for x in d])
    assert abs(u.mean() - 0.5) < 0.01 and u.min() >= 0 and u.max() < 1
    # within one epoch images repeat (drawn with replacement, not a permutation)
    small = [x[0] for x in EpochDraws(12, 12, paper_augmentation, seed=0).draws(0)]
    assert len(set(small)) < 12


def test_random_augmentation_draws_continuous_variants():
    aug = T.make_augmentation("random", zoom_range=(0.6, 0.9))
    d = EpochDraws(4, 500, aug, seed=1).draws(0)
    angles, zooms = np.array([x[2] for x in d]), np.array([x[3] for x in d])
    assert all(x[1] == -1 for x in d)
    assert angles.min() >= 0 and angles.max() < 2 * math.pi and len(set(angles)) == 500
    assert zooms.min() >= 0.6 and zooms.max() <= 0.9
