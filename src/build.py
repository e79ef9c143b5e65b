"""Everything a training run is built from, read from its composed config: the run folder, the model, the
data module with its augmentation, the callbacks and loggers (with the progress bar that fits where the run
prints), the feature cache where it applies, the thread count, and the trainer settings Lightning would
misread. :mod:`src.train` (and the benchmarks) build a run from these."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from lightning.pytorch.callbacks import ProgressBar, TQDMProgressBar
from omegaconf import DictConfig, OmegaConf, open_dict

from .data.cache import resolve_cache
from .data.view import View
from .errors import ConfigError, positive_int
from .utils import instantiate, stderr_is_terminal

log = logging.getLogger("src.train")


def run_dir_of(cfg: DictConfig) -> Path:
    """The job's folder: Hydra's output dir, or ``cfg.run_dir`` when composed outside Hydra."""
    if cfg.get("run_dir"):
        return Path(cfg.run_dir)
    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    raise ConfigError("no run folder: call through `python -m src.train` or set run_dir")


def abs_path(path: str) -> str:
    return hydra.utils.to_absolute_path(str(path)) if HydraConfig.initialized() else os.path.abspath(str(path))


def is_multirun() -> bool:
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def build_module(cfg: DictConfig):
    """The model of ``cfg.model`` (its ``_target_`` names the family's class), untrained."""
    return instantiate(cfg.model, _recursive_=False, _convert_="all")


def view_of(cfg: DictConfig) -> View:
    """The run's view, from its ``view`` node (every key checked by :class:`~src.data.view.View`)."""
    return View.from_dict(OmegaConf.to_container(cfg.view, resolve=True))


def build_augmentation(cfg: DictConfig):
    return instantiate(cfg.augmentation)


def build_datamodule(cfg: DictConfig):
    """The data module of ``cfg.data`` (``_target_``), with the run's view (the ``view`` node, the one the model
    saves as its ``preprocessing``), augmentation, seed and evaluation settings."""
    # partial first: the augmentation is an object, which instantiate would try to turn into a config
    make = instantiate(cfg.data, _partial_=True)
    return make(view=view_of(cfg), augmentation=build_augmentation(cfg), seed=int(cfg.seed),
                eval_augment=bool(cfg.eval.augment), eval_augment_batches=int(cfg.eval.batches),
                eval_augment_batch_size=int(cfg.eval.batch_size))


def progress_bar(setting, callbacks: list) -> bool:
    """``trainer.enable_progress_bar``: ``auto`` shows a live bar only on a terminal (a run in a log file
    gets :class:`src.callbacks.EpochLine`'s one line per epoch instead). A bar is always tqdm's, so a
    run looks the same whether or not ``rich`` is installed (Lightning would switch to its rich bar,
    which prints nothing to a file until the run ends)."""
    if isinstance(setting, str):
        if setting.lower() != "auto":
            raise ConfigError(f"trainer.enable_progress_bar must be true, false or auto, got {setting!r}")
        setting = stderr_is_terminal()
    if setting and not any(isinstance(c, ProgressBar) for c in callbacks):
        callbacks.append(TQDMProgressBar())
    return bool(setting)


def build_callbacks(cfg: DictConfig) -> list:
    """Every callback of ``cfg.callbacks`` that has a ``_target_``."""
    built = [instantiate(node) for node in (cfg.get("callbacks") or {}).values()
             if isinstance(node, DictConfig) and "_target_" in node]
    return [c for c in built if c is not None]      # a factory may build none (callbacks.ema.decay: 0)


def build_loggers(cfg: DictConfig) -> list:
    return [instantiate(node) for node in (cfg.get("logger") or {}).values()
            if isinstance(node, DictConfig) and "_target_" in node]


def attach_cache(cfg: DictConfig, model, dm) -> None:
    """Train the head on cached features where the cache applies (``cache=auto|on|off``)."""
    cc = cfg.cache
    if not resolve_cache(str(cc.mode), model.encoder_frozen(), dm.augmentation):
        return
    use_cuda = torch.cuda.is_available() and str(cfg.trainer.get("accelerator", "auto")) in ("auto", "gpu", "cuda")
    device = torch.device("cuda" if use_cuda else "cpu")
    cuda_bf16 = use_cuda and "bf16" in str(cfg.trainer.get("precision", ""))
    precision = "bf16" if (cuda_bf16 or (model.autocast and not use_cuda)) else "fp32"
    encoder = model.encoder_and_rest()[0]          # the frozen encoder whose features are cached
    if encoder is None:
        raise ConfigError(f"the {model.family} family says its encoder is frozen (encoder_frozen) but names no "
                          f"encoder (encoder_and_rest); set cache=off")
    encoder.to(device)

    def features_fn(x):
        x = x.to(device, non_blocking=True)
        if cuda_bf16:
            with torch.autocast("cuda", dtype=torch.bfloat16):
                return model.features(x)
        return model.features(x)

    spec = {**model.feature_cache_spec(), "precision": precision}
    dm.use_feature_cache(features_fn, model.feature_dim, spec, abs_path(cc.dir), str(cc.dtype), int(cc.batch_size),
                         int(cc.workers))


def threads_per_job(cfg: DictConfig) -> int:
    """Torch threads for this job: ``threads`` when set, else the cores shared among
    the jobs a parallel launcher (joblib's ``n_jobs``) runs at once, so that they
    don't oversubscribe the machine."""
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


def with_run_dir(cfg: DictConfig, run_dir: Path) -> DictConfig:
    """A copy of ``cfg`` whose ``run_dir`` is the job's folder (the callbacks' and loggers' configs use it)."""
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.run_dir = str(run_dir)
    return cfg
