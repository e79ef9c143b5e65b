"""What a finished training scored: the record's metrics, the fixed-grasp floor, the best checkpoint scored
under the other crop protocol (label-free for a GT-centred run and the other way round), the batch-1
latency, the mean of the last epochs, the TensorBoard hparams, and the one summary line a run ends with."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from lightning.pytorch.callbacks import Callback
from omegaconf import DictConfig

from .inference import Detector, detect_dataset, forward_latency_ms
from .metrics import fixed_grasp_floor, topk_success
from .record import essentials

log = logging.getLogger("src.train")


#: ``val/acc_last5``: the mean of the last epochs' val/acc, steadier than one epoch's (issue #17's figure)
LAST_EPOCHS = 5


def floor_encoding(settings) -> tuple[bool, str]:
    """The target encoding the fixed-grasp floor averages in: the regressor's (``output_norm``, ``angle`` of
    ``settings``, the run's ``model`` node or a checkpoint's hyperparameters); a family without them (dense)
    gets the regressor's defaults, (sin t, cos t) normalised, as every floor the project reports was computed."""
    settings = settings or {}
    return (bool(settings.get("output_norm", True)), str(settings.get("angle", "sincos")))


def last_epochs_mean(history: list[dict], key: str, n: int = LAST_EPOCHS) -> float:
    """The mean of ``key`` over the last ``n`` epochs of ``history`` that have it (fewer when the run is
    shorter; NaN when none has it)."""
    values = [r[key] for r in history if r.get(key) is not None][-n:]
    return float(sum(values) / len(values)) if values else math.nan


#: the crop centre a GT-centred run is also scored with, and the metric prefix each protocol gets
LABEL_FREE_CENTER = "image"
PROTOCOL_PREFIX = {"label_free": "val_labelfree", "gt": "val_gt"}


def view_floor(dm, parts: Sequence[str], view, encoding: tuple[bool, str], train_view=None) -> dict | None:
    """What one fixed grasp scores on ``parts`` of ``dm`` seen through ``view``: the mean training target in
    ``train_view`` (the view the model was trained in; default the data module's), what a head that ignores
    its input converges to (:func:`src.metrics.fixed_grasp_floor`); None without a training split."""
    if "train" not in dm.stores:
        return None
    evals = [g for p in parts for g in dm.plain_view_grasps(p, view)]
    return fixed_grasp_floor(dm.plain_view_grasps("train", train_view), evals, dm.input_size, *encoding)


@dataclass
class Scored:
    """A detector's ranked rectangles on evaluation images, and what they score: ``metrics`` holds ``acc``
    (top-1), ``acc_top{k}`` and ``acc_constant`` (the fixed-grasp floor of the same images and view)."""

    grasps: np.ndarray       # (N, K, 5) view pixels, most confident first
    gts: np.ndarray          # (N, G, 5) view pixels, NaN-padded
    losses: np.ndarray       # (N,) the loss to the nearest ground truth
    metrics: dict[str, float]
    floor: dict | None
    scores: np.ndarray | None = None          # (N, K) each rectangle's ranking quality
    label_quality: np.ndarray | None = None   # (N,) that quality at the best ground-truth centre (dense family)


def score_detector(detector: Detector, dm, parts: Sequence[str], view, topk: Sequence[int],
                   encoding: tuple[bool, str], label_quality: bool = True) -> Scored:
    """Run ``detector`` over ``parts`` of ``dm`` through ``view`` and score it: the one scoring path of a
    checkpoint, shared by :class:`PostFitScoring` (after a training) and ``src.evaluate``. The floor's
    fixed grasp is the mean training target in the view the detector was trained in (``detector.view``);
    ``label_quality=False``: no quality read at the labels' centres (``Scored.label_quality`` None)."""
    found = [detect_dataset(detector, dm.eval_dataset(p, view), dm.val_batch_size, label_quality) for p in parts]
    grasps = np.concatenate([f.grasps for f in found])
    width = max(f.gts.shape[1] for f in found)
    gts = np.concatenate([np.pad(f.gts, ((0, 0), (0, width - f.gts.shape[1]), (0, 0)), constant_values=np.nan)
                          for f in found])
    metrics = {"acc": float(topk_success(grasps, gts, 1).mean())}
    for k in topk:
        if 1 < int(k) <= grasps.shape[1]:
            metrics[f"acc_top{int(k)}"] = float(topk_success(grasps, gts, int(k)).mean())
    floor = view_floor(dm, parts, view, encoding, detector.view)
    if floor is not None:
        metrics["acc_constant"] = floor["acc"]
    label_q = [f.label_quality for f in found]
    return Scored(grasps, gts, np.concatenate([f.losses for f in found]), metrics, floor,
                  np.concatenate([f.scores for f in found]),
                  None if any(q is None for q in label_q) else np.concatenate(label_q))


def other_protocol(dm, best_path: str | None, encoding: tuple[bool, str], enabled: bool = True) -> dict[str, Any]:
    """The best checkpoint scored on the validation images under the other crop protocol.

    A GT-centred run (the literature's protocol) is also scored with a label-free image-centred
    crop, and a label-free run with the GT-centred one, so that every accuracy can stand beside
    both: ``val_labelfree/acc`` (``val_gt/acc``), ``.../acc_top{k}`` and the fixed-grasp floor of
    the same training targets under that protocol, ``.../acc_constant``. Evaluation only.
    """
    if not best_path or "val" not in dm.stores or dm.eval_augment or not enabled:
        return {}
    kind = "label_free" if dm.crop_center == "gt" else "gt"
    view = dm.view.replace(crop_center=LABEL_FREE_CENTER if kind == "label_free" else "gt")
    detector = Detector.from_checkpoint(best_path)
    # the record keeps the metrics only: no near ties, so no quality read at the labels
    scored = score_detector(detector, dm, ["val"], view, detector.model.topk, encoding, label_quality=False)
    prefix = PROTOCOL_PREFIX[kind]
    metrics = {f"{prefix}/{k}": v for k, v in scored.metrics.items()}
    log.info("%s scored %s: %s", best_path, "label-free (image-centred crop)" if kind == "label_free"
             else "with the GT-centred crop", ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
    return {"protocol": kind, "crop_center": view.crop_center, "checkpoint": best_path, "metrics": metrics}


class PostFitScoring(Callback):
    """After ``trainer.fit``, on rank 0: the fixed-grasp floor of the validation images (the run's own view) and
    the best checkpoint of ``checkpoint`` (the run's monitored ModelCheckpoint, or None) scored under the other
    crop protocol (:func:`other_protocol`, through :func:`score_detector`, as ``src.evaluate`` scores a
    checkpoint). :func:`fit_result` puts both in the record. Under DDP the other ranks go on meanwhile (to
    ``trainer.test`` where there is a test split, whose first barrier waits for rank 0's scoring)."""

    def __init__(self, encoding: tuple[bool, str], checkpoint=None, other: bool = True):
        self.encoding = encoding
        self.checkpoint = checkpoint
        self.other = other
        self.floor: dict | None = None
        self.other_result: dict[str, Any] = {}

    def on_fit_end(self, trainer, pl_module) -> None:
        # Lightning calls on_fit_end only after a fit that ran to its end; the interrupted check is a guard
        if trainer.interrupted or not trainer.is_global_zero:
            return
        dm = trainer.datamodule
        if "val" in dm.stores and not dm.eval_augment:
            self.floor = view_floor(dm, ["val"], dm.view, self.encoding)
        best = (self.checkpoint.best_model_path or None) if self.checkpoint is not None else None
        self.other_result = other_protocol(dm, best, self.encoding, self.other)


def fit_result(cfg: DictConfig, trainer, model, dm, history: list[dict], best_ckpt, tensorboard, run_dir: Path,
               metrics: dict[str, float], best_path: str | None, scoring: PostFitScoring) -> dict[str, Any]:
    """The completed record's contents after ``trainer.fit`` (and test): every metric of the module
    docstring, the summary line logged, and where the checkpoints are."""
    final = {
        "val/acc": metrics.get("val/acc", math.nan),
        "val/acc_best": metrics.get("val/acc_best", math.nan),
        "val/loss": metrics.get("val/loss", math.nan),
        "train/loss": metrics.get("train/loss", math.nan),
    }
    final.update({k: v for k, v in metrics.items() if k.startswith(("val/acc_top", "test/"))})
    baseline = scoring.floor        # what one fixed grasp scores: the floor a trained model must beat
    if baseline is not None:
        final["val/acc_constant"] = baseline["acc"]
    other = dict(scoring.other_result)
    latency = forward_latency_ms(Detector(model)) if cfg.get("record_latency", True) else None
    final.update(other.pop("metrics", {}))
    best_epoch = None
    if history:
        best_row = max(history, key=lambda r: r.get("val/acc", -1))
        best_epoch = best_row["epoch"]
        final["val/acc_last5"] = last_epochs_mean(history, "val/acc", LAST_EPOCHS)
    if tensorboard is not None:
        flat = {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                for k, v in essentials(cfg).items() if v is not None}
        tensorboard.log_hyperparams(flat, metrics={k: v for k, v in final.items() if not math.isnan(v)})
        tensorboard.finalize("success")
    ckpt_dir = Path(best_ckpt.dirpath) if best_ckpt is not None else run_dir / "checkpoints"
    parts = [f"val/acc {final['val/acc']:.3f} (best {final['val/acc_best']:.3f}"
             # counted from 1 of max_epochs, as the epoch lines are (the record's best_epoch counts from 0)
             + (f" at epoch {best_epoch + 1}/{trainer.max_epochs}" if best_epoch is not None else "")
             + (f"; one fixed grasp scores {baseline['acc']:.3f}" if baseline else "") + ")"]
    if other:
        p = PROTOCOL_PREFIX[other["protocol"]]
        parts.append(f"{p}/acc {final[p + '/acc']:.3f} (floor {final[p + '/acc_constant']:.3f})")
    if "test/acc" in final:
        parts.append(f"test/acc {final['test/acc']:.3f}")
    summary = ", ".join(parts) + f" | logs: {run_dir} | checkpoints: {ckpt_dir}"
    log.info(summary)        # once: Hydra's console handler prints it, its file handler keeps it in train.log
    return {"metrics": final, "constant_baseline": baseline, "best_epoch": best_epoch,
            "epochs": int(trainer.current_epoch),
            "checkpoints": {"best": best_path, "last": str(ckpt_dir / "last.ckpt")},
            "model": {"family": model.family, **model.parameter_counts()}, "other_protocol": other or None,
            "latency_ms": latency, "data": dm.describe(), "history": history}
