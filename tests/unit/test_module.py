"""The model: backbone registry and feature sizes, RGB-D widening, the head, hyperparameters, checkpoints."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from helpers import compose_cfg, full_run_overrides
from src.models.backbones import BackboneError, build_backbone, list_backbones, pooled
from src.models.head import ACTIVATIONS, GraspHead
from src.models.module import GraspModule


def _convs_and_linears(module):
    return [m for m in module.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]


# --------------------------------------------------------------------------
# head
# --------------------------------------------------------------------------

@pytest.mark.parametrize("features", [256, 9216])
def test_head_layers_are_f_512_512_6(features):
    head = GraspHead(features)
    lin = [m for m in head.modules() if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(features, 512), (512, 512), (512, 6)]
    drops = [m for m in head.modules() if isinstance(m, nn.Dropout)]
    assert [d.p for d in drops] == [0.5, 0.5]
    tanhs = [m for m in head.net if isinstance(m, nn.Tanh)]
    assert len(tanhs) == 3, "Tanh after both hidden layers and at the output (the paper)"
    assert head(torch.randn(3, features)).shape == (3, 6)


@pytest.mark.parametrize("act, lo, hi", [("tanh", -1, 1), ("sigmoid", 0, 1)])
def test_bounded_output_activations(act, lo, hi):
    head = GraspHead(8, out_activation=act).eval()
    with torch.no_grad():
        head.net[-2].bias.fill_(50.0)          # drive the output layer far into saturation
        y_hi = head(torch.randn(4, 8))
        head.net[-2].bias.fill_(-50.0)
        y_lo = head(torch.randn(4, 8))
    assert torch.all(y_hi <= hi) and torch.all(y_lo >= lo)
    assert torch.allclose(y_hi, torch.full_like(y_hi, hi), atol=1e-4)
    assert torch.allclose(y_lo, torch.full_like(y_lo, lo), atol=1e-4)


def test_identity_output_is_unbounded():
    head = GraspHead(8, out_activation="identity").eval()
    with torch.no_grad():
        head.net[-2].weight.zero_()
        head.net[-2].bias.copy_(torch.tensor([3.0, -2.0, 0.5, 7.0, 100.0, -9.0]))
        y = head(torch.randn(2, 8))
    assert torch.equal(y, torch.tensor([[3.0, -2.0, 0.5, 7.0, 100.0, -9.0]] * 2))


def test_head_eval_is_deterministic_and_train_drops_out():
    torch.manual_seed(0)
    head = GraspHead(16)
    x = torch.randn(64, 16)
    head.eval()
    assert torch.equal(head(x), head(x))
    head.train()
    assert not torch.equal(head(x), head(x))


def test_unknown_activation_lists_choices():
    with pytest.raises(ValueError) as info:
        GraspHead(8, out_activation="softplus")
    for name in ACTIVATIONS:
        assert name in str(info.value)


# --------------------------------------------------------------------------
# backbones: feature sizes
# --------------------------------------------------------------------------

# channels of the last feature map and the native pooled grid side (None: global)
BACKBONES = {"alexnet": (256, 6), "vgg19_bn": (512, 7), "resnet18": (512, None), "resnet50": (2048, None),
             "mobilenet_v3_large": (960, None), "efficientnet_b0": (1280, None), "convnext_tiny": (768, None)}


def _expected_dim(name, pool, k):
    c, native = BACKBONES[name]
    side = {"native": native or 1, "spatial": k, "global": 1}[pool]
    return c * side * side


def test_expected_dims_by_hand():
    # the numbers the paper / torchvision give, written out
    assert _expected_dim("alexnet", "native", 4) == 9216 == 256 * 6 * 6
    assert _expected_dim("vgg19_bn", "native", 4) == 25088 == 512 * 7 * 7
    assert _expected_dim("resnet50", "native", 4) == 2048
    assert _expected_dim("resnet18", "spatial", 2) == 512 * 4


@pytest.mark.parametrize("name", ["alexnet", "resnet18"])
@pytest.mark.parametrize("pool, k", [("native", 4), ("spatial", 2), ("spatial", 3), ("global", 4)])
def test_feature_dim_matches_a_forward_pass_at_224(name, pool, k):
    torch.manual_seed(0)
    module, dim = build_backbone(name, pretrained=False, pool=pool, pool_size=k)
    assert dim == _expected_dim(name, pool, k)
    with torch.no_grad():
        f = module.eval()(torch.randn(2, 3, 224, 224))
    assert f.shape == (2, dim)


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
@pytest.mark.parametrize("name", ["vgg19_bn", "resnet50", "mobilenet_v3_large", "efficientnet_b0", "convnext_tiny"])
def test_feature_dim_of_the_other_backbones(name):
    module, dim = build_backbone(name, pretrained=False)
    assert dim == _expected_dim(name, "native", 4)
    with torch.no_grad():            # adaptive pooling: the size does not depend on the input size
        f = module.eval()(torch.randn(1, 3, 64, 64))
    assert f.shape == (1, dim)


def test_random_alexnet_features_are_torchvisions_for_the_same_seed_without_the_classifier():
    """The random AlexNet trunk is built without drawing the 58M classifier weights it drops: for a seed its
    convolutions are, bit for bit, those of ``torchvision.models.alexnet(weights=None).features`` (the
    independent reference, which draws them first, in construction order)."""
    import torchvision

    torch.manual_seed(3)
    module, _ = build_backbone("alexnet", pretrained=False)
    torch.manual_seed(3)
    reference = torchvision.models.alexnet(weights=None).features
    ours = [p for m in _convs_and_linears(module) for p in (m.weight, m.bias)]
    theirs = [p for m in _convs_and_linears(reference) for p in (m.weight, m.bias)]
    assert len(ours) == len(theirs) == 10
    assert all(a.shape == b.shape and torch.equal(a, b) for a, b in zip(ours, theirs))
    assert not any(p.is_meta for p in module.parameters())


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md): the reference builds VGG19-BN's 124M classifier weights
def test_random_vgg_features_follow_torchvisions_initialisation():
    """VGG19-BN's random trunk, built without its classifier, has torchvision's layers and initialisation: each
    convolution He-normal with fan-out (std sqrt(2 / (out channels * 3 * 3)), worked out per layer), zero
    biases, BatchNorm weight 1 and bias 0 with fresh running statistics."""
    import torchvision

    module, _ = build_backbone("vgg19_bn", pretrained=False)
    ours = list(module.modules())
    reference = list(torchvision.models.vgg19_bn(weights=None).features.modules())

    def layers(mods):
        return [(type(m).__name__, tuple(p.shape for p in m.parameters(recurse=False))) for m in mods
                if isinstance(m, (nn.Conv2d, nn.BatchNorm2d, nn.MaxPool2d))]
    assert layers(ours) == layers(reference)        # the same layers, in order
    convs = [m for m in ours if isinstance(m, nn.Conv2d)]
    norms = [m for m in ours if isinstance(m, nn.BatchNorm2d)]
    assert len(convs) == len(norms) == 16
    for conv in convs:
        expected = math.sqrt(2.0 / (conv.out_channels * 3 * 3))
        assert conv.weight.std().item() == pytest.approx(expected, rel=0.05), conv
        assert conv.weight.mean().abs().item() < 0.05 * expected
        assert torch.count_nonzero(conv.bias) == 0
    for bn in norms:
        assert torch.all(bn.weight == 1) and torch.all(bn.bias == 0)
        assert torch.all(bn.running_mean == 0) and torch.all(bn.running_var == 1)


def test_pooled_spatial_and_global_semantics():
    trunk = nn.Identity()
    x = torch.arange(2 * 3 * 4 * 4, dtype=torch.float32).reshape(2, 3, 4, 4)
    sp, d_sp = pooled(trunk, 3, native=None, pool="spatial", pool_size=2)
    gl, d_gl = pooled(trunk, 3, native=None, pool="global", pool_size=2)
    assert (d_sp, d_gl) == (12, 3)
    # spatial 2x2: the mean of each 2x2 quadrant, channel-major
    quad = x.reshape(2, 3, 2, 2, 2, 2).mean((3, 5)).reshape(2, 12)
    assert torch.allclose(sp(x), quad)
    assert torch.allclose(gl(x), x.mean((2, 3)))


def test_unknown_backbone_lists_registered_names():
    with pytest.raises(BackboneError) as info:
        build_backbone("resnet1000")
    msg = str(info.value)
    assert "resnet1000" in msg
    names = list_backbones()
    assert set(BACKBONES) | {"efficientnet_lite0"} <= set(names)
    for n in names:
        assert n in msg
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("kwargs, word", [(dict(pool="max"), "backbone.pool"),
                                          (dict(pool="spatial", pool_size=0), "pool_size")])
def test_bad_pool_settings(kwargs, word):
    with pytest.raises(BackboneError, match=word):
        build_backbone("alexnet", **kwargs)


# --------------------------------------------------------------------------
# RGB-D: the widened first convolution
# --------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["alexnet", "resnet18"])
def test_rgbd4_widens_the_first_conv_with_the_mean_filter(name):
    torch.manual_seed(0)
    rgb, dim3 = build_backbone(name, in_channels=3)
    torch.manual_seed(0)                              # the same random weights
    rgbd, dim4 = build_backbone(name, in_channels=4)
    assert dim3 == dim4
    c3 = next(m for m in rgb.modules() if isinstance(m, nn.Conv2d))
    c4 = next(m for m in rgbd.modules() if isinstance(m, nn.Conv2d))
    assert c3.in_channels == 3 and c4.in_channels == 4
    assert (c4.out_channels, c4.kernel_size, c4.stride, c4.padding) == \
        (c3.out_channels, c3.kernel_size, c3.stride, c3.padding)
    assert torch.equal(c4.weight[:, :3], c3.weight)
    assert torch.allclose(c4.weight[:, 3], c3.weight.mean(1), atol=1e-7)
    if c3.bias is not None:
        assert torch.equal(c4.bias, c3.bias)
    # the rest of the network is untouched
    rest3, rest4 = _convs_and_linears(rgb)[1:], _convs_and_linears(rgbd)[1:]
    assert all(torch.equal(a.weight, b.weight) for a, b in zip(rest3, rest4))
    # a zero depth channel leaves the features exactly as the RGB network computes them
    x = torch.randn(1, 3, 64, 64)
    x4 = torch.cat([x, torch.zeros(1, 1, 64, 64)], 1)
    with torch.no_grad():
        assert torch.allclose(rgb.eval()(x), rgbd.eval()(x4), atol=1e-5)
        assert rgbd(torch.randn(2, 4, 64, 64)).shape == (2, dim4)


def test_module_with_rgbd4_input():
    m = GraspModule(backbone="alexnet", in_channels=4, input_size=64).eval()
    assert m.hparams.in_channels == 4
    assert m(torch.randn(2, 4, 64, 64)).shape == (2, 6)


# --------------------------------------------------------------------------
# the LightningModule
# --------------------------------------------------------------------------

def test_frozen_backbone_modes_and_grads():
    m = GraspModule(backbone="resnet18", input_size=64)
    # a fresh module is already in its training modes: frozen backbone in eval, head in train
    assert not m.backbone.training and m.head.training
    assert not any(p.requires_grad for p in m.backbone.parameters())
    assert all(p.requires_grad for p in m.head.parameters())
    m.eval()
    assert not m.head.training
    m.train()
    assert not any(mod.training for mod in m.backbone.modules()) and m.head.training
    mb = GraspModule(backbone="resnet18", input_size=64, bn="train")
    bns = [mod for mod in mb.backbone.modules() if isinstance(mod, nn.BatchNorm2d)]
    assert bns and all(b.training for b in bns)
    assert not any(mod.training for mod in mb.backbone.modules() if not isinstance(mod, nn.BatchNorm2d))
    # the optimiser sees the head only
    opt = m.configure_optimizers()
    params = {id(p) for g in opt.param_groups for p in g["params"]}
    assert params == {id(p) for p in m.head.parameters()}


def test_unfrozen_backbone_gets_its_lr_multiplier():
    m = GraspModule(backbone="alexnet", freeze=False, backbone_lr_mult=0.1,
                    optimizer={"_target_": "torch.optim.SGD", "_partial_": True, "lr": 0.5})
    opt = m.configure_optimizers()
    assert isinstance(opt, torch.optim.SGD)
    assert [g["lr"] for g in opt.param_groups] == [0.5, pytest.approx(0.05)]
    assert m.backbone.training


@pytest.mark.parametrize("kwargs, word", [(dict(bn="frozen"), "backbone.bn"), (dict(angle="deg"), "angle"),
                                          (dict(loss="l3"), "model.loss")])
def test_bad_module_settings(kwargs, word):
    with pytest.raises(ValueError, match=word):
        GraspModule(backbone="alexnet", **kwargs)


def _is_primitive_tree(v):
    if v is None or isinstance(v, (bool, int, float, str)):
        return True
    if isinstance(v, (list, tuple)):
        return all(_is_primitive_tree(x) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and _is_primitive_tree(x) for k, x in v.items())
    return False


def test_hyperparameters_are_primitives(synth_root, tmp_path):
    from src.build import build_module

    # the session's reference run's configuration (conftest.full_run), composed without training it
    cfg = compose_cfg(full_run_overrides(synth_root, tmp_path / "cache"), tmp_path / "run")
    m = build_module(cfg)
    hp = dict(m.hparams)
    assert _is_primitive_tree(hp), {k: type(v) for k, v in hp.items()}
    assert hp["backbone"] == "alexnet" and hp["input_size"] == 64 and hp["in_channels"] == 3
    from omegaconf import OmegaConf
    assert hp["optimizer"] == OmegaConf.to_container(cfg.optimizer, resolve=True)
    assert hp["optimizer"]["_target_"] == "torch.optim.Adam" and hp["optimizer"]["lr"] == 5e-4
    assert type(hp["optimizer"]) is dict


# --------------------------------------------------------------------------
# label assignment and winner-takes-all (hand-computed codes, output_norm at 224)
# --------------------------------------------------------------------------

S = 224
# two hand-placed labels; with output_norm (Eq. 6) and angle=sincos their codes are
# (x/S, y/S, (sin 0 + 1)/2, (cos 0 + 1)/2, w/S, h/S)
G1 = (56.0, 56.0, 0.0, 56.0, 28.0)          # code (0.25, 0.25, 0.5, 1, 0.25, 0.125)
G2 = (168.0, 168.0, 0.0, 56.0, 28.0)        # code (0.75, 0.75, 0.5, 1, 0.25, 0.125)
E1 = torch.tensor([0.25, 0.25, 0.5, 1.0, 0.25, 0.125])
E2 = torch.tensor([0.75, 0.75, 0.5, 1.0, 0.25, 0.125])
NAN = (float("nan"),) * 5


def _batch(label, *gts):
    return {"grasp": torch.tensor([label]), "gts": torch.tensor([list(gts) + [NAN]])}


def _grad(model, raw, batch):
    raw = raw.clone().requires_grad_(True)
    loss = model.loss(raw, batch)
    loss.backward()
    return float(loss.detach()), raw.grad[0]


@pytest.mark.parametrize("assign", ["random", "nearest"])
def test_nearest_assignment_pulls_only_towards_the_nearer_label(assign):
    model = GraspModule(backbone="alexnet", input_size=S, assign=assign)
    p = torch.tensor([[0.30, 0.30, 0.5, 1.0, 0.25, 0.125]])      # 0.05 from G1 in x and y, far from G2
    # the random label drawn for this step is G2; nearest ignores it and takes G1
    loss, grad = _grad(model, p, _batch(G2, G1, G2))
    target = E1 if assign == "nearest" else E2
    # MSE over the 6 outputs: loss = mean((p - e)^2), d loss / d p = 2 (p - e) / 6
    assert loss == pytest.approx(float(((p[0] - target) ** 2).mean()), rel=1e-6)
    torch.testing.assert_close(grad, 2 * (p[0] - target) / 6)
    if assign == "nearest":
        assert loss == pytest.approx(2 * 0.05 ** 2 / 6, rel=1e-5)
        assert grad[0] > 0 and grad[1] > 0 and torch.all(grad[2:] == 0)   # descent moves x, y down, to G1


def test_winner_takes_all_gradients_by_hand():
    ow, cw = 0.05, 1.0
    model = GraspModule(backbone="alexnet", input_size=S, head={"hypotheses": 2}, others_weight=ow,
                        confidence_weight=cw)
    h0 = torch.tensor([0.70, 0.70, 0.5, 1.0, 0.25, 0.125])     # near G2
    h1 = torch.tensor([0.30, 0.30, 0.5, 1.0, 0.25, 0.125])     # near G1: the winner for label G1
    raw = torch.cat([h0, h1, torch.zeros(2)])[None]           # 2 x 6 rectangle outputs, then 2 logits (0, 0)
    loss, grad = _grad(model, raw, _batch(G1, G1, G2))
    e0, e1 = float(((h0 - E1) ** 2).mean()), float(((h1 - E1) ** 2).mean())
    # winner's loss + ow x the other's + cw x cross-entropy of logits (0, 0) against class 1 (= ln 2)
    assert loss == pytest.approx(e1 + ow * e0 + cw * math.log(2), rel=1e-5)
    torch.testing.assert_close(grad[6:12], 2 * (h1 - E1) / 6)              # the winner: the full gradient
    torch.testing.assert_close(grad[:6], ow * 2 * (h0 - E1) / 6)           # the other: ow of its own
    torch.testing.assert_close(grad[12:], cw * torch.tensor([0.5, -0.5]))  # softmax - one-hot(winner)


def test_nearest_winner_takes_all_picks_the_closest_pair():
    model = GraspModule(backbone="alexnet", input_size=S, head={"hypotheses": 2}, assign="nearest",
                        others_weight=0.0, confidence_weight=0.0)
    h0 = torch.tensor([0.74, 0.74, 0.5, 1.0, 0.25, 0.125])     # 0.01 from G2
    h1 = torch.tensor([0.30, 0.30, 0.5, 1.0, 0.25, 0.125])     # 0.05 from G1
    raw = torch.cat([h0, h1, torch.zeros(2)])[None]
    loss, grad = _grad(model, raw, _batch(G1, G1, G2))
    assert loss == pytest.approx(float(((h0 - E2) ** 2).mean()), rel=1e-5)   # pair (h0, G2) is the closest
    torch.testing.assert_close(grad[:6], 2 * (h0 - E2) / 6)
    assert torch.all(grad[6:] == 0)


def test_hypotheses_are_decoded_in_confidence_order():
    model = GraspModule(backbone="alexnet", input_size=S, head={"hypotheses": 3}).eval()
    codes = torch.stack([E1, E2, E1 * 0 + 0.5])
    raw = torch.cat([codes.flatten(), torch.tensor([0.0, 2.0, -1.0])])[None]
    grasps, scores = model.decode(raw)
    p = torch.softmax(torch.tensor([0.0, 2.0, -1.0]), 0)
    torch.testing.assert_close(scores[0], p[[1, 0, 2]])
    torch.testing.assert_close(grasps[0, 0].double(), torch.tensor(G2, dtype=torch.float64), atol=1e-4, rtol=0)
    torch.testing.assert_close(grasps[0, 1].double(), torch.tensor(G1, dtype=torch.float64), atol=1e-4, rtol=0)
    assert model.topk == [] and GraspModule(backbone="alexnet", head={"hypotheses": 5}).topk == [5]


def test_head_with_hypotheses_and_confidence_heads():
    for kind, extra in (("shared", [(512, 4)]), ("separate", [(64, 512), (512, 4)])):
        head = GraspHead(64, hypotheses=4, confidence=kind).eval()
        lin = [(m.in_features, m.out_features) for m in head.modules() if isinstance(m, nn.Linear)]
        assert lin == [(64, 512), (512, 512), (512, 24)] + extra
        out = head(torch.zeros(2, 64))
        assert out.shape == (2, 4 * 6 + 4)
        rects, logits = head.split(out)
        assert rects.shape == (2, 4, 6) and logits.shape == (2, 4)
        assert torch.all(rects.abs() < 1)                      # the Tanh output applies to the rectangles only
