"""What a finished training scored: the record's metrics, the fixed-grasp floor, the best checkpoint scored
under the other crop protocol (label-free for a GT-centred run and the other way round), the batch-1
latency, the mean of the last epochs, the TensorBoard hparams, and the one summary line a run ends with."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from .inference import Detector, detect_dataset, forward_latency_ms
from .metrics import fixed_grasp_floor, topk_success
from .record import essentials

log = logging.getLogger("src.train")


#: ``val/acc_last5``: the mean of the last epochs' val/acc, steadier than one epoch's (issue #17's figure)
LAST_EPOCHS = 5


def floor_encoding(cfg: DictConfig) -> tuple[bool, str]:
    """The target encoding the fixed-grasp floor averages in: the regressor's (``model.output_norm``,
    ``model.angle``); a family without them (dense) gets the regressor's defaults, (sin t, cos t) normalised,
    as every floor the project reports was computed."""
    return (bool(OmegaConf.select(cfg, "model.output_norm", default=True)),
            str(OmegaConf.select(cfg, "model.angle", default="sincos")))


def last_epochs_mean(history: list[dict], key: str, n: int = LAST_EPOCHS) -> float:
    """The mean of ``key`` over the last ``n`` epochs of ``history`` that have it (fewer when the run is
    shorter; NaN when none has it)."""
    values = [r[key] for r in history if r.get(key) is not None][-n:]
    return float(sum(values) / len(values)) if values else math.nan


#: the crop centre a GT-centred run is also scored with, and the metric prefix each protocol gets
LABEL_FREE_CENTER = "image"
PROTOCOL_PREFIX = {"label_free": "val_labelfree", "gt": "val_gt"}


def other_protocol(cfg: DictConfig, dm, best_path: str | None) -> dict[str, Any]:
    """The best checkpoint scored on the validation images under the other crop protocol.

    A GT-centred run (the literature's protocol) is also scored with a label-free image-centred
    crop, and a label-free run with the GT-centred one, so that every accuracy can stand beside
    both: ``val_labelfree/acc`` (``val_gt/acc``), ``.../acc_top{k}`` and the fixed-grasp floor of
    the same training targets under that protocol, ``.../acc_constant``. Evaluation only.
    """
    if not best_path or "val" not in dm.stores or dm.eval_augment or not cfg.get("score_other_protocol", True):
        return {}
    kind = "label_free" if dm.crop_center == "gt" else "gt"
    view = dm.view.replace(crop_center=LABEL_FREE_CENTER if kind == "label_free" else "gt")
    detector = Detector.from_checkpoint(best_path)
    found = detect_dataset(detector, dm.eval_dataset("val", view), dm.val_batch_size)
    prefix = PROTOCOL_PREFIX[kind]
    metrics = {f"{prefix}/acc": float(topk_success(found.grasps, found.gts, 1).mean())}
    for k in detector.model.topk:
        metrics[f"{prefix}/acc_top{k}"] = float(topk_success(found.grasps, found.gts, k).mean())
    floor = fixed_grasp_floor(dm.plain_view_grasps("train"), dm.plain_view_grasps("val", view), dm.input_size,
                              *floor_encoding(cfg))
    metrics[f"{prefix}/acc_constant"] = floor["acc"]
    log.info("%s scored %s: %s", best_path, "label-free (image-centred crop)" if kind == "label_free"
             else "with the GT-centred crop", ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
    return {"protocol": kind, "crop_center": view.crop_center, "checkpoint": best_path, "metrics": metrics}


def fit_result(cfg: DictConfig, trainer, model, dm, history: list[dict], best_ckpt, tensorboard, run_dir: Path,
               metrics: dict[str, float], best_path: str | None) -> dict[str, Any]:
    """The completed record's contents after ``trainer.fit`` (and test): every metric of the module
    docstring, the summary line logged, and where the checkpoints are."""
    final = {
        "val/acc": metrics.get("val/acc", math.nan),
        "val/acc_best": metrics.get("val/acc_best", math.nan),
        "val/loss": metrics.get("val/loss", math.nan),
        "train/loss": metrics.get("train/loss", math.nan),
    }
    final.update({k: v for k, v in metrics.items() if k.startswith(("val/acc_top", "test/"))})
    baseline = None
    if "val" in dm.stores and not dm.eval_augment:
        # what one fixed grasp scores: the floor a trained model must beat (see fixed_grasp_floor)
        baseline = fixed_grasp_floor(dm.plain_view_grasps("train"), dm.plain_view_grasps("val"), dm.input_size,
                                     *floor_encoding(cfg))
        final["val/acc_constant"] = baseline["acc"]
    other = other_protocol(cfg, dm, best_path)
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
