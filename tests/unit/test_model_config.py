"""A detector is a model family, an image backbone (or none) and, for the dense family, a network
(``model/net=``): how they compose, what each refuses, and how the old keys and checkpoints are met."""

from __future__ import annotations

from pathlib import Path

import lightning
import pytest
import torch
from omegaconf import OmegaConf, open_dict

from helpers import CONF_DIR, compose_cfg
from src.build import build_module
from src.errors import ConfigError
from src.inference import load_model
from src.models.dense import DenseGraspModule
from src.models.dense_nets import (DENSE_NETS, ENCODER_UNET, Heads, build_dense_net, list_dense_nets,
                                   net_options, register_dense_net)
from src.renamed import check_config, check_overrides, current_overrides

VIEW = {"input_size": 32, "crop_size": 32, "crop_center": "image", "depth": "blue"}


def _net_name(cfg):
    return OmegaConf.select(cfg, "model.net.name")


def test_the_dense_family_defaults_to_the_unet_from_scratch_with_no_backbone():
    cfg = compose_cfg(["model=dense"])
    assert (cfg.model.family, cfg.backbone.name, _net_name(cfg)) == ("dense", "none", "unet")
    # the keys of an image backbone are not there to be misread
    assert "bn" not in cfg.backbone and "pool" not in cfg.backbone
    # the regressor's target encoding is the regressor's, not global
    assert "angle" not in cfg and "output_norm" not in cfg and "angle" not in cfg.model
    reg = compose_cfg([])
    assert (reg.model.angle, reg.model.output_norm, _net_name(reg)) == ("sincos", True, None)


@pytest.mark.parametrize("net", ["grconvnet", "ggcnn", "unet"])
def test_each_network_from_scratch_sets_no_backbone_by_itself(net):
    cfg = compose_cfg(["model=dense", f"model/net={net}"])
    assert (cfg.backbone.name, _net_name(cfg)) == ("none", net)
    model = build_module(compose_cfg(["model=dense", f"model/net={net}", "depth=blue"]))
    assert model.hparams.net["name"] == net and model.hparams.backbone == "none"


def test_the_encoder_unet_takes_the_configured_image_backbone():
    cfg = compose_cfg(["model=dense", "model/net=encoder_unet", "backbone=alexnet", "backbone.pretrained=false"])
    model = build_module(cfg)
    assert model.hparams.backbone == "alexnet" and model.hparams.net == {"name": ENCODER_UNET, "channels": 32}
    assert type(model.net.encoder).__name__ == "Sequential"


@pytest.mark.parametrize("overrides, words", [
    (["model=dense", "backbone=alexnet"], ["model/net=unet is trained from scratch", "backbone=alexnet",
                                           "backbone=none", "model/net=encoder_unet"]),
    (["model=dense", "model/net=encoder_unet", "backbone=none"], ["decoder over an image backbone",
                                                                 "backbone=none", "backbone=efficientnet_lite0"]),
    (["backbone=none"], ["regressor", "backbone=none", "model=dense model/net=unet"]),
    (["model=dense", "model/net=unet", "model.net.stem_stride=3"], ["model.net.stem_stride must be 1 or 2"]),
    (["model=dense", "model/net=unet", "model.net.fuse_kernel=2"], ["model.net.fuse_kernel must be 1 or 3"]),
])
def test_a_mismatched_family_network_and_backbone_is_refused_naming_the_fix(overrides, words):
    with pytest.raises(ConfigError) as info:
        build_module(compose_cfg(overrides + ["backbone.pretrained=false"] if "backbone=alexnet" in overrides
                                 else overrides))
    for w in words:
        assert w in str(info.value)


def test_unknown_networks_and_options_are_refused_with_the_choices():
    with pytest.raises(ConfigError, match="grconvnet.*encoder_unet"):
        build_dense_net({"name": "resnet"}, 3)
    with pytest.raises(ConfigError, match="model.net=ggcnn has no option channels; its options: members, member_batches "):
        build_dense_net({"name": "ggcnn", "channels": 8}, 1)
    # every network from scratch also takes members and member_batches (build_dense_net's: that many of it side by side)
    assert net_options("unet") == ("channels", "dropout", "stem_stride", "fuse_kernel", "members", "member_batches")
    assert net_options("grconvnet") == ("channels", "dropout", "members", "member_batches") and net_options(ENCODER_UNET) == ("channels",)


def test_a_1x1_fuse_drops_exactly_the_decoders_3x3_taps_and_keeps_the_maps_size():
    """model.net.fuse_kernel=1: the first convolution of each decoder level becomes 1x1. At width 4 on RGB the
    three levels mix (16 + 16) -> 8, (8 + 8) -> 4 and (4 + 4) -> 4 channels, so 8 of 9 taps of
    32*8 + 16*4 + 8*4 = 352 kernel rows go: 2,816 weights fewer; nothing else changes."""
    def params(m):
        return sum(p.numel() for p in m.parameters())
    three = build_dense_net({"name": "unet", "channels": 4, "stem_stride": 2}, 3)
    one = build_dense_net({"name": "unet", "channels": 4, "stem_stride": 2, "fuse_kernel": 1}, 3)
    assert params(three) - params(one) == 2_816
    assert one.up0.conv[0][0].kernel_size == (1, 1) and one.up0.conv[1][0].kernel_size == (3, 3)
    assert params(build_dense_net({"name": "unet", "channels": 4, "stem_stride": 2, "fuse_kernel": 3}, 3)) == params(three)
    assert one(torch.zeros(2, 3, 40, 40)).shape == (2, 4, 40, 40)


@pytest.mark.parametrize("kernel", [1, 3])
def test_the_four_heads_run_as_one_convolution_with_each_heads_own_maps_and_gradients(kernel):
    """Heads stacks its four 1-channel kernels into one convolution (speed): each output map must be what
    that head's own nn.Conv2d gives alone, and each head's weights must get the gradient they would alone."""
    torch.manual_seed(0)
    heads = Heads(6, kernel=kernel)
    x = torch.randn(2, 6, 9, 11)
    out = heads(x)
    assert out.shape == (2, 4, 9, 11)
    alone = torch.cat([h(x) for h in heads.heads], 1)
    torch.testing.assert_close(out, alone, rtol=0, atol=1e-6)
    g = torch.randn_like(out)
    (out * g).sum().backward()
    fused = [h.weight.grad.clone() for h in heads.heads]
    heads.zero_grad()
    (alone * g).sum().backward()
    for a, b in zip(fused, [h.weight.grad for h in heads.heads]):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    assert sorted(heads.state_dict()) == sorted(f"heads.{i}.{p}" for i in range(4) for p in ("weight", "bias"))


def test_swapping_a_recipes_network_names_the_option_to_drop():
    """detector=cornell_quick sets model.net.stem_stride for its U-Net; model/net=encoder_unet keeps it (Hydra
    merges the recipe after the group), so the refusal names the override that removes it, which then works."""
    swap = ["detector=cornell_quick", "model/net=encoder_unet", "backbone=efficientnet_lite0",
            "backbone.pretrained=false"]
    with pytest.raises(ConfigError, match='no option stem_stride.*swapped: add "~model.net.stem_stride" to the command'):
        build_module(compose_cfg(swap))
    model = build_module(compose_cfg(swap + ["~model.net.stem_stride"]))
    assert type(model.net).__name__ == "EncoderUNet"


def test_every_network_from_scratch_has_its_yaml_and_every_yaml_its_network():
    yamls = {p.stem for p in (CONF_DIR / "model" / "net").glob("*.yaml")}
    assert yamls == set(list_dense_nets()) | {ENCODER_UNET}
    for name in [*list_dense_nets(), ENCODER_UNET]:     # each YAML's options are the builder's
        node = OmegaConf.load(CONF_DIR / "model" / "net" / f"{name}.yaml")
        assert set(node) - {"defaults", "name"} == set(net_options(name)) and node.name == name, name
        # a network from scratch sets backbone=none itself; the encoder's decoder leaves the backbone alone
        overrides = [str(d) for d in node.get("defaults", [])]
        assert overrides == ([] if name == ENCODER_UNET else ["{'override /backbone@_global_.backbone': 'none'}"]), name


def test_a_new_network_is_one_registered_builder():
    @register_dense_net("tiny")
    def tiny(in_channels: int, channels: int = 4) -> torch.nn.Module:
        return torch.nn.Conv2d(in_channels, 4, 3, padding=1) if channels == 4 else torch.nn.Identity()

    try:
        model = DenseGraspModule(net={"name": "tiny", "channels": 4}, preprocessing=VIEW, backbone_autocast="off")
        assert tuple(model(torch.zeros(2, 3, 32, 32)).shape) == (2, 4, 32, 32)
        assert "tiny" in list_dense_nets() and net_options("tiny") == ("channels", "members", "member_batches")
    finally:            # registered for this test only
        del DENSE_NETS["tiny"]


# ------------------------------------------------------------------ old keys and old checkpoints
@pytest.mark.parametrize("arg, new", [
    ("angle=sincos2", "model.angle=sincos2"),
    ("output_norm=true,false", "model.output_norm=true,false"),
    ("+output_norm=false", "model.output_norm=false"),
    ("backbone.channels=16", "model.net.channels=16"),
    ("backbone.stem_stride=2", "model.net.stem_stride=2"),
    ("backbone=grconvnet", "model=dense model/net=grconvnet"),
    ("backbone=alexnet,unet", "model=dense model/net=unet"),
    ("backbone=choice(ggcnn, alexnet)", "model=dense model/net=ggcnn"),
    ("model.channels=16", "model.net.channels=16"),
    ("hydra.sweeper.params.angle=choice(sincos,sincos2)", "hydra.sweeper.params.model.angle=choice(sincos,sincos2)"),
])
def test_an_old_command_line_is_refused_naming_the_new_key(arg, new):
    with pytest.raises(ConfigError) as info:
        check_overrides(["-m", "data=synthetic", arg])
    assert new in str(info.value) and repr(arg) in str(info.value)


def test_current_command_lines_pass_the_old_key_check():
    check_overrides(["-m", "model.angle=sincos2", "backbone=alexnet,resnet50", "model=dense", "model/net=unet",
                     "model.net.channels=16", "hydra.run.dir=/tmp/angle=1", "experiment=paper_ablation",
                     "hydra.sweeper.params.model.angle=choice(sincos,sincos2)",
                     "data.root=/data/angle=1"])


@pytest.mark.parametrize("old, new", [
    (["backbone=unet,grconvnet", "angle=sincos2", "seed=0,1"],
     ["model=dense", "model/net=unet,grconvnet", "model.angle=sincos2", "seed=0,1"]),
    (["data.crop_size=300", "~output_norm", "+backbone.stem_stride=2"],
     ["view.crop_size=300", "~model.output_norm", "+model.net.stem_stride=2"]),
    (["hydra.sweeper.params.data.input_size=96,112", "hydra.run.dir=/tmp/angle=1"],
     ["hydra.sweeper.params.view.input_size=96,112", "hydra.run.dir=/tmp/angle=1"]),
    (["backbone=alexnet,unet", "data.root=/data/angle=1"], ["backbone=alexnet,unet", "data.root=/data/angle=1"]),
])
def test_an_old_command_line_is_written_with_todays_keys(old, new):
    """What a report prints beside an old sweep's command: the keys moved by hand; a mixed backbone sweep
    cannot be one override and stays (and is still refused); every other translation passes the check."""
    assert current_overrides(old) == new
    if "backbone=alexnet,unet" in new:
        with pytest.raises(ConfigError):
            check_overrides(new)
    else:
        check_overrides(new)


@pytest.mark.parametrize("node, key, old, new", [
    (None, "angle", "angle", "model.angle"),                 # a user's `# @package _global_` YAML with `angle:`
    ("data", "crop_size", "data.crop_size", "view.crop_size"),          # a user's data YAML from before the view
    ("backbone", "channels", "backbone.channels", "model.net.channels"),   # a detector YAML setting the old width
])
def test_an_old_key_merged_in_by_a_yaml_is_refused(node, key, old, new):
    cfg = compose_cfg([])
    check_config(cfg)
    with open_dict(cfg):
        (cfg if node is None else cfg[node])[key] = 300
    with pytest.raises(ConfigError, match=f"sets {old}, which is now {new}"):
        check_config(cfg)


def _old_checkpoint(path: Path, model: DenseGraspModule, **old_hp) -> Path:
    """``model``'s weights saved with the hyper-parameters of a checkpoint written before model/net=."""
    hp = {k: v for k, v in dict(model.hparams).items() if k != "net"}
    torch.save({"state_dict": model.state_dict(), "hyper_parameters": {**hp, **old_hp},
                "pytorch-lightning_version": lightning.__version__, "epoch": 0, "global_step": 0}, path)
    return path


@pytest.mark.parametrize("new, old", [
    ({"net": {"name": "unet", "channels": 4, "dropout": 0.0, "stem_stride": 2}},
     {"backbone": "unet", "channels": 4, "dropout": 0.0, "stem_stride": 2}),
    ({"net": {"name": "ggcnn"}}, {"backbone": "ggcnn", "channels": 32, "dropout": 0.0, "stem_stride": 1}),
    ({"net": {"name": ENCODER_UNET, "channels": 8}, "backbone": "alexnet"},
     {"backbone": "alexnet", "channels": 8, "dropout": 0.0, "stem_stride": 1}),
])
def test_an_old_dense_checkpoint_loads_as_the_same_network(new, old, tmp_path):
    torch.manual_seed(0)
    view = {**VIEW, "depth": "only1"} if new["net"]["name"] == "ggcnn" else VIEW
    if new["net"]["name"] == ENCODER_UNET:       # AlexNet's trunk needs more than 32 px
        view = {**view, "input_size": 96, "crop_size": 96}
    model = DenseGraspModule(**new, pretrained=False, preprocessing=view, backbone_autocast="off").eval()
    loaded = load_model(_old_checkpoint(tmp_path / "old.ckpt", model, **old))
    assert loaded.hparams.net == model.hparams.net and loaded.hparams.backbone == model.hparams.backbone
    size = model.view.input_size
    x = torch.randn(2, model.view.in_channels, size, size)
    with torch.no_grad():
        assert torch.equal(loaded(x), model(x))


def test_a_negative_angle_sigma_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match="model.decode.angle_sigma must be >= 0"):
        DenseGraspModule(net="ggcnn", preprocessing={**VIEW, "depth": "only1"}, decode={"angle_sigma": -1.0})


def test_the_shared_keys_are_the_base_yamls_and_each_family_takes_them_once():
    """``conf/model/_base.yaml`` and ``SHARED_DEFAULTS`` name the same keys (the backbone's three aside,
    whose defaults differ by family), and no family lists one of them again in its signature or YAML."""
    import inspect

    from src.models.family import SHARED_DEFAULTS
    from src.models.module import GraspModule

    yaml = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "model" / "_base.yaml"), resolve=False)
    base = set(yaml) - {"backbone", "pretrained", "freeze"}
    assert base == set(SHARED_DEFAULTS)
    # the same defaults where the YAML gives a value, not an interpolation of another group's
    literal = {k: v for k, v in yaml.items() if k in base and not (isinstance(v, str) and "${" in v) and v != "???"}
    assert set(literal) == {"topk", "iou_threshold", "angle_threshold", "backbone_autocast", "channels_last"}
    assert {k: (list(v) if isinstance(v, tuple) else v) for k, v in SHARED_DEFAULTS.items() if k in literal} == literal
    for cls, yaml in ((GraspModule, "regressor"), (DenseGraspModule, "dense")):
        own = set(inspect.signature(cls.__init__).parameters) - {"self", "shared"}
        assert not own & set(SHARED_DEFAULTS), cls
        assert not (set(OmegaConf.load(CONF_DIR / "model" / f"{yaml}.yaml")) - {"family"}) & set(SHARED_DEFAULTS), yaml
    m = DenseGraspModule(preprocessing=VIEW, iou_threshold=0.4, topk=[3], backbone_lr_mult=0.3)
    assert (m.hparams.iou_threshold, m.hparams.topk, m.hparams.backbone_lr_mult, m.hparams.family) == (0.4, [3], 0.3, "dense")
    assert m.val_acc.iou_threshold == 0.4 and m.topk == [3] and m.hparams.channels_last is True


def test_an_unknown_model_key_is_refused_naming_it(tmp_path):
    """From the configuration: a ConfigError naming the key; from a checkpoint that holds one (a setting
    this version does not know): a CheckpointError naming the file and the key."""
    from src.errors import CheckpointError

    with pytest.raises(ConfigError, match="unknown model key.s. iou_treshold for the dense family"):
        DenseGraspModule(preprocessing=VIEW, iou_treshold=0.4)
    model = DenseGraspModule(net={"name": "unet", "channels": 4}, preprocessing=VIEW)
    path = tmp_path / "stale.ckpt"
    torch.save({"state_dict": model.state_dict(), "hyper_parameters": {**dict(model.hparams), "old_knob": 1},
                "pytorch-lightning_version": lightning.__version__, "epoch": 0, "global_step": 0}, path)
    with pytest.raises(CheckpointError, match=f"checkpoint {path}: unknown model key.s. old_knob"):
        load_model(path)


def test_the_jaw_ratio_is_measured_on_the_labels_the_datamodule_gives_and_only_when_asked(caplog):
    """fit_to_training_labels: jaw_rule=data takes the median h / w of the labels it is given (by hand:
    h / w = 0.5, 0.6 and 0.9 -> 0.6; a NaN row and a zero width ignored); another jaw rule never asks for
    them; fitting without a datamodule keeps jaw_value, with a warning; a datamodule that cannot give them
    is a ConfigError naming what is missing."""
    import numpy as np
    from types import SimpleNamespace

    labels = [np.array([[10, 10, 0.1, 20, 10], [5, 5, 0.0, 10, 6]]),
              np.array([[1, 2, 0.3, 30, 27], [np.nan, 1, 0, 9, 9], [3, 3, 0.0, 0.0, 4]])]
    data = DenseGraspModule(preprocessing=VIEW)
    data.fit_to_training_labels(lambda: labels)
    assert float(data.jaw_ratio) == pytest.approx(0.6)

    def never():
        raise AssertionError("the labels were read for a rule that does not use them")

    ratio = DenseGraspModule(preprocessing=VIEW, decode={"jaw_rule": "ratio", "jaw_value": 0.4})
    ratio.fit_to_training_labels(never)
    assert float(ratio.jaw_ratio) == pytest.approx(0.4)
    alone = DenseGraspModule(preprocessing=VIEW, decode={"jaw_value": 0.45})
    with caplog.at_level("WARNING"):
        alone.fit_to_training_labels(None)
    assert float(alone.jaw_ratio) == pytest.approx(0.45) and "no training labels" in caplog.text
    odd = DenseGraspModule(preprocessing=VIEW)
    odd.trainer = SimpleNamespace(datamodule=SimpleNamespace(stores={"train": object()}))
    with pytest.raises(ConfigError, match="SimpleNamespace has no plain_view_grasps"):
        odd.on_fit_start()


@pytest.mark.parametrize("family", ["dense", "regressor"])
def test_a_trained_encoder_gets_its_own_learning_rate_and_a_frozen_one_none(family):
    """param_groups, written once for both families: the rest at lr, a trained encoder at lr x
    backbone_lr_mult (0.5 x 0.2 = 0.1 by hand), a frozen encoder in no group; a network from scratch is one
    group of every parameter."""
    from src.models.module import GraspModule

    opt = {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 0.5}
    kw = dict(backbone="alexnet", preprocessing=VIEW, optimizer=opt, backbone_lr_mult=0.2)
    if family == "dense":
        def build(freeze):
            return DenseGraspModule(net={"name": ENCODER_UNET}, freeze=freeze, **kw)

        def encoder(m):
            return m.net.encoder
    else:
        def build(freeze):
            return GraspModule(freeze=freeze, **kw)

        def encoder(m):
            return m.backbone
    tuned, frozen = build(False), build(True)
    groups = tuned.param_groups()
    assert len(groups) == 2 and groups[1]["lr"] == pytest.approx(0.1) and "lr" not in groups[0]
    enc = {id(p) for p in encoder(tuned).parameters()}
    assert {id(p) for p in groups[1]["params"]} == enc
    assert {id(p) for p in groups[0]["params"]} == {id(p) for p in tuned.parameters()} - enc
    assert len(frozen.param_groups()) == 1
    assert not {id(p) for p in frozen.param_groups()[0]["params"]} & {id(p) for p in encoder(frozen).parameters()}
    scratch = DenseGraspModule(preprocessing=VIEW).param_groups()
    assert len(scratch) == 1 and len(scratch[0]["params"]) == len(list(DenseGraspModule(preprocessing=VIEW).parameters()))


def test_averaged_nets_are_the_mean_of_their_raw_maps():
    """src.models.dense_nets.AveragedNets (evaluate's ensemble=): two 1x1 convolutions of weights 1 and 3 (no bias)
    average to weight 2: 2 x the channel sum, by hand."""
    import torch
    from torch import nn
    from src.models.dense_nets import AveragedNets
    a, b = nn.Conv2d(3, 4, 1, bias=False), nn.Conv2d(3, 4, 1, bias=False)
    with torch.no_grad():
        a.weight.fill_(1.0)
        b.weight.fill_(3.0)
    x = torch.arange(2 * 3 * 5 * 5, dtype=torch.float32).reshape(2, 3, 5, 5)
    out = AveragedNets([a, b])(x)
    want = 2.0 * x.sum(1, keepdim=True).expand(2, 4, 5, 5)
    assert torch.equal(out, want)
    assert torch.equal(AveragedNets([a])(x), a(x))


def _assert_the_mean_of_the_members_losses(two, ones, loss, own) -> None:
    """``loss`` (two members') is the mean of the one-network modules' losses ``own``, and backward gives each
    member half its module's gradient."""
    assert loss.item() == pytest.approx(sum(v.item() for v in own) / 2, rel=1e-5)
    loss.backward()
    for one, member, l1 in zip(ones, two.net.nets, own):
        l1.backward()
        for (name, p), q in zip(member.named_parameters(), one.net.parameters()):
            torch.testing.assert_close(p.grad, q.grad / 2, rtol=1e-4, atol=1e-7, msg=name)


def test_members_are_trained_side_by_side_each_on_its_own_loss():
    """model.net.members=2: two U-Nets from two draws of the initial weights. Trained, each member's raw maps
    and loss are its own (checked against two one-network modules loaded with the members' weights): the loss
    is the mean of theirs and each member's gradient half its own module's; evaluated, the maps are the mean
    of the two modules' (with the quarter turns and the no-data mask, both linear in the raw maps or applied
    after the mean)."""
    import torch
    from src.errors import ConfigError
    from src.models.dense import DenseGraspModule
    from src.models.dense_nets import AveragedNets, build_dense_net

    view = {"input_size": 48, "crop_size": 300, "crop_center": "image", "depth": "rgbd4"}
    decode = {"tta": "rot4", "mask_no_data": True}
    spec = {"name": "unet", "channels": 8}
    torch.manual_seed(0)
    two = DenseGraspModule(net={**spec, "members": 2}, preprocessing=view, decode=decode, backbone_autocast="off")
    ones = [DenseGraspModule(net=spec, preprocessing=view, decode=decode, backbone_autocast="off") for _ in range(2)]
    assert isinstance(two.net, AveragedNets) and len(two.net.nets) == 2
    assert two.parameter_counts()["parameters"] == 2 * ones[0].parameter_counts()["parameters"]
    first = [next(m.parameters()) for m in two.net.nets]         # the first convolution's weights
    assert first[0].shape == first[1].shape and not torch.equal(first[0], first[1])
    for one, member in zip(ones, two.net.nets):
        one.net.load_state_dict(member.state_dict())
    x = torch.randn(3, 4, 48, 48)
    x[0, :, :, :10] = -1.0                      # a black border: no quality there
    batch = {"gts": torch.tensor([[[24.0, 24.0, 0.3, 20.0, 10.0]]] * 3)}
    two.train()
    raw = two(x)
    assert raw.shape == (2, 3, 4, 48, 48)
    own = []
    for one in ones:
        one.train()
        own.append(one.loss(one(x), batch))
    _assert_the_mean_of_the_members_losses(two, ones, two.loss(raw, batch), own)
    per_view, terms = two.eval_loss_and_terms(raw.detach(), batch)
    assert per_view.shape == (3,) and set(terms) == {"quality", "angle", "width"}
    two.eval()
    with torch.no_grad():
        want = (ones[0].eval()(x) + ones[1].eval()(x)) / 2
        got = two(x)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    assert float(got[0, 0, :, :10].max()) == -30.0           # the mask, after the mean
    # bad counts and a network that cannot take members name the key
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(ConfigError, match="model.net.members"):
            build_dense_net({**spec, "members": bad}, 4)
    with pytest.raises(ConfigError, match="model.net.members=2 .*encoder_unet"):
        build_dense_net({"name": "encoder_unet", "members": 2}, 4, backbone="resnet18")
    assert not isinstance(build_dense_net({**spec, "members": 1}, 4), AveragedNets)


def test_members_with_own_batches_each_train_on_their_part_of_the_batch_alone():
    """model.net.member_batches=own: member k's maps in training are member k's alone on the k-th K-th of the
    batch (checked against one-network modules loaded with the members' weights, each given only its part), the
    loss is the plain mean over the views, so each member's gradient is its own module's on its part, halved;
    and nothing that another member's part holds reaches it. Evaluated, the members average as with shared."""
    import torch
    from src.errors import ConfigError
    from src.models.dense import DenseGraspModule
    from src.models.dense_nets import AveragedNets, build_dense_net

    view = {"input_size": 32, "crop_size": 300, "crop_center": "image", "depth": "blue"}
    spec = {"name": "unet", "channels": 8}
    torch.manual_seed(1)
    two = DenseGraspModule(net={**spec, "members": 2, "member_batches": "own"}, preprocessing=view,
                           backbone_autocast="off")
    ones = [DenseGraspModule(net=spec, preprocessing=view, backbone_autocast="off") for _ in range(2)]
    assert isinstance(two.net, AveragedNets) and two.net.own_batches
    for one, member in zip(ones, two.net.nets):
        one.net.load_state_dict(member.state_dict())
    x = torch.randn(4, 3, 32, 32)
    gts = torch.tensor([[[16.0, 16.0, 0.3, 12.0, 6.0]], [[10.0, 20.0, -0.5, 10.0, 5.0]],
                        [[20.0, 12.0, 1.0, 14.0, 7.0]], [[16.0, 10.0, 0.0, 8.0, 4.0]]])
    two.train()
    raw = two(x)
    assert raw.shape == (4, 4, 32, 32)                    # one member's maps per view, not (2, 4, ...)
    own = []
    for k, one in enumerate(ones):
        one.train()
        part = slice(2 * k, 2 * k + 2)
        out = one(x[part])
        torch.testing.assert_close(raw[part], out, rtol=1e-5, atol=1e-6)
        own.append(one.loss(out, {"gts": gts[part]}))
    _assert_the_mean_of_the_members_losses(two, ones, two.loss(raw, {"gts": gts}), own)
    # member 0 never sees views 2 and 3: changing them leaves its maps and its gradient as they were
    g0 = [p.grad.clone() for p in two.net.nets[0].parameters()]
    two.zero_grad()
    y = x.clone()
    y[2:] = torch.randn(2, 3, 32, 32)
    two.loss(two(y), {"gts": gts}).backward()
    for a, b in zip(g0, (p.grad for p in two.net.nets[0].parameters())):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-8)
    two.eval()
    for one, member in zip(ones, two.net.nets):          # the batch norms' running statistics as they are now
        one.net.load_state_dict(member.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(two(x), (ones[0].eval()(x) + ones[1].eval()(x)) / 2, rtol=1e-5, atol=1e-5)
    # a batch the members cannot share evenly, and an unknown setting, name the keys
    two.train()
    with pytest.raises(ConfigError, match="member_batches=own .* 3 views: set data.batch_size to a multiple of 2"):
        two(torch.randn(3, 3, 32, 32))
    with pytest.raises(ConfigError, match="model.net.member_batches='mine'"):
        build_dense_net({**spec, "members": 2, "member_batches": "mine"}, 3)
    assert not build_dense_net({**spec, "members": 2}, 3).own_batches
