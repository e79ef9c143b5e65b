"""The synthetic data set: Cornell layout, determinism, label validity, statistics, atomicity."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from src.data import synthetic as S
from src.data.cornell import IMAGE_SHAPE, discover, load_depth, read_object_ids, read_pcd_depth, read_rectangles

N = 20  # ids 100..119: two point-cloud-only samples (100, 110)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic") / "set"
    stats = S.generate(out, images=N, seed=0, progress=False, workers=1)
    return out, stats


def _gen(out: Path, **kwargs) -> Path:
    S.generate(out, progress=False, **kwargs)
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _z_and_table(depth: np.ndarray):
    """z along the optical axis, and the table plane fitted to a 40 px frame of the image. An object placed
    near an edge (within 94 px of the centre, up to 210 px across) can reach into the frame: the fit is
    made twice, the second time without the frame pixels more than 5 mm above the first plane (objects
    stand at least 1.5 cm tall)."""
    v, u = np.mgrid[0:IMAGE_SHAPE[0], 0:IMAGE_SHAPE[1]].astype(np.float64)
    z = depth / np.sqrt(1 + ((u - S.CENTRE[0]) / S.FOCAL) ** 2 + ((v - S.CENTRE[1]) / S.FOCAL) ** 2)
    frame = np.ones(depth.shape, bool)
    frame[40:-40, 40:-40] = False
    for _ in range(2):
        a = np.stack([np.ones(frame.sum()), u[frame], v[frame]], 1)
        coef = np.linalg.lstsq(a, z[frame], rcond=None)[0]
        table = coef[0] + coef[1] * u + coef[2] * v
        frame &= table - z < 0.005
    return z, table


# --------------------------------------------------------------------------
# determinism
# --------------------------------------------------------------------------

@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_same_seed_same_bytes_and_stable_prefix(dataset, tmp_path):
    root, _ = dataset
    a = _files(_gen(tmp_path / "a", images=6, seed=0))
    b = _files(_gen(tmp_path / "b", images=6, seed=0))
    assert a == b
    # the first 6 images of the 20-image set are the same files: ids are seeded by (seed, id)
    full = _files(root)
    for name, data in a.items():
        if name.startswith("01/"):
            assert full[name] == data, name


def test_different_seed_differs(dataset, tmp_path):
    root, _ = dataset
    other = _files(_gen(tmp_path / "s1", images=3, seed=1))
    full = _files(root)
    for name in ("01/pcd0101r.png", "01/pcd0101cpos.txt", "01/pcd0101d.tiff"):
        assert other[name] != full[name], name


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_workers_do_not_change_files(dataset, tmp_path):
    root, _ = dataset
    par = _files(_gen(tmp_path / "p", images=2, seed=0, workers=2))
    full = _files(root)
    for name, data in par.items():
        if name.startswith("01/"):
            assert full[name] == data, name


# --------------------------------------------------------------------------
# validity: everything parses with the project's own reader
# --------------------------------------------------------------------------

def test_layout_and_files_parse(dataset):
    root, stats = dataset
    samples = discover(root)
    assert [s.id for s in samples] == list(range(100, 100 + N))
    assert {s.folder.name for s in samples} == {"01"}
    assert (root / "z.txt").is_file() and (root / S.METADATA).is_file()
    for s in samples:
        bgr = cv2.imread(str(s.rgb), cv2.IMREAD_COLOR)
        assert bgr is not None and bgr.shape == (*IMAGE_SHAPE, 3) and bgr.dtype == np.uint8
        cloud_only = s.id % S.CLOUD_EVERY == 0
        assert s.cloud.is_file() == cloud_only and s.depth_tiff.is_file() == (not cloud_only)
        depth = load_depth(s)
        assert depth.shape == IMAGE_SHAPE and depth.dtype == np.float32
        assert np.isfinite(depth).all() and 0.4 < depth.min() and depth.max() < 1.2
        pos = read_rectangles(s.pos)
        neg = read_rectangles(s.neg)
        assert len(pos.corners) >= 1 and len(neg.corners) >= 1 and pos.dropped_nan == 0
        centres = pos.corners.mean(1)
        assert ((centres >= 0) & (centres < [IMAGE_SHAPE[1], IMAGE_SHAPE[0]])).all()
        inside = ((pos.corners >= 0) & (pos.corners <= [IMAGE_SHAPE[1] - 1, IMAGE_SHAPE[0] - 1])).all(-1)
        assert inside.mean() >= 0.9


def test_rgb_is_written_in_rgb_order(dataset):
    root, _ = dataset
    scene = S.render(101, 0)
    bgr = cv2.imread(str(root / "01" / "pcd0101r.png"), cv2.IMREAD_COLOR)
    assert np.array_equal(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), scene.rgb)


def test_z_txt_one_line_per_positive(dataset):
    root, _ = dataset
    lines = [ln.split() for ln in (root / "z.txt").read_text().splitlines() if ln.strip()]
    assert all(len(t) == 4 for t in lines)
    per_image = Counter(int(t[0]) for t in lines)
    ids = read_object_ids(root)
    for s in discover(root):
        assert per_image[s.id] == len(read_rectangles(s.pos).corners)
        assert s.id in ids
    # one object id per image, a fixed description per object
    desc = {}
    for t in lines:
        assert desc.setdefault(int(t[1]), t[2]) == t[2]


def test_metadata_matches_files(dataset):
    root, stats = dataset
    meta = json.loads((root / S.METADATA).read_text())
    assert meta["generator"] == S.GENERATOR and meta["params"] == {"images": N, "seed": 0}
    assert meta["stats"] == {k: v for k, v in stats.items() if k != "seconds"}
    assert meta["stats"] == S.compute_stats(N, 0)
    total = sum(len(read_rectangles(s.pos).corners) for s in discover(root))
    assert stats["positives_total"] == total
    camo_lines = {int(ln.split()[1]) for ln in (root / "z.txt").read_text().splitlines() if "_camouflaged" in ln}
    assert camo_lines == set(meta["camouflaged_object_ids"])


# --------------------------------------------------------------------------
# depth: the point-cloud path, objects standing above the table
# --------------------------------------------------------------------------

def test_point_cloud_path_agrees_with_rendered_depth(dataset):
    root, _ = dataset
    sample = next(s for s in discover(root) if s.id == 110)
    assert not sample.depth_tiff.exists()
    from_cloud = load_depth(sample)
    scene = S.render(110, 0)
    valid = ~scene.holes
    # the cloud holds exactly the measured depth, and the reader fills holes like the tiff path
    assert np.abs(from_cloud[valid] - scene.depth_raw[valid]).max() < 1e-5
    assert np.abs(from_cloud - scene.depth).max() < 2e-3
    # and it is the noise-free scene up to sensor noise and quantisation
    err = np.abs(from_cloud - scene.depth_clean)[valid]
    assert np.median(err) < 0.002 and np.percentile(err, 99) < 0.008
    # the object's known height above the table shows in the cloud
    z, table = _z_and_table(from_cloud)
    top = max(p.height for p in scene.plan.geometry.prims)
    measured = np.percentile((table - z)[scene.mask], 99)
    assert abs(measured - top) < 0.006


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_depth_tiffs_of_the_generator_are_what_prepare_reads_from_the_cloud(dataset, tmp_path):
    # depth_tiffs=True (what the synthetic source asks for) writes, beside each point-cloud-only sample's cloud,
    # the tiff that parsing the cloud gives (read_pcd_depth, prepare's step), to the bit; other files unchanged
    root, _ = dataset
    out = _gen(tmp_path / "t", images=12, seed=0, workers=1, depth_tiffs=True)
    clouds = [s for s in discover(out) if s.cloud.is_file() and s.id % S.CLOUD_EVERY == 0]
    assert [s.id for s in clouds] == [100, 110]
    for s in clouds:
        assert s.depth_tiff.is_file()
        np.testing.assert_array_equal(cv2.imread(str(s.depth_tiff), cv2.IMREAD_UNCHANGED),
                                      read_pcd_depth(s.cloud))
    plain, with_tiffs = _files(root), _files(out)
    extra = {n for n in with_tiffs if n not in plain}
    assert extra == {"01/pcd0100d.tiff", "01/pcd0110d.tiff"}
    assert all(with_tiffs[n] == plain[n] for n in with_tiffs if n not in extra and n != S.METADATA
               and not n.endswith("z.txt"))


def test_positives_sit_on_the_object(dataset):
    root, _ = dataset
    on = []
    off_neg = []
    for s in discover(root):
        z, table = _z_and_table(load_depth(s))
        height = table - z
        for corners, into in ((read_rectangles(s.pos).corners, on), (read_rectangles(s.neg).corners, off_neg)):
            c = np.round(corners.mean(1)).astype(int)
            into.extend(height[c[:, 1], c[:, 0]] > 0.008)
    assert np.mean(on) >= 0.95
    # negatives mix colliding grasps on the object and misses beside it
    assert 0.3 <= np.mean(off_neg) <= 0.9


def test_depth_has_holes_and_noise(dataset):
    scene = S.render(105, 0)
    assert 0 < scene.holes.mean() < 0.05
    noise = (scene.depth_raw - scene.depth_clean)[~scene.holes & ~scene.mask]
    assert 0.0007 < noise.std() < 0.003


# --------------------------------------------------------------------------
# statistics as documented
# --------------------------------------------------------------------------

def test_statistics_as_documented():
    st = S.compute_stats(300, 0)
    assert st["objects"] < st["images"] and 2.5 < st["views_per_object"]["mean"] < 4.5
    pos = st["positives_per_image"]
    # generator version 2 labels every grasp mode (issue #19): at least a real Cornell count (mean 5.8, min 2),
    # more where an object's parts need more slots to be covered; it was 1 + Poisson(4), mean about 5
    assert 7.0 <= pos["mean"] <= 11.0 and pos["min"] >= 2 and pos["max"] <= S.POSITIVES_RANGE[1]
    assert 2.5 <= st["negatives_per_image"]["mean"] <= 3.7
    assert abs(st["camouflaged_object_share"] - 1 / S.CAMOUFLAGE_BLOCK) < 0.03
    assert abs(st["camouflaged_image_share"] - 1 / S.CAMOUFLAGE_BLOCK) < 0.08
    assert abs(st["point_cloud_only_share"] - 1 / S.CLOUD_EVERY) < 0.01
    assert set(st["shapes_objects"]) == set(S.SHAPES)


def test_object_views_share_shape_size_colour():
    plans = [S.plan_image(i, 0) for i in range(100, 160)]
    by_object = {}
    for p in plans:
        by_object.setdefault(p.object.id, []).append(p)
    assert any(len(v) > 1 for v in by_object.values())
    for views in by_object.values():
        assert len({(v.object.shape, json.dumps(v.object.dims), v.object.colour) for v in views}) == 1
        assert [v.view for v in views] == list(range(len(views)))


def _contrast(scene):
    """Mean RGB difference between the object and a ring of table around it, and its height (m)."""
    z, table = _z_and_table(scene.depth)
    foot = ((table - z) > 0.008).astype(np.uint8)
    inner = cv2.erode(foot, np.ones((7, 7), np.uint8)).astype(bool)
    ring = (cv2.dilate(foot, np.ones((25, 25), np.uint8)) - cv2.dilate(foot, np.ones((9, 9), np.uint8))).astype(bool)
    rgb = scene.rgb.astype(np.float64)
    colour = np.linalg.norm(rgb[inner].mean(0) - rgb[ring].mean(0))
    return colour, float(np.median((table - z)[inner]))


def test_camouflaged_objects_are_clear_in_depth_only():
    plans = [S.plan_image(i, 0) for i in range(100, 260)]
    camo = [p.image_id for p in plans if p.object.camouflaged][::4][:4]
    visible = [p.image_id for p in plans if not p.object.camouflaged][::15][:6]
    assert len(camo) >= 3
    for i in camo:
        colour, height = _contrast(S.render(i, 0))
        assert colour < 12 and height > 0.01, (i, colour, height)
    visible_contrast = [_contrast(S.render(i, 0)) for i in visible]
    assert all(h > 0.01 for _, h in visible_contrast)
    assert np.mean([c > 40 for c, _ in visible_contrast]) >= 0.8, visible_contrast


# --------------------------------------------------------------------------
# atomic generation, ensure_synthetic
# --------------------------------------------------------------------------

def test_ensure_does_not_regenerate_complete_set(dataset):
    root, _ = dataset
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    assert S.ensure_synthetic(root, N, 0, progress=False) == root.absolute()
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == before


def test_every_grasp_mode_is_labelled_as_cornells_annotators_do():
    """Issue #19: each site's slots (its length, arc or angle range cut by the cover spacing) each hold a
    label, in the object frame; the count is never below the slots; jaw / opening follows the measured
    Cornell median (0.595)."""
    import math

    from src.data.synthetic.plan import slots
    from src.grasp import corners_to_grasps, invert, transform_points

    ratios = []
    for image_id in range(100, 160):
        plan = S.plan_image(image_id, 0)
        geo = plan.geometry
        obj = corners_to_grasps(transform_points(plan.pos, invert(plan.matrix)))     # object frame
        ratios += list(obj[:, 4] / obj[:, 3])
        assert len(obj) >= sum(slots(site) for site in geo.sites)
        for site in geo.sites:
            n = slots(site)
            if site.kind == "line":
                p, q = np.asarray(site.p), np.asarray(site.q)
                length = float(np.linalg.norm(q - p))
                t = (obj[:, :2] - p) @ (q - p) / max(length, 1e-9) ** 2        # 0..1 along the site
                r = obj[:, :2] - p
                off = np.abs((q - p)[0] * r[:, 1] - (q - p)[1] * r[:, 0]) / max(length, 1e-9)
                on = (off <= 2.0) & (np.abs(np.cos(obj[:, 2] - site.theta)) > math.cos(math.radians(20)))
            elif site.kind == "rim":
                d = obj[:, :2] - np.asarray(site.p)
                t = (np.mod(np.arctan2(d[:, 1], d[:, 0]) - site.lo, 2 * math.pi)) / (site.hi - site.lo)
                on = np.abs(np.hypot(d[:, 0], d[:, 1]) - site.r) <= 1.5
            else:
                continue                # a disc's labels share its centre; their angles are checked by slot count
            for k in range(n):
                assert (on & (t >= k / n - 1e-6) & (t <= (k + 1) / n + 1e-6)).any(), (image_id, site.kind, k, n)
    assert 0.5 <= float(np.median(ratios)) <= 0.7


def test_label_ceiling_bounds_and_split_ids():
    """The test bed's ceiling (src.data.synthetic.ceiling): deterministic, top-5 covers at least what top-1
    does, and the validation ids are the sequential split's last tenth (885 images: 0896..0984)."""
    from src.data.synthetic.ceiling import ceiling, validation_ids

    r = ceiling(range(100, 106), candidates=30, label_sets=10)
    assert r == ceiling(range(100, 106), candidates=30, label_sets=10)
    assert 0 <= r["oracle_top1_expected"] <= r["oracle_top5_expected"] <= 1
    assert r["oracle_top1"] <= r["oracle_top5"] and r["images"] == 6
    assert validation_ids(885) == list(range(896, 985)) and validation_ids(32, 0.1) == list(range(128, 132))
