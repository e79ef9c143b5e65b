"""The frozen-backbone feature cache: equivalence with the online pipeline, keys, faults."""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import time
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import open_dict

from src.data import cache as C
from src.data.transforms import make_augmentation
from src.models.dense import DenseGraspModule
from src.models.module import GraspModule
from src.train import train


CONF = str(Path(__file__).resolve().parents[2] / "conf")


def _cfg(root, run_dir, cache_dir, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose(config_name="train", overrides=[
            "data=cornell", f"data.root={root}", "backbone=alexnet", "backbone.pretrained=false",
            "view.input_size=64", "data.batch_size=8", "data.batches_per_epoch=3", "trainer.max_epochs=2",
            "augmentation=rotate", "logger=none", "callbacks.image_grid.every_n_epochs=0",
            "trainer.enable_progress_bar=false", "model.backbone_autocast=off", f"cache.dir={cache_dir}",
            "cache.workers=0", *overrides])
    with open_dict(cfg):
        cfg.run_dir = str(run_dir)
    return cfg


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    from src.data.synthetic import ensure_synthetic
    # with the pcdNNNNd.tiff that src.data.prepare writes (as the session's set has): each training decodes
    # the set, and parsing a 300k-point ASCII cloud takes about a second
    return ensure_synthetic(tmp_path_factory.mktemp("syn") / "set", images=20, seed=3, progress=False, workers=1,
                            depth_tiffs=True)


def _history(record):
    return [(r["epoch"], r["train/loss"], r["val/loss"], r["val/acc"]) for r in record["history"]]


@pytest.fixture(scope="module")
def online(tiny_set, tmp_path_factory):
    """The reference both cache checks compare with: the same training without a cache (read-only)."""
    tmp = tmp_path_factory.mktemp("online")
    return train(_cfg(tiny_set, tmp / "run", tmp / "unused_cache", "cache=off"))


def test_cached_training_equals_online_in_fp32(tiny_set, online, tmp_path):
    cached = train(_cfg(tiny_set, tmp_path / "cached", tmp_path / "cache", "cache=on",
                        "cache.dtype=float32"))
    assert online["status"] == cached["status"] == "completed"
    # same draws, same dropout masks, same features: the same numbers, bit for bit
    assert _history(online) == _history(cached)
    assert len(list((tmp_path / "cache").glob("*/index.json"))) == 2       # train and val caches


def test_float16_cache_within_tolerance_and_shared_across_head_settings(tiny_set, online, tmp_path):
    cache_dir = tmp_path / "cache"
    half = train(_cfg(tiny_set, tmp_path / "half", cache_dir, "cache=on"))
    for (e1, tl1, vl1, _), (e2, tl2, vl2, _) in zip(_history(online), _history(half)):
        assert e1 == e2
        # float16 features (relative precision 2^-11) move the losses by well under 1%
        assert tl2 == pytest.approx(tl1, rel=1e-2)
        assert vl2 == pytest.approx(vl1, rel=1e-2)
    before = sorted(p.name for p in cache_dir.iterdir() if not p.name.startswith("."))
    # a job differing only in head / target settings reuses the same caches
    train(_cfg(tiny_set, tmp_path / "other_head", cache_dir, "cache=on", "model.output_norm=false",
               "model.head.out_activation=identity", "model.angle=sincos2"))
    after = sorted(p.name for p in cache_dir.iterdir() if not p.name.startswith("."))
    assert before == after and len(after) == 2


def test_cache_on_where_it_cannot_apply_is_an_error():
    rnd = make_augmentation("random")
    disc = make_augmentation("rotate", [0, 90], [1.0])
    frozen, tuned = (True, ""), (False, "the backbone is fine-tuned (backbone.freeze=false)")
    with pytest.raises(C.CacheError, match="random"):
        C.resolve_cache("on", frozen, rnd)
    with pytest.raises(C.CacheError, match="freeze=false"):
        C.resolve_cache("on", tuned, disc)
    with pytest.raises(C.CacheError, match="auto, on, off"):
        C.resolve_cache("sometimes", frozen, disc)
    assert C.resolve_cache("auto", frozen, rnd) is False
    assert C.resolve_cache("auto", tuned, disc) is False
    flipped = make_augmentation("rotate", [0, 90], [1.0], flip=True)
    with pytest.raises(C.CacheError, match="augmentation.flip"):
        C.resolve_cache("on", frozen, flipped)
    assert C.resolve_cache("auto", frozen, flipped) is False
    assert C.resolve_cache("auto", frozen, disc) is True
    assert C.resolve_cache("off", frozen, disc) is False


@pytest.mark.parametrize("kwargs, frozen, why", [
    ({}, True, ""),
    ({"freeze": False}, False, "freeze=false"),
    ({"bn": "train"}, False, "bn=train"),
])
def test_the_regressor_answers_whether_its_encoder_is_frozen(kwargs, frozen, why):
    model = GraspModule(backbone="alexnet", pretrained=False, **kwargs)
    ok, reason = model.encoder_frozen()
    assert ok is frozen and why in reason
    if ok:      # what identifies its cached features: the encoder, its pooling and its weights
        spec = model.feature_cache_spec()
        assert spec["name"] == "alexnet" and spec["weights"] == C.weights_digest(model.backbone)


@pytest.mark.parametrize("net, backbone, why", [
    ({"name": "unet", "channels": 8}, "none", "from scratch"),
    ({"name": "encoder_unet", "channels": 8}, "alexnet", "reads the view"),
])
def test_a_dense_model_never_trains_from_cached_features(net, backbone, why):
    model = DenseGraspModule(net=net, backbone=backbone, freeze=True)
    ok, reason = model.encoder_frozen()
    assert not ok and why in reason
    with pytest.raises(C.CacheError, match=why):
        C.resolve_cache("on", model.encoder_frozen(), make_augmentation("rotate", [0, 90], [1.0]))


def _fill(value):
    calls = []

    def build(out):
        calls.append(1)
        out[...] = value
    return build, calls


SPEC = {"backbone": {"name": "x", "weights": "abc"}, "crop_size": 300}


def _get(root, spec=SPEC, value=1.0, dtype="float16"):
    build, calls = _fill(value)
    c = C.get_or_build(root, spec, 3, 4, [(0.0, 1.0), (1.0, 0.5)], ["a", "b", "c"], build, dtype)
    return c, len(calls)


def test_hit_miss_and_key_changes(tmp_path):
    c1, n1 = _get(tmp_path)
    assert n1 == 1 and c1.features.shape == (3, 2, 4) and np.all(c1.features == 1.0)
    c2, n2 = _get(tmp_path)
    assert n2 == 0 and c2.path == c1.path                     # a hit builds nothing
    for change in ({**SPEC, "crop_size": 301}, {**SPEC, "backbone": {"name": "x", "weights": "abd"}}):
        c3, n3 = _get(tmp_path, change)
        assert n3 == 1 and c3.path != c1.path                 # any change is a new key
    c4, n4 = _get(tmp_path, dtype="float32")
    assert n4 == 1 and c4.path != c1.path and c4.features.dtype == np.float32


def test_truncated_or_corrupt_cache_is_rebuilt(tmp_path, caplog):
    c, _ = _get(tmp_path, value=2.0)
    feat = c.path / "features.npy"
    data = feat.read_bytes()
    feat.write_bytes(data[:-10])                               # truncated (disk full, killed)
    c2, n = _get(tmp_path, value=2.0)
    assert n == 1 and np.all(c2.features == 2.0)
    raw = bytearray(feat.read_bytes())
    raw[-1] ^= 0xFF                                            # same size, one flipped byte
    feat.write_bytes(bytes(raw))
    with caplog.at_level(logging.WARNING):
        c3, n = _get(tmp_path, value=2.0)
    assert n == 1 and "checksum" in caplog.text and np.all(c3.features == 2.0)
    index = json.loads((c.path / "index.json").read_text())
    index["complete"] = False
    (c.path / "index.json").write_text(json.dumps(index))
    _, n = _get(tmp_path, value=2.0)
    assert n == 1


def test_killed_build_leaves_no_valid_cache(tmp_path):
    def dies(out):
        out[0] = 5.0
        raise KeyboardInterrupt        # killed mid-build
    with pytest.raises(KeyboardInterrupt):
        C.get_or_build(tmp_path, SPEC, 3, 4, [(0.0, 1.0)], ["a", "b", "c"], dies)
    assert not [p for p in tmp_path.iterdir() if p.is_dir()]   # the temporary folder is gone
    _, n = _get(tmp_path)
    assert n == 1


def _concurrent_job(root, marker_dir, q):
    def build(out):
        (Path(marker_dir) / f"built-{mp.current_process().pid}").touch()
        time.sleep(1.0)
        out[...] = 7.0
    c = C.get_or_build(Path(root), SPEC, 3, 4, [(0.0, 1.0)], ["a", "b", "c"], build)
    q.put((str(c.path), float(np.asarray(c.features).sum())))


def test_concurrent_builders_build_once(tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    procs = [ctx.Process(target=_concurrent_job, args=(tmp_path / "cache", markers, q)) for _ in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    results = [q.get(timeout=5) for _ in procs]
    assert len({r[0] for r in results}) == 1
    assert all(r[1] == 7.0 * 12 for r in results)
    assert len(list(markers.iterdir())) == 1                  # one build, two hits
