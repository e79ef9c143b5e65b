"""The model-family seam: what every grasp detector is to the rest of rectgrasp.

A family is a LightningModule subclass of :class:`GraspModel`, registered by
name with :func:`register_family` and chosen by configuration
(``model=regressor`` / ``model=dense``; each ``conf/model/*.yaml`` names its
class as ``_target_``). The data views, the depth placements, the rectangle
metric, the callbacks and image grid, the report, evaluation, prediction,
export and the latency benchmark talk to a detector only through this
interface:

* ``forward(x)``: ``(B, C, S, S)`` views -> the raw output tensor;
* :meth:`GraspModel.decode`: raw outputs -> ``(grasps, scores)``, ``(B, K, 5)``
  rectangles ``(x, y, theta, w, h)`` in view pixels, sorted by decreasing
  score, and their ``(B, K)`` scores;
* :meth:`GraspModel.loss` (training) and :meth:`GraspModel.eval_loss`
  (``val/loss``, per sample) on a batch of :mod:`src.data.sampling`;
* :meth:`GraspModel.export_parts`: the network and the decoding as two
  traceable modules, for :mod:`src.export`.

A family's constructor names its own arguments and passes every family's
(:data:`SHARED_DEFAULTS`) through ``**shared`` to :meth:`GraspModel.__init__`,
which checks and stores them; :meth:`GraspModel.encoder_and_rest` gives the
optimiser's parameter groups, :meth:`GraspModel.fit_to_training_labels` the
training labels when fitting starts.

The base class holds what the families share: the :class:`~src.data.view.View`
saved as the ``preprocessing`` hyper-parameter, the top-1 / top-k rectangle
metric and its logging, the optimiser built from its ``_target_`` dict, bf16
autocast on CPUs with bf16 units, and the best-accuracy tracker kept across
resumes. Hyper-parameters are primitives only (names, numbers, dicts), so a
checkpoint loads with ``weights_only=True`` in a fresh process.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Callable

import lightning as L
import torch
from hydra.utils import instantiate
from torch import nn
from torchmetrics import MaxMetric, MeanMetric

from ..cpu import resolve_autocast
from ..data.view import View
from ..errors import ConfigError
from ..metrics import RectangleAccuracy
from ..utils import Registry

_FAMILIES: Registry = Registry("model family", "model families")

#: the model family of checkpoints written before families had names
LEGACY_FAMILY = "regressor"
#: how often a learning-rate schedule steps (``scheduler.interval``): once per epoch, or after every optimiser step
SCHEDULER_INTERVALS = ("epoch", "step")


def scheduler_interval(sched) -> str:
    """``scheduler.interval`` of a schedule's config (``epoch`` when unset), checked."""
    interval = str((sched or {}).get("interval", "epoch"))
    if interval not in SCHEDULER_INTERVALS:
        raise ConfigError(f"scheduler.interval={interval!r}: choose one of {', '.join(SCHEDULER_INTERVALS)} "
                          f"(how often the learning-rate schedule steps)")
    return interval


def register_family(name: str) -> Callable[[type], type]:
    """Class decorator: make a :class:`GraspModel` subclass available as family ``name``."""
    def deco(cls):
        cls.family = name
        return _FAMILIES.register(name)(cls)
    return deco


def list_families() -> list[str]:
    return _FAMILIES.names()


def family_class(name: str | None) -> type["GraspModel"]:
    return _FAMILIES.get_or_raise(name or LEGACY_FAMILY, ConfigError)


def constructor_args(scope: dict) -> dict:
    """A constructor's own arguments (its ``locals()``), minus ``self``, ``__class__`` and ``shared``."""
    return {k: v for k, v in scope.items() if k not in ("self", "__class__", "shared")}


#: the constructor arguments every family takes (``conf/model/_base.yaml``'s keys less the backbone's, whose
#: defaults differ by family), with their defaults when a model is built from Python. A family's signature
#: names its own arguments and takes these as ``**shared``; :class:`GraspModel` checks, stores and applies them
SHARED_DEFAULTS: dict[str, Any] = {
    "preprocessing": None,          # the View's dict (src.data.view), saved so a checkpoint rebuilds its inputs
    "optimizer": None,              # a _target_ dict (default: Adam, lr 5e-4)
    "scheduler": None,              # a _target_ dict (stepped per epoch, or per step with interval: step), or None
    "backbone_lr_mult": 0.1,        # the encoder's learning rate over the rest's, when it is trained
    "iou_threshold": 0.25,          # the rectangle metric
    "angle_threshold": 30.0,
    "topk": (5,),                   # also log val/acc_top{k}
    "backbone_autocast": "auto",    # bf16 autocast on CPUs with bf16 units: auto | on | off
    "channels_last": True,
    "family": None,                 # the family's registered name (set by the class)
}


class GraspModel(L.LightningModule):
    """The interface of a grasp-detector family, and what the families share."""

    family = "base"
    #: state-dict key prefixes every checkpoint of the family has (checked before loading)
    checkpoint_prefixes: tuple[str, ...] = ()
    #: the named terms of the family's loss, logged unweighted beside train/loss and val/loss as
    #: ``train/loss_<term>`` and ``val/loss_<term>`` (:meth:`eval_loss_and_terms`); none by default
    loss_term_names: tuple[str, ...] = ()

    # ------------------------------------------------------------- set-up
    def __init__(self, own: dict, shared: dict, hypotheses: int, **resolved):
        """Checks and stores the hyper-parameters, and builds what every family shares.

        ``own``: the family's own constructor arguments (:func:`constructor_args`); ``shared``: its
        ``**shared`` (:data:`SHARED_DEFAULTS`' keys); ``resolved``: hyper-parameters the family has put in
        their stored form (its view's dict as ``preprocessing``, its settings with their defaults filled
        in), which replace the values given; ``hypotheses``: the rectangles the model gives per view.
        A family checks its own arguments before calling this, and builds its modules after."""
        unknown = sorted(set(shared) - set(SHARED_DEFAULTS))
        if unknown:
            raise ConfigError(f"unknown model key(s) {', '.join(unknown)} for the {self.family} family; its own are "
                              f"{', '.join(own)}, and every family's {', '.join(SHARED_DEFAULTS)}")
        super().__init__()
        shared = {**SHARED_DEFAULTS, **shared, "optimizer": self.default_optimizer(shared.get("optimizer"))}
        shared["topk"] = list(shared["topk"] or ())
        scheduler_interval(shared.get("scheduler"))        # a typo is refused here, before any data is read
        self.save_hyperparameters({**own, **shared, **resolved, "family": self.family})
        hp = self.hparams
        iou_threshold, angle_threshold = hp.iou_threshold, hp.angle_threshold
        self.channels_last = bool(hp.channels_last)
        self.hypotheses = int(hypotheses)
        self.topk = sorted({int(k) for k in hp.topk if 1 < int(k) <= self.hypotheses})
        self.val_acc = RectangleAccuracy(iou_threshold, angle_threshold)
        self.test_acc = RectangleAccuracy(iou_threshold, angle_threshold)
        self.val_acc_topk = nn.ModuleDict({str(k): RectangleAccuracy(iou_threshold, angle_threshold, k)
                                           for k in self.topk})
        self.test_acc_topk = nn.ModuleDict({str(k): RectangleAccuracy(iou_threshold, angle_threshold, k)
                                            for k in self.topk})
        self.val_loss = MeanMetric()
        self.val_loss_terms = nn.ModuleDict({k: MeanMetric() for k in self.loss_term_names})
        self.val_acc_best = MaxMetric()
        self.autocast = resolve_autocast(hp.backbone_autocast)

    @staticmethod
    def default_optimizer(optimizer: dict | None) -> dict:
        return dict(optimizer or {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 5e-4})

    @property
    def view(self) -> View:
        """How this model's inputs are made (saved in the checkpoint as ``preprocessing``)."""
        return View.from_dict(self.hparams.preprocessing)

    # ------------------------------------------------- the family interface
    def raw_outputs(self, batch: dict) -> torch.Tensor:
        """The raw outputs for a batch of :mod:`src.data.sampling` (views under ``x``)."""
        return self(batch["x"])

    def decode(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(grasps (B, K, 5) in view pixels, scores (B, K))``, sorted by decreasing score."""
        raise NotImplementedError

    def loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        raise NotImplementedError

    def eval_loss(self, raw: torch.Tensor, batch: dict) -> torch.Tensor:
        """Per-sample loss against the evaluation batch's ground truths (``val/loss``)."""
        raise NotImplementedError

    def export_parts(self) -> tuple[nn.Module, nn.Module]:
        """``(net, decode)``: ``net(x) -> raw`` and ``decode(raw) -> (grasps, scores)`` of one view
        (``(K, 5)`` and ``(K,)``), both traceable; fp32 copies that leave this model untouched."""
        raise NotImplementedError

    @classmethod
    def upgrade_hparams(cls, hp: dict) -> dict:
        """A checkpoint's hyper-parameters in this version's form (older layouts are converted)."""
        return dict(hp)

    def set_decode(self, **settings) -> None:
        """Change how raw outputs are decoded (a dense model's ``decode`` settings), e.g. for an evaluation."""
        raise ConfigError(f"the {self.family} family has no decode settings to change")

    def display_maps(self, raw: torch.Tensor) -> torch.Tensor | None:
        """``(B, S, S)`` maps in [0, 1] to show beside the views in the image grid (a dense model's
        grasp quality), or None."""
        return None

    @classmethod
    def upgrade_state_dict(cls, state: dict, hp: dict) -> dict:
        """A checkpoint's weights in this version's form (buffers added since are given their defaults)."""
        return state

    def encoder_frozen(self) -> tuple[bool, str]:
        """The one question the feature cache (:mod:`src.data.cache`) asks a model: is its encoder frozen, so
        that its features are a function of the view alone and training can read them from the cache?
        ``(answer, why not)``; a family that trains its whole network answers no."""
        return False, f"the {self.family} family trains its whole network"

    def feature_cache_spec(self) -> dict[str, Any]:
        """What identifies this model's cached features (the encoder, its pooling and weights), for a model
        whose :meth:`encoder_frozen` says yes; with :attr:`features` and :attr:`feature_dim`."""
        raise NotImplementedError(f"the {self.family} family has no feature cache")

    def encoder_and_rest(self) -> tuple[nn.Module | None, list[nn.Parameter], bool]:
        """``(encoder, the other parameters the optimiser trains, is the encoder frozen)``: the image encoder
        (None for a network without one) and the rest, for :meth:`param_groups`. By default: no encoder,
        every parameter that requires a gradient."""
        return None, [p for p in self.parameters() if p.requires_grad], True

    def param_groups(self) -> list[dict[str, Any]]:
        """Parameter groups for the optimiser: the rest at the optimiser's learning rate, and a trained
        encoder at ``backbone_lr_mult`` times it (:meth:`encoder_and_rest`)."""
        encoder, rest, frozen = self.encoder_and_rest()
        groups = [{"params": list(rest)}]
        if encoder is not None and not frozen:
            lr = self.hparams.optimizer.get("lr", 1e-3) * self.hparams.backbone_lr_mult
            groups.append({"params": list(encoder.parameters()), "lr": lr})
        return groups

    def fit_to_training_labels(self, grasps: Callable[[], list] | None) -> None:
        """Called once when fitting starts (:meth:`on_fit_start`), for a family that measures something on
        the training labels (the dense family's jaw ratio): ``grasps()`` gives the training split's ground
        truths in the model's plain view (``(M, 5)`` arrays, one per image), computed only if called;
        None when fitting has no datamodule with a training split (dataloaders given directly). Nothing by
        default."""

    def on_fit_start(self):
        # the one place a model reads its datamodule: the training labels, for fit_to_training_labels
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or "train" not in getattr(dm, "stores", {}):
            self.fit_to_training_labels(None)
            return

        def grasps():
            if not hasattr(dm, "plain_view_grasps"):
                raise ConfigError(f"the {self.family} family measures its settings on the training labels, but "
                                  f"{type(dm).__name__} has no plain_view_grasps(part) to give them")
            return dm.plain_view_grasps("train")

        self.fit_to_training_labels(grasps)

    # ---------------------------------------------------------- inference
    def autocast_context(self, device: torch.device):
        if self.autocast and device.type == "cpu":
            return torch.autocast("cpu", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    @torch.no_grad()
    def detect(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Batched detection: ``(B, C, S, S)`` views -> ``(grasps (B, K, 5), scores (B, K))``."""
        return self.decode(self(x))

    @torch.no_grad()
    def predict_grasps(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 5)``: the most confident grasp of each view, in view pixels."""
        return self.detect(x)[0][:, 0]

    # --------------------------------------------------------------- steps
    def eval_loss_and_terms(self, raw: torch.Tensor, batch: dict) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """:meth:`eval_loss` ``(B,)`` and each of :attr:`loss_term_names`' per-view values ``(B,)``, unweighted
        and without gradient (a family with named terms computes both at once; none by default)."""
        return self.eval_loss(raw, batch), {}

    def training_step(self, batch, batch_idx):
        raw = self.raw_outputs(batch)
        n = len(batch["grasp"])
        if self.loss_term_names:
            per_view, terms = self.eval_loss_and_terms(raw, batch)
            loss = per_view.mean()
        else:
            loss, terms = self.loss(raw, batch), {}
        self.log("train/loss", loss, on_step=False, on_epoch=True, prog_bar=True,
                 batch_size=n, sync_dist=True)     # under DDP: the mean over processes
        for name, value in terms.items():
            self.log(f"train/loss_{name}", value.mean(), on_step=False, on_epoch=True, batch_size=n, sync_dist=True)
        return loss

    def _eval_step(self, batch, acc: RectangleAccuracy, acc_topk: nn.ModuleDict) -> torch.Tensor:
        raw = self.raw_outputs(batch)
        grasps, _ = self.decode(raw)
        acc.update(grasps[:, 0], batch["gts"])
        for k, metric in acc_topk.items():
            metric.update(grasps, batch["gts"])
        return raw

    def validation_step(self, batch, batch_idx):
        raw = self._eval_step(batch, self.val_acc, self.val_acc_topk)
        per_view, terms = self.eval_loss_and_terms(raw, batch)
        self.val_loss.update(per_view)
        for name, value in terms.items():
            self.val_loss_terms[name].update(value)

    def on_validation_epoch_end(self):
        # the metrics' compute() already sums their counts over DDP processes (torchmetrics), so every
        # process logs the same value; sync_dist=True only says so to Lightning (a no-op in one process)
        acc = self.val_acc.compute()
        self.val_acc_best.update(acc)
        self.log("val/acc", acc, prog_bar=True, sync_dist=True)
        for k, metric in self.val_acc_topk.items():
            self.log(f"val/acc_top{k}", metric.compute(), sync_dist=True)
            metric.reset()
        self.log("val/loss", self.val_loss.compute(), sync_dist=True)
        for name, metric in self.val_loss_terms.items():
            if metric.update_count:
                self.log(f"val/loss_{name}", metric.compute(), sync_dist=True)
            metric.reset()
        self.log("val/acc_best", self.val_acc_best.compute(), prog_bar=True, sync_dist=True)
        self.val_acc.reset()
        self.val_loss.reset()

    def test_step(self, batch, batch_idx):
        self._eval_step(batch, self.test_acc, self.test_acc_topk)

    def on_test_epoch_end(self):
        self.log("test/acc", self.test_acc.compute(), sync_dist=True)
        self.test_acc.reset()
        for k, metric in self.test_acc_topk.items():
            self.log(f"test/acc_top{k}", metric.compute(), sync_dist=True)
            metric.reset()

    def on_train_epoch_start(self):
        opt = self.optimizers()
        if not isinstance(opt, list):
            self.log("lr", opt.param_groups[0]["lr"], on_step=False, on_epoch=True, sync_dist=True)

    # ----------------------------------------------------------- optimiser
    def configure_optimizers(self):
        """The optimiser of ``optimizer`` (a ``_partial_`` ``_target_`` dict), and the learning-rate
        schedule of ``scheduler`` when one is set: stepped once per epoch, or after every optimiser step with
        ``interval: step``; a ``T_max: null`` is the run's length in those units (its epochs, or its optimiser
        steps as Lightning estimates them: ``conf/scheduler/cosine_steps.yaml``)."""
        opt = instantiate(self.hparams.optimizer)(self.param_groups())
        sched = self.hparams.get("scheduler")
        if not sched:
            return opt
        interval = scheduler_interval(sched)
        sched = {k: v for k, v in dict(sched).items() if k != "interval"}
        if "T_max" in sched and sched["T_max"] is None:
            if getattr(self, "_trainer", None) is None:
                raise ConfigError("scheduler.T_max=null is the run's length, which only a Trainer fitting this model "
                                  "knows: fit it through a Trainer, or set scheduler.T_max")
            length = float(self.trainer.estimated_stepping_batches if interval == "step" else self.trainer.max_epochs)
            if not math.isfinite(length) or length < 1:
                raise ConfigError(f"scheduler.T_max=null: the run has no finite length in {interval}s to anneal over "
                                  f"(trainer.max_epochs / trainer.max_steps); set scheduler.T_max")
            sched["T_max"] = int(length)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": instantiate(sched)(opt), "interval": interval}}

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # the best-so-far tracker restarts from the checkpoint's own record
        best = checkpoint.get("rectgrasp", {}).get("val_acc_best")
        if best is not None:
            self.val_acc_best.update(torch.tensor(best))

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if self.val_acc_best.update_called:
            checkpoint["rectgrasp"] = {"val_acc_best": float(self.val_acc_best.compute())}

    def parameter_counts(self) -> dict[str, int]:
        return {"parameters": int(sum(p.numel() for p in self.parameters())),
                "trainable_parameters": int(sum(p.numel() for p in self.parameters() if p.requires_grad))}
