"""Train a grasp detector: ``python -m src.train [overrides]``, sweeps with ``-m``.

``train(cfg)`` does the work and returns the metrics; ``main()`` is the
``@hydra.main`` entry point and returns ``val/acc_best`` for sweepers. Each
job writes into its own folder (Hydra's run or sweep subdir): ``.hydra/``,
TensorBoard events, ``checkpoints/best.ckpt`` and ``last.ckpt``, and
``metrics.json`` (final and best metrics, config essentials, wall time,
status). A failing job inside a multirun records ``status: failed`` and its
error, and the sweep goes on.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict

from .errors import USER_ERRORS, ConfigError
from .record import essentials, write_record
from .utils import git_commit, quiet_console

log = logging.getLogger("src.train")

OPTIMISED_METRIC = "val/acc_best"


def run_dir_of(cfg: DictConfig) -> Path:
    """The job's folder: Hydra's output dir, or ``cfg.run_dir`` when composed outside Hydra."""
    if cfg.get("run_dir"):
        return Path(cfg.run_dir)
    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    raise ConfigError("no run folder: call through `python -m src.train` or set run_dir")


def _abs(path: str) -> str:
    return hydra.utils.to_absolute_path(str(path)) if HydraConfig.initialized() else os.path.abspath(str(path))


def _is_multirun() -> bool:
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def build_module(cfg: DictConfig):
    """The model of ``cfg.model`` (its ``_target_`` names the family's class), untrained."""
    from .utils import instantiate

    return instantiate(cfg.model, _recursive_=False, _convert_="all")


def build_augmentation(cfg: DictConfig):
    from .utils import instantiate

    return instantiate(cfg.augmentation)


def build_datamodule(cfg: DictConfig):
    """The data module of ``cfg.data`` (``_target_``), with the run's augmentation, depth placement,
    seed and evaluation settings."""
    from .utils import instantiate

    # partial first: the augmentation is an object, which instantiate would try to turn into a config
    make = instantiate(cfg.data, _partial_=True)
    return make(augmentation=build_augmentation(cfg), depth=cfg.depth.placement, seed=int(cfg.seed),
                eval_augment=bool(cfg.eval.augment), eval_augment_batches=int(cfg.eval.batches),
                eval_augment_batch_size=int(cfg.eval.batch_size))


def build_callbacks(cfg: DictConfig) -> list:
    """Every callback of ``cfg.callbacks`` that has a ``_target_``."""
    from .utils import instantiate

    return [instantiate(node) for node in (cfg.get("callbacks") or {}).values()
            if isinstance(node, DictConfig) and "_target_" in node]


def build_loggers(cfg: DictConfig) -> list:
    from .utils import instantiate

    return [instantiate(node) for node in (cfg.get("logger") or {}).values()
            if isinstance(node, DictConfig) and "_target_" in node]


def _attach_cache(cfg: DictConfig, model, dm) -> None:
    """Train the head on cached features where the cache applies (``cache=auto|on|off``)."""
    import torch

    from .data.cache import CacheError, resolve_cache, weights_digest

    cc = cfg.cache
    if not model.caches_features:
        if str(cc.mode) == "on":
            raise CacheError(f"cache=on, but the {model.family} family trains its whole network, so there are no "
                             f"frozen features to cache; use cache=auto or cache=off")
        log.info("feature cache: off, because the %s family trains its whole network", model.family)
        return
    if not resolve_cache(str(cc.mode), model.freeze, model.hparams.bn, dm.augmentation):
        return
    use_cuda = torch.cuda.is_available() and str(cfg.trainer.get("accelerator", "auto")) in ("auto", "gpu", "cuda")
    device = torch.device("cuda" if use_cuda else "cpu")
    cuda_bf16 = use_cuda and "bf16" in str(cfg.trainer.get("precision", ""))
    precision = "bf16" if (cuda_bf16 or (model.autocast and not use_cuda)) else "fp32"
    model.backbone.to(device)

    def features_fn(x):
        x = x.to(device, non_blocking=True)
        if cuda_bf16:
            with torch.autocast("cuda", dtype=torch.bfloat16):
                return model.features(x)
        return model.features(x)

    hp = model.hparams
    spec = {"name": hp.backbone, "pool": hp.pool, "pool_size": hp.pool_size, "in_channels": hp.in_channels,
            "weights": weights_digest(model.backbone), "precision": precision,
            "channels_last": hp.channels_last}
    dm.use_feature_cache(features_fn, model.feature_dim, spec, _abs(cc.dir), str(cc.dtype), int(cc.batch_size),
                         int(cc.workers))


def threads_per_job(cfg: DictConfig) -> int:
    """Torch threads for this job: ``threads`` when set, else the cores shared among
    the jobs a parallel launcher (joblib's ``n_jobs``) runs at once, so that they
    don't oversubscribe the machine."""
    import torch

    if cfg.get("threads"):
        return max(1, int(cfg.threads))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    parallel = 1
    if HydraConfig.initialized():
        launcher = HydraConfig.get().launcher
        if "joblib" in str(launcher.get("_target_", "")):
            n_jobs = int(launcher.get("n_jobs", -1) or -1)
            parallel = cores if n_jobs < 0 else n_jobs
    return max(1, min(torch.get_num_threads(), cores) // max(1, parallel)) if parallel > 1 else torch.get_num_threads()


def _resume_path(cfg: DictConfig, run_dir: Path) -> str | None:
    if cfg.get("ckpt_path"):
        p = Path(_abs(cfg.ckpt_path))
        if not p.is_file():
            raise ConfigError(f"ckpt_path={cfg.ckpt_path}: no such checkpoint file")
        return str(p)
    if cfg.get("resume"):
        p = run_dir / "checkpoints" / "last.ckpt"
        if not p.is_file():
            raise ConfigError(
                f"resume=true but {p} does not exist; pass hydra.run.dir=<the run folder to resume> "
                f"or ckpt_path=<checkpoint>")
        return str(p)
    return None


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit one configuration; returns the metrics written to ``metrics.json``."""
    run_dir = run_dir_of(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    started = time.time()
    record: dict[str, Any] = {"status": "running", "run_dir": str(run_dir), "git_commit": git_commit()}
    try:
        record.update(_fit(cfg, run_dir))
        record["status"] = "completed"
    except KeyboardInterrupt:
        record.update(status="interrupted", error="KeyboardInterrupt")
        raise
    except Exception as exc:
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc())
        raise
    finally:
        record["wall_time_s"] = round(time.time() - started, 3)
        try:
            record["config"] = essentials(cfg)
        except Exception:  # a config so broken that even its essentials fail
            record["config"] = {}
        write_record(run_dir, record)
    return record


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
    from .inference import Detector, detect_dataset
    from .metrics import fixed_grasp_floor, topk_success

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
                              bool(cfg.output_norm), str(cfg.angle))
    metrics[f"{prefix}/acc_constant"] = floor["acc"]
    log.info("%s scored %s: %s", best_path, "label-free (image-centred crop)" if kind == "label_free"
             else "with the GT-centred crop", ", ".join(f"{k} {v:.3f}" for k, v in metrics.items()))
    return {"protocol": kind, "crop_center": view.crop_center, "checkpoint": best_path, "metrics": metrics}


def _with_run_dir(cfg: DictConfig, run_dir: Path) -> DictConfig:
    """A copy of ``cfg`` whose ``run_dir`` is the job's folder (the callbacks' and loggers' configs use it)."""
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.run_dir = str(run_dir)
    return cfg


def _fit(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    import lightning as L
    import torch
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import TensorBoardLogger

    from .callbacks import MetricsHistory
    from .inference import Detector, forward_latency_ms
    from .metrics import fixed_grasp_floor

    cfg = _with_run_dir(cfg, run_dir)
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    torch.set_num_threads(threads_per_job(cfg))
    try:
        model = build_module(cfg)       # fails fast on a bad backbone or missing weights
        dm = build_datamodule(cfg)
    except ValueError as exc:
        # the constructors' checks are all about config values: report them like the other user errors
        if isinstance(exc, USER_ERRORS):
            raise
        raise ConfigError(str(exc)) from exc
    dm.build_source()                   # a wrong data.root fails here, before any training
    _attach_cache(cfg, model, dm)
    callbacks = build_callbacks(cfg)
    history = next((c for c in callbacks if isinstance(c, MetricsHistory)), None)
    if history is None:
        history = MetricsHistory()
        callbacks.append(history)
    best_ckpt = next((c for c in callbacks if isinstance(c, ModelCheckpoint) and c.monitor), None)
    loggers = build_loggers(cfg)
    tensorboard = next((lg for lg in loggers if isinstance(lg, TensorBoardLogger)), None)
    trainer_kwargs = OmegaConf.to_container(cfg.trainer, resolve=True)
    trainer = L.Trainer(default_root_dir=str(run_dir), callbacks=callbacks, logger=loggers or False,
                        **trainer_kwargs)
    resume = _resume_path(cfg, run_dir)
    trainer.fit(model, datamodule=dm, ckpt_path=resume)
    if trainer.interrupted:
        raise KeyboardInterrupt
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    best_path = (best_ckpt.best_model_path or None) if best_ckpt is not None else None
    if cfg.get("test", True) and "test" in dm.stores:
        out = trainer.test(model, datamodule=dm, ckpt_path=best_path or None, verbose=False)
        metrics.update({k: float(v) for k, v in (out[0] if out else {}).items()})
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
                                     bool(cfg.output_norm), str(cfg.angle))
        final["val/acc_constant"] = baseline["acc"]
    other = other_protocol(cfg, dm, best_path)
    latency = forward_latency_ms(Detector(model)) if cfg.get("record_latency", True) else None
    final.update(other.pop("metrics", {}))
    best_epoch = None
    if history.history:
        best_row = max(history.history, key=lambda r: r.get("val/acc", -1))
        best_epoch = best_row["epoch"]
    if tensorboard is not None:
        flat = {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                for k, v in essentials(cfg).items() if v is not None}
        tensorboard.log_hyperparams(flat, metrics={k: v for k, v in final.items() if not math.isnan(v)})
        tensorboard.finalize("success")
    ckpt_dir = Path(best_ckpt.dirpath) if best_ckpt is not None else run_dir / "checkpoints"
    parts = [f"val/acc {final['val/acc']:.3f} (best {final['val/acc_best']:.3f}"
             + (f" at epoch {best_epoch}" if best_epoch is not None else "")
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
            "latency_ms": latency,
            "data": dm.describe(), "history": history.history}


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> float:
    quiet_console()
    try:
        record = train(cfg)
    except Exception as exc:
        if isinstance(exc, USER_ERRORS) and not _is_multirun():
            # a mistake the user can fix: say what and where, without a traceback
            log.error("%s", exc)
            print(f"error: {exc}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        if _is_multirun():
            # one failing job must not abort the sweep: metrics.json records the failure
            log.error("job failed: %s: %s", type(exc).__name__, exc)
            return float("nan")
        raise
    return float(record["metrics"].get(OPTIMISED_METRIC, math.nan))


if __name__ == "__main__":
    main()
