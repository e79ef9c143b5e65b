"""The dense family: a network predicts grasp maps over the whole view, read out at their peaks.

``model=dense`` with ``model/net=unet | grconvnet | ggcnn`` (trained from
scratch, no image backbone) or ``model/net=encoder_unet backbone=<image
backbone>`` (a U-Net decoder over its pretrained encoder, frozen with
``backbone.freeze=true`` or fine-tuned); :mod:`src.models.dense_nets`.
The data pipeline, views, depth placements, metric and tools are the
regressor's; only the head, the loss and the decoding differ:

* **targets** are rasterised from the batch's view positives (``gts``) by
  :func:`src.maps.rasterise`, after the view's warp, so maps and rectangles
  cannot disagree;
* **loss**: binary cross-entropy of the quality logits (``quality_loss=bce``;
  or ``mse`` / ``smooth_l1`` on the quality itself, as GR-ConvNet does), plus
  ``loss`` (``mse`` | ``smooth_l1``) on cos 2θ, sin 2θ and width, on the
  grasp pixels only with ``masked=true`` (elsewhere they mean nothing) or on
  every pixel; each of the three (quality, angle, width) times its
  ``loss_weights`` entry (1 each by default);
* **decoding**: :func:`src.maps.decode_maps` (smoothing, peaks by non-maximum
  suppression, ``peaks`` rectangles, the jaw size by ``jaw_rule``: ``data``,
  the default, measures the median jaw / opening ratio of the training labels
  when fitting starts and keeps it with the weights), mapped
  back to image pixels through the inverse view like the regressor's.
"""

from __future__ import annotations

import copy
import logging
import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..data.view import View
from ..data.viewops import minmax
from ..errors import ConfigError
from ..maps import JAW_RULES, QUALITY_SHAPES, RANKS, decode_maps, quality_at, ranking_quality, rasterise
from .dense_nets import (ENCODER_UNET, NO_BACKBONE, AveragedNets, EncoderUNet, build_dense_net, list_dense_nets,
                         net_options)
from .family import GraspModel, constructor_args, register_family

log = logging.getLogger(__name__)

QUALITY_LOSSES = ("bce", "mse", "smooth_l1")
MAP_LOSSES = {"mse": F.mse_loss, "smooth_l1": F.smooth_l1_loss}
DECODE_DEFAULTS = {"peaks": 5, "sigma": 2.0, "min_distance": 4, "threshold": 0.1, "jaw_rule": "data",
                   "jaw_value": 0.5, "mask_no_data": False, "tta": "none", "angle_sigma": 0.0, "rank": "smoothed"}
#: test-time augmentation (``decode.tta``): the views besides the plain one, each as (quarter turns, mirrored
#: left-right first[, turned by 45 degrees before]), whose maps are put back (:func:`put_back`) and averaged.
#: flip2's second view, a left-right mirror turned a half turn, is the up-down mirror; d4 is the square's eight
#: symmetries; rot8 the eight 45-degree turns the rotation augmentation trains on (:func:`diagonal_turn`)
TTA_VIEWS = {"none": (), "flip": ((0, True),), "flip2": ((0, True), (2, True)),
             "rot4": ((1, False), (2, False), (3, False)),
             "rot8": ((1, False), (2, False), (3, False), (0, False, True), (1, False, True), (2, False, True),
                      (3, False, True)),
             "d4": ((1, False), (2, False), (3, False), (0, True), (1, True), (2, True), (3, True))}
#: jaw rules of the model: those of src.maps, and ``data``: the ratio h / w measured on the training labels
DENSE_JAW_RULES = (*JAW_RULES, "data")
#: the weights of the losses (model.loss_weights): 1 each for the three maps is the plain sum GG-CNN and GR-ConvNet
#: train with; ``rank`` (0: off) weighs the view's quality map as one distribution over its pixels against the
#: target's (:func:`rank_loss`)
LOSS_WEIGHT_DEFAULTS = {"quality": 1.0, "angle": 1.0, "width": 1.0, "rank": 0.0}


@register_family("dense")
class DenseGraspModule(GraspModel):
    checkpoint_prefixes = ("net.",)

    def __init__(self, net: dict | str | None = None, backbone: str = NO_BACKBONE, pretrained: bool = False,
                 freeze: bool = False, quality_loss: str = "bce", loss: str = "mse", masked: bool = True,
                 quality_fraction: float = 1 / 3, quality_shape: str = "box", quality_union: float = 0.0,
                 loss_weights: dict | None = None, decode: dict | None = None, **shared):
        """The dense family's own arguments; ``shared``: every family's (:data:`~.family.SHARED_DEFAULTS`)."""
        own = constructor_args(locals())
        if quality_loss not in QUALITY_LOSSES:
            raise ConfigError(f"unknown model.quality_loss {quality_loss!r}; choose one of {', '.join(QUALITY_LOSSES)}")
        if loss not in MAP_LOSSES:
            raise ConfigError(f"unknown model.loss {loss!r}; choose one of {', '.join(MAP_LOSSES)}")
        if not 0 < quality_fraction <= 1:
            raise ConfigError(f"model.quality_fraction must be in (0, 1], got {quality_fraction}")
        if quality_shape not in QUALITY_SHAPES:
            raise ConfigError(f"unknown model.quality_shape {quality_shape!r}; choose one of {', '.join(QUALITY_SHAPES)}")
        if not 0 <= quality_union <= 1:
            raise ConfigError(f"model.quality_union must be in [0, 1] (0: the labels' maximum; p > 0: each label a "
                              f"chance p, combined as a union), got {quality_union}")
        decode = checked_decode({**DECODE_DEFAULTS, **(decode or {})})
        loss_weights = checked_loss_weights({**LOSS_WEIGHT_DEFAULTS, **(loss_weights or {})})
        preprocessing = shared.get("preprocessing")
        view = View.from_dict(preprocessing) if preprocessing is not None else View()
        net = {"name": net} if isinstance(net, str) else dict(net or {"name": "unet"})
        super().__init__(own, shared, int(decode["peaks"]), net=net, decode=decode, loss_weights=loss_weights,
                         preprocessing=view.to_dict())
        self.net = build_dense_net(net, view.in_channels, backbone, pretrained=pretrained, freeze=freeze)
        if self.channels_last:
            self.net.to(memory_format=torch.channels_last)
        self.map_loss = MAP_LOSSES[loss]
        # the jaw / opening ratio of jaw_rule=data, measured on the training labels when fitting starts
        # (saved with the weights); jaw_value until then
        self.register_buffer("jaw_ratio", torch.tensor(float(decode["jaw_value"])))

    @property
    def loss_term_names(self) -> tuple[str, ...]:
        """The loss's terms, logged as ``train/loss_quality``, ...: quality, angle and width, and ``rank`` when its
        weight is above 0 (a term the loss does not use is neither computed nor logged)."""
        return tuple(k for k in LOSS_WEIGHT_DEFAULTS if k != "rank" or self.hparams.loss_weights["rank"])

    # ------------------------------------------------------------- forward
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 4, S, S)`` raw maps: quality logit (or value), cos 2θ, sin 2θ, width / S; with
        ``decode.mask_no_data`` no quality where the view holds no data (:func:`no_data_pixels`)."""
        if self.channels_last and x.dim() == 4:
            x = x.contiguous(memory_format=torch.channels_last)
        tta = () if self.training else TTA_VIEWS[self.hparams.decode.get("tta", "none")]
        with self.autocast_context(x.device):
            if self.training and isinstance(self.net, AveragedNets):
                out = self.net.training_forward(x)      # each member is trained on its own maps
            else:
                out = tta_averaged(self.net, x, tta)
        out = out.float().contiguous()
        if self.hparams.decode.get("mask_no_data", False):
            out = mask_no_data(out, x, self.hparams.quality_loss)
        return out

    def maps(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw outputs -> the maps of :mod:`src.maps` (quality in [0, 1])."""
        return maps_of(raw, self.hparams.quality_loss)

    def decode(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return decode_maps(self.maps(raw), **_decode_args(self.hparams.decode, float(self.jaw_ratio)))

    def label_quality(self, raw: torch.Tensor, gts: torch.Tensor) -> torch.Tensor:
        """``(B,)``: the highest quality the decoding ranks by (``decode.rank``'s map) at any of each view's
        ground-truth centres (``gts``: ``B x G x 5`` view pixels, NaN-padded), to set beside the top peak's
        score (``src.evaluate``'s near ties: a failure whose labelled place the network rated about as high)."""
        args = _decode_args(self.hparams.decode, float(self.jaw_ratio))
        return quality_at(ranking_quality(self.maps(raw), args["sigma"], args["rank"]), gts[..., :2].float())

    def fit_to_training_labels(self, grasps) -> None:
        """``decode.jaw_rule=data``: the jaw ratio is the training labels' median h / w."""
        if self.hparams.decode["jaw_rule"] != "data":
            return
        if grasps is None:
            log.warning("jaw_rule=data: fitting without a datamodule, so no training labels to measure the jaw "
                        "ratio on; jaw = %.3f x opening (model.decode.jaw_value)", float(self.jaw_ratio))
            return
        labels = grasps()
        if not labels:
            return
        g = np.concatenate([np.asarray(p).reshape(-1, 5) for p in labels])
        g = g[np.isfinite(g).all(1) & (g[:, 3] > 0)]
        if len(g):
            self.jaw_ratio.fill_(float(np.median(g[:, 4] / g[:, 3])))
            log.info("jaw_rule=data: jaw = %.3f x opening (the median of %d training labels)",
                     float(self.jaw_ratio), len(g))

    @classmethod
    def upgrade_hparams(cls, hp: dict) -> dict:
        # before model.net (model/net=...), the network was named by `backbone` and its options were top-level
        # (`channels`, `dropout`, `stem_stride`): backbone=unet -> net unet, backbone none; backbone=<image
        # backbone> -> net encoder_unet over it
        hp = dict(hp)
        if "net" in hp:
            return hp
        old = {k: hp.pop(k) for k in ("channels", "dropout", "stem_stride") if k in hp}
        name = str(hp.get("backbone", "grconvnet"))      # the constructor's default then
        if name in list_dense_nets():
            hp["backbone"] = NO_BACKBONE
        else:
            name = ENCODER_UNET
        hp["net"] = {"name": name, **{k: v for k, v in old.items() if k in net_options(name)}}
        return hp

    @classmethod
    def upgrade_state_dict(cls, state: dict, hp: dict) -> dict:
        # checkpoints written before jaw_rule=data had no measured ratio: their decoding used jaw_value
        if "jaw_ratio" not in state:
            state = {**state, "jaw_ratio": torch.tensor(float((hp.get("decode") or {}).get("jaw_value", 0.5)))}
        return state

    def encoder_frozen(self) -> tuple[bool, str]:
        if not isinstance(self.net, EncoderUNet):
            return False, f"model/net={self.hparams.net['name']} is trained from scratch (no frozen encoder)"
        if not self.net.freeze:
            return False, "the encoder is fine-tuned (backbone.freeze=false)"
        # frozen, but the decoder also reads the view itself (its full-resolution stem), so the views of a
        # training step cannot be replaced by cached features
        return False, f"model/net={ENCODER_UNET} reads the view beside its encoder's features"

    def set_decode(self, **settings) -> None:
        decode = checked_decode({**self.hparams.decode, **settings})
        if int(decode["peaks"]) != self.hypotheses:
            raise ConfigError("decode.peaks is fixed by the checkpoint's metrics; change the other decode settings")
        self.hparams.decode = decode

    def display_maps(self, raw: torch.Tensor) -> torch.Tensor:
        return self.maps(raw)[:, 0]

    # ---------------------------------------------------------------- loss
    def _loss_maps(self, raw: torch.Tensor, t: dict):
        """Per view: the quality loss ``(B,)``; per pixel: the angle and width losses ``(B, S, S)``, the
        pixels' weight (the grasp pixels when masked, each by the labels' maximum there: 1 for the box shape,
        the target quality itself without ``quality_union``) and its sum per view; ``t``: the view's targets
        (:meth:`_targets`)."""
        hp = self.hparams
        raw = raw.float()
        q = t["quality"]
        if hp.quality_loss == "bce":
            lq = F.binary_cross_entropy_with_logits(raw[:, 0], q, reduction="none")
        else:
            lq = MAP_LOSSES[hp.quality_loss](raw[:, 0], q, reduction="none")
        weight = t["weight"] if hp.masked else torch.ones_like(q)
        angle = self.map_loss(raw[:, 1], t["cos2"], reduction="none") + self.map_loss(raw[:, 2], t["sin2"],
                                                                                      reduction="none")
        width = self.map_loss(raw[:, 3], t["width"], reduction="none")
        return lq.flatten(1).mean(1), angle, width, weight, weight.flatten(1).sum(1).clamp(min=1.0)

    def _targets(self, gts: torch.Tensor, size: int) -> dict:
        hp = self.hparams
        return rasterise(gts, size, hp.quality_fraction, hp.quality_shape, hp.quality_union)

    def per_sample_loss(self, raw: torch.Tensor, gts: torch.Tensor) -> torch.Tensor:
        """``(B,)``: the quality loss plus the angle (cos 2θ and sin 2θ) and width losses of each view, each
        times its ``loss_weights`` entry."""
        return self._loss_and_terms(raw, gts, terms=False)[0]

    def _loss_and_terms(self, raw: torch.Tensor, gts: torch.Tensor, terms: bool, t: dict | None = None):
        if raw.dim() == 5:
            # the members of model.net.members, trained side by side: each one's loss against the same maps,
            # averaged (the members share no weights, so each one's gradient is its own loss's over K, a scale
            # Adam's steps do not depend on)
            t = self._targets(gts, raw.shape[-1])
            parts = [self._loss_and_terms(r, gts, terms, t) for r in raw]
            loss = torch.stack([p[0] for p in parts]).mean(0)
            return loss, {k: torch.stack([p[1][k] for p in parts]).mean(0) for k in parts[0][1]}
        w = self.hparams.loss_weights       # the defaults filled in (__init__)
        if t is None:
            t = self._targets(gts, raw.shape[-1])
        lq, angle, width, weight, norm = self._loss_maps(raw, t)
        rest = w["angle"] * angle + w["width"] * width
        loss = w["quality"] * lq + (rest * weight).flatten(1).sum(1) / norm
        # the ranking term only where it weighs: computed and logged then, neither at weight 0
        ranked = rank_loss(raw[:, 0].float(), t["quality"]) if w["rank"] else None
        if ranked is not None:
            loss = loss + w["rank"] * ranked
        if not terms:
            return loss, {}
        with torch.no_grad():
            out = {"quality": lq, "angle": (angle * weight).flatten(1).sum(1) / norm,
                   "width": (width * weight).flatten(1).sum(1) / norm}
            return loss, out if ranked is None else {**out, "rank": ranked.detach()}

    def loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        return self.per_sample_loss(raw, batch["gts"]).mean()

    def eval_loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        return self.per_sample_loss(raw, batch["gts"])

    def eval_loss_and_terms(self, raw: torch.Tensor, batch: dict) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return self._loss_and_terms(raw, batch["gts"], terms=True)

    # ----------------------------------------------------------- optimiser
    def encoder_and_rest(self):
        net = self.net
        if isinstance(net, EncoderUNet):
            decoder = [p for n, p in net.named_parameters() if not n.startswith("encoder.")]
            return net.encoder, decoder, bool(net.freeze)
        return None, list(net.parameters()), True

    # -------------------------------------------------------------- export
    def export_parts(self) -> tuple[nn.Module, nn.Module]:
        net = copy.deepcopy(self.net).eval().float().to(memory_format=torch.contiguous_format)
        if TTA_VIEWS[self.hparams.decode.get("tta", "none")]:
            net = _TTAveraged(net, TTA_VIEWS[self.hparams.decode["tta"]])
        if self.hparams.decode.get("mask_no_data", False):
            net = _MaskNoData(net, self.hparams.quality_loss)
        return net, _Decode(self.hparams.quality_loss, _decode_args(self.hparams.decode, float(self.jaw_ratio)))


def quarter_turns(x: torch.Tensor, k: int) -> torch.Tensor:
    """``x`` turned by ``k`` quarter turns in its last two dims, as ``torch.rot90(x, k, (-2, -1))``
    (counter-clockwise on screen: the pixel at column c, row r goes to column r, row S - 1 - c), written
    as transposes and flips so that ONNX export takes it."""
    for _ in range(k % 4):
        x = x.transpose(-2, -1).flip(-2)
    return x


def diagonal_turn(x: torch.Tensor, sign: float, fill: float = 0.0) -> torch.Tensor:
    """``x`` (``B x C x S x S``) turned about its centre by ``sign`` · 45°, counter-clockwise on screen for
    ``sign = 1`` as :func:`quarter_turns` (the pixel at centred ``(x, y)`` goes to ``(x cos φ + y sin φ,
    −x sin φ + y cos φ)``, y down), resampled bilinear; what comes from outside the square is ``fill``. Its
    sampling grid is built from the input's own size with plain tensor operations, so that ONNX export
    takes it (no ``affine_grid``)."""
    s = x.shape[-1]
    c = math.sqrt(0.5)
    u = (torch.arange(s, dtype=x.dtype, device=x.device) * 2 + 1) / s - 1       # pixel centres, align_corners=False
    gx, gy = u[None, :].expand(s, s), u[:, None].expand(s, s)
    # the output pixel (x', y') reads the input at the inverse turn: (x' cos φ − y' sin φ, x' sin φ + y' cos φ)
    grid = torch.stack([c * gx - sign * c * gy, sign * c * gx + c * gy], -1)
    grid = grid.unsqueeze(0).expand(x.shape[0], s, s, 2)
    out = F.grid_sample(x - fill, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return out + fill


def tta_view(x: torch.Tensor, turns: int, mirror: bool, diagonal: bool = False) -> torch.Tensor:
    """A square view under one symmetry of the square: mirrored left-right (when ``mirror``), then turned
    by ``turns`` quarter turns (:func:`quarter_turns`). ``diagonal``: turned by 45° first (:func:`diagonal_turn`),
    as the rotation augmentation turns a training view, the corners it brings in black (-1 in every channel,
    what a black border is after Eq. 4) and each channel scaled to [-1, 1] again (Eq. 4, as a training view is
    after its warp)."""
    if diagonal:
        x = minmax(diagonal_turn(x, 1.0, fill=-1.0))
    return quarter_turns(x.flip(-1) if mirror else x, turns)


def put_back(raw: torch.Tensor, turns: int, mirror: bool, diagonal: bool = False) -> torch.Tensor:
    """The raw maps of :func:`tta_view` ``(x, turns, mirror, diagonal)``, put back in the view's frame: turned
    back, un-mirrored, and the angle mapped back. A mirror turns θ into -θ (sin 2θ negated, cos 2θ even); a
    quarter turn adds ±90° to θ, so 180° to 2θ, and negates both cos 2θ and sin 2θ whichever its direction;
    quality and width are scalars and keep their values. ``diagonal``: then turned back by 45° (resampled, what
    lay outside the turned square 0) and 2θ turned back by 90°; :func:`tta_averaged` weighs such maps by
    :func:`diagonal_coverage`."""
    out = quarter_turns(raw, -turns)
    if mirror:
        out = out.flip(-1)
    odd = turns % 2 == 1
    cos_sign, sin_sign = (-1.0 if odd else 1.0), (-1.0 if odd != bool(mirror) else 1.0)
    if cos_sign != 1.0 or sin_sign != 1.0:
        out = torch.cat([out[:, :1], cos_sign * out[:, 1:2], sin_sign * out[:, 2:3], out[:, 3:]], 1)
    if diagonal:
        # a view turned by φ = 45° holds a grasp at θ − φ (its direction turns with its pixels), so the view's θ
        # is θ' + φ and 2θ = 2θ' + 90°: (cos 2θ, sin 2θ) = (−sin 2θ', cos 2θ')
        out = diagonal_turn(out, -1.0)
        out = torch.cat([out[:, :1], -out[:, 2:3], out[:, 1:2], out[:, 3:]], 1)
    return out


def diagonal_coverage(x: torch.Tensor) -> torch.Tensor:
    """``1 x 1 x S x S``: how much of each pixel of an ``S``-square view a 45°-turned view, turned back, covers
    (1 inside the turned square, 0 at the view's corners, which it never saw; bilinear in between)."""
    s = x.shape[-1]
    return diagonal_turn(diagonal_turn(x.new_ones(1, 1, s, s), 1.0), -1.0).clamp(0, 1)


def tta_averaged(net: nn.Module, x: torch.Tensor, views: tuple = ()) -> torch.Tensor:
    """``net(x)``, averaged with its outputs on each of ``views`` (``(turns, mirror[, diagonal])``, put back
    by :func:`put_back`): test-time augmentation. Quality is averaged as logits, the angle as its
    (cos 2θ, sin 2θ) vector, the width as a number; a 45°-turned view's maps count at each pixel by how much of
    it the turned view saw (:func:`diagonal_coverage`), so the view's corners are the other views' mean. The
    view and its transformed copies go through the network as one batch (one forward; in eval mode each
    image's maps do not depend on the others')."""
    if not views:
        return net(x)
    raws = net(torch.cat([x, *(tta_view(x, *v) for v in views)])).chunk(1 + len(views))
    out, weight = raws[0], 1.0
    cover = diagonal_coverage(x) if any(len(v) > 2 and v[2] for v in views) else None
    for raw, v in zip(raws[1:], views):
        back = put_back(raw, *v)
        if len(v) > 2 and v[2]:
            out, weight = out + cover * back, weight + cover
        else:
            out, weight = out + back, weight + 1.0
    return out / weight


class _TTAveraged(nn.Module):
    """The network under :func:`tta_averaged` (what ``forward`` does with ``decode.tta``, for export)."""

    def __init__(self, net: nn.Module, views: tuple):
        super().__init__()
        self.net, self.views = net, tuple(views)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tta_averaged(self.net, x, self.views)      # traced by export: chunk by count keeps the batch free


def no_data_pixels(x: torch.Tensor) -> torch.Tensor:
    """``(B, S, S)``: the view's pixels that hold no data, every channel exactly -1.

    A black border (``view.border=constant``) or the black wedge of a rotated crop is 0 in every
    plane, RGB and depth alike, and Eq. 4's min-max maps 0 to exactly -1 wherever 0 is the channel's
    minimum, as it is for such an image. A real pixel at every channel's own minimum at once is rare."""
    return (x == -1).all(1)


def mask_no_data(raw: torch.Tensor, x: torch.Tensor, quality_loss: str) -> torch.Tensor:
    """``raw`` with no grasp quality where the view ``x`` holds no data (a logit of -30 for BCE, 0 else):
    the quality map's peak can never sit on a black border, which the network never saw labelled."""
    off = -30.0 if quality_loss == "bce" else 0.0
    q = raw[..., :1, :, :]          # raw may be (B, 4, S, S) or the members' (K, B, 4, S, S)
    q = torch.where(no_data_pixels(x)[:, None], torch.full_like(q, off), q)
    return torch.cat([q, raw[..., 1:, :, :]], -3)


class _MaskNoData(nn.Module):
    """The network, then :func:`mask_no_data` (what ``forward`` does, for export)."""

    def __init__(self, net: nn.Module, quality_loss: str):
        super().__init__()
        self.net, self.quality_loss = net, str(quality_loss)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return mask_no_data(self.net(x), x, self.quality_loss)


def rank_loss(quality: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``(B,)``: each view's quality map ``(B, S, S)``, as logits of one distribution over its pixels (a softmax),
    against the target quality normalised to a distribution: their KL divergence, ``Σ t (log t − log softmax)``,
    0 when the map ranks the pixels as the labels weigh them. Where BCE judges each pixel alone, this judges
    the pixels against each other, as top-1 does (the highest peak wins); a view without labels adds 0."""
    z = quality.flatten(1)
    mass = target.flatten(1).sum(1, keepdim=True)
    p = target.flatten(1) / mass.clamp(min=1e-12)
    logp = torch.log(p.clamp(min=1e-30))
    kl = (p * (logp - torch.log_softmax(z, 1))).sum(1)
    return torch.where(mass[:, 0] > 0, kl, torch.zeros_like(kl))


def checked_loss_weights(weights: dict) -> dict:
    """``model.loss_weights``, checked: the known keys, each a finite number >= 0, not all 0."""
    unknown = sorted(set(weights) - set(LOSS_WEIGHT_DEFAULTS))
    if unknown:
        raise ConfigError(f"unknown model.loss_weights key(s) {', '.join(unknown)}; known: "
                          f"{', '.join(LOSS_WEIGHT_DEFAULTS)}")
    out = {}
    for k, v in weights.items():
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            raise ConfigError(f"model.loss_weights.{k} must be a number, got {v!r}") from None
        if not math.isfinite(out[k]) or out[k] < 0:
            raise ConfigError(f"model.loss_weights.{k} must be a finite number >= 0, got {v!r}")
    if not any(out.values()):
        raise ConfigError("model.loss_weights are all 0: nothing would be learned; give one a weight > 0")
    return out


def checked_decode(decode: dict) -> dict:
    """``model.decode`` settings, checked (unknown keys, jaw rule, peaks)."""
    unknown = sorted(set(decode) - set(DECODE_DEFAULTS))
    if unknown:
        raise ConfigError(f"unknown model.decode key(s) {', '.join(unknown)}; known: {', '.join(DECODE_DEFAULTS)}")
    if decode["jaw_rule"] not in DENSE_JAW_RULES:
        raise ConfigError(f"unknown model.decode.jaw_rule {decode['jaw_rule']!r}; choose one of "
                          f"{', '.join(DENSE_JAW_RULES)}")
    if int(decode["peaks"]) < 1:
        raise ConfigError(f"model.decode.peaks must be >= 1, got {decode['peaks']}")
    if float(decode.get("angle_sigma", 0.0)) < 0:
        raise ConfigError(f"model.decode.angle_sigma must be >= 0 (0: the peak pixel's angle and width), got "
                          f"{decode['angle_sigma']}")
    if decode.get("rank", "smoothed") not in RANKS:
        raise ConfigError(f"unknown model.decode.rank {decode['rank']!r}; choose one of {', '.join(RANKS)} (how the "
                          f"peaks are ordered: by the smoothed quality map, or by the raw quality at the peak)")
    if decode.get("tta", "none") not in TTA_VIEWS:
        raise ConfigError(f"unknown model.decode.tta {decode['tta']!r}; choose one of {', '.join(TTA_VIEWS)}")
    return decode


def maps_of(raw: torch.Tensor, quality_loss: str) -> torch.Tensor:
    q = torch.sigmoid(raw[:, :1]) if quality_loss == "bce" else raw[:, :1].clamp(0.0, 1.0)
    return torch.cat([q, raw[:, 1:]], 1)


def _decode_args(decode: dict, jaw_ratio: float) -> dict:
    """:func:`decode_maps`'s arguments; ``jaw_rule=data`` decodes as ``ratio`` with the measured ratio."""
    data = decode["jaw_rule"] == "data"
    return {"k": int(decode["peaks"]), "sigma": float(decode["sigma"]), "min_distance": int(decode["min_distance"]),
            "threshold": float(decode["threshold"]), "jaw_rule": "ratio" if data else str(decode["jaw_rule"]),
            "jaw_value": jaw_ratio if data else float(decode["jaw_value"]),
            "angle_sigma": float(decode.get("angle_sigma", 0.0)), "rank": str(decode.get("rank", "smoothed"))}


class _Decode(nn.Module):
    """One view's raw maps ``(1, 4, S, S)`` -> ``(grasps (K, 5), scores (K,))``, through :func:`decode_maps`."""

    def __init__(self, quality_loss: str, args: dict):
        super().__init__()
        self.quality_loss, self.args = str(quality_loss), dict(args)

    def forward(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        grasps, scores = decode_maps(maps_of(raw.float(), self.quality_loss), **self.args)
        return grasps[0], scores[0]
