"""The datamodule: preprocessing geometry and labels, channels, the paper's sampling, evaluation views, stores."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch

from helpers import compose_cfg, rgb_only_root, variant_set
from src.data import transforms as T
from src.data.view import DEPTH_PLACEMENTS, View, minmax_channels
from src.data.datamodule import DataConfigError, GraspDataModule
from src.errors import ConfigError
from src.data.sampling import DrawBatches, EpochDraws, TrainViews
from src.grasp import (corners_to_grasps, decode_grasps, encode_grasps, grasps_to_corners, transform_points,
                       view_matrix)

INPUT, CROP = 64, 300


def hand_view_points(points, center, crop, size, angle, zoom):
    """The view transform written out: p' = size / (crop * zoom) * R(angle) (p - c) + size / 2."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    p = np.asarray(points, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    return (p @ rot.T) * (size / (crop * zoom)) + size / 2.0


def same_rectangle(a, b, atol):
    """Corners ``a`` and ``b`` (4 x 2) are the same rectangle (the same corner order, or half a turn on)."""
    return any(np.allclose(np.roll(a, shift, axis=0), b, atol=atol) for shift in (0, 2))


@pytest.fixture(scope="module")
def paper_augmentation():
    from src.build import build_augmentation

    aug = build_augmentation(compose_cfg(["augmentation=rotate_zoom"]))
    assert len(aug.variants) == 48
    return aug


# --------------------------------------------------------------------------
# geometry: the label of a training view is a positive moved with the image
# --------------------------------------------------------------------------

def test_view_matrix_is_the_hand_formula():
    pts = np.array([[0.0, 0.0], [640.0, 480.0], [123.4, 56.7]])
    for angle in (0.0, 0.7, math.pi, -2.0):
        for zoom in (0.5, 0.8, 1.0):
            m = view_matrix((300.5, 211.0), CROP, INPUT, angle, zoom)
            assert np.allclose(transform_points(pts, m), hand_view_points(pts, (300.5, 211.0), CROP, INPUT, angle, zoom))


@pytest.mark.parametrize("image", [0, 5, 17])
def test_training_label_is_a_transformed_positive_for_every_variant(tiny_dm, paper_augmentation, image):
    store = tiny_dm.stores["train"]
    ds = TrainViews(store, View(INPUT, CROP, "gt", "blue"), tiny_dm.max_gts)
    pos = store.positives[image]
    center = pos.reshape(-1, 2).mean(0)        # the mean of the rectangle centres, computed here
    assert np.allclose(store.centers[image], center)
    rng = np.random.default_rng(0)
    variants = list(paper_augmentation.variants) + [(rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 1.0))
                                                   for _ in range(4)]       # and a few `random` ones
    chosen = set()
    for k, (angle, zoom) in enumerate(variants):
        expected = hand_view_points(pos, center, CROP, INPUT, angle, zoom)          # (M, 4, 2)
        inside = [(0 <= e.mean(0)[0] < INPUT) and (0 <= e.mean(0)[1] < INPUT) for e in expected]
        for u in (0.0, 0.37, 0.999):
            item = ds[(image, k, angle, zoom, u, False, 0.0, 0.0)]
            assert item["x"].shape == (3, INPUT, INPUT) and item["x"].dtype == torch.float32
            label = item["grasp"].numpy().astype(np.float64)
            # the padded view positives: exactly those whose centre is inside (all when none is)
            gts = item["gts"].numpy()
            assert gts.shape == (tiny_dm.max_gts, 5)
            kept = [j for j in range(len(expected)) if inside[j]] if any(inside) else list(range(len(expected)))
            finite = gts[np.isfinite(gts).all(1)]
            assert len(finite) == len(kept) and np.isnan(gts[len(kept):]).all()
            for row, j in zip(finite, kept):
                assert same_rectangle(grasps_to_corners(row.astype(np.float64)), expected[j], atol=2e-3)
            for norm in (True, False):
                for enc in ("sincos", "sincos2"):
                    target = encode_grasps(label, INPUT, norm, enc)
                    corners = grasps_to_corners(decode_grasps(target, INPUT, norm, enc))
                    hits = [j for j, e in enumerate(expected) if same_rectangle(corners, e, atol=2e-3)]
                    assert hits, f"variant {k} ({math.degrees(angle):.0f} deg, zoom {zoom}), u={u}, " \
                                 f"output_norm={norm}, angle={enc}: label matches no positive"
                    if any(inside):
                        assert any(inside[j] for j in hits), "the label's centre lies inside the view"
                    if norm:       # Eq. 6: the angle pair in [0, 1]; the centre too when inside the view
                        assert np.all((target[2:4] >= 0) & (target[2:4] <= 1))
                        if any(inside):
                            assert np.all((target[:2] >= 0) & (target[:2] < 1))
            chosen.add(hits[0])
    assert len(chosen) > 1 or len(pos) == 1, "u picks among the positives"


def test_image_and_rectangles_move_together():
    """A bright square on a dark image lands where its transformed centre says (pixel conventions)."""
    h, w = 240, 320
    rgb = np.zeros((h, w, 3), np.uint8)
    depth = np.full((h, w), 0.7, np.float16)
    cx, cy = 162, 111                                  # square centre (integer pixel coordinates), in every view
    rgb[cy - 5:cy + 6, cx - 5:cx + 6] = 255
    center, crop, size = (150.0, 120.0), 128, 64
    for angle in np.radians([0, 45, 90, 135, 180, 225, 270, 315, 17]):
        for zoom in (0.5, 0.75, 1.0):
            x, _, m = View(size, crop, "image", "none").make(rgb, depth, None, center, angle, zoom)
            v = (x[0] + 1) / 2                          # R channel back to [0, 1]
            ys, xs = np.mgrid[0:size, 0:size]
            got = np.array([(v * xs).sum() / v.sum(), (v * ys).sum() / v.sum()])
            want = hand_view_points([[cx, cy]], center, crop, size, angle, zoom)[0]
            assert np.allclose(got, want, atol=0.12), (math.degrees(angle), zoom, got, want)  # half a pixel off: 0.25-0.5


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
# channels (Eq. 4 and the depth placements)
# --------------------------------------------------------------------------

def _hand_image(constant_depth=False):
    h = w = 20
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:, :10, 0], rgb[:, 10:, 0] = 200, 50            # R: left bright, right dark
    rgb[:10, :, 1], rgb[10:, :, 1] = 30, 90             # G: top dark, bottom bright
    rgb[..., 2] = 120                                   # B: constant
    depth = np.full((h, w), 0.65, np.float16)
    if not constant_depth:
        depth[5:12, 6:15] = 0.70                        # the larger value: +1 after min-max
    return rgb, depth


def _expected_planes(constant_depth=False):
    r = np.where(np.arange(20)[None, :] < 10, 1.0, -1.0) * np.ones((20, 1))
    g = np.where(np.arange(20)[:, None] < 10, -1.0, 1.0) * np.ones((1, 20))
    b = np.zeros((20, 20))
    d = -np.ones((20, 20))
    d[5:12, 6:15] = 1.0
    if constant_depth:
        d = np.zeros((20, 20))
    return {"r": r, "g": g, "b": b, "d": d}


@pytest.mark.parametrize("mode, order", [("blue", "rgd"), ("red", "dgb"), ("green", "rdb"), ("none", "rgb"),
                                         ("only", "ddd"), ("only1", "d"), ("rgbd4", "rgbd")])
@pytest.mark.parametrize("constant_depth", [False, True])
def test_depth_placement_and_minmax(mode, order, constant_depth):
    rgb, depth = _hand_image(constant_depth)
    # crop = input = 20 around the image centre: the view is the image itself, pixel for pixel
    view = View(input_size=20, crop_size=20, depth=mode)
    x, _, m = view.make(rgb, depth, None, (10.0, 10.0))
    assert np.allclose(m, [[1, 0, 0], [0, 1, 0]])
    assert x.dtype == np.float32 and x.shape == (len(order), 20, 20)
    assert view.in_channels == len(order) and DEPTH_PLACEMENTS[mode] == order
    assert np.isfinite(x).all(), "a constant channel gives 0, not NaN"
    planes = _expected_planes(constant_depth)
    for c, name in enumerate(order):
        assert np.allclose(x[c], planes[name], atol=1e-6), (mode, c, name)


def test_minmax_range_per_channel():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 8, 8)).astype(np.float32) * np.array([1, 10, 1e-3, 100], np.float32)[:, None, None]
    x[2] = 5.0
    ref = x.copy()
    out = minmax_channels(x)
    for c in (0, 1, 3):
        assert out[c].min() == pytest.approx(-1, abs=1e-6) and out[c].max() == pytest.approx(1, abs=1e-6)
        lo, hi = ref[c].min(), ref[c].max()
        assert np.allclose(out[c], 2 * (ref[c] - lo) / (hi - lo) - 1, atol=1e-5)
    assert np.all(out[2] == 0)


def test_unknown_depth_mode_is_refused(synth_root):
    with pytest.raises(ValueError, match="blue"):
        View(depth="alpha")
    with pytest.raises(ConfigError, match="depth placement 'alpha'"):
        GraspDataModule(root=str(synth_root), depth="alpha")


def test_training_views_of_the_set_are_normalised(tiny_dm):
    ds = TrainViews(tiny_dm.stores["train"], View(INPUT, CROP, "gt", "blue"), tiny_dm.max_gts)
    x = ds[(3, 0, 0.0, 1.0, 0.5, False, 0.0, 0.0)]["x"]
    assert x.shape == (3, INPUT, INPUT)
    assert torch.allclose(x.amin((1, 2)), torch.full((3,), -1.0)) and torch.allclose(x.amax((1, 2)), torch.ones(3))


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


# --------------------------------------------------------------------------
# which images are used
# --------------------------------------------------------------------------

def test_images_without_positives_are_excluded_and_counted(synth_root, tmp_path, caplog):
    root = variant_set(synth_root, tmp_path / "set", write={"01/pcd0105cpos.txt": b""})
    dm = GraspDataModule(root=str(root), input_size=INPUT, val_fraction=0.1)
    with caplog.at_level(logging.WARNING, logger="src.data.datamodule"):
        dm.setup()
    names = dm.stores["train"].names + dm.stores["val"].names
    assert len(names) == 31 and "pcd0105" not in names
    assert "pcd0104" in names and "pcd0106" in names
    assert any("1 of 32 samples have no positive rectangle" in r.getMessage() for r in caplog.records)
    # 31 usable, 10 % validation: ceil(3.1) = 4
    assert len(dm.stores["val"]) == 4


# --------------------------------------------------------------------------
# evaluation views
# --------------------------------------------------------------------------

def test_eval_views_are_unaugmented_with_all_positives(synth_root, paper_augmentation):
    dm = GraspDataModule(root=str(synth_root), input_size=INPUT, crop_size=CROP, val_batch_size=3, crop_center="gt",
                         augmentation=paper_augmentation)
    dm.setup()
    store = dm.stores["val"]
    src = dm.source
    assert dm.eval_variants() == [(0.0, 1.0)]
    assert dm.eval_items("val") == [(i, 0) for i in range(len(store))]
    most = max(len(src.positives(i)) for i in range(len(src)))
    assert dm.max_gts == most
    seen = 0
    for batch in dm.val_dataloader():
        assert batch["gts"].shape[1:] == (most, 5)
        for x, gts, i in zip(batch["x"], batch["gts"], batch["image"].tolist()):
            pos = store.positives[i]
            x_ref, _, _ = View(INPUT, CROP, "gt", "blue").make(store.rgb[i], store.depth[i], pos, store.centers[i])
            assert torch.equal(x, torch.from_numpy(x_ref)), "angle 0, zoom 1: the plain view"
            finite = torch.isfinite(gts).all(1)
            assert int(finite.sum()) == len(pos) and bool(finite[:len(pos)].all())
            assert torch.isnan(gts[len(pos):]).all()
            expected = corners_to_grasps(hand_view_points(pos, pos.reshape(-1, 2).mean(0), CROP, INPUT, 0.0, 1.0))
            assert np.allclose(gts[:len(pos)].numpy(), expected, atol=1e-3)
            seen += 1
    assert seen == len(store)


def test_augmented_evaluation_uses_the_augmentation_set(synth_root, paper_augmentation):
    dm = GraspDataModule(root=str(synth_root), input_size=INPUT, augmentation=paper_augmentation,
                         eval_augment=True, eval_augment_batches=3, eval_augment_batch_size=5)
    dm.setup()
    items = dm.eval_items("val")
    assert len(items) == 15 and items == dm.eval_items("val")
    assert all(0 <= i < len(dm.stores["val"]) and 0 <= k < 48 for i, k in items)
    assert len(list(dm.val_dataloader())) == 3
    with pytest.raises(DataConfigError, match="discrete"):
        GraspDataModule(root=str(synth_root), augmentation=T.make_augmentation("random"),
                        eval_augment=True).eval_variants()


# --------------------------------------------------------------------------
# memory
# --------------------------------------------------------------------------

def test_stores_hold_uint8_rgb_and_float16_depth(tiny_dm, synth_root):
    for part in ("train", "val"):
        s = tiny_dm.stores[part]
        assert len(s.rgb) == len(s.depth) == len(s.positives) == len(s.names)
        for rgb, depth in zip(s.rgb, s.depth):
            assert rgb.dtype == np.uint8 and rgb.shape == (480, 640, 3)
            assert depth.dtype == np.float16 and depth.shape == (480, 640)
    # decoded on access: the same arrays
    lazy = GraspDataModule(root=str(synth_root), input_size=INPUT, in_memory="false", crop_center="gt")
    lazy.setup()
    s, ref = lazy.stores["val"], tiny_dm.stores["val"]
    for j in range(len(ref)):
        assert s.rgb[j].dtype == np.uint8 and s.depth[j].dtype == np.float16
        assert np.array_equal(s.rgb[j], ref.rgb[j]) and np.array_equal(s.depth[j], ref.depth[j])
        assert s.centers[j] == ref.centers[j]


@pytest.mark.parametrize("angle", ["sincos", "sincos2"])
def test_constant_baseline_is_the_mean_target_scored_on_the_val_loader(tiny_dm, angle):
    """The fixed-grasp floor, recomputed through the independent paths: the training
    views' labels (make_view) for the mean, and the validation loader's padded
    ground truths for the score."""
    import numpy as np
    import torch

    from src.data.sampling import EvalViews
    from src.grasp import corners_to_grasps, decode_grasps, encode_grasps
    from src.metrics import fixed_grasp_floor, rectangle_success

    s = tiny_dm.stores["train"]
    view = View(64, 300, "gt", "blue")
    labels = []
    for i in range(len(s)):
        _, corners, _ = view.make(s.rgb[i], s.depth[i], s.positives[i], s.centers[i])
        labels.append(corners_to_grasps(corners))
    mean = encode_grasps(np.concatenate(labels), 64, True, angle).mean(0)
    grasp = decode_grasps(mean, 64, True, angle)
    v = tiny_dm.stores["val"]
    ds = EvalViews(v, view, [(i, 0.0, 1.0) for i in range(len(v))], tiny_dm.max_gts)
    gts = torch.stack([ds[k]["gts"] for k in range(len(ds))])
    expected = rectangle_success(np.repeat(grasp[None], len(ds), 0), gts).mean()
    got = fixed_grasp_floor(tiny_dm.plain_view_grasps("train"), tiny_dm.plain_view_grasps("val"), 64, True, angle)
    assert got["acc"] == pytest.approx(expected)
    assert got["grasp"] == pytest.approx([round(float(g), 4) for g in grasp], abs=1e-3)


# --------------------------------------------------------------------------
# RGB-only roots (crops that carry depth in a colour channel, and no depth file)
# --------------------------------------------------------------------------

def test_rgb_only_root_loads_with_a_placement_that_uses_no_depth(synth_root, tmp_path):
    root = rgb_only_root(synth_root, tmp_path / "rgb")
    dm = GraspDataModule(root=str(root), input_size=INPUT, crop_size=CROP, crop_center="image", depth="none",
                         val_fraction=0.1)
    dm.setup()
    assert len(dm.stores["train"]) + len(dm.stores["val"]) == 32
    assert all(d is None for d in dm.stores["train"].depth)
    # the view is the RGB alone: the same as a full root's depth=none view, bit for bit
    full = GraspDataModule(root=str(synth_root), input_size=INPUT, crop_size=CROP, crop_center="image",
                           depth="none", val_fraction=0.1)
    full.setup()
    a, b = dm.eval_dataset("val")[0], full.eval_dataset("val")[0]
    assert a["x"].shape == (3, INPUT, INPUT)
    assert torch.equal(a["x"], b["x"]) and torch.equal(a["gts"].nan_to_num(-1), b["gts"].nan_to_num(-1))


@pytest.mark.parametrize("depth, center", [("blue", "image"), ("none", "depth")])
def test_rgb_only_root_names_the_missing_depth_file_when_the_view_needs_depth(synth_root, tmp_path, depth, center):
    root = rgb_only_root(synth_root, tmp_path / "rgb")
    dm = GraspDataModule(root=str(root), input_size=INPUT, crop_size=CROP, crop_center=center, depth=depth)
    with pytest.raises(FileNotFoundError, match=r"point cloud .*pcd0\d{3}\.txt is missing"):
        dm.setup()


def test_a_placement_with_depth_refuses_a_view_made_without_it():
    rgb = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ConfigError, match="needs a depth image"):
        View(input_size=8, crop_size=8, depth="blue").make(rgb, None, None, (4, 4))
    assert View(depth="none").needs_depth is False and View(depth="rgbd4").needs_depth is True
    assert View(depth="none", crop_center="depth").needs_depth is True


def test_view_border_is_checked_and_a_constant_border_reaches_the_views(synth_root):
    with pytest.raises(ConfigError, match="unknown view border 'mirror'"):
        View(border="mirror")
    # a crop reaching past the 640 x 480 frame: black (0 -> -1 after min-max) there with border=constant
    kw = dict(root=str(synth_root), input_size=INPUT, crop_size=600, crop_center="image", depth="none")
    black = GraspDataModule(border="constant", **kw)
    black.setup()
    edge = GraspDataModule(**kw)
    edge.setup()
    xb, xe = black.eval_dataset("val")[0]["x"], edge.eval_dataset("val")[0]["x"]
    # rows 0..2 of a 600-px crop of a 480-px frame, resized to 64, lie above the frame
    assert torch.all(xb[:, :2] == -1) and not torch.all(xe[:, :2] == -1)
    assert black.view.border == "constant" and black.view.to_dict()["border"] == "constant"
