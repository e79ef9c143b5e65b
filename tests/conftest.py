"""Shared fixtures: one tiny synthetic data set per test session, config composition, CLI runs.

The set is made by :func:`src.data.synthetic.ensure_synthetic` (Cornell layout)
into a session temporary folder; the few point-cloud-only samples also get the
``pcdNNNNd.tiff`` that ``python -m src.data.prepare`` would write (``depth_tiffs``),
so that every test decoding the set does not re-parse 300k-point ASCII clouds
(the reader's point-cloud path has its own tests in ``test_cornell.py``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from helpers import N_IMAGES, SYNTH_SEED, compose_cfg, full_run_overrides, make_checkpoint


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory) -> Path:
    """The session's tiny synthetic Cornell-format set (read-only for tests: copy to change it)."""
    from src.data.synthetic import ensure_synthetic

    root = ensure_synthetic(tmp_path_factory.mktemp("synthetic") / f"set{N_IMAGES}", images=N_IMAGES,
                            seed=SYNTH_SEED, progress=False, workers=1, depth_tiffs=True)
    return Path(root)


@pytest.fixture(scope="session")
def tiny_dm(synth_root):
    """A set-up datamodule on the tiny set (sequential split, no augmentation, depth=blue, GT-centred crop)."""
    from src.data.datamodule import GraspDataModule

    dm = GraspDataModule(root=str(synth_root), batch_size=8, batches_per_epoch=2, val_batch_size=16, seed=0,
                         view={"input_size": 64, "crop_size": 300, "crop_center": "gt", "depth": "blue"})
    dm.setup("fit")
    return dm


@pytest.fixture(scope="session")
def full_run(synth_root, tmp_path_factory):
    """``train(cfg)`` once, 2 epochs of 2 batches: ``(run_dir, record, cfg)``. Read-only for tests."""
    from src.train import train

    base = tmp_path_factory.mktemp("full_run")
    cfg = compose_cfg(full_run_overrides(synth_root, base / "cache"), base / "run")
    record = train(cfg)
    return base / "run", record, cfg


def pytest_collection_finish(session):
    """Once every test module is imported (torch, Lightning, Hydra and the project: ~0.5M objects that live as
    long as the session), move them out of the cyclic collector's reach: a full collection, which every training's
    end runs (``src.record``) and Python runs as the heap grows, then scans only what the tests made since
    (0.3 s a collection on a 2-core EPYC before, about nothing after). Nothing in the suite needs those objects
    collected."""
    import gc

    gc.collect()
    gc.freeze()


def pytest_collection_modifyitems(config, items):
    """Every test under ``tests/integration/`` is ``slow`` (it trains or runs a command line), so that
    ``pytest -m "not slow"`` is the quick loop of the unit tests (a unit test that takes over 0.8 s alone
    is marked ``slow`` where it is defined)."""
    integration = Path(__file__).parent / "integration"
    for item in items:
        if integration in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def paper_augmentation():
    from src.build import build_augmentation

    aug = build_augmentation(compose_cfg(["augmentation=rotate_zoom"]))
    assert len(aug.variants) == 48
    return aug


@pytest.fixture(scope="session")
def files(tmp_path_factory):
    """A synthetic scene as a user would have it: RGB PNG, depth as float tiff / 16-bit PNG / .npy."""
    from src.data.synthetic import render

    d = tmp_path_factory.mktemp("predict_in")
    sc = render(105, 0)
    cv2.imwrite(str(d / "scene.png"), cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(d / "scene.tiff"), sc.depth.astype(np.float32))
    cv2.imwrite(str(d / "scene_mm.png"), np.round(sc.depth * 1000).astype(np.uint16))
    np.save(d / "scene.npy", sc.depth.astype(np.float32))
    ckpt = make_checkpoint(d / "hand.ckpt")
    return {"dir": d, "rgb": d / "scene.png", "tiff": d / "scene.tiff", "png16": d / "scene_mm.png",
            "npy": d / "scene.npy", "ckpt": ckpt, "scene": sc}
