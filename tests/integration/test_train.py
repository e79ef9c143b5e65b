"""Training end to end: a few steps per paper backbone, run artifacts, sweeps, errors, resume,
the frozen backbone, and that a short training learns."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

from helpers import compose_cfg, event_tags, run_cli, run_module, tiny_overrides, variant_set
from src.errors import ConfigError


def _read_metrics(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


# --------------------------------------------------------------------------
# a few steps for each of the paper's backbones
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def three_batches(synth_root):
    from src.build import build_datamodule

    cfg = compose_cfg(tiny_overrides(synth_root) + ["data.batch_size=4", "data.batches_per_epoch=3"])
    dm = build_datamodule(cfg)
    dm.setup("fit")
    return list(dm.train_dataloader())


@pytest.mark.parametrize("backbone", ["alexnet", "vgg19_bn", "resnet50"])
def test_few_steps_decrease_the_loss(backbone, synth_root, three_batches):
    from src.build import build_module

    cfg = compose_cfg(tiny_overrides(synth_root) + [f"backbone={backbone}", "backbone.pretrained=false",
                                                    "data.batch_size=4", "data.batches_per_epoch=3"])
    torch.manual_seed(0)
    model = build_module(cfg)
    batches = three_batches
    assert len(batches) == 3 and batches[0]["x"].shape == (4, 3, 64, 64)
    frozen = {k: v.clone() for k, v in model.backbone.state_dict().items()}
    head0 = [p.detach().clone() for p in model.head.parameters()]
    opt = model.configure_optimizers()
    model.train()
    with torch.no_grad():
        assert all(math.isfinite(float(model.training_step(b, i))) for i, b in enumerate(batches))
    losses = []
    for step in range(8):                       # one fixed batch: the loss must go down
        loss = model.training_step(batches[0], step)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert all(math.isfinite(v) for v in losses), losses
    # from the untrained start (about 0.3-0.7) to about 0.05-0.1 (with dropout's noise) in a few steps
    assert losses[0] == max(losses) and sum(losses[-3:]) / 3 < 0.5 * losses[0], f"{backbone}: {losses}"
    assert all(p.grad is None for p in model.backbone.parameters())
    assert all(torch.equal(v, frozen[k]) for k, v in model.backbone.state_dict().items())
    assert all(not torch.equal(p, p0) for p, p0 in zip(model.head.parameters(), head0))


# --------------------------------------------------------------------------
# a full run's artifacts (the session's reference run, conftest.full_run)
# --------------------------------------------------------------------------

def test_full_run_writes_metrics_json(full_run):
    run_dir, record, cfg = full_run
    m = _read_metrics(run_dir)
    assert m["status"] == "completed" and record["status"] == "completed"
    for k in ("val/acc", "val/acc_best", "val/loss", "train/loss", "test/acc"):
        assert k in m["metrics"] and math.isfinite(m["metrics"][k]), k
    hist = m["history"]
    assert [r["epoch"] for r in hist] == [0, 1] and [r["step"] for r in hist] == [2, 4]
    for r in hist:
        assert set(r) >= {"train/loss", "val/loss", "val/acc", "val/acc_best", "lr"}
        assert r["lr"] == pytest.approx(5e-4)
    assert m["metrics"]["val/acc"] == pytest.approx(hist[-1]["val/acc"])
    assert m["metrics"]["val/acc_best"] == pytest.approx(max(r["val/acc"] for r in hist))
    assert [r["val/acc_best"] for r in hist] == [pytest.approx(max(x["val/acc"] for x in hist[:i + 1]))
                                                 for i in range(len(hist))]
    assert m["epochs"] == 2
    assert m["data"]["images"] == {"train": 24, "val": 4, "test": 4}      # 32: test ceil(4.0), val ceil(3.2)
    assert m["config"]["backbone"] == "alexnet" and m["config"]["augmentation"] == "rotate_zoom"
    assert m["wall_time_s"] > 0


def test_full_run_writes_checkpoints(full_run):
    run_dir, record, _ = full_run
    best, last = run_dir / "checkpoints" / "best.ckpt", run_dir / "checkpoints" / "last.ckpt"
    assert best.is_file() and last.is_file()
    assert Path(record["checkpoints"]["best"]) == best and Path(record["checkpoints"]["last"]) == last
    ck = torch.load(last, map_location="cpu", weights_only=True)
    assert ck["global_step"] == 4 and ck["epoch"] == 1
    assert any(k.startswith("head.") for k in ck["state_dict"])


def test_full_run_writes_tensorboard_events(full_run):
    run_dir, record, _ = full_run
    scalars, images = event_tags(run_dir)
    assert {"train/loss", "val/loss", "val/acc", "val/acc_best", "lr"} <= set(scalars), sorted(scalars)
    assert "val/predictions" in images
    # one value per epoch (at the epoch's last step), the ones metrics.json keeps; at step 0 the final
    # metrics, logged with the hyperparameters
    hist = record["history"]
    for tag in ("val/acc", "val/loss", "train/loss", "val/acc_best", "lr"):
        per_epoch = sorted((s, v) for s, v in scalars[tag] if s > 0)
        assert [s for s, _ in per_epoch] == [r["step"] - 1 for r in hist], tag
        assert [v for _, v in per_epoch] == pytest.approx([r[tag] for r in hist], rel=1e-6), tag
    for tag in ("val/acc", "val/loss", "train/loss", "test/acc"):
        assert [v for s, v in scalars[tag] if s == 0] == pytest.approx([record["metrics"][tag]]), tag


def test_no_image_grid_when_disabled(synth_root, tmp_path):
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + ["logger=tensorboard", "callbacks.image_grid.every_n_epochs=0"],
                      tmp_path / "run")
    train(cfg)
    scalars, images = event_tags(tmp_path / "run")
    assert "val/acc" in scalars and "val/predictions" not in images


# --------------------------------------------------------------------------
# a sweep through the command line
# --------------------------------------------------------------------------

def test_multirun_writes_one_folder_per_job(synth_root, tmp_path):
    sweep = tmp_path / "sweep"
    res = run_cli(["backbone=alexnet,resnet18", "backbone.pretrained=false", "data=synthetic",
                   f"data.root={synth_root}", "data.source_options.images=32", "view.input_size=64",
                   "data.batch_size=8", "data.batches_per_epoch=2", "data.val_batch_size=16", "trainer.max_epochs=1",
                   "trainer.enable_progress_bar=false", "logger=tensorboard", "callbacks.image_grid.every_n_epochs=0",
                   "cache=off", "hydra.callbacks.report.enabled=false", f"hydra.sweep.dir={sweep}"],
                  multirun=True, timeout=300)
    assert res.returncode == 0, res.stderr[-4000:]
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir() and (p / ".hydra").is_dir())
    assert len(jobs) == 2, [p.name for p in sweep.iterdir()]
    for num, (job, backbone) in enumerate(zip(jobs, ["alexnet", "resnet18"])):
        assert job.name.startswith(f"{num}_") and f"backbone={backbone}" in job.name, job.name
        assert "data.root" not in job.name and str(synth_root) not in job.name
        m = _read_metrics(job)
        assert m["status"] == "completed", m.get("error")
        assert m["config"]["backbone"] == backbone and len(m["history"]) == 1
        assert (job / "checkpoints" / "last.ckpt").is_file()
        scalars, _ = event_tags(job)
        assert "val/acc" in scalars and "train/loss" in scalars
        assert f"backbone={backbone}" in (job / ".hydra" / "overrides.yaml").read_text()


# --------------------------------------------------------------------------
# mistakes a user can make: a clear message, no traceback, a non-zero exit
# --------------------------------------------------------------------------

BAD = {
    # name: (overrides, data set variant, words the message must contain, composes?)
    "missing_root": (["data.root={tmp}/no_such_folder"], None, ["no_such_folder", "data.root"], True),
    "unknown_backbone": (["backbone.name=resnet1000"], None, ["resnet1000", "registered backbones", "alexnet",
                                                            "vgg19_bn", "resnet50", "efficientnet_lite0"], True),
    "unknown_backbone_group": (["backbone=resnet1000"], None, ["backbone/resnet1000", "alexnet", "vgg19_bn"], False),
    "unknown_depth_group": (["depth=alpha"], None, ["depth/alpha", "blue", "rgbd4"], False),
    "unknown_depth_placement": (["depth.placement=alpha"], None, ["alpha", "blue", "rgbd4"], True),
    "object_split_without_z": (["data.split=object"], "no_z", ["z.txt", "data.split"], True),
    "zero_batch_size": (["data.batch_size=0"], None, ["data.batch_size", "positive"], True),
    "corrupt_image": ([], "corrupt", ["pcd0103r.png", "decoded"], True),
}


@pytest.fixture(scope="module")
def bad_runs(synth_root, tmp_path_factory):
    """Every BAD case through ``python -m src.train``."""
    tmp = tmp_path_factory.mktemp("bad")
    variants = {
        "no_z": lambda d: variant_set(synth_root, d, skip=["z.txt"]),
        "corrupt": lambda d: variant_set(synth_root, d, write={"01/pcd0103r.png": b"\x89PNG\r\n garbage" * 50}),
    }
    out = {}
    for name, (overrides, variant, _, _) in BAD.items():
        root = variants[variant](tmp / f"set_{name}") if variant else synth_root
        args = tiny_overrides(root) + [o.format(tmp=tmp) for o in overrides] + [
            f"hydra.run.dir={tmp / 'runs' / name}", "threads=1"]
        p = run_module("src.train", args, timeout=300)
        out[name] = (p.returncode, p.stdout, p.stderr, tmp / "runs" / name)
    return out


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input_fails_fast_with_a_clear_message(bad_runs, name):
    rc, stdout, stderr, run_dir = bad_runs[name]
    _, _, words, composes = BAD[name]
    assert rc != 0
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr[-3000:]
    for w in words:
        assert w in stderr, f"{w!r} not in: {stderr[-2000:]}"
    if composes:
        assert "error: " in stderr
        m = _read_metrics(run_dir)
        assert m["status"] == "failed" and words[0] in m["error"]
        assert not list(run_dir.rglob("*.ckpt")), "nothing was trained"


# --------------------------------------------------------------------------
# resume
# --------------------------------------------------------------------------

def test_resume_continues_the_epoch_count(synth_root, tmp_path):
    from src.train import ConfigError, train

    base = tiny_overrides(synth_root)
    first = train(compose_cfg(base + ["trainer.max_epochs=2"], tmp_path / "a"))
    assert [r["epoch"] for r in first["history"]] == [0, 1]
    last = tmp_path / "a" / "checkpoints" / "last.ckpt"

    def check(rec, run_dir):
        assert rec["status"] == "completed" and rec["epochs"] == 3
        hist = rec["history"]
        assert [r["epoch"] for r in hist] == [0, 1, 2]
        assert [r["step"] for r in hist] == [2, 4, 6], "global step 3 epochs x 2 batches: epoch 2 trained once"
        assert hist[:2] == first["history"], "the first two epochs are restored, not retrained"
        assert hist[2]["val/acc_best"] == pytest.approx(max(r["val/acc"] for r in hist))
        ck = torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
        assert ck["global_step"] == 6 and ck["epoch"] == 2
        assert _read_metrics(run_dir)["history"] == hist

    from_path = train(compose_cfg(base + ["trainer.max_epochs=3", f"ckpt_path={last}"], tmp_path / "b"))
    check(from_path, tmp_path / "b")
    again = train(compose_cfg(base + ["trainer.max_epochs=3", "resume=true"], tmp_path / "a"))
    check(again, tmp_path / "a")

    with pytest.raises(ConfigError, match="resume=true"):
        train(compose_cfg(base + ["resume=true"], tmp_path / "empty"))
    with pytest.raises(ConfigError, match="ckpt_path"):
        train(compose_cfg(base + [f"ckpt_path={tmp_path / 'nope.ckpt'}"], tmp_path / "c"))


# --------------------------------------------------------------------------
# the frozen backbone
# --------------------------------------------------------------------------

@pytest.mark.parametrize("bn", ["eval", "train"])
def test_frozen_backbone_and_batchnorm_statistics(bn, synth_root, tmp_path):
    import lightning as L

    from src.build import build_module
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + ["backbone=resnet18", f"backbone.bn={bn}"], tmp_path / "run")
    rec = train(cfg)
    assert rec["status"] == "completed"
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)    # train() builds the model right after this
    start = {k: v for k, v in build_module(cfg).state_dict().items()}
    end = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu",
                     weights_only=True)["state_dict"]
    backbone = [k for k in start if k.startswith("backbone.")]
    stats = [k for k in backbone if k.endswith(("running_mean", "running_var"))]
    counts = [k for k in backbone if k.endswith("num_batches_tracked")]
    weights = [k for k in backbone if k not in stats and k not in counts]
    assert len(stats) == 2 * len(counts) == 40                    # resnet18: 20 BatchNorm layers
    for k in weights:
        assert torch.equal(start[k], end[k]), f"backbone weight {k} changed"
    if bn == "eval":
        for k in stats + counts:
            assert torch.equal(start[k], end[k]), f"BatchNorm buffer {k} changed with bn=eval"
    else:
        changed = [k for k in stats if not torch.equal(start[k], end[k])]
        assert len(changed) == len(stats), "bn=train: every running statistic moves"
        for k in counts:        # one update per training batch (2), none during validation
            assert int(end[k]) == int(start[k]) + 2
    head = [k for k in start if k.startswith("head.")]
    assert any(not torch.equal(start[k], end[k]) for k in head), "the head trained"


# --------------------------------------------------------------------------
# learning
# --------------------------------------------------------------------------

LEARN = ["backbone=resnet18", "backbone.pretrained=false", "backbone.pool=spatial", "backbone.pool_size=2",
         "view.input_size=64", "data.split=image", "data.val_fraction=0.5", "augmentation=rotate",
         "eval.augment=true", "eval.batches=10", "eval.batch_size=50",
         "data.batch_size=32", "data.batches_per_epoch=100", "trainer.max_epochs=2", "cache=auto", "seed=0"]


def test_short_training_learns(synth_root, tmp_path):
    """Random-weight ResNet18 features (kept spatial, 2x2), the paper's head, 200 steps over the 8 rotations of
    16 images at 64 px, validation over the 8 rotations of the other 16.

    Measured with seeds 0-7 (synthetic set version 5): untrained val/acc 0.000 for every seed (a fresh Tanh
    head outputs about 0: rectangles at the view's corner); trained final val/acc 0.42-0.58 (median 0.46), best
    0.42-0.58; val/loss falls to 0.05-0.08 of the untrained one. The thresholds are about half the lowest value
    seen. (It was 600 steps of the 48 rotations and zooms at 128 px, 50 s on a 2-core AVX2 EPYC; this is 11 s
    there, and learns as much: 0.33-0.59 at 64 px with the 48 variants.)
    """
    import lightning as L

    from src.build import attach_cache, build_datamodule, build_module
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + LEARN + [f"cache.dir={tmp_path / 'cache'}"], tmp_path / "run")
    # the untrained model, scored the same way (and building the feature cache the run then reuses)
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    model, dm = build_module(cfg), build_datamodule(cfg)
    dm.build_source()
    attach_cache(cfg, model, dm)
    dm.setup("validate")
    trainer = L.Trainer(logger=False, enable_progress_bar=False, enable_model_summary=False, accelerator="cpu",
                        enable_checkpointing=False)
    untrained = trainer.validate(model, datamodule=dm, verbose=False)[0]
    rec = train(cfg)
    trained = rec["metrics"]
    print(f"untrained {untrained}, trained {trained}, history {[r['val/acc'] for r in rec['history']]}")
    assert rec["data"]["images"] == {"train": 16, "val": 16, "test": 0}
    assert untrained["val/acc"] <= 0.02
    assert trained["val/acc"] >= 0.2
    assert trained["val/acc_best"] >= 0.2
    assert trained["val/loss"] < 0.2 * untrained["val/loss"]
    assert trained["val/acc_best"] == pytest.approx(max(r["val/acc"] for r in rec["history"]))


def test_cosine_schedule_steps_the_learning_rate_per_epoch(synth_root, tmp_path):
    """scheduler=cosine over 3 epochs from 5e-4: epoch e starts at 5e-4 (1 + cos(pi e / 3)) / 2,
    i.e. 5e-4, 3.75e-4, 1.25e-4."""
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + ["scheduler=cosine", "trainer.max_epochs=3",
                                                    "score_other_protocol=false", "record_latency=false"],
                      run_dir=tmp_path / "run")
    record = train(cfg)
    lrs = [r["lr"] for r in record["history"]]
    assert lrs == pytest.approx([5e-4 * (1 + math.cos(math.pi * e / 3)) / 2 for e in range(3)], rel=1e-6)


def test_cosine_steps_anneals_after_every_step_to_zero_at_the_last(synth_root, tmp_path):
    """scheduler=cosine_steps over 3 epochs of 2 batches: T_max is the run's 6 steps, so epoch e starts after 2 e
    steps at 5e-4 (1 + cos(pi 2 e / 6)) / 2 (the per-epoch schedule's values at those points) and the last step
    leaves 5e-4 (1 + cos(pi)) / 2 = 0, where the per-epoch schedule would still be at 1.25e-4 (its scheduler has
    stepped 3 times, not 6)."""
    from src.train import train

    cfg = compose_cfg(tiny_overrides(synth_root) + ["scheduler=cosine_steps", "trainer.max_epochs=3",
                                                    "score_other_protocol=false", "record_latency=false"],
                      run_dir=tmp_path / "run")
    record = train(cfg)
    assert [r["lr"] for r in record["history"]] == pytest.approx(
        [5e-4 * (1 + math.cos(math.pi * 2 * e / 6)) / 2 for e in range(3)], rel=1e-6)
    ck = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    sched = ck["lr_schedulers"][0]
    assert sched["T_max"] == 6 and sched["last_epoch"] == 6
    assert ck["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ConfigError, match="scheduler.interval='hourly'"):
        train(compose_cfg(tiny_overrides(synth_root) + ["scheduler=cosine_steps", "scheduler.interval=hourly",
                                                        "score_other_protocol=false", "record_latency=false"],
                          run_dir=tmp_path / "run2"))
