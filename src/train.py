"""Train a grasp detector: ``python -m src.train [overrides]``, sweeps with ``-m``.

``train(cfg)`` does the work and returns the record; ``main()`` is the Hydra entry point and returns
``val/acc_best`` for sweepers. Each job writes into its own folder (Hydra's run or sweep subdir), which it
owns (:mod:`src.runlock`): ``.hydra/``, TensorBoard events, ``checkpoints/best.ckpt`` and ``last.ckpt``, and
``metrics.json``, whose status tells how the run ended (:class:`src.record.RunRecord`: ``completed``,
``failed``, ``diverged`` or ``interrupted``; the process then exits with 128 + the signal's number). A failing
job inside a multirun records its failure and the sweep goes on. What a run is built from is
:mod:`src.build`; what it scored, :mod:`src.scoring`.
"""

from __future__ import annotations

import logging
import math
import sys
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import DictConfig, OmegaConf

from . import renamed, runlock
from .build import (attach_cache, build_callbacks, build_datamodule, build_loggers, build_module,
                    check_trainer, is_multirun, progress_bar, run_dir_of, threads_per_job, with_run_dir)
from .callbacks import MetricsHistory, TrainingStarted, quiet_console
from .errors import USER_ERRORS, ConfigError, run_or_exit
from .inference import resume_point
from .record import Progress, RunInterrupted, RunRecord, completed_record
from .scoring import PostFitScoring, fit_result, floor_encoding
from .utils import writable_folder

log = logging.getLogger("src.train")

OPTIMISED_METRIC = "val/acc_best"


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit one configuration; returns the record written to ``metrics.json``. Raises
    :class:`~src.record.RunInterrupted` (a KeyboardInterrupt) after recording an interrupted run."""
    run_dir = run_dir_of(cfg)
    with runlock.hold(run_dir):
        done = completed_record(run_dir, cfg) if is_multirun() and cfg.get("skip_completed", True) else None
        if done is not None:        # a rerun of a killed sweep: this job finished before
            log.info("job already completed in %s with these settings: skipped (skip_completed=false retrains "
                     "it)", run_dir)
            return done
        run = RunRecord(cfg, run_dir, rank=runlock.launcher_rank())
        with run as progress:
            progress.result = _fit(cfg, run_dir, progress)
        return run.record


def _fit(cfg: DictConfig, run_dir: Path, progress: Progress) -> dict[str, Any]:
    cfg = with_run_dir(cfg, run_dir)
    renamed.check_config(cfg)
    check_trainer(cfg)
    # a wrong checkpoint fails here, before the model and the data
    resume = resume_point(cfg.get("ckpt_path"), bool(cfg.get("resume")), run_dir,
                          OmegaConf.select(cfg, "model.family"), OmegaConf.select(cfg, "backbone.name"),
                          cfg.trainer.get("max_epochs"), OmegaConf.select(cfg, "model.net.name"))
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
    attach_cache(cfg, model, dm)
    callbacks = build_callbacks(cfg)
    history = next((c for c in callbacks if isinstance(c, MetricsHistory)), None) or MetricsHistory()
    callbacks += ([history] if history not in callbacks else []) + [TrainingStarted(progress)]
    progress.history = history.history
    best_ckpt = next((c for c in callbacks if isinstance(c, ModelCheckpoint) and c.monitor), None)
    scoring = PostFitScoring(floor_encoding(cfg.model), best_ckpt, bool(cfg.get("score_other_protocol", True)))
    callbacks.append(scoring)
    for c in callbacks:     # an unwritable checkpoint folder is one error now, not "best.ckpt does not exist" later
        if isinstance(c, ModelCheckpoint) and c.dirpath:
            writable_folder(c.dirpath, "checkpoint folder (callbacks.checkpoint.dirpath)")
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
    # under DDP the other processes stop here; rank 0 (scored after fit by PostFitScoring) times and records
    result = (fit_result(cfg, trainer, model, dm, history.history, best_ckpt, tensorboard, run_dir, metrics,
                         best_path, scoring) if trainer.is_global_zero else {})
    dm.release()        # a sweep runs its jobs in one process: let go of this job's decoded images and caches
    return result


def main() -> float:
    """``python -m src.train``: an override with a key that moved is refused with the new key's name before Hydra
    composes (which would answer it with "not in struct"); then Hydra's entry point, :func:`hydra_main`."""
    run_or_exit(renamed.check_overrides, sys.argv[1:])
    return hydra_main()


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def hydra_main(cfg: DictConfig) -> float:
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
        if isinstance(exc, USER_ERRORS) and not is_multirun():
            # a mistake the user can fix: say what and where, without a traceback
            log.error("%s", exc)
            print(f"error: {exc}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        if is_multirun():
            # one failing job must not abort the sweep: metrics.json records the failure
            log.error("job failed: %s: %s", type(exc).__name__, exc)
            return float("nan")
        raise
    return float((record.get("metrics") or {}).get(OPTIMISED_METRIC, math.nan))   # none on DDP ranks > 0


if __name__ == "__main__":
    main()
