"""Experiment, launcher and search configs: each composes and expands into the intended sweep."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from src import paper
from src.record import SETTING_PATHS

CONF = Path(__file__).resolve().parents[2] / "conf"

SEEDS = 5
#: experiment -> jobs its sweep launches
EXPECTED_JOBS = {
    "paper": 1,
    "paper_backbones": 3 * SEEDS,
    "paper_ablation": 2 * 2 * 4 * SEEDS,
    "depth_placement": 6 * SEEDS,
    "fair_ablation": 2 * SEEDS,
    "angle_encoding": 2 * SEEDS,
    "resnet_gap": 2 * 2 * 2 * SEEDS,
    "crop_protocol": 2 * 2 * SEEDS,
    "improved": SEEDS,
    "splits": 3 * SEEDS,
    "splits_cv": 3 * 5,
    "grasp_assignment": 2 * 2 * 2 * 3,
}
#: experiment -> its axes, in sweep order
EXPECTED_AXES = {
    "paper": [],
    "paper_backbones": ["backbone", "seed"],
    "paper_ablation": ["depth", "model.output_norm", "augmentation", "seed"],
    "depth_placement": ["depth", "seed"],
    "fair_ablation": ["model.output_norm", "seed"],
    "angle_encoding": ["model.angle", "seed"],
    "resnet_gap": ["backbone", "backbone.bn", "backbone.pool", "seed"],
    "crop_protocol": ["model.angle", "view.crop_center", "seed"],
    "improved": ["seed"],
    "splits": ["data.split", "seed"],
    "splits_cv": ["data.split", "data.fold", "seed"],
    "grasp_assignment": ["model.assign", "model.head.hypotheses", "model.angle", "seed"],
}
#: the paper's pipeline and protocol (src/paper.py), which every experiment starts from (dotted key -> value)
PAPER = {
    **{SETTING_PATHS[k]: v for k, v in {**paper.PIPELINE, **paper.TRAINING}.items()},
    **{f"data.{k}": v for k, v in paper.SPLIT.items()},
    SETTING_PATHS["backbone"]: paper.BACKBONE, SETTING_PATHS["crop_center"]: paper.CROP_CENTER,
}
#: the experiments that stand beside the paper's figures keep its GT-centred crop; the others are label-free
BESIDE_THE_PAPER = ("paper", "paper_backbones", "paper_ablation", "improved", "crop_protocol")
LABEL_FREE = {"view.crop_center": "image"}
#: what an experiment changes on purpose, besides its sweep
CHANGES = {"fair_ablation": {"model.head.out_activation": "identity", **LABEL_FREE},
           "improved": {"model.angle": "sincos2"}, "splits_cv": {"data.folds": 5, **LABEL_FREE},
           **{name: LABEL_FREE for name in ("depth_placement", "angle_encoding", "resnet_gap", "splits")},
           "grasp_assignment": {**LABEL_FREE, "backbone.name": "efficientnet_lite0", "backbone.pool": "spatial"}}


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="train", overrides=list(overrides), return_hydra_config=True)


def _select(cfg, dotted):
    from omegaconf import OmegaConf
    return OmegaConf.select(cfg, dotted)


def sweep_axes(cfg) -> dict[str, list[str]]:
    """``hydra.sweeper.params`` as axis -> values (comma lists split)."""
    params = cfg.hydra.sweeper.get("params") or {}
    return {k: [v.strip() for v in str(val).split(",")] for k, val in params.items()}


def n_jobs(axes: dict[str, list[str]]) -> int:
    return len(list(itertools.product(*axes.values()))) if axes else 1


ALL_EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))


def test_every_experiment_file_is_known():
    assert set(EXPECTED_JOBS) <= set(ALL_EXPERIMENTS), f"missing: {set(EXPECTED_JOBS) - set(ALL_EXPERIMENTS)}"


@pytest.mark.parametrize("name", ALL_EXPERIMENTS)
def test_every_experiment_composes(name):
    cfg = _compose([f"experiment={name}"])
    assert cfg.experiment_name == name
    assert n_jobs(sweep_axes(cfg)) >= 1


@pytest.mark.parametrize("name", sorted(EXPECTED_JOBS))
def test_experiment_composes_and_expands(name):
    cfg = _compose([f"experiment={name}"])
    assert cfg.experiment_name == name
    axes = sweep_axes(cfg)
    assert list(axes) == EXPECTED_AXES[name]
    assert n_jobs(axes) == EXPECTED_JOBS[name]
    if "seed" in axes and name not in ("splits_cv", "grasp_assignment"):
        assert axes["seed"] == [str(s) for s in range(SEEDS)]
    # the paper's settings underneath, except the axes and the deliberate changes
    swept = {k if "." in k else {"backbone": "backbone.name", "depth": "depth.placement",
                                 "augmentation": "augmentation.name"}.get(k, k) for k in axes}
    for key, value in {**PAPER, **CHANGES.get(name, {})}.items():
        if key not in swept:
            assert _select(cfg, key) == value, (name, key)


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
@pytest.mark.parametrize("name", sorted(EXPECTED_JOBS))
def test_every_swept_value_composes(name):
    """One job per value of each axis (the others at their first value) composes, with that value."""
    axes = sweep_axes(_compose([f"experiment={name}"]))
    for axis, values in axes.items():
        if axis == "seed":
            continue
        for v in values:
            job = [f"{a}={(v if a == axis else vs[0])}" for a, vs in axes.items()]
            cfg = _compose([f"experiment={name}", *job])
            key = {"backbone": "backbone.name", "depth": "depth.placement",
                   "augmentation": "augmentation.name"}.get(axis, axis)
            assert str(_select(cfg, key)).lower() == v.lower(), (name, axis, v)


def test_command_line_overrides_an_axis():
    """Hydra's basic sweeper: a command-line value replaces the experiment's list for that axis."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    cfg = _compose(["experiment=paper_ablation", "augmentation=none"])
    assert cfg.augmentation.name == "none"
    params = [f"{k}={v}" for k, v in cfg.hydra.sweeper.params.items()] + ["augmentation=rotate_zoom,none",
                                                                         "seed=0,1"]
    parsed = OverridesParser.create().parse_overrides(params)
    batches = BasicSweeper.split_arguments(parsed, None)
    assert len(batches[0]) == 2 * 2 * 2 * 2


def test_slurm_launcher_composes():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason='pip install -e ".[slurm]"')
    cfg = _compose(["experiment=paper_backbones", "hydra/launcher=slurm"])
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert launcher.gpus_per_node == 1 and launcher.cpus_per_task == 8 and launcher.timeout_min == 120
    assert "partition" in launcher and "setup" in launcher
    cfg = _compose(["hydra/launcher=slurm", "hydra.launcher.partition=gpu", "hydra.launcher.timeout_min=30"])
    assert cfg.hydra.launcher.partition == "gpu" and cfg.hydra.launcher.timeout_min == 30


def test_joblib_launcher_composes():
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher", reason='pip install -e ".[joblib]"')
    cfg = _compose(["experiment=improved", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"])
    assert cfg.hydra.launcher._target_ == "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert cfg.hydra.launcher.n_jobs == 2


def test_optuna_search_composes():
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason='pip install -e ".[optuna]"')
    cfg = _compose(["hparams_search=optuna", "experiment=paper", "hydra.sweeper.n_trials=7"])
    sw = cfg.hydra.sweeper
    assert sw._target_ == "hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper"
    assert str(sw.direction) in ("maximize", "Direction.maximize") and sw.n_trials == 7
    assert set(sw.params) == {"optimizer.lr", "model.head.dropout", "model.head.hidden"}
    assert "log" in sw.params["optimizer.lr"] and "interval" in sw.params["optimizer.lr"]
    assert sw.params["model.head.hidden"].replace(" ", "") == "choice(256,512,1024)"


def test_report_callback_registered():
    cfg = _compose([])
    assert cfg.hydra.callbacks.report._target_ == "src.report.ReportCallback"
    from hydra.utils import instantiate
    cb = instantiate(cfg.hydra.callbacks.report)
    assert type(cb).__name__ == "ReportCallback"


def test_paper_experiment_reads_its_protocol_from_src_paper():
    """conf/experiment/paper.yaml restates no figure: ``${paper:KEY}`` resolves to src/paper.py's."""
    from omegaconf import OmegaConf

    cfg = _compose(["experiment=paper"])
    raw = OmegaConf.to_container(cfg, resolve=False)
    for key, dotted in (("max_epochs", "trainer.max_epochs"), ("batch_size", "data.batch_size"),
                        ("batches_per_epoch", "data.batches_per_epoch"), ("lr", "optimizer.lr"),
                        ("split", "data.split"), ("val_fraction", "data.val_fraction")):
        node = raw
        for part in dotted.split("."):
            node = node[part]
        assert node == f"${{paper:{key}}}", dotted
        assert _select(cfg, dotted) == paper.PROTOCOL[key] and type(_select(cfg, dotted)) is type(
            paper.PROTOCOL[key]), dotted
    assert (cfg.trainer.max_epochs, cfg.data.batches_per_epoch, cfg.data.batch_size) == (
        paper.MAX_EPOCHS, paper.BATCHES_PER_EPOCH, paper.BATCH_SIZE)
    # a command-line value still wins over the paper's
    assert _compose(["experiment=paper", "trainer.max_epochs=3"]).trainer.max_epochs == 3


def test_paper_resolver_names_the_known_keys():
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"x": "${paper:epochs}"})
    with pytest.raises(Exception, match="no 'epochs'; known: .*max_epochs"):
        _ = cfg.x


def test_paper_augmentation_is_its_rotations_by_its_zooms():
    from src.data.transforms import PAPER_ANGLES, PAPER_ZOOMS

    assert (paper.ROTATIONS, paper.ZOOMS) == (len(PAPER_ANGLES), len(PAPER_ZOOMS))
    aug = _compose(["experiment=paper"]).augmentation
    assert aug.name == paper.PIPELINE["augmentation"]
    assert (len(aug.angles), len(aug.zooms)) == (paper.ROTATIONS, paper.ZOOMS)


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_grasp_families_compares_the_families_label_free():
    """experiment=grasp_families: one job per detector recipe and seed; each recipe composes into its family."""
    cfg = _compose(["experiment=grasp_families"])
    axes = sweep_axes(cfg)
    assert list(axes) == ["detector", "seed"] and n_jobs(axes) == 5 * 3
    assert cfg.view.crop_center == "image"
    expect = {"paper_regressor": ("regressor", "efficientnet_lite0", None, 1),
              "best_regressor": ("regressor", "efficientnet_lite0", None, 1),
              "lite0_unet": ("dense", "efficientnet_lite0", "encoder_unet", None),
              "grconvnet": ("dense", "none", "grconvnet", None), "unet": ("dense", "none", "unet", None)}
    assert axes["detector"] == list(expect)
    for name, (family, backbone, net, k) in expect.items():
        job = _compose(["experiment=grasp_families", f"detector={name}", "seed=0"])
        assert job.model.family == family and job.backbone.name == backbone and job.detector_name == name
        assert OmegaConf.select(job, "model.net.name") == net, name
        assert job.view.crop_center == "image", name
        if k is not None:
            assert job.model.head.hypotheses == k
    best = _compose(["experiment=grasp_families", "detector=best_regressor", "seed=0"])
    # what grasp_assignment measured: (sin 2t, cos 2t), a 4x4 spatial pool, the paper's random assignment
    assert (best.model.angle, best.backbone.pool, best.backbone.pool_size, best.model.assign) == ("sincos2", "spatial", 4, "random")


def test_cornell_tiers_are_label_free_five_fold_runs_of_their_recipes():
    """experiment=cornell_quick / cornell_full: the image-centre crop of 224 px (a whole 224 crop, the centre
    of a 640 x 480 frame), the image-wise 5-fold split, the tier's recipe; data.root and depth stay the
    user's to set."""
    for tier in ("cornell_quick", "cornell_full"):
        cfg = _compose([f"experiment={tier}"])
        assert cfg.experiment_name == tier and cfg.detector_name == tier
        assert (cfg.data.source, cfg.view.crop_size, cfg.view.crop_center) == ("cornell", 224, "image")
        assert (cfg.data.split, cfg.data.folds, cfg.data.fold) == ("image", 5, 0)
        assert cfg.model.family == "dense" and cfg.view.border == "constant"
        assert cfg.model.preprocessing.border == "constant"     # the checkpoint carries it
        job = _compose([f"experiment={tier}", "data.root=/some/crops", "depth=none", "data.split=object"])
        assert (job.data.root, job.depth.placement, job.data.split) == ("/some/crops", "none", "object")
    quick, full = _compose(["experiment=cornell_quick"]), _compose(["experiment=cornell_full"])
    lite0 = _compose(["experiment=cornell_full", "detector=cornell_lite0"])
    # the full tier is the quick one with four networks trained side by side (model.net.members): everything
    # else, network, maps, loss, views, epochs and decoding, the same
    assert full.model.net.members == 4 and quick.model.net.members == 1
    assert OmegaConf.to_container(full.model.net) == {**OmegaConf.to_container(quick.model.net), "members": 4}
    for part in ("view", "augmentation", "data", "trainer", "optimizer", "scheduler", "backbone"):
        assert _select(quick, part) == _select(full, part), part
    assert ({k: v for k, v in quick.model.items() if k != "net"} == {k: v for k, v in full.model.items() if k != "net"})
    # the former full tier (detector=cornell_lite0) shares the views, loss, budget in epochs and most of the
    # decoding (_cornell.yaml) and puts a U-Net decoder on frozen ImageNet Lite0; the quick one alone was
    # measured with the Gaussian quality target, its 1-px peak smoothing, the no-data mask and the quarter-turn
    # averaging (rot4: on the same five trainings 87.6 % last-5 against 85.9 with flip)
    for key in ("view", "augmentation", "model.quality_fraction", "model.quality_loss",
                "data.batches_per_epoch", "trainer.max_epochs", "optimizer.lr"):
        assert _select(quick, key) == _select(lite0, key), key
    own = {"sigma", "mask_no_data", "tta"}
    assert (quick.model.decode.tta, lite0.model.decode.tta) == ("rot4", "flip")
    assert ({k: v for k, v in quick.model.decode.items() if k not in own}
            == {k: v for k, v in lite0.model.decode.items() if k not in own})
    assert (quick.model.quality_shape, quick.model.decode.sigma, quick.model.decode.mask_no_data) == ("gaussian", 1.0, True)
    assert (lite0.model.quality_shape, lite0.model.decode.sigma, lite0.model.decode.mask_no_data) == ("box", 4.0, False)
    # the pixel-ranking loss beside BCE, measured on the quick tier only (the former full tier trains without it)
    assert (quick.model.loss_weights.rank, lite0.model.loss_weights.rank) == (0.1, 0.0)
    assert {k: v for k, v in quick.model.loss_weights.items() if k != "rank"} == {"quality": 1.0, "angle": 1.0, "width": 1.0}
    assert (quick.model.net.name, quick.backbone.name) == ("unet", "none")
    assert (lite0.model.net.name, lite0.backbone.name, lite0.backbone.freeze) == ("encoder_unet", "efficientnet_lite0", True)
    assert lite0.detector_name == "cornell_lite0"


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_cornell_benchmark_sweeps_every_recipe_over_both_splits_and_five_folds():
    cfg = _compose(["experiment=cornell_benchmark"])
    axes = sweep_axes(cfg)
    assert list(axes) == ["detector", "data.split", "data.fold"]
    assert set(axes["detector"]) == {p.stem for p in (CONF / "detector").glob("*.yaml") if not p.stem.startswith("_")}
    assert axes["data.split"] == ["image", "object"] and axes["data.fold"] == [str(k) for k in range(5)]
    assert n_jobs(axes) == len(axes["detector"]) * 2 * 5
    for name in axes["detector"]:
        job = _compose(["experiment=cornell_benchmark", f"detector={name}", "data.split=object", "data.fold=3"])
        assert job.detector_name == name and job.view.crop_center == "image" and job.view.crop_size == 224
        assert (job.data.split, job.data.fold, job.data.folds) == ("object", 3, 5)


def test_quickstart_trains_the_real_data_recipe_on_the_synthetic_set():
    """Issue #17: the quickstart follows the real measurements: detector=cornell_quick's network, views and
    decoding, on the embedded synthetic set, label-free, with its own shorter budget. Issue #18: that budget
    is 2 epochs at twice the recipe's learning rate (docs/results.md, "The quickstart, measured": on 885
    held-out synthetic images 0.759 against 0.766 for 5 epochs at the recipe's rate, with 40 % of the steps), so
    besides the epochs the learning rate is the one training setting of the recipe it does not share."""
    quick, real = _compose(["experiment=quickstart"]), _compose(["experiment=cornell_quick"])
    assert quick.detector_name == "cornell_quick" and quick.data.source == "synthetic"
    assert quick.view.crop_center == "image" and quick.view.crop_size == 400     # data=synthetic's view: where its objects stand
    for key in ("model.family", "backbone.name", "model.net.channels", "model.net.stem_stride", "view.input_size",
                "view.border", "augmentation.name", "depth.placement", "data.batch_size",
                "data.batches_per_epoch", "scheduler._target_"):
        assert _select(quick, key) == _select(real, key), key
    assert (quick.trainer.max_epochs, real.trainer.max_epochs) == (2, 9)
    # at 2 epochs the tier's Gaussian quality target (decoded with sigma 1) scores lower, so the quickstart keeps
    # the box target and its decoding (0.759 held out against the Gaussian's 0.720 decoded with sigma 1, 0.736 with 4)
    assert (quick.model.quality_shape, quick.model.decode.sigma, quick.model.decode.mask_no_data) == ("box", 4.0, False)
    assert (real.model.quality_shape, real.model.decode.sigma, real.model.decode.mask_no_data) == ("gaussian", 1.0, True)
    # and the tier's ranking loss: with the box target at 2 epochs 0.715 held out against 0.756 without it
    assert (quick.model.loss_weights.rank, real.model.loss_weights.rank) == (0.0, 0.1)
    assert {k: v for k, v in quick.model.decode.items() if k not in ("sigma", "mask_no_data")} == \
        {k: v for k, v in real.model.decode.items() if k not in ("sigma", "mask_no_data")}
    # the tier's quarter-turn averaging it does take (the same checkpoint held out: 0.775 against 0.763 with flip)
    assert quick.model.decode.tta == real.model.decode.tta == "rot4"
    assert quick.optimizer.lr == 2 * real.optimizer.lr
