"""The datamodule: preprocessing geometry and labels, channels, the paper's sampling, evaluation views, stores."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch

from helpers import hand_view_points, rgb_only_root, variant_set
from src.data import transforms as T
from src.data.view import DEPTH_PLACEMENTS, View, minmax_channels
from src.data.datamodule import DataConfigError, GraspDataModule
from src.errors import ConfigError
from src.data.sampling import TrainViews
from src.grasp import (corners_to_grasps, decode_grasps, encode_grasps, grasps_to_corners, transform_points,
                       view_matrix)

INPUT, CROP = 64, 300


def same_rectangle(a, b, atol):
    """Corners ``a`` and ``b`` (4 x 2) are the same rectangle (the same corner order, or half a turn on)."""
    return any(np.allclose(np.roll(a, shift, axis=0), b, atol=atol) for shift in (0, 2))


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
    # every variant's geometry at one draw of the label (u = 0.37); the draw's ends too (u = 0 and 0.999, the
    # first and the last positive) on one variant per rotation, the zooms in turn, and on the random ones:
    # rendering the view is what takes the time here
    rotations = sorted({round(a, 9) for a, _ in paper_augmentation.variants})
    zooms = sorted({z for _, z in paper_augmentation.variants})
    ends = {variants.index(next(v for v in variants if round(v[0], 9) == r and v[1] == zooms[i % len(zooms)]))
            for i, r in enumerate(rotations)} | set(range(len(paper_augmentation.variants), len(variants)))
    assert len(rotations) == 8 and len(ends) == 12
    chosen = set()
    for k, (angle, zoom) in enumerate(variants):
        expected = hand_view_points(pos, center, CROP, INPUT, angle, zoom)          # (M, 4, 2)
        inside = [(0 <= e.mean(0)[0] < INPUT) and (0 <= e.mean(0)[1] < INPUT) for e in expected]
        for u in ((0.0, 0.37, 0.999) if k in ends else (0.37,)):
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
        GraspDataModule(root=str(synth_root), view={"depth": "alpha"})


def test_training_views_of_the_set_are_normalised(tiny_dm):
    ds = TrainViews(tiny_dm.stores["train"], View(INPUT, CROP, "gt", "blue"), tiny_dm.max_gts)
    x = ds[(3, 0, 0.0, 1.0, 0.5, False, 0.0, 0.0)]["x"]
    assert x.shape == (3, INPUT, INPUT)
    assert torch.allclose(x.amin((1, 2)), torch.full((3,), -1.0)) and torch.allclose(x.amax((1, 2)), torch.ones(3))


# --------------------------------------------------------------------------
# which images are used
# --------------------------------------------------------------------------

def test_images_without_positives_are_excluded_and_counted(synth_root, tmp_path, caplog):
    root = variant_set(synth_root, tmp_path / "set", write={"01/pcd0105cpos.txt": b""})
    dm = GraspDataModule(root=str(root), val_fraction=0.1, view={"input_size": INPUT})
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
    dm = GraspDataModule(root=str(synth_root), val_batch_size=3, augmentation=paper_augmentation, view={"input_size": INPUT, "crop_size": CROP, "crop_center": "gt"})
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
    dm = GraspDataModule(root=str(synth_root), augmentation=paper_augmentation, eval_augment=True, eval_augment_batches=3, eval_augment_batch_size=5, view={"input_size": INPUT})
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
    lazy = GraspDataModule(root=str(synth_root), in_memory="false", view={"input_size": INPUT, "crop_center": "gt"})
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
    dm = GraspDataModule(root=str(root), val_fraction=0.1, view={"input_size": INPUT, "crop_size": CROP, "crop_center": "image", "depth": "none"})
    dm.setup()
    assert len(dm.stores["train"]) + len(dm.stores["val"]) == 32
    assert all(d is None for d in dm.stores["train"].depth)
    # the view is the RGB alone: the same as a full root's depth=none view, bit for bit
    full = GraspDataModule(root=str(synth_root), val_fraction=0.1, view={"input_size": INPUT, "crop_size": CROP, "crop_center": "image", "depth": "none"})
    full.setup()
    a, b = dm.eval_dataset("val")[0], full.eval_dataset("val")[0]
    assert a["x"].shape == (3, INPUT, INPUT)
    assert torch.equal(a["x"], b["x"]) and torch.equal(a["gts"].nan_to_num(-1), b["gts"].nan_to_num(-1))


@pytest.mark.parametrize("depth, center", [("blue", "image"), ("none", "depth")])
def test_rgb_only_root_names_the_missing_depth_file_when_the_view_needs_depth(synth_root, tmp_path, depth, center):
    root = rgb_only_root(synth_root, tmp_path / "rgb")
    dm = GraspDataModule(root=str(root), view={"input_size": INPUT, "crop_size": CROP, "crop_center": center, "depth": depth})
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
    view = {"input_size": INPUT, "crop_size": 600, "crop_center": "image", "depth": "none"}
    black = GraspDataModule(root=str(synth_root), view={**view, "border": "constant"})
    black.setup()
    edge = GraspDataModule(root=str(synth_root), view=view)
    edge.setup()
    xb, xe = black.eval_dataset("val")[0]["x"], edge.eval_dataset("val")[0]["x"]
    # rows 0..2 of a 600-px crop of a 480-px frame, resized to 64, lie above the frame
    assert torch.all(xb[:, :2] == -1) and not torch.all(xe[:, :2] == -1)
    assert black.view.border == "constant" and black.view.to_dict()["border"] == "constant"
