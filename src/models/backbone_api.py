"""The backbone registry's API, which the registry (:mod:`.backbones`) and every module that registers a
backbone (:mod:`.efficientnet_lite`) import: so neither imports the other's internals, and the import graph
has no cycle (torchvision's ``_api.py`` pattern)."""

from __future__ import annotations

from torch import nn

from ..errors import ConfigError
from ..utils import Registry

POOLS = ("native", "spatial", "global")

#: backbone name -> builder ``fn(pretrained, pool, pool_size) -> (module, feature size)``
REGISTRY: Registry = Registry("backbone")


class BackboneError(ConfigError):
    """A backbone that cannot be built as configured (unknown name, missing weights)."""


def register_backbone(name: str):
    """Decorator: make a builder available as ``backbone=<name>``."""
    return REGISTRY.register(name)


def pooled(trunk: nn.Module, channels: int, native: int | None, pool: str, pool_size: int,
           post: nn.Module | None = None) -> tuple[nn.Module, int]:
    """Trunk -> pooling -> (post) -> flatten, and the resulting feature size.

    ``native`` is the model's own pooled grid side (6 for AlexNet, 7 for VGG),
    or ``None`` when the model pools globally.
    """
    side = {"native": native, "spatial": pool_size, "global": None}[pool]
    layers = [trunk, nn.AdaptiveAvgPool2d(side or 1)]
    if post is not None:
        layers.append(post)
    layers.append(nn.Flatten(1))
    return nn.Sequential(*layers), channels * (side or 1) ** 2
