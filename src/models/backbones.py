"""Backbone registry: name -> builder returning ``(feature module, feature size)``.

A builder takes ``pretrained``, ``pool`` and ``pool_size`` and returns the
network with its ImageNet classifier removed, as the paper did, plus the
length of the flat feature vector it produces for a 224 x 224 input.

``pool`` chooses what happens between the last convolution and the head:

* ``native``: whatever the torchvision model does before its classifier
  (AlexNet: 6x6 average pool, 256*6*6 = 9216; VGG19-BN: 7x7, 512*7*7 = 25088;
  ResNet50: global average, 2048);
* ``spatial``: adaptive average pooling to ``pool_size x pool_size``, then
  flatten, which keeps *where* things are;
* ``global``: global average pooling, which keeps only *what* is there.

Add a backbone with::

    @register_backbone("my_net")
    def my_net(pretrained: bool, pool: str, pool_size: int):
        trunk = ...                      # (B, 3, H, W) -> (B, C, h, w)
        return pooled(trunk, C, native=None, pool=pool, pool_size=pool_size)
"""

from __future__ import annotations

import os

import torch
import torchvision
from torch import nn

from . import efficientnet_lite  # noqa: F401  (registers efficientnet_lite0)
from .backbone_api import REGISTRY, POOLS, BackboneError, pooled, register_backbone  # noqa: F401  (the public API)

def list_backbones() -> list[str]:
    return REGISTRY.names()


def build_backbone(name: str, pretrained: bool = False, pool: str = "native",
                   pool_size: int = 4, in_channels: int = 3) -> tuple[nn.Module, int]:
    """Build a registered backbone. ``in_channels=4`` widens its first convolution (RGB-D)."""
    builder = REGISTRY.get_or_raise(name, BackboneError)
    if pool not in POOLS:
        raise BackboneError(f"unknown backbone.pool {pool!r}; choose one of {', '.join(POOLS)}")
    if pool == "spatial" and int(pool_size) < 1:
        raise BackboneError(f"backbone.pool_size must be >= 1 for pool=spatial, got {pool_size}")
    module, dim = builder(pretrained=pretrained, pool=pool, pool_size=int(pool_size))
    if in_channels != 3:
        widen_first_conv(module, in_channels)
    return module, dim


def widen_first_conv(module: nn.Module, in_channels: int) -> None:
    """Give the first convolution ``in_channels`` inputs (RGB-D needs 4).

    The RGB filters are kept; each extra input channel's filter is the mean
    of the RGB filters, so a pretrained net sees depth as one more
    intensity-like channel instead of noise.
    """
    for parent in module.modules():
        for child_name, child in parent.named_children():
            if isinstance(child, nn.Conv2d):
                if child.in_channels == in_channels:
                    return
                new = nn.Conv2d(in_channels, child.out_channels, child.kernel_size, child.stride,
                                child.padding, child.dilation, child.groups, child.bias is not None,
                                child.padding_mode)
                with torch.no_grad():
                    w = child.weight
                    keep = min(w.shape[1], in_channels)
                    new.weight[:, :keep] = w[:, :keep]
                    new.weight[:, keep:] = w.mean(1, keepdim=True)
                    if child.bias is not None:
                        new.bias.copy_(child.bias)
                setattr(parent, child_name, new)
                return
    raise BackboneError("backbone has no Conv2d to widen for extra input channels")


# --------------------------------------------------------------------------
# torchvision backbones
# --------------------------------------------------------------------------

def _torchvision(arch: str, pretrained: bool) -> nn.Module:
    """A torchvision model with its default ImageNet weights, or random ones.

    Weights come through torchvision's own cache (``$TORCH_HOME/hub/checkpoints``).
    Offline, a missing file fails here, before any data work, and says where
    to put it.
    """
    if not pretrained:
        return torchvision.models.get_model(arch, weights=None)
    weights = torchvision.models.get_model_weights(arch).DEFAULT
    target = os.path.join(torch.hub.get_dir(), "checkpoints", os.path.basename(weights.url))
    try:
        return torchvision.models.get_model(arch, weights=weights)
    except Exception as exc:  # network errors come in many types
        raise BackboneError(
            f"could not load ImageNet weights for {arch} ({type(exc).__name__}: {exc}). "
            f"Download {weights.url} and place it at {target}, "
            f"or train from random weights with backbone.pretrained=false"
        ) from exc


def _random_features(arch: str) -> nn.Module:
    """``features`` of torchvision's ``arch`` (AlexNet or VGG) with random weights, the ImageNet classifier never
    initialised: it is dropped, and its 58M (AlexNet) or 124M (VGG19-BN) weights took 0.5 s and 2.4 s to draw on
    a 2-core CPU, at every build (each test's model, each reload of a checkpoint). The model is built on the
    ``meta`` device (no memory, no draws), then ``features`` alone gets memory and torchvision's initialisation
    for ``arch``: PyTorch's default for AlexNet, which draws in construction order and so gives, for a seed, the
    very weights ``get_model(arch, weights=None).features`` has; VGG's own rule (He-normal fan-out convolutions,
    zero biases, BatchNorm 1 and 0), in distribution (its classifier's draws came before the convolutions'
    redraw there)."""
    with torch.device("meta"):
        model = torchvision.models.get_model(arch, weights=None)
    features = model.features.to_empty(device="cpu")
    for module in features.modules():
        if isinstance(module, (nn.Conv2d, nn.BatchNorm2d)):
            module.reset_parameters()
    if arch.startswith("vgg"):      # torchvision.models.VGG.__init__ with init_weights=True
        for module in features.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
                if module.bias is not None:
                    nn.init.constant_(module.bias, 0)
    return features


@register_backbone("alexnet")
def alexnet(pretrained: bool, pool: str, pool_size: int):
    features = _torchvision("alexnet", True).features if pretrained else _random_features("alexnet")
    return pooled(features, 256, 6, pool, pool_size)


@register_backbone("vgg19_bn")
def vgg19_bn(pretrained: bool, pool: str, pool_size: int):
    features = _torchvision("vgg19_bn", True).features if pretrained else _random_features("vgg19_bn")
    return pooled(features, 512, 7, pool, pool_size)


def _resnet(arch: str, channels: int, pretrained: bool, pool: str, pool_size: int):
    m = _torchvision(arch, pretrained)
    trunk = nn.Sequential(m.conv1, m.bn1, m.relu, m.maxpool, m.layer1, m.layer2, m.layer3, m.layer4)
    return pooled(trunk, channels, None, pool, pool_size)


@register_backbone("resnet50")
def resnet50(pretrained: bool, pool: str, pool_size: int):
    return _resnet("resnet50", 2048, pretrained, pool, pool_size)


@register_backbone("resnet18")
def resnet18(pretrained: bool, pool: str, pool_size: int):
    return _resnet("resnet18", 512, pretrained, pool, pool_size)


@register_backbone("mobilenet_v3_large")
def mobilenet_v3_large(pretrained: bool, pool: str, pool_size: int):
    m = _torchvision("mobilenet_v3_large", pretrained)
    return pooled(m.features, 960, None, pool, pool_size)


@register_backbone("efficientnet_b0")
def efficientnet_b0(pretrained: bool, pool: str, pool_size: int):
    m = _torchvision("efficientnet_b0", pretrained)
    return pooled(m.features, 1280, None, pool, pool_size)


@register_backbone("convnext_tiny")
def convnext_tiny(pretrained: bool, pool: str, pool_size: int):
    m = _torchvision("convnext_tiny", pretrained)
    # the classifier is LayerNorm2d -> Flatten -> Linear: keep its norm, drop the Linear
    return pooled(m.features, 768, None, pool, pool_size, post=m.classifier[0])
