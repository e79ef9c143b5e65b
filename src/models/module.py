"""The LightningModule: a pluggable (frozen) backbone and the normalised 6-output head.

Hyperparameters are saved as primitives only (the backbone *name*, not the
module; the optimizer as a ``_target_`` dict), so a checkpoint loads in a
fresh process with ``weights_only=True`` and needs nothing but this package.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any

import lightning as L
import torch
import torch.nn.functional as F
from hydra.utils import instantiate
from torch import nn
from torchmetrics import MaxMetric, MeanMetric

from ..grasp import ANGLE_ENCODINGS, decode_grasps, encode_grasps
from ..metrics import RectangleAccuracy
from .backbones import build_backbone
from .head import GraspHead
from .speed import resolve_autocast

log = logging.getLogger(__name__)

BN_MODES = ("eval", "train")
LOSSES = {"mse": F.mse_loss, "smooth_l1": F.smooth_l1_loss}


class GraspModule(L.LightningModule):
    def __init__(self, backbone: str = "alexnet", pretrained: bool = False, freeze: bool = True,
                 bn: str = "eval", pool: str = "native", pool_size: int = 4, in_channels: int = 3,
                 hidden: int = 512, dropout: float = 0.5, hidden_activation: str = "tanh",
                 out_activation: str = "tanh", output_norm: bool = True, angle: str = "sincos",
                 input_size: int = 224, loss: str = "mse", optimizer: dict | None = None,
                 backbone_lr_mult: float = 0.1, iou_threshold: float = 0.25, angle_threshold: float = 30.0,
                 backbone_autocast: str = "auto", channels_last: bool = True,
                 preprocessing: dict | None = None):
        super().__init__()
        if bn not in BN_MODES:
            raise ValueError(f"backbone.bn must be one of {', '.join(BN_MODES)}, got {bn!r}")
        if angle not in ANGLE_ENCODINGS:
            raise ValueError(f"unknown angle encoding {angle!r}; choose one of {', '.join(ANGLE_ENCODINGS)}")
        if loss not in LOSSES:
            raise ValueError(f"unknown model.loss {loss!r}; choose one of {', '.join(LOSSES)}")
        optimizer = dict(optimizer or {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 5e-4})
        # how inputs were made (crop, centre, size, depth placement): evaluation and
        # prediction rebuild the same preprocessing from the checkpoint alone
        preprocessing = dict(preprocessing or {"input_size": input_size, "crop_size": 300,
                                               "crop_center": "gt", "depth": "blue"})
        self.save_hyperparameters({**locals_hparams(locals()), "optimizer": optimizer,
                                   "preprocessing": preprocessing})
        self.backbone, self.feature_dim = build_backbone(backbone, pretrained, pool, pool_size, in_channels)
        self.head = GraspHead(self.feature_dim, hidden, dropout, hidden_activation, out_activation)
        self.freeze = bool(freeze)
        if self.freeze:
            self.backbone.requires_grad_(False)
        self.channels_last = bool(channels_last)
        if self.channels_last:
            self.backbone.to(memory_format=torch.channels_last)
        self.autocast = resolve_autocast(backbone_autocast)
        self.loss_fn = LOSSES[loss]
        self.val_acc = RectangleAccuracy(iou_threshold, angle_threshold)
        self.test_acc = RectangleAccuracy(iou_threshold, angle_threshold)
        self.val_loss = MeanMetric()
        self.val_acc_best = MaxMetric()
        # Lightning (>= 2.2) no longer calls .train() when fitting starts: apply the
        # frozen-backbone modes now, so a fresh module (and a feature-cache build)
        # never runs the backbone's BatchNorm / drop-connect in training mode
        self.train()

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

    # ------------------------------------------------------------- forward
    def _autocast(self, device: torch.device):
        if self.autocast and device.type == "cpu":
            return torch.autocast("cpu", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Backbone features, fp32. No graph is kept through a frozen backbone."""
        if self.channels_last and x.dim() == 4:
            x = x.contiguous(memory_format=torch.channels_last)
        grad = torch.enable_grad() if (not self.freeze and torch.is_grad_enabled()) else torch.no_grad()
        with grad, self._autocast(x.device):
            f = self.backbone(x)
        return f.float()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Raw 6 outputs ``(x, y, s, c, w, h)`` in the target encoding."""
        return self.head(self.features(x))

    def head_outputs(self, batch: dict) -> torch.Tensor:
        if "features" in batch:
            return self.head(batch["features"].float())
        return self(batch["x"])

    def decode(self, outputs: torch.Tensor) -> torch.Tensor:
        hp = self.hparams
        return decode_grasps(outputs.float(), hp.input_size, hp.output_norm, hp.angle)

    def encode(self, grasps: torch.Tensor) -> torch.Tensor:
        hp = self.hparams
        return encode_grasps(grasps.float(), hp.input_size, hp.output_norm, hp.angle)

    @torch.no_grad()
    def predict_grasps(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 5)`` grasps in view pixels for ``(B, C, S, S)`` preprocessed inputs."""
        return self.decode(self(x))

    # --------------------------------------------------------------- steps
    def training_step(self, batch, batch_idx):
        out = self.head_outputs(batch)
        loss = self.loss_fn(out, self.encode(batch["grasp"]))
        self.log("train/loss", loss, on_step=False, on_epoch=True, prog_bar=True,
                 batch_size=len(out))
        return loss

    def _nearest_gt_loss(self, out: torch.Tensor, gts: torch.Tensor) -> torch.Tensor:
        """Per-sample loss against the closest ground truth (gts NaN-padded)."""
        enc = self.encode(torch.nan_to_num(gts, nan=0.0))                   # B, M, 6
        err = ((out.unsqueeze(1) - enc) ** 2).mean(-1)                      # B, M
        err = torch.where(torch.isfinite(gts).all(-1), err, torch.full_like(err, float("inf")))
        return err.min(1).values

    def _eval_step(self, batch, metric: RectangleAccuracy):
        out = self.head_outputs(batch)
        metric.update(self.decode(out), batch["gts"])
        return out

    def validation_step(self, batch, batch_idx):
        out = self._eval_step(batch, self.val_acc)
        self.val_loss.update(self._nearest_gt_loss(out, batch["gts"]))

    def on_validation_epoch_end(self):
        acc = self.val_acc.compute()
        self.val_acc_best.update(acc)
        self.log("val/acc", acc, prog_bar=True)
        self.log("val/loss", self.val_loss.compute())
        self.log("val/acc_best", self.val_acc_best.compute(), prog_bar=True)
        self.val_acc.reset()
        self.val_loss.reset()

    def test_step(self, batch, batch_idx):
        self._eval_step(batch, self.test_acc)

    def on_test_epoch_end(self):
        self.log("test/acc", self.test_acc.compute())
        self.test_acc.reset()

    def on_train_start(self):
        # the modes of :meth:`train`, even where the module was put in eval mode before fit
        self.train()

    def on_train_epoch_start(self):
        opt = self.optimizers()
        if not isinstance(opt, list):
            self.log("lr", opt.param_groups[0]["lr"], on_step=False, on_epoch=True)

    # ----------------------------------------------------------- optimiser
    def configure_optimizers(self):
        hp = self.hparams
        groups = [{"params": self.head.parameters()}]
        if not self.freeze:
            base_lr = hp.optimizer.get("lr", 1e-3)
            groups.append({"params": self.backbone.parameters(), "lr": base_lr * hp.backbone_lr_mult})
        return instantiate(hp.optimizer)(groups)

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # the best-so-far tracker restarts from the checkpoint's own record
        best = checkpoint.get("rectgrasp", {}).get("val_acc_best")
        if best is not None:
            self.val_acc_best.update(torch.tensor(best))

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if self.val_acc_best.update_called:
            checkpoint["rectgrasp"] = {"val_acc_best": float(self.val_acc_best.compute())}


def locals_hparams(scope: dict) -> dict:
    """The constructor's arguments, minus ``self`` and ``__class__``."""
    return {k: v for k, v in scope.items() if k not in ("self", "__class__")}
