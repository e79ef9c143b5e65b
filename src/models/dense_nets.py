"""Networks of the dense family: ``(B, C, S, S)`` views -> ``(B, 4, S, S)`` grasp maps.

The four output channels are the maps of :mod:`src.maps` in order: the grasp
quality *logit*, cos 2θ, sin 2θ and the opening width / S. A network is
chosen by ``model/net=<name>`` (``conf/model/net/<name>.yaml``: its name and
options, the ``model.net`` node); the networks trained from scratch are
registered here with :func:`register_dense_net` and take no image backbone
(``backbone=none``), while ``encoder_unet`` is :class:`EncoderUNet`, a U-Net
decoder over the multi-scale features of ``backbone=<image backbone>`` of
:mod:`src.models.backbones` (pretrained, frozen or fine-tuned).

* ``grconvnet`` -- GR-ConvNet's shape (Kumra et al., IROS 2020): a 9x9
  convolution, two stride-2 4x4 convolutions, five residual blocks,
  transposed convolutions back to the input size and four output heads;
  ``channels`` (32 in the paper: about 1.9M parameters) sets the width.
* ``ggcnn`` -- GG-CNN (Morrison et al., RSS 2018): three strided convolutions
  (9x9/3, 5x5/2, 3x3/2) and three transposed ones back, about 62k
  parameters, meant for depth alone (``depth=only1``).
* ``unet`` -- a small U-Net trained from scratch: three stride levels with
  skip connections (``channels`` 32: 0.84M parameters on RGB); ``stem_stride=2``
  runs it at half the input's resolution.

A new network is one registered builder here plus one YAML in ``conf/model/net/``.
"""

from __future__ import annotations

import inspect

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError
from ..utils import Registry
from .backbones import BackboneError, build_backbone, list_backbones

OUT_MAPS = 4
#: ``model.net.name`` of the U-Net decoder over an image backbone; every other network takes no backbone
ENCODER_UNET = "encoder_unet"
#: ``backbone.name`` when there is no image backbone (conf/backbone/none.yaml)
NO_BACKBONE = "none"
#: dense network name -> builder ``fn(in_channels, **options) -> nn.Module``
DENSE_NETS: Registry = Registry("dense network")


def register_dense_net(name: str):
    """Decorator: make a builder ``fn(in_channels, **options) -> nn.Module`` available as a dense network
    trained from scratch (``model/net=<name>``, with ``conf/model/net/<name>.yaml``)."""
    return DENSE_NETS.register(name)


def list_dense_nets() -> list[str]:
    """The networks trained from scratch (``encoder_unet`` aside)."""
    return DENSE_NETS.names()


#: ``model.net.member_batches``: what each of ``model.net.members`` trains on
MEMBER_BATCHES = ("shared", "own")


def net_options(name: str) -> tuple[str, ...]:
    """The options (``model.net.*`` besides ``name``) network ``name`` takes."""
    if name == ENCODER_UNET:
        return ("channels",)
    params = inspect.signature(DENSE_NETS.get_or_raise(name, ConfigError)).parameters.values()
    own = tuple(p.name for p in params if p.name != "in_channels" and p.kind is p.POSITIONAL_OR_KEYWORD)
    return (*own, "members", "member_batches")       # build_dense_net's: that many of it, trained side by side


def build_dense_net(net: dict | str, in_channels: int, backbone: str = NO_BACKBONE, pretrained: bool = False,
                    freeze: bool = False) -> nn.Module:
    """The network of ``model.net`` (``{"name": ..., **options}``, or a bare name): one trained from scratch,
    which takes no backbone, or ``encoder_unet`` over the image backbone ``backbone``. ``members: K`` (any
    network trained from scratch; 1 by default) builds K of them, each from its own draw of the initial weights,
    as one :class:`AveragedNets`, which trains each on the whole batch (``member_batches: shared``) or on its own
    K-th of it (``own``)."""
    spec = {"name": net} if isinstance(net, str) else dict(net)
    name = str(spec.pop("name", None))
    members = spec.pop("members", 1)
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ConfigError(f"model.net.members={members!r}: the number of networks trained side by side and "
                          "averaged must be a whole number >= 1 (1: one network)")
    batches = spec.pop("member_batches", "shared")
    if batches not in MEMBER_BATCHES:
        raise ConfigError(f"model.net.member_batches={batches!r}: choose shared (every member trains on the whole "
                          f"batch) or own (the batch split into model.net.members parts, one per member)")
    if members > 1:
        if name == ENCODER_UNET:
            raise ConfigError(f"model.net.members={members} trains several networks from scratch side by side; "
                              f"model/net={ENCODER_UNET} (over {backbone}) is not supported (its members would "
                              "repeat one frozen encoder): set model.net.members=1, or pick a network trained "
                              f"from scratch ({', '.join(list_dense_nets())})")
        return AveragedNets([build_dense_net({"name": name, **spec}, in_channels, backbone, pretrained, freeze)
                             for _ in range(members)], own_batches=batches == "own")
    choices = f"{', '.join(list_dense_nets())} (from scratch, backbone=none) or {ENCODER_UNET} (over an image backbone)"
    if name != ENCODER_UNET and name not in DENSE_NETS:
        raise ConfigError(f"unknown dense network model.net.name={name!r}; choose model/net= {choices}")
    unknown = sorted(set(spec) - set(net_options(name)))
    if unknown:
        # most often a recipe's option for the network it picked, kept when model/net= swaps the network
        drop = " ".join(f'"~model.net.{k}"' for k in unknown)
        raise ConfigError(f"model.net={name} has no option {', '.join(unknown)}; its options: "
                          f"{', '.join(net_options(name)) or 'none'} (if a recipe set it for its own network, "
                          f"which model/net= swapped: add {drop} to the command line)")
    if name == ENCODER_UNET:
        if backbone == NO_BACKBONE:
            raise ConfigError(f"model/net={ENCODER_UNET} is a decoder over an image backbone, but backbone=none; "
                              f"name one, e.g. backbone=efficientnet_lite0 (image backbones: "
                              f"{', '.join(list_backbones())})")
        return EncoderUNet(backbone, in_channels, pretrained=pretrained, freeze=freeze, **spec)
    if backbone != NO_BACKBONE:
        raise ConfigError(f"model/net={name} is trained from scratch and takes no image backbone, but "
                          f"backbone={backbone}; set backbone=none, or model/net={ENCODER_UNET} for a U-Net decoder "
                          f"over {backbone}'s features")
    return DENSE_NETS[name](in_channels=in_channels, **spec)


class AveragedNets(nn.Module):
    """Several networks of one recipe as one: their raw maps averaged as ``src.models.dense.tta_averaged``
    averages views (quality as logits, the angle as its (cos 2θ, sin 2θ) vector, the width as a number).
    ``model.net.members: K`` trains K of them side by side (``members_forward``: each its own maps and its
    own loss); ``src.evaluate``'s ``ensemble=``: several trainings' networks decoded as one detector.
    ``own_batches`` (``model.net.member_batches: own``): in training, member k sees only the k-th of K equal parts
    of each batch, so the members draw their views independently, as K separate trainings would."""

    def __init__(self, nets, own_batches: bool = False):
        super().__init__()
        self.nets = nn.ModuleList(nets)
        self.own_batches = bool(own_batches)

    def members_forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(K, B, 4, S, S)``: each member's raw maps."""
        return torch.stack([net(x) for net in self.nets])

    def training_forward(self, x: torch.Tensor) -> torch.Tensor:
        """The maps each member is trained on: ``(K, B, 4, S, S)``, every member's on the whole batch; with
        ``own_batches``, ``(B, 4, S, S)``, the k-th K-th of the batch's views through member k only (so each
        view has one member's maps, and the plain per-view loss trains each member on its part alone)."""
        if not self.own_batches:
            return self.members_forward(x)
        k = len(self.nets)
        if x.shape[0] % k:
            raise ConfigError(f"model.net.member_batches=own splits each training batch among the {k} members, but "
                              f"a batch holds {x.shape[0]} views: set data.batch_size to a multiple of {k} (K times "
                              f"one network's batch)")
        return torch.cat([net(part) for net, part in zip(self.nets, x.chunk(k))])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.members_forward(x).mean(0)


def conv_bn(cin: int, cout: int, k: int = 3, stride: int = 1, padding: int | None = None) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2 if padding is None else padding, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class Heads(nn.Module):
    """Four 1-channel output convolutions (quality logit, cos 2θ, sin 2θ, width), concatenated."""

    def __init__(self, channels: int, dropout: float = 0.0, kernel: int = 3):
        super().__init__()
        self.dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.heads = nn.ModuleList(nn.Conv2d(channels, 1, kernel, padding=kernel // 2) for _ in range(OUT_MAPS))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.dropout(x)
        # one convolution with the four kernels stacked: the maps of four 1-channel convolutions (the same
        # parameters and checkpoints), in a third of their forward + backward time on a CPU, where a
        # 1-output convolution leaves most of each vector unused (10 against 31 ms at batch 32, 24 channels,
        # 56 px, channels_last, on a 2-core Zen 2: docs/results.md, "Where a training step goes")
        first = self.heads[0]
        weight = torch.cat([h.weight for h in self.heads])
        bias = torch.cat([h.bias for h in self.heads])
        return F.conv2d(x, weight, bias, first.stride, first.padding)


def _to_size(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``y`` resized to ``x``'s height and width where strides left it off by a few pixels."""
    if y.shape[-2:] != x.shape[-2:]:
        y = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
    return y


# --------------------------------------------------------------------------
# GR-ConvNet
# --------------------------------------------------------------------------

class Residual(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.body = nn.Sequential(nn.Conv2d(channels, channels, 3, 1, 1, bias=False), nn.BatchNorm2d(channels),
                                  nn.ReLU(inplace=True), nn.Conv2d(channels, channels, 3, 1, 1, bias=False),
                                  nn.BatchNorm2d(channels))

    def forward(self, x):
        return F.relu(x + self.body(x))


class GRConvNet(nn.Module):
    def __init__(self, in_channels: int = 4, channels: int = 32, dropout: float = 0.0, residuals: int = 5):
        super().__init__()
        c = int(channels)
        self.down = nn.Sequential(conv_bn(in_channels, c, 9), conv_bn(c, 2 * c, 4, 2, 1), conv_bn(2 * c, 4 * c, 4, 2, 1))
        self.res = nn.Sequential(*(Residual(4 * c) for _ in range(residuals)))
        self.up = nn.Sequential(
            nn.ConvTranspose2d(4 * c, 2 * c, 4, 2, 1, bias=False), nn.BatchNorm2d(2 * c), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(2 * c, c, 4, 2, 1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c, c, 9, 1, 4))
        self.heads = Heads(c, dropout)

    def forward(self, x):
        return self.heads(_to_size(self.up(self.res(self.down(x))), x))


@register_dense_net("grconvnet")
def grconvnet(in_channels: int, channels: int = 32, dropout: float = 0.0) -> nn.Module:
    return GRConvNet(in_channels, channels, dropout)


# --------------------------------------------------------------------------
# GG-CNN
# --------------------------------------------------------------------------

class GGCNN(nn.Module):
    def __init__(self, in_channels: int = 1, filters=(32, 16, 8)):
        super().__init__()
        a, b, c = filters
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, a, 9, 3, 4), nn.ReLU(inplace=True),
            nn.Conv2d(a, b, 5, 2, 2), nn.ReLU(inplace=True),
            nn.Conv2d(b, c, 3, 2, 1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c, c, 3, 2, 1, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c, b, 5, 2, 2, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(b, a, 9, 3, 3, output_padding=0), nn.ReLU(inplace=True))
        self.heads = Heads(a, kernel=3)

    def forward(self, x):
        return self.heads(_to_size(self.net(x), x))


@register_dense_net("ggcnn")
def ggcnn(in_channels: int) -> nn.Module:
    return GGCNN(in_channels)


# --------------------------------------------------------------------------
# U-Nets: from scratch, and over a pretrained encoder
# --------------------------------------------------------------------------

class Up(nn.Module):
    """Upsample ×2, concatenate the skip connection, two convolutions: the first (``fuse_kernel``, 3 or 1)
    mixes the concatenation down to ``cout`` channels, the second is 3x3."""

    def __init__(self, cin: int, skip: int, cout: int, fuse_kernel: int = 3):
        super().__init__()
        self.conv = nn.Sequential(conv_bn(cin + skip, cout, int(fuse_kernel)), conv_bn(cout, cout))

    def forward(self, x, skip):
        x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.conv(torch.cat([x, skip], 1))


class UNet(nn.Module):
    """Three stride levels with skip connections: ``c`` at full, ``2c`` at 1/2, ``4c`` at 1/4, ``8c`` at 1/8.

    ``stem_stride=2`` makes the first convolution strided, so every level works at half the resolution
    (a quarter of the FLOPs) and the maps are upsampled (bilinear) to the input size at the end: grasp
    centres at 2-pixel steps, for four times the views in the same CPU time.

    ``fuse_kernel=1`` makes the first convolution of each decoder level (the one that mixes the upsampled
    map with its skip connection, the widest of the level) 1x1 instead of 3x3: a third fewer FLOPs at
    width 32, the receptive field then grown by the level's second 3x3 convolution."""

    def __init__(self, in_channels: int = 3, channels: int = 32, dropout: float = 0.0, stem_stride: int = 1,
                 fuse_kernel: int = 3):
        super().__init__()
        c = int(channels)
        if int(stem_stride) not in (1, 2):
            raise ConfigError(f"model.net.stem_stride must be 1 or 2, got {stem_stride}")
        if int(fuse_kernel) not in (1, 3):
            raise ConfigError(f"model.net.fuse_kernel must be 1 or 3, got {fuse_kernel}")
        self.enc0 = nn.Sequential(conv_bn(in_channels, c, 3, int(stem_stride)), conv_bn(c, c))
        self.enc1 = nn.Sequential(conv_bn(c, 2 * c, 3, 2), conv_bn(2 * c, 2 * c))
        self.enc2 = nn.Sequential(conv_bn(2 * c, 4 * c, 3, 2), conv_bn(4 * c, 4 * c))
        self.enc3 = nn.Sequential(conv_bn(4 * c, 4 * c, 3, 2), conv_bn(4 * c, 4 * c))
        k = int(fuse_kernel)
        self.up2 = Up(4 * c, 4 * c, 2 * c, k)
        self.up1 = Up(2 * c, 2 * c, c, k)
        self.up0 = Up(c, c, c, k)
        self.heads = Heads(c, dropout)

    def forward(self, x):
        e0 = self.enc0(x)
        e1 = self.enc1(e0)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        return _to_size(self.heads(self.up0(self.up1(self.up2(e3, e2), e1), e0)), x)


@register_dense_net("unet")
def unet(in_channels: int, channels: int = 32, dropout: float = 0.0, stem_stride: int = 1,
         fuse_kernel: int = 3) -> nn.Module:
    return UNet(in_channels, channels, dropout, stem_stride, fuse_kernel)


def stage_outputs(trunk: nn.Module, x: torch.Tensor) -> list[torch.Tensor]:
    """The last feature map at each resolution of an image backbone's trunk, finest first.

    A trunk with a ``stages`` method gives its own; a ``nn.Sequential`` trunk is
    run child by child and the output before each change of resolution is kept.
    """
    if hasattr(trunk, "stages"):
        return list(trunk.stages(x))
    if not isinstance(trunk, nn.Sequential):
        raise BackboneError(f"cannot read multi-scale features of a {type(trunk).__name__} trunk")
    outs: list[torch.Tensor] = []
    for child in trunk:
        x = child(x)
        if outs and outs[-1].shape[-2:] == x.shape[-2:]:
            outs[-1] = x
        else:
            outs.append(x)
    return outs


class EncoderUNet(nn.Module):
    """A U-Net decoder over an image backbone's multi-scale features (``freeze``: the encoder is fixed
    and kept in eval mode; its parameters are ``encoder.*``, the decoder's the rest)."""

    def __init__(self, backbone: str, in_channels: int = 3, pretrained: bool = True, freeze: bool = True,
                 channels: int = 32, levels: int = 4):
        super().__init__()
        module, _ = build_backbone(backbone, pretrained, "global", 1, in_channels)
        self.encoder = module[0]                 # the trunk, before pooling and flattening
        self.freeze = bool(freeze)
        if self.freeze:
            self.encoder.requires_grad_(False)
        with torch.no_grad():
            was = self.encoder.training
            self.encoder.eval()
            probe = stage_outputs(self.encoder, torch.zeros(1, in_channels, 64, 64))
            self.encoder.train(was)
        self.levels = min(int(levels), len(probe))
        chans = [p.shape[1] for p in probe][:self.levels]
        c = int(channels)
        widths = [c * 2 ** i for i in range(self.levels)]
        self.stem = nn.Sequential(conv_bn(in_channels, c), conv_bn(c, c))       # full resolution
        self.lateral = nn.ModuleList(nn.Conv2d(ch, w, 1) for ch, w in zip(chans, widths))
        self.ups = nn.ModuleList(Up(widths[i + 1], widths[i], widths[i]) for i in range(self.levels - 1))
        self.final = Up(widths[0], c, c)
        self.heads = Heads(c)

    def train(self, mode: bool = True):
        super().train(mode)
        if self.freeze:
            self.encoder.eval()
        return self

    def forward(self, x):
        grad = torch.no_grad() if self.freeze else torch.enable_grad() if torch.is_grad_enabled() \
            else torch.no_grad()
        with grad:
            feats = stage_outputs(self.encoder, x)[:self.levels]
        feats = [lat(f.float()) for lat, f in zip(self.lateral, feats)]
        y = feats[-1]
        for i in range(self.levels - 2, -1, -1):
            y = self.ups[i](y, feats[i])
        return self.heads(self.final(y, self.stem(x)))
