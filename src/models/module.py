"""The regressor family: a pluggable (frozen) backbone and the normalised 6-output head.

The paper's model (``hypotheses=1``, ``assign=random``): the head regresses
one rectangle ``(x, y, s, c, w, h)`` per image against a random positive
label each step. Two generalisations, both off by default:

* ``assign=nearest``: each sample trains against the positive of its view
  nearest to the prediction, in the loss's own space (the minimum of the
  per-pair loss over the view's positives), instead of a random one. The MSE
  optimum of random assignment is the *mean* of an image's positives, which
  for a mug or a ring is no grasp at all.
* ``hypotheses=K``: the head gives ``K`` rectangles and ``K`` confidence
  logits, trained winner-takes-all: the hypothesis nearest to the assigned
  label (``random``), or the (hypothesis, positive) pair nearest overall
  (``nearest``), gets the regression loss; the others get
  ``others_weight`` times theirs, so that none dies; a cross-entropy loss
  (weight ``confidence_weight``) trains the logits to predict the winner.
  Decoding sorts the hypotheses by confidence.
"""

from __future__ import annotations

import copy
import logging

import torch
import torch.nn.functional as F
from torch import nn

from ..data.cache import weights_digest
from ..data.view import View
from ..errors import ConfigError
from ..grasp import ANGLE_ENCODINGS, decode_grasps, encode_grasps
from .backbones import build_backbone
from .family import GraspModel, constructor_args, register_family
from .head import GraspHead

log = logging.getLogger(__name__)

BN_MODES = ("eval", "train")
#: the head's settings (``model.head.*``): the paper's 512-512-6 Tanh head with one hypothesis
HEAD_DEFAULTS = {"hidden": 512, "dropout": 0.5, "hidden_activation": "tanh", "out_activation": "tanh",
                 "hypotheses": 1, "confidence": "shared"}
ASSIGNMENTS = ("random", "nearest")
#: element-wise training losses (``reduction="none"``)
LOSSES = {"mse": F.mse_loss, "smooth_l1": F.smooth_l1_loss}


def rank_hypotheses(grasps: torch.Tensor, logits: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, K, 5)`` grasps and ``(B, K)`` logits -> both sorted by decreasing confidence (softmax);
    one hypothesis has confidence 1."""
    if logits is None:
        return grasps, torch.ones(grasps.shape[:-1], dtype=grasps.dtype, device=grasps.device)
    scores = logits.softmax(-1)
    order = scores.argsort(-1, descending=True)
    return grasps.gather(-2, order[..., None].expand_as(grasps)), scores.gather(-1, order)


@register_family("regressor")
class GraspModule(GraspModel):
    checkpoint_prefixes = ("backbone.", "head.")

    def __init__(self, backbone: str = "alexnet", pretrained: bool = False, freeze: bool = True,
                 bn: str = "eval", pool: str = "native", pool_size: int = 4, in_channels: int | None = None,
                 head: dict | None = None, output_norm: bool = True, angle: str = "sincos",
                 input_size: int | None = None, loss: str = "mse", assign: str = "random",
                 others_weight: float = 0.05, confidence_weight: float = 1.0, **shared):
        """The regressor's own arguments; ``shared``: every family's (:data:`~.family.SHARED_DEFAULTS`)."""
        own = constructor_args(locals())
        if backbone == "none":
            raise ConfigError("the regressor family reads an image backbone's features, but backbone=none; name one "
                              "(backbone=efficientnet_lite0, alexnet, ...), or train a network from scratch with "
                              "model=dense model/net=unet")
        if bn not in BN_MODES:
            raise ConfigError(f"backbone.bn must be one of {', '.join(BN_MODES)}, got {bn!r}")
        if angle not in ANGLE_ENCODINGS:
            raise ConfigError(f"unknown model.angle {angle!r}; choose one of {', '.join(ANGLE_ENCODINGS)}")
        if loss not in LOSSES:
            raise ConfigError(f"unknown model.loss {loss!r}; choose one of {', '.join(LOSSES)}")
        if assign not in ASSIGNMENTS:
            raise ConfigError(f"unknown model.assign {assign!r}; choose one of {', '.join(ASSIGNMENTS)}")
        if others_weight < 0 or confidence_weight < 0:
            raise ConfigError("model.others_weight and model.confidence_weight must be >= 0")
        head = {**HEAD_DEFAULTS, **(head or {})}
        unknown = sorted(set(head) - set(HEAD_DEFAULTS))
        if unknown:
            raise ConfigError(f"unknown model.head key(s) {', '.join(unknown)}; known: {', '.join(HEAD_DEFAULTS)}")
        # how inputs were made: evaluation and prediction rebuild the same view from the checkpoint alone
        view = self._view_from(shared.get("preprocessing"), input_size)
        in_channels = view.in_channels if in_channels is None else int(in_channels)
        super().__init__(own, shared, head["hypotheses"], head=head, preprocessing=view.to_dict(),
                         input_size=view.input_size, in_channels=in_channels)
        self.backbone, self.feature_dim = build_backbone(backbone, pretrained, pool, pool_size, in_channels)
        self.head = GraspHead(self.feature_dim, **head)
        self.freeze = bool(freeze)
        if self.freeze:
            self.backbone.requires_grad_(False)
        if self.channels_last:
            self.backbone.to(memory_format=torch.channels_last)
        self.loss_fn = LOSSES[loss]
        # Lightning (>= 2.2) no longer calls .train() when fitting starts: apply the
        # frozen-backbone modes now, so a fresh module (and a feature-cache build)
        # never runs the backbone's BatchNorm / drop-connect in training mode
        self.train()

    @staticmethod
    def _view_from(preprocessing: dict | None, input_size: int | None) -> View:
        if preprocessing is not None:
            return View.from_dict(preprocessing)
        return View() if input_size is None else View(input_size=int(input_size))

    @classmethod
    def upgrade_hparams(cls, hp: dict) -> dict:
        """Hyper-parameters of an older checkpoint in this version's form (the head's settings
        were once top-level arguments)."""
        hp = dict(hp)
        head = dict(hp.pop("head", None) or {})
        for key in HEAD_DEFAULTS:
            if key in hp:
                head.setdefault(key, hp.pop(key))
        hp["head"] = head
        return hp

    # --------------------------------------------------------------- modes
    def train(self, mode: bool = True):
        super().train(mode)
        if self.freeze:
            # a frozen backbone stays in eval mode, so BatchNorm statistics don't drift;
            # bn=train lets only the BatchNorm layers update their running statistics
            self.backbone.eval()
            if mode and self.hparams.bn == "train":
                for m in self.backbone.modules():
                    if isinstance(m, nn.modules.batchnorm._BatchNorm):
                        m.train()
        return self

    def on_train_start(self):
        # the modes of :meth:`train`, even where the module was put in eval mode before fit
        self.train()

    # -------------------------------------------------------- feature cache
    def encoder_frozen(self) -> tuple[bool, str]:
        if not self.freeze:
            return False, "the backbone is fine-tuned (backbone.freeze=false)"
        if self.hparams.bn != "eval":
            return False, "BatchNorm statistics drift (backbone.bn=train)"
        return True, ""

    def feature_cache_spec(self) -> dict:
        hp = self.hparams
        return {"name": hp.backbone, "pool": hp.pool, "pool_size": hp.pool_size, "in_channels": hp.in_channels,
                "weights": weights_digest(self.backbone), "channels_last": hp.channels_last}

    # ------------------------------------------------------------- forward
    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Backbone features, fp32. No graph is kept through a frozen backbone."""
        if self.channels_last and x.dim() == 4:
            x = x.contiguous(memory_format=torch.channels_last)
        grad = torch.enable_grad() if (not self.freeze and torch.is_grad_enabled()) else torch.no_grad()
        with grad, self.autocast_context(x.device):
            f = self.backbone(x)
        return f.float()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Raw outputs: ``6 K`` rectangle outputs ``(x, y, s, c, w, h)`` in the target encoding, then ``K`` logits."""
        return self.head(self.features(x))

    def raw_outputs(self, batch: dict) -> torch.Tensor:
        if "features" in batch:             # the feature-cache path
            return self.head(batch["features"].float())
        return self(batch["x"])

    def encode(self, grasps: torch.Tensor) -> torch.Tensor:
        hp = self.hparams
        return encode_grasps(grasps.float(), hp.input_size, hp.output_norm, hp.angle)

    def decode_rectangles(self, rects: torch.Tensor) -> torch.Tensor:
        hp = self.hparams
        return decode_grasps(rects.float(), hp.input_size, hp.output_norm, hp.angle)

    def decode(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rects, logits = self.head.split(raw.float())
        return rank_hypotheses(self.decode_rectangles(rects), logits)

    # ---------------------------------------------------------------- loss
    def pair_errors(self, rects: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        """``(B, K, M)``: the training loss of each hypothesis against each target, averaged over the 6 outputs."""
        a, b = torch.broadcast_tensors(rects[:, :, None], targets[:, None])
        return self.loss_fn(a, b, reduction="none").mean(-1)

    def hypothesis_errors(self, rects: torch.Tensor, batch: dict) -> torch.Tensor:
        """``(B, K)``: each hypothesis' loss against the sample's assigned label (``random``)
        or against its nearest positive in the view (``nearest``)."""
        if self.hparams.assign == "random":
            return self.pair_errors(rects, self.encode(batch["grasp"])[:, None])[..., 0]
        gts = batch["gts"]
        valid = torch.isfinite(gts).all(-1)                                  # B, M
        err = self.pair_errors(rects, self.encode(torch.nan_to_num(gts, nan=0.0)))
        err = torch.where(valid[:, None], err, torch.full_like(err, float("inf")))
        return err.min(-1).values

    def loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        rects, logits = self.head.split(raw)
        if self.hypotheses == 1 and self.hparams.assign == "random":
            return self.loss_fn(rects[:, 0], self.encode(batch["grasp"]))       # the paper's loss, exactly
        err = self.hypothesis_errors(rects, batch)                               # B, K
        winner = err.detach().argmin(1)
        win = err.gather(1, winner[:, None])[:, 0]
        loss = win
        if self.hypotheses > 1:
            others = (err.sum(1) - win) / (self.hypotheses - 1)
            loss = win + self.hparams.others_weight * others
        loss = loss.mean()
        if logits is not None:
            loss = loss + self.hparams.confidence_weight * F.cross_entropy(logits.float(), winner)
        return loss

    def eval_loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        """Per sample: the squared error of the most confident rectangle to the closest ground truth."""
        rects, logits = self.head.split(raw.float())
        best = rects[:, 0] if logits is None else rects[torch.arange(len(rects)), logits.argmax(-1)]
        gts = batch["gts"]
        enc = self.encode(torch.nan_to_num(gts, nan=0.0))                       # B, M, 6
        err = ((best.unsqueeze(1) - enc) ** 2).mean(-1)                          # B, M
        err = torch.where(torch.isfinite(gts).all(-1), err, torch.full_like(err, float("inf")))
        return err.min(1).values

    # ----------------------------------------------------------- optimiser
    def encoder_and_rest(self):
        return self.backbone, list(self.head.parameters()), self.freeze

    # -------------------------------------------------------------- export
    def export_parts(self) -> tuple[nn.Module, nn.Module]:
        net = copy.deepcopy(_Net(self.backbone, self.head)).eval().float().to(memory_format=torch.contiguous_format)
        return net, _Decode(self)


class _Net(nn.Module):
    def __init__(self, backbone: nn.Module, head: nn.Module):
        super().__init__()
        self.backbone, self.head = backbone, head

    def forward(self, x):
        return self.head(self.backbone(x))


class _Decode(nn.Module):
    """One view's raw outputs ``(1, D)`` -> ``(grasps (K, 5), scores (K,))``, through the model's own decode."""

    def __init__(self, model: GraspModule):
        super().__init__()
        self.head = copy.deepcopy(model.head).eval()
        hp = model.hparams
        self.input_size, self.output_norm, self.angle = int(hp.input_size), bool(hp.output_norm), str(hp.angle)

    def forward(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rects, logits = self.head.split(raw.float())
        grasps, scores = rank_hypotheses(decode_grasps(rects, self.input_size, self.output_norm, self.angle), logits)
        return grasps[0], scores[0]
