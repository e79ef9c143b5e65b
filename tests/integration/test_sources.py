"""Data sets as plug-ins: the registry, dotted import paths, and the user example
(``examples/my_lab_dataset.py`` + ``examples/my_lab.yaml``) trained end to end."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from src.data.registry import build_source, list_sources, resolve_source
from src.data.sources import CornellSource, GraspSource, JacquardSource, SourceError

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"


def test_registered_sources():
    assert {"cornell", "jacquard"} <= set(list_sources())
    assert resolve_source("cornell") is CornellSource and resolve_source("jacquard") is JacquardSource


def test_unknown_name_lists_the_registered_ones():
    with pytest.raises(SourceError) as exc:
        build_source("cornel", "/nowhere")
    msg = str(exc.value)
    assert "'cornel'" in msg and "registered sources: cornell, jacquard" in msg
    assert "import path of a GraspSource subclass" in msg


def test_dotted_path_errors():
    with pytest.raises(SourceError, match="cannot import module 'no_such_pkg_xyz.mod'.*PYTHONPATH"):
        resolve_source("no_such_pkg_xyz.mod.MySource")
    with pytest.raises(SourceError, match="has no 'Nope'"):
        resolve_source("src.data.sources.Nope")
    with pytest.raises(SourceError, match="not a subclass of src.data.sources.GraspSource"):
        resolve_source("collections.OrderedDict")
    with pytest.raises(SourceError, match="not a subclass"):
        resolve_source("os.path.join")
    assert resolve_source("src.data.sources.JacquardSource") is JacquardSource


def test_options_a_source_does_not_take_are_named(tmp_path):
    with pytest.raises(SourceError, match="depth_knd"):
        build_source("jacquard", tmp_path, depth_knd="stereo")


# --------------------------------------------------------------------------
# the user example
# --------------------------------------------------------------------------

def make_my_lab_set(root: Path, n: int = 8, size: int = 96) -> Path:
    """A tiny set in the example's format: a bar on a table, grasps across it, two views per object."""
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    objects = []
    for i in range(n):
        name = f"scene{i:02d}"
        angle = rng.uniform(-90, 90)
        cx, cy = size / 2 + rng.uniform(-8, 8), size / 2 + rng.uniform(-8, 8)
        rgb = np.full((size, size, 3), (180, 160, 120), np.uint8)
        rgb = np.clip(rgb + rng.normal(0, 4, rgb.shape), 0, 255).astype(np.uint8)
        bar = cv2.boxPoints(((cx, cy), (50, 12), angle)).astype(np.int32)   # long axis at `angle`
        cv2.fillPoly(rgb, [bar], (30, 60, 200))
        depth = np.full((size, size), 0.70, np.float32)
        cv2.fillPoly(depth, [bar], 0.67)
        depth[2, 2] = 0.0                                                  # a hole
        cv2.imwrite(str(root / f"{name}_rgb.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        np.save(root / f"{name}_depth.npy", depth)
        with open(root / f"{name}_grasps.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["x", "y", "theta_deg", "w", "h"])
            rad = math.radians(angle)
            for t in (-12, 0, 12):                     # across the bar: closing at angle + 90 degrees
                w.writerow([cx + t * math.cos(rad), cy + t * math.sin(rad), angle + 90, 24, 8])
        objects.append((name, f"obj{i // 2}"))
    with open(root / "objects.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([("name", "object"), *objects])
    return root


def test_example_source_reads_its_format(tmp_path, monkeypatch):
    root = make_my_lab_set(tmp_path / "lab", n=2)
    monkeypatch.syspath_prepend(str(REPO))
    src = build_source("examples.my_lab_dataset.MyLabSource", root, depth_scale=1.0)
    assert isinstance(src, GraspSource) and src.names == ["scene00", "scene01"]
    assert src.load_rgb(0).shape == (96, 96, 3) and src.load_rgb(0).dtype == np.uint8
    d = src.load_depth(0)
    assert d.dtype == np.float32 and np.isfinite(d).all() and d.min() > 0.6
    corners = src.positives(0)
    assert corners.shape == (3, 4, 2)
    assert src.object_id(0) == src.object_id(1) == "obj0"
    assert [p.name for p in src.files(0)] == ["scene00_grasps.csv", "scene00_rgb.png", "scene00_depth.npy"]


def test_user_class_outside_the_repository(tmp_path, monkeypatch):
    pkg = tmp_path / "userpkg"
    pkg.mkdir()
    shutil.copy(EXAMPLES / "my_lab_dataset.py", pkg / "lab_reader.py")
    monkeypatch.syspath_prepend(str(pkg))
    src = build_source("lab_reader.MyLabSource", make_my_lab_set(tmp_path / "lab", n=2))
    assert len(src) == 2 and type(src).__module__ == "lab_reader"


def test_short_training_with_the_example(tmp_path, monkeypatch):
    """One class + one YAML: the example YAML, as a user would copy it to conf/data/, drives a training."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from src.train import train

    monkeypatch.syspath_prepend(str(REPO))           # `examples.` importable, as when run from the repo root
    root = make_my_lab_set(tmp_path / "lab", n=8)
    extra = tmp_path / "conf_extra" / "data"
    extra.mkdir(parents=True)
    shutil.copy(EXAMPLES / "my_lab.yaml", extra / "my_lab.yaml")   # = copying it into conf/data/
    overrides = [
        f"hydra.searchpath=[file://{extra.parent}]", "data=my_lab", f"data.root={root}",
        "data.split=object", "view.crop_size=96",
        "backbone=alexnet", "backbone.pretrained=false", "view.input_size=64", "data.batch_size=4",
        "data.batches_per_epoch=2", "data.val_batch_size=8", "trainer.max_epochs=1", "trainer.accelerator=cpu",
        "trainer.enable_progress_bar=false", "logger=none", "callbacks.image_grid.every_n_epochs=0",
        f"cache.dir={tmp_path / 'cache'}", "threads=2",
    ]
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose(config_name="train", overrides=overrides)
    assert cfg.data.source == "examples.my_lab_dataset.MyLabSource"
    with open_dict(cfg):
        cfg.run_dir = str(tmp_path / "run")
    record = train(cfg)
    assert record["status"] == "completed"
    for key in ("train/loss", "val/loss", "val/acc"):
        assert math.isfinite(record["metrics"][key]), key
    assert record["data"]["images"] == {"train": 6, "val": 2, "test": 0}
