"""Train a grasp detector: ``python -m src.train [overrides]``, sweeps with ``-m``.

``train(cfg)`` does the work and returns the metrics; ``main()`` is the
``@hydra.main`` entry point and returns ``val/acc_best`` for sweepers. Each
job writes into its own folder (Hydra's run or sweep subdir): ``.hydra/``,
TensorBoard events, ``checkpoints/best.ckpt`` and ``last.ckpt``, and
``metrics.json`` (final and best metrics, config essentials, wall time,
status). A failing job inside a multirun records ``status: failed`` and its
error, and the sweep goes on.

The record tells the truth about how a run ended: ``completed``; ``failed``
with the error; ``interrupted`` on Ctrl-C (SIGINT) or SIGTERM, at any point
of :func:`train`, the process then exiting with status 128 + the signal's
number. A record written by an earlier invocation (a resume, or a rerun into
the same folder) is replaced only once this invocation has started training;
a failure or interrupt before that goes to ``metrics.attempt-<time>.json``
beside it.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict

from . import runlock
from .errors import USER_ERRORS, ConfigError, TrainingDiverged, positive_int
from .runlock import RANK_VARIABLES, launcher_rank  # noqa: F401  (RANK_VARIABLES: the DDP tests read it here)
from .record import RECORD_NAME, attempt_record_name, essentials, rank_record_name, write_record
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


#: ``val/acc_last5``: the mean of the last epochs' val/acc, steadier than one epoch's (issue #17's figure)
LAST_EPOCHS = 5


def last_epochs_mean(history: list[dict], key: str, n: int = LAST_EPOCHS) -> float:
    """The mean of ``key`` over the last ``n`` epochs of ``history`` that have it (fewer when the run is
    shorter; NaN when none has it)."""
    values = [r[key] for r in history if r.get(key) is not None][-n:]
    return float(sum(values) / len(values)) if values else math.nan


def progress_bar(setting, callbacks: list) -> bool:
    """``trainer.enable_progress_bar``: ``auto`` shows a live bar only on a terminal (a run in a log file
    gets :class:`src.callbacks.EpochLine`'s one line per epoch instead). A bar is always tqdm's, so a
    run looks the same whether or not ``rich`` is installed (Lightning would switch to its rich bar,
    which prints nothing to a file until the run ends)."""
    from lightning.pytorch.callbacks import ProgressBar, TQDMProgressBar

    if isinstance(setting, str):
        if setting.lower() != "auto":
            raise ConfigError(f"trainer.enable_progress_bar must be true, false or auto, got {setting!r}")
        setting = sys.stderr.isatty()
    if setting and not any(isinstance(c, ProgressBar) for c in callbacks):
        callbacks.append(TQDMProgressBar())
    return bool(setting)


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

    if cfg.get("threads") is not None:
        return positive_int(cfg.threads, "threads")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    parallel = 1
    if HydraConfig.initialized():
        launcher = HydraConfig.get().launcher
        if "joblib" in str(launcher.get("_target_", "")):
            n_jobs = int(launcher.get("n_jobs", -1) or -1)
            parallel = cores if n_jobs < 0 else n_jobs
    return max(1, min(torch.get_num_threads(), cores) // max(1, parallel)) if parallel > 1 else torch.get_num_threads()


def check_trainer(cfg: DictConfig) -> None:
    """Trainer settings Lightning would accept but read as something else."""
    value = cfg.trainer.get("max_epochs")
    if value is None:
        return
    try:
        epochs = int(value)
    except (TypeError, ValueError):
        epochs = None
    if epochs is None or epochs < 1 or epochs != value:
        # Lightning reads max_epochs=-1 as "no limit": a run that never ends and never says why
        raise ConfigError(f"trainer.max_epochs={value}: must be a whole number of epochs, at least 1 "
                          f"(Lightning would read {value} as 'train forever')")


@dataclass
class ResumePoint:
    """The checkpoint a run resumes from: its path, the config key that named it, its contents."""

    path: str
    key: str
    ckpt: dict = field(repr=False)

    def check_model(self, model) -> None:
        """The configured model has every weight of the checkpoint, in the same shapes; else a user error
        saying so, rather than Lightning's state-dict traceback halfway through the restore."""
        from .errors import CheckpointError

        mine = {k: tuple(v.shape) for k, v in model.state_dict().items()}
        theirs = {k: tuple(getattr(v, "shape", ())) for k, v in self.ckpt["state_dict"].items()}
        diffs = ([f"{k} is {theirs[k]} there, {mine[k]} here" for k in mine if k in theirs and mine[k] != theirs[k]]
                 + [f"{k} only here" for k in mine if k not in theirs]
                 + [f"{k} only there" for k in theirs if k not in mine])
        if diffs:
            more = f" and {len(diffs) - 3} more" if len(diffs) > 3 else ""
            raise CheckpointError(f"{self.key}: checkpoint {self.path} does not fit the configured model "
                                  f"({'; '.join(diffs[:3])}{more}); resume with the settings it was trained with")


def resume_point(cfg: DictConfig, run_dir: Path) -> ResumePoint | None:
    """The checkpoint of ``ckpt_path=`` or ``resume=true``, checked as predict checks one
    (:func:`src.inference.inspect_checkpoint`) and against the configured family and backbone;
    before any data work, so that a wrong file costs no data set decoding."""
    from .errors import CheckpointError
    from .inference import inspect_checkpoint
    from .models import family_class

    if cfg.get("ckpt_path"):
        key, p = f"ckpt_path={cfg.ckpt_path}", Path(_abs(cfg.ckpt_path))
        if not p.is_file():
            raise ConfigError(f"{key}: no such checkpoint file")
    elif cfg.get("resume"):
        key, p = "resume=true", run_dir / "checkpoints" / "last.ckpt"
        if not p.is_file():
            raise ConfigError(
                f"resume=true but {p} does not exist; pass hydra.run.dir=<the run folder to resume> "
                f"or ckpt_path=<checkpoint>")
    else:
        return None
    try:
        ckpt = inspect_checkpoint(p)
    except CheckpointError as exc:
        raise CheckpointError(f"{key}: {exc}") from None
    hp = ckpt["hyper_parameters"]
    theirs = (family_class(hp.get("family")).family, str(hp.get("backbone")))
    ours = (str(OmegaConf.select(cfg, "model.family")), str(OmegaConf.select(cfg, "backbone.name")))
    if theirs != ours:
        raise CheckpointError(
            f"{key}: checkpoint {p} is a {theirs[0]} model with backbone {theirs[1]}, but this run is configured "
            f"as a {ours[0]} model with backbone {ours[1]}; resume with the settings it was trained with "
            f"(model={theirs[0]} backbone={theirs[1]}) or start a new run without {key.split('=')[0]}")
    loop = (ckpt.get("loops") or {}).get("fit_loop") or {}
    done = int(ckpt.get("epoch", 0)) + bool((loop.get("epoch_loop.batch_progress") or {}).get("is_last_batch"))
    max_epochs = cfg.trainer.get("max_epochs")
    if max_epochs is not None and done >= int(max_epochs):
        # Lightning would restore it, train nothing and leave a record without metrics in place of the run's
        raise ConfigError(f"{key}: checkpoint {p} has trained {done} epoch(s) and trainer.max_epochs={max_epochs}, "
                          f"so nothing is left to train; set trainer.max_epochs above {done} to train on")
    return ResumePoint(str(p), key, ckpt)


#: the signals that interrupt a run, recorded as ``status: interrupted``
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C or SIGTERM; its record says ``interrupted``."""

    def __init__(self, reason: str, signum: int | None, record: Path):
        super().__init__(reason)
        self.reason, self.signum, self.record = reason, signum, record

    @property
    def exit_status(self) -> int:
        # the shell's convention for a process ended by a signal (130 for Ctrl-C, 143 for SIGTERM)
        return 128 + (self.signum or signal.SIGINT)


@contextlib.contextmanager
def _stop_on_signals():
    """SIGINT and SIGTERM raise KeyboardInterrupt (the first one; later ones are logged) for the ``with``
    block, and the previous handlers are restored after it. Lightning turns a KeyboardInterrupt into
    ``sys.exit(1)``, stops on SIGTERM only at the end of an epoch, and before fitting a SIGTERM killed the
    process unrecorded; this way both signals reach :func:`train` at once, wherever it is, and are recorded.
    Yields a dict that gets ``signum`` when a signal came."""
    caught: dict[str, int] = {}
    if threading.current_thread() is not threading.main_thread():   # signal handlers: main thread only
        yield caught
        return

    def handler(signum, frame):
        if caught:
            log.warning("%s received again; already stopping", signal.Signals(signum).name)
            return
        caught["signum"] = signum
        raise KeyboardInterrupt

    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        if previous[s] != signal.SIG_IGN:     # a signal the launcher ignores (a background job's SIGINT) stays so
            signal.signal(s, handler)
    try:
        yield caught
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def _reason(exc: BaseException, signum: int | None) -> str:
    if signum is not None:
        name = signal.Signals(signum).name
        return f"interrupted by {name}" + (" (Ctrl-C)" if signum == signal.SIGINT else "")
    return type(exc).__name__ + (f": {exc}" if str(exc) else "")


@dataclass
class Progress:
    """How far :func:`_fit` got: whether training has started (the checkpoint, if any, restored), and the
    epochs recorded so far, for the record of a run that stops early."""

    training: bool = False
    history: list = field(default_factory=list)
    last_ckpt: str | None = None
    rank: int = 0           # the process's global rank under DDP: only rank 0 keeps the record


def _started_callback(progress: Progress):
    import lightning as L

    class TrainingStarted(L.Callback):
        def on_train_start(self, trainer, pl_module):
            progress.training = True

    return TrainingStarted()


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit one configuration; returns the metrics written to ``metrics.json``.

    Under DDP only rank 0 writes ``metrics.json``; another process records a run that it saw fail or
    be interrupted in ``metrics.rank<N>.json`` beside it.
    Raises :class:`RunInterrupted` (a KeyboardInterrupt) after recording an interrupted run.
    """
    run_dir = run_dir_of(cfg)
    with runlock.hold(run_dir):
        return _train_locked(cfg, run_dir)


def _train_locked(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    started = time.time()
    earlier = (run_dir / RECORD_NAME).is_file()     # a resume, or a rerun into the same folder
    progress = Progress(rank=launcher_rank())
    interrupted: RunInterrupted | None = None
    record: dict[str, Any] = {"status": "running", "run_dir": str(run_dir), "git_commit": git_commit()}
    with _stop_on_signals() as caught:
        try:
            record.update(_fit(cfg, run_dir, progress))
            record["status"] = "completed"
        except (KeyboardInterrupt, SystemExit) as exc:
            # Ctrl-C, SIGTERM, or Lightning's sys.exit(1) after catching either
            record.update(status="interrupted", error=_reason(exc, caught.get("signum")))
            if progress.history:
                record.update(epochs=len(progress.history), history=progress.history)
            if progress.last_ckpt and Path(progress.last_ckpt).is_file():
                record["checkpoints"] = {"last": progress.last_ckpt}
            interrupted = RunInterrupted(record["error"], caught.get("signum"), run_dir / RECORD_NAME)
            raise interrupted from None
        except Exception as exc:
            record.update(status="diverged" if isinstance(exc, TrainingDiverged) else "failed",
                          error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
            raise
        finally:
            record["wall_time_s"] = round(time.time() - started, 3)
            try:
                record["config"] = essentials(cfg)
            except Exception:  # a config so broken that even its essentials fail
                record["config"] = {}
            path = None
            if progress.rank != 0:
                # another DDP process of this run: rank 0 writes the one record; this one keeps only
                # what went wrong here (Lightning then stops rank 0, which may have no time to write)
                if record["status"] != "completed":
                    path = write_record(run_dir, record, rank_record_name(progress.rank))
            elif earlier and not progress.training and record["status"] != "completed":
                # this invocation never trained: the folder's record is an earlier run's, keep it
                path = write_record(run_dir, record, attempt_record_name(started))
                log.warning("the earlier record %s is kept as it was; this attempt (%s) is recorded in %s",
                            run_dir / RECORD_NAME, record["status"], path)
            else:
                path = write_record(run_dir, record)
            if interrupted is not None:
                interrupted.record = path
            gc.collect()            # the next job of a sweep starts with this one's memory returned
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


def _fit(cfg: DictConfig, run_dir: Path, progress: Progress | None = None) -> dict[str, Any]:
    import lightning as L
    import torch
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import TensorBoardLogger

    from .callbacks import MetricsHistory
    from .inference import Detector, forward_latency_ms
    from .metrics import fixed_grasp_floor

    progress = progress if progress is not None else Progress()
    cfg = _with_run_dir(cfg, run_dir)
    check_trainer(cfg)
    resume = resume_point(cfg, run_dir)   # a wrong checkpoint fails here, before the model and the data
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
    if resume is not None:
        resume.check_model(model)
    dm.build_source()                   # a wrong data.root fails here, before any training
    _attach_cache(cfg, model, dm)
    callbacks = build_callbacks(cfg)
    history = next((c for c in callbacks if isinstance(c, MetricsHistory)), None)
    if history is None:
        history = MetricsHistory()
        callbacks.append(history)
    callbacks.append(_started_callback(progress))
    progress.history = history.history
    best_ckpt = next((c for c in callbacks if isinstance(c, ModelCheckpoint) and c.monitor), None)
    loggers = build_loggers(cfg)
    tensorboard = next((lg for lg in loggers if isinstance(lg, TensorBoardLogger)), None)
    trainer_kwargs = OmegaConf.to_container(cfg.trainer, resolve=True)
    trainer_kwargs["enable_progress_bar"] = progress_bar(trainer_kwargs.get("enable_progress_bar", "auto"),
                                                         callbacks)
    trainer = L.Trainer(default_root_dir=str(run_dir), callbacks=callbacks, logger=loggers or False,
                        **trainer_kwargs)
    progress.last_ckpt = str(Path(best_ckpt.dirpath or run_dir / "checkpoints") / "last.ckpt") if best_ckpt else None
    progress.rank = int(trainer.global_rank)
    trainer.fit(model, datamodule=dm, ckpt_path=resume.path if resume is not None else None)
    if trainer.interrupted:
        raise KeyboardInterrupt
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    best_path = (best_ckpt.best_model_path or None) if best_ckpt is not None else None
    if cfg.get("test", True) and "test" in dm.stores:
        out = trainer.test(model, datamodule=dm, ckpt_path=best_path or None, verbose=False)
        metrics.update({k: float(v) for k, v in (out[0] if out else {}).items()})
    if not trainer.is_global_zero:
        # under DDP the other processes stop here; rank 0 scores, times and records the run
        dm.release()
        return {}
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
        final["val/acc_last5"] = last_epochs_mean(history.history, "val/acc", LAST_EPOCHS)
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
    result = {"metrics": final, "constant_baseline": baseline, "best_epoch": best_epoch,
              "epochs": int(trainer.current_epoch),
              "checkpoints": {"best": best_path, "last": str(ckpt_dir / "last.ckpt")},
              "model": {"family": model.family, **model.parameter_counts()}, "other_protocol": other or None,
              "latency_ms": latency, "data": dm.describe(), "history": history.history}
    # a sweep runs its jobs in one process: let go of this job's decoded images and caches now
    dm.release()
    return result


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> float:
    quiet_console()
    try:
        record = train(cfg)
    except RunInterrupted as exc:
        # recorded; a sweep stops here too (Ctrl-C means stop everything)
        log.warning("%s; recorded in %s", exc.reason, exc.record)
        if (exc.record.parent / "checkpoints" / "last.ckpt").is_file():
            log.warning("resume with resume=true hydra.run.dir=%s and the same settings", exc.record.parent)
        print(f"{exc.reason}; recorded in {exc.record}", file=sys.stderr, flush=True)
        raise SystemExit(exc.exit_status) from None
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
    return float((record.get("metrics") or {}).get(OPTIMISED_METRIC, math.nan))   # none on DDP ranks > 0


if __name__ == "__main__":
    main()
