"""The Jacquard reader and source: grasp lines and the theta sign, layouts, object splits, depth kinds,
the synthetic Jacquard-format set and a short training on it."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from src.data import jacquard as J
from src.data import synthetic as S
from src.data.registry import build_source
from src.data.sources import JacquardSource, SourceError
from src.data.splits import make_split
from src.grasp import corners_to_grasps, transform_points

REPO = Path(__file__).resolve().parents[2]
R3 = math.sqrt(3.0)


def write_view(folder: Path, obj: str, k: int, grasps: str = "16;16;0;10;4\n", size: int = 32,
               perfect: float = 0.5, stereo: float = 0.6) -> Path:
    """One hand-made view: the five files of ``k_<obj>_*`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"{folder}/{k}_{obj}_"
    cv2.imwrite(stem + "RGB.png", np.full((size, size, 3), 90 + k, np.uint8))
    cv2.imwrite(stem + "perfect_depth.tiff", np.full((size, size), perfect, np.float32))
    st = np.full((size, size), stereo, np.float32)
    st[3, 3], st[5, 6] = 0.0, np.nan                     # stereo holes: filled on load
    cv2.imwrite(stem + "stereo_depth.tiff", st)
    mask = np.zeros((size, size), np.uint8)
    mask[8:24, 8:24] = 255
    cv2.imwrite(stem + "mask.png", mask)
    Path(stem + "grasps.txt").write_text(grasps)
    return folder


# --------------------------------------------------------------------------
# grasp lines, the theta sign
# --------------------------------------------------------------------------

def test_hand_made_grasps_file_gives_hand_computed_corners(tmp_path):
    path = tmp_path / "0_abc_grasps.txt"
    # +30 degrees, opening 40, jaw 10; 90 degrees (wraps to -90), opening 20, jaw 8; blank line, CRLF
    path.write_bytes(b"100;200;30;40;10\r\n\r\n 50;60;90;20;8 \n")
    g = J.read_grasps(path)
    assert g.dropped_nan == 0 and g.grasps.shape == (2, 5)
    # u = (cos 30, sin 30) = (R3/2, 1/2) along the opening, v = (-1/2, R3/2) along the jaws;
    # p0 = c - 20u - 5v, p1 = c + 20u - 5v, p2 = c + 20u + 5v, p3 = c - 20u + 5v
    expected_30 = [(100 - 10 * R3 + 2.5, 200 - 10 - 2.5 * R3),
                   (100 + 10 * R3 + 2.5, 200 + 10 - 2.5 * R3),
                   (100 + 10 * R3 - 2.5, 200 + 10 + 2.5 * R3),
                   (100 - 10 * R3 - 2.5, 200 - 10 + 2.5 * R3)]
    # theta -90: u = (0, -1), v = (1, 0): the opening is vertical, the jaws horizontal
    expected_90 = [(46, 70), (46, 50), (54, 50), (54, 70)]
    np.testing.assert_allclose(g.corners[0], expected_30, atol=1e-9)
    np.testing.assert_allclose(g.corners[1], expected_90, atol=1e-9)
    np.testing.assert_allclose(g.grasps[:, 2], [math.radians(30), -math.pi / 2])
    np.testing.assert_allclose(g.grasps[:, 3:], [[40, 10], [20, 8]])
    # and back through the geometry module: the file's five numbers again
    back = corners_to_grasps(g.corners)
    np.testing.assert_allclose(back[0], [100, 200, math.radians(30), 40, 10], atol=1e-9)


def test_theta_sign_positive_is_clockwise_on_screen(tmp_path):
    """A positive file angle turns the opening direction clockwise on screen (y down): the jaw at
    the end of the opening sits lower-right. This is also where GG-CNN's loader (which negates the
    angle into its counter-clockwise convention) puts the grasp axis: (82.68, 190) -> (117.32, 210)."""
    assert J.JACQUARD_THETA_SIGN == 1
    path = tmp_path / "0_abc_grasps.txt"
    path.write_text("100;200;30;40;10\n")
    c = J.read_grasps(path).corners[0]
    start, end = (c[0] + c[3]) / 2, (c[1] + c[2]) / 2     # centres of the two jaws
    np.testing.assert_allclose(start, [100 - 10 * R3, 190], atol=1e-9)
    np.testing.assert_allclose(end, [100 + 10 * R3, 210], atol=1e-9)
    assert end[0] > start[0] and end[1] > start[1]        # right and down: clockwise from +x
    assert J.theta_to_jacquard(J.theta_from_jacquard(-47.5)) == pytest.approx(-47.5)
    assert J.format_grasps(np.array([[1, 2, math.radians(30), 4, 5]])) == "1.00;2.00;30.00;4.00;5.00\n"


@pytest.mark.parametrize("line, message", [
    ("1;2;3;4", "expected five ';'-separated numbers"),
    ("1;2;3;4;5;6", "expected five ';'-separated numbers"),
    ("1 2 3 4 5", "expected five ';'-separated numbers"),
    ("1;2;x;4;5", "not a number"),
    ("1;2;3;0;5", "must be positive"),
    ("1;2;3;4;-1", "must be positive"),
])
def test_malformed_line_names_file_and_line(tmp_path, line, message):
    path = tmp_path / "0_abc_grasps.txt"
    path.write_text(f"10;10;0;5;5\n\n{line}\n")
    with pytest.raises(J.JacquardFormatError, match=message) as exc:
        J.read_grasps(path)
    assert f"{path}:3:" in str(exc.value)


def test_nan_lines_dropped_and_counted(tmp_path):
    path = tmp_path / "0_abc_grasps.txt"
    path.write_text("10;10;0;5;5\nnan;10;0;5;5\n10;10;0;5;5\n")
    g = J.read_grasps(path)
    assert len(g.grasps) == 2 and g.dropped_nan == 1


# --------------------------------------------------------------------------
# layouts
# --------------------------------------------------------------------------

OBJECTS = ("b2", "a1", "c3")


def _layout(root: Path, kind: str) -> Path:
    for n, obj in enumerate(OBJECTS):
        if kind == "parts":
            folder = root / f"Jacquard_Dataset_{n % 2 + 1}" / obj
        elif kind == "samples":
            folder = root / "Jacquard_Samples" / "Samples" / obj
        else:
            folder = root / obj
        for k in (1, 0):
            write_view(folder, obj, k)
    return root


@pytest.mark.parametrize("kind", ["parts", "flat", "samples"])
def test_layouts_discover_the_same_sorted_samples(tmp_path, kind):
    src = build_source("jacquard", _layout(tmp_path, kind))
    assert src.names == ["a1/0", "a1/1", "b2/0", "b2/1", "c3/0", "c3/1"]
    assert [src.object_id(i) for i in range(len(src))] == ["a1", "a1", "b2", "b2", "c3", "c3"]
    assert src.load_rgb(1).shape == (32, 32, 3) and src.load_rgb(1)[0, 0, 0] == 91
    assert src.positives(0).shape == (1, 4, 2)
    assert src.load_mask(0).sum() == 16 * 16


def test_discovery_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a folder"):
        J.discover(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no <k>_<hash>_grasps.txt"):
        J.discover(tmp_path / "empty")
    write_view(tmp_path / "dup" / "Jacquard_Dataset_1" / "a1", "a1", 0)
    write_view(tmp_path / "dup" / "Jacquard_Dataset_2" / "a1", "a1", 0)
    with pytest.raises(J.JacquardFormatError, match="appears twice"):
        J.discover(tmp_path / "dup")


def test_missing_images_name_the_file(tmp_path):
    folder = write_view(tmp_path / "a1", "a1", 0)
    (folder / "0_a1_RGB.png").unlink()
    (folder / "0_a1_stereo_depth.tiff").unlink()
    src = build_source("jacquard", tmp_path, depth_kind="stereo")
    with pytest.raises(FileNotFoundError, match="0_a1_RGB.png"):
        src.load_rgb(0)
    with pytest.raises(FileNotFoundError, match="0_a1_stereo_depth.tiff"):
        src.load_depth(0)


# --------------------------------------------------------------------------
# depth kinds, object-wise splits
# --------------------------------------------------------------------------

def test_depth_kind_selects_the_file(tmp_path):
    write_view(tmp_path / "a1", "a1", 0, perfect=0.5, stereo=0.6)
    perfect = build_source("jacquard", tmp_path)                       # default: perfect
    stereo = build_source("jacquard", tmp_path, depth_kind="stereo")
    assert perfect.files(0)[-1].name == "0_a1_perfect_depth.tiff"
    assert stereo.files(0)[-1].name == "0_a1_stereo_depth.tiff"
    dp, ds = perfect.load_depth(0), stereo.load_depth(0)
    assert dp.dtype == np.float32 and np.all(dp == 0.5)
    assert np.isfinite(ds).all() and np.allclose(ds, 0.6, atol=1e-3)  # the holes were filled
    with pytest.raises(SourceError, match="perfect, stereo"):
        build_source("jacquard", tmp_path, depth_kind="kinect")


def test_object_split_keeps_each_hash_on_one_side(tmp_path):
    objs = [f"{n:02x}obj" for n in range(12)]
    for n, obj in enumerate(objs):
        for k in range(1 + n % 4):
            write_view(tmp_path / f"Jacquard_Dataset_{n // 6 + 1}" / obj, obj, k)
    src = build_source("jacquard", tmp_path)
    ids = [src.object_id(i) for i in range(len(src))]
    for seed in range(4):
        split = make_split(len(src), "object", 0.25, 0.15, object_ids=ids, seed=seed)
        sides = [{ids[i] for i in getattr(split, part)} for part in ("train", "val", "test")]
        assert sides[0] and sides[1] and sides[2]
        assert not (sides[0] & sides[1]) and not (sides[0] & sides[2]) and not (sides[1] & sides[2])
        assert set().union(*sides) == set(objs)

    from src.data.datamodule import GraspDataModule
    dm = GraspDataModule(source="jacquard", root=str(tmp_path), split="object", val_fraction=0.25, batch_size=2, batches_per_epoch=1, decode_workers=1, view={"input_size": 16, "crop_size": 32})
    dm.setup("fit")
    train = {n.split("/")[0] for n in dm.stores["train"].names}
    val = {n.split("/")[0] for n in dm.stores["val"].names}
    assert train and val and not train & val


# --------------------------------------------------------------------------
# the synthetic Jacquard-format set
# --------------------------------------------------------------------------

N_SYNTH = 12


@pytest.fixture(scope="module")
def synth_jacquard(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synthetic_jacquard") / "set"
    return S.ensure_synthetic(root, N_SYNTH, 0, progress=False, workers=1, format="jacquard")


def test_synthetic_jacquard_layout_and_labels(synth_jacquard):
    root = synth_jacquard
    assert S.is_complete(root, N_SYNTH, 0, "jacquard") and not S.is_complete(root, N_SYNTH, 0)
    src = JacquardSource(root)
    assert len(src) == N_SYNTH
    assert all(s.folder.parent.name == "Jacquard_Dataset_1" for s in src.samples)
    plans = {(S.object_hash(p.object.id, 0), p.view): p for p in map(S.plan_image, S.image_ids(N_SYNTH))}
    for i, s in enumerate(src.samples):
        plan = plans[(s.object, s.view)]
        assert s.folder.name == s.object == src.object_id(i)
        rgb = src.load_rgb(i)
        assert rgb.shape == (1024, 1024, 3)
        for kind in J.DEPTH_KINDS:
            assert s.depth(kind).is_file()
        # every positive at each jaw size, with the documented sign, in Jacquard pixels
        g = src.grasps(i)
        assert len(g) == len(plan.pos) * len(S.JAW_FACTORS)
        truth = corners_to_grasps(transform_points(plan.pos, S.jacquard_matrix()))
        np.testing.assert_allclose(g[::len(S.JAW_FACTORS), :4], truth[:, :4], atol=0.01)
        np.testing.assert_allclose(g[:, 4].reshape(-1, len(S.JAW_FACTORS)),
                                   truth[:, 4:5] * np.asarray(S.JAW_FACTORS), atol=0.01)
        first = s.grasps.read_text().splitlines()[0].split(";")
        assert float(first[2]) == pytest.approx(math.degrees(truth[0, 2]), abs=0.006)
    # stereo depth is the noisier one: compare both with the scene's noise-free depth
    scene = S.render(S.FIRST_ID + 1, 0)
    s = next(k for k, smp in enumerate(src.samples) if plans[(smp.object, smp.view)].image_id == S.FIRST_ID + 1)
    clean = cv2.warpAffine(scene.depth_clean, S.jacquard_matrix(), (1024, 1024), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
    err_perfect = np.abs(src.load_depth(s) - clean).mean()
    err_stereo = np.abs(JacquardSource(root, depth_kind="stereo").load_depth(s) - clean).mean()
    assert err_perfect < 1e-5 < 1e-3 < err_stereo < 0.01
    assert src.load_mask(s).any()


def test_synthetic_cli_jacquard(tmp_path, capsys):
    out = tmp_path / "cli"
    assert S.main(["--format", "jacquard", "--out", str(out), "--images", "2", "--seed", "5",
                   "--no-progress", "--workers", "1"]) == 0
    assert "Jacquard-layout" in capsys.readouterr().out
    assert len(list(out.rglob("*_grasps.txt"))) == 2
    assert S.main(["--format", "jacquard", "--out", str(out), "--images", "2", "--seed", "5"]) == 0
    assert "already there" in capsys.readouterr().out


def test_short_training_on_synthetic_jacquard(synth_jacquard, tmp_path):
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from src.train import train

    overrides = [
        "data=synthetic_jacquard", f"data.root={synth_jacquard}", f"data.source_options.images={N_SYNTH}",
        "data.source_options.seed=0", "backbone=alexnet", "backbone.pretrained=false", "view.input_size=64",
        "data.batch_size=4", "data.batches_per_epoch=2", "data.val_batch_size=8", "trainer.max_epochs=1",
        "trainer.accelerator=cpu", "trainer.enable_progress_bar=false", "logger=none",
        "callbacks.image_grid.every_n_epochs=0", f"cache.dir={tmp_path / 'cache'}", "threads=2",
    ]
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="train", overrides=overrides)
    with open_dict(cfg):
        cfg.run_dir = str(tmp_path / "run")
    record = train(cfg)
    assert record["status"] == "completed"
    assert S.is_complete(synth_jacquard, N_SYNTH, 0, "jacquard")       # used, not regenerated as Cornell
    for key in ("train/loss", "val/loss", "val/acc"):
        assert math.isfinite(record["metrics"][key]), key
    assert record["data"]["source"] == "synthetic_jacquard" and record["data"]["split"] == "object"
    images = record["data"]["images"]
    assert images["train"] + images["val"] == N_SYNTH and images["val"] > 0
