"""Every option of every configuration group composes and instantiates, and the defaults are the paper's."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf

from helpers import CONF_DIR, compose_cfg
from src.errors import ConfigError

GROUPS = ("backbone", "data", "augmentation", "depth", "model", "model/net", "trainer", "logger", "callbacks",
          "cache", "scheduler", "detector")
# options whose name starts with "_" (conf/backbone/_base.yaml) are bases the others extend
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF_DIR / g).glob("*.yaml")) if not p.stem.startswith("_")]
# backbones built fully elsewhere (test_module builds each; VGG19-BN also trains below)
BUILT_ELSEWHERE = {"vgg19_bn", "resnet50", "convnext_tiny"}


# --------------------------------------------------------------------------
# every config option composes and instantiates
# --------------------------------------------------------------------------

def test_option_list_is_complete():
    found = {g: {o for gg, o in OPTIONS if gg == g} for g in GROUPS}
    assert {"alexnet", "vgg19_bn", "resnet50", "efficientnet_lite0"} <= found["backbone"]
    assert {"none", "rotate", "zoom", "rotate_zoom", "random"} <= found["augmentation"]
    from src.data.view import DEPTH_PLACEMENTS

    assert found["depth"] == set(DEPTH_PLACEMENTS)
    assert {"cornell", "synthetic"} <= found["data"]


@pytest.mark.parametrize("group, option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_config_option_composes_and_instantiates(group, option, synth_root):
    import lightning as L

    from src.data.view import DEPTH_PLACEMENTS, View
    from src.models.backbones import BackboneError, list_backbones
    from src.models.dense_nets import list_dense_nets
    from src.build import build_augmentation, build_callbacks, build_datamodule, build_module

    overrides = [f"{group}={option}", "backbone.pretrained=false"]
    if group == "model/net":
        overrides.append("model=dense")
    # a small image backbone where the option leaves it to the default (a recipe or a network sets its own)
    if group not in ("backbone", "detector", "model/net") and (group, option) != ("model", "dense") \
            or (group, option) == ("model/net", "encoder_unet"):
        overrides.append("backbone=alexnet")
    cfg = compose_cfg(overrides)
    assert cfg.get("detector_name") == option if group == "detector" else \
        OmegaConf.select(cfg, group.replace("/", ".")) is not None
    dm = build_datamodule(cfg)                        # constructs without touching the disk
    aug = build_augmentation(cfg)
    if group == "backbone" and option == "none":
        # no image backbone: the dense networks from scratch; the regressor refuses it, naming the fix
        assert cfg.backbone.pretrained is False and cfg.backbone.freeze is False and "pool" not in cfg.backbone
        with pytest.raises(ConfigError, match="backbone=none"):
            build_module(cfg)
        m = build_module(compose_cfg(overrides + ["model=dense"]))
        assert m.family == "dense" and m.hparams.backbone == "none" and m.hparams.net["name"] == "unet"
    elif group == "model/net":
        m = build_module(cfg)
        assert m.family == "dense" and m.hparams.net["name"] == option == cfg.model.net.name
        assert m.hparams.backbone == ("alexnet" if option == "encoder_unet" else "none")
        assert option in list_dense_nets() or option == "encoder_unet"
    elif group == "backbone":
        assert cfg.backbone.name == option and option in list_backbones()
        assert cfg.backbone.pool == "native" and cfg.backbone.freeze is True
        if option in BUILT_ELSEWHERE:
            return
        if option == "efficientnet_lite0":
            try:
                import efficientnet_lite_pytorch  # noqa: F401
            except ImportError:
                with pytest.raises(BackboneError, match="lite"):
                    build_module(cfg)
                return
        m = build_module(cfg)
        assert m.hparams.backbone == option and m.head.net[0].in_features == m.feature_dim
    elif group == "data":
        assert dm.source_name == cfg.data.source and dm.batch_size == cfg.data.batch_size
        assert dm.input_size == cfg.view.input_size and dm.split == cfg.data.split
    elif group == "augmentation":
        counts = {"none": 1, "rotate": 8, "zoom": 6, "rotate_zoom": 48}
        if option == "random":
            assert not aug.discrete and aug.zoom_range == (0.5, 1.0)
        else:
            assert len(aug.variants) == counts[option]
            assert {round(math.degrees(a)) for a, _ in aug.variants} <= {0, 45, 90, 135, 180, 225, 270, 315}
        assert dm.augmentation == aug
    elif group == "depth":
        assert dm.depth == option == cfg.depth.placement
        assert View(depth=option).in_channels == len(DEPTH_PLACEMENTS[option])
    elif group == "model":
        from src.models import family_class
        m = build_module(cfg)
        assert isinstance(m, family_class(option)) and m.family == option == cfg.model.family
        assert isinstance(m.configure_optimizers(), torch.optim.Adam)
        if option == "regressor":
            lin = [x for x in m.head.modules() if isinstance(x, torch.nn.Linear)]
            assert [(x.in_features, x.out_features) for x in lin] == [(9216, 512), (512, 512), (512, 6)]
    elif group == "trainer":
        kwargs = dict(cfg.trainer)
        if kwargs["accelerator"] == "gpu" and not torch.cuda.is_available():
            assert kwargs["precision"] == "bf16-mixed"
            return
        trainer = L.Trainer(**kwargs, logger=False, enable_checkpointing=False)
        assert trainer.max_epochs == cfg.trainer.max_epochs
    elif group == "logger":
        assert ("tensorboard" in cfg.logger) is (option == "tensorboard")
    elif group == "callbacks":
        from lightning.pytorch.callbacks import ModelCheckpoint

        from src.callbacks import GraspImageLogger, MetricsHistory
        callbacks = build_callbacks(compose_cfg(overrides, run_dir="/tmp/run"))
        best = [c for c in callbacks if isinstance(c, ModelCheckpoint) and c.monitor]
        assert len(best) == 1 and best[0].monitor == "val/acc" and best[0].mode == "max"
        assert best[0].dirpath == "/tmp/run/checkpoints"
        assert sum(isinstance(c, MetricsHistory) for c in callbacks) == 1
        g = next(c for c in callbacks if isinstance(c, GraspImageLogger))
        assert g.every_n_epochs == 5 and g.n == 8
    elif group == "cache":
        assert cfg.cache.mode == option and cfg.cache.dir == "outputs/cache"
    elif group == "scheduler":
        m = build_module(cfg)
        if cfg.scheduler.T_max is None:     # the run's steps, which a Trainer knows (test_train's cosine_steps test)
            assert cfg.scheduler.interval == "step"
            with pytest.raises(ConfigError, match="scheduler.T_max=null"):
                m.configure_optimizers()
        else:
            assert m.configure_optimizers()["lr_scheduler"]["scheduler"].T_max == cfg.trainer.max_epochs
    elif group == "detector":
        # a recipe sets the family, backbone and view; a recipe with a torchvision backbone needs its weights
        assert cfg.model.family in ("regressor", "dense") and cfg.view.input_size >= 64


def test_paper_defaults():
    cfg = compose_cfg([])
    assert cfg.augmentation.name == "rotate_zoom" and cfg.depth.placement == "blue"
    assert cfg.data.batch_size == 128 and cfg.data.batches_per_epoch == 100 and cfg.trainer.max_epochs == 25
    assert cfg.optimizer.lr == 5e-4 and cfg.model.output_norm is True and cfg.model.head.out_activation == "tanh"
