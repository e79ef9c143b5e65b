"""Training callbacks: the per-epoch history and line, the stop on a non-finite loss, the TensorBoard image grid,
and the moving average of the weights."""

from __future__ import annotations

import logging
import math
import time

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import WeightAveraging

from .data.datamodule import listing
from .errors import TrainingDiverged
from .grasp import GT_COLOUR, draw_detections, draw_heatmap, draw_rectangles, grasps_to_corners

log = logging.getLogger(__name__)


class MetricsHistory(L.Callback):
    """Keeps every epoch's logged scalars, for ``metrics.json`` and the report's curves."""

    KEYS = ("train/loss", "val/loss", "val/acc", "val/acc_best", "lr")

    def __init__(self):
        self.history: list[dict] = []

    # An epoch's scalars are all logged once its training epoch ends (validation
    # runs inside it): in this callback's on_train_epoch_end, which Lightning calls
    # before the checkpoint callbacks' (they run last), so a checkpoint saved at
    # the end of the training epoch holds the epoch's row. The next epoch's start
    # and the end of fitting record any row still missing (a checkpoint saved
    # earlier, at validation end, lacks its own epoch's row).
    def _record(self, trainer, epoch: int) -> None:
        if epoch < 0 or any(r["epoch"] == epoch for r in self.history):
            return
        row = {"epoch": epoch, "step": int(trainer.global_step)}
        # and a family's loss terms (the dense family's train/loss_quality, val/loss_angle, ...)
        terms = sorted(k for k in trainer.callback_metrics if k.startswith(("train/loss_", "val/loss_")))
        for k in (*self.KEYS, *terms):
            v = trainer.callback_metrics.get(k)
            if v is not None:
                row[k] = float(v)
        self.history.append(row)

    def on_train_epoch_end(self, trainer, pl_module):
        self._record(trainer, trainer.current_epoch)

    def on_train_epoch_start(self, trainer, pl_module):
        self._record(trainer, trainer.current_epoch - 1)

    def on_fit_end(self, trainer, pl_module):
        self._record(trainer, trainer.current_epoch - 1)

    def state_dict(self):
        return {"history": self.history}

    def load_state_dict(self, state_dict):
        # Lightning restores callback state for every stage, so `trainer.test(ckpt_path=best)`
        # after fitting loads best.ckpt's older history: keep the rows already recorded and
        # add only the checkpoint's others (a resumed fit starts empty and gets them all)
        known = {r["epoch"] for r in self.history}
        rows = [dict(r) for r in state_dict.get("history", []) if r["epoch"] not in known]
        self.history = sorted(self.history + rows, key=lambda r: r["epoch"])


class TrainingStarted(L.Callback):
    """Marks ``progress.training`` once training starts (a resumed checkpoint restored): from then on the
    folder's record is this run's (:class:`src.record.RunRecord`)."""

    def __init__(self, progress):
        self.progress = progress

    def on_train_start(self, trainer, pl_module):
        self.progress.training = True


class StopOnNonFinite(L.Callback):
    """Stops a training whose loss goes NaN or infinite at the first such batch, raising
    :class:`~src.errors.TrainingDiverged` with the batch's samples named (and which of them carry non-finite
    inputs); the run then records ``status: diverged``, never ``completed``.

    Lightning's own check (``EarlyStopping(check_finite=True)``) looks at a monitored metric once an epoch
    and then ends the run as if it had finished; ``detect_anomaly`` slows every step. This check costs one
    ``isfinite`` a batch and stops at once, before any checkpoint of the poisoned weights is written.
    """

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        loss = outputs.get("loss") if isinstance(outputs, dict) else outputs
        if loss is None or bool(torch.isfinite(loss.detach()).all()):
            return
        names, bad = [], []
        images = batch.get("image") if isinstance(batch, dict) else None
        store = getattr(getattr(trainer, "datamodule", None), "stores", {}).get("train")
        inputs = batch.get("x", batch.get("features")) if isinstance(batch, dict) else None
        if images is not None:
            idx = [int(i) for i in torch.as_tensor(images).reshape(-1)]
            names = [str(store.names[i]) if store is not None else f"#{i}" for i in idx]
            if isinstance(inputs, torch.Tensor) and len(inputs) == len(names):
                finite = torch.isfinite(inputs.detach().float().reshape(len(names), -1)).all(dim=1)
                bad = [n for n, ok in zip(names, finite.tolist()) if not ok]
        where = f"epoch {trainer.current_epoch + 1}, batch {batch_idx + 1}"
        samples = f"; the batch's samples: {listing(sorted(set(names)))}" if names else ""
        inputs_text = (f"; {len(bad)} of them carry non-finite input values: {listing(bad)} (check their depth "
                       "and labels: python -m src.data.prepare)" if bad else
                       "; every input in it is finite, so the optimisation itself diverged: lower optimizer.lr")
        raise TrainingDiverged(f"training diverged: train/loss is {float(loss.detach().float())} at {where}"
                               f"{samples}{inputs_text}. No checkpoint of this epoch was written")


class EpochLine(L.Callback):
    """One log line per epoch: its scalars and wall time, e.g.
    ``epoch 3/25 | train/loss 0.412 | val/acc 0.828 (best 0.844) | 41.2 s``.

    It goes through logging, so Hydra's console handler prints it and its file handler keeps it in
    ``train.log``: a run in a log file (nohup, SLURM, CI) shows its progress without a progress bar's
    carriage returns, whichever extras are installed."""

    KEYS = ("train/loss", "val/loss", "val/acc", "val/acc_top5")

    def __init__(self):
        self._start = None

    def on_train_epoch_start(self, trainer, pl_module):
        self._start = time.perf_counter()

    def on_train_epoch_end(self, trainer, pl_module):
        if not trainer.is_global_zero or trainer.sanity_checking:
            return
        log.info(epoch_line(trainer.current_epoch, trainer.max_epochs, trainer.callback_metrics,
                            time.perf_counter() - self._start if self._start is not None else None))


def epoch_line(epoch: int, max_epochs: int | None, metrics: dict, seconds: float | None) -> str:
    """The text of :class:`EpochLine` (epochs counted from 1)."""
    parts = [f"epoch {epoch + 1}/{max_epochs}" if max_epochs and max_epochs > 0 else f"epoch {epoch + 1}"]
    for k in EpochLine.KEYS:
        v = metrics.get(k)
        if v is None:
            continue
        text = f"{k} {float(v):.3f}"
        if k == "val/acc" and metrics.get("val/acc_best") is not None:
            text += f" (best {float(metrics['val/acc_best']):.3f})"
        parts.append(text)
    if seconds is not None:
        parts.append(f"{seconds:.1f} s")
    return " | ".join(parts)


def grasp_grid(rgb: np.ndarray, gts: torch.Tensor, preds: torch.Tensor, columns: int = 4,
               maps: torch.Tensor | None = None) -> np.ndarray:
    """Views with ground truths (green) and predictions (red: the most confident bold, the others
    thin), tiled; ``H x W x 3`` uint8. ``preds`` is ``(B, 5)`` or ``(B, K, 5)``; with ``maps``
    (``(B, S, S)`` in [0, 1], a dense model's grasp quality) each view has its map beside it."""
    tiles = []
    for b, (img, g, p) in enumerate(zip(rgb, gts, preds)):
        g = g[torch.isfinite(g).all(-1)].cpu().numpy()
        out = draw_rectangles(img, grasps_to_corners(g), GT_COLOUR, 1)
        out = draw_detections(out, p.cpu().numpy().reshape(-1, 5))
        if maps is not None:
            out = np.concatenate([out, draw_heatmap(maps[b].float().cpu().numpy(), out.shape[0])], 1)
        tiles.append(out)
    n = len(tiles)
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    h, w, _ = tiles[0].shape
    grid = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        grid[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
    return grid


class GraspImageLogger(L.Callback):
    """Every ``every_n_epochs`` epochs, log a grid of validation views to TensorBoard."""

    def __init__(self, every_n_epochs: int = 5, n: int = 8):
        self.every_n_epochs, self.n = int(every_n_epochs), int(n)
        self._batch = None

    def on_validation_epoch_end(self, trainer, pl_module):
        if trainer.sanity_checking or self.every_n_epochs <= 0 or self.n <= 0:
            return
        epoch = trainer.current_epoch
        last = epoch + 1 >= (trainer.max_epochs or 0)
        if epoch % self.every_n_epochs and not last:
            return
        experiment = getattr(trainer.logger, "experiment", None)
        if experiment is None or not hasattr(experiment, "add_image"):
            return
        dm = trainer.datamodule
        if self._batch is None:
            self._batch = dm.display_batch("val", self.n)
        b = self._batch
        was_training = pl_module.training
        pl_module.eval()
        with torch.no_grad():
            x = b["x"].to(pl_module.device)
            raw = pl_module(x)
            preds, _ = pl_module.decode(raw)
            maps = pl_module.display_maps(raw)
        pl_module.train(was_training)
        grid = grasp_grid(b["rgb"], b["gts"], preds, maps=maps)
        experiment.add_image("val/predictions", grid, global_step=trainer.global_step, dataformats="HWC")


def ema_decay_at(decay: float, n_averaged: int) -> float:
    """The weight the average keeps at its update number ``n_averaged`` (counted from 0): the plain mean of
    the weights seen so far while they are fewer than 1 / (1 - decay), then the exponential average."""
    return min(decay, n_averaged / (n_averaged + 1.0))


class WeightEMA(WeightAveraging):
    """An exponential moving average of the weights (and buffers), updated after every optimizer step:
    validation, both checkpoints' ``state_dict``, ``trainer.test`` and the model left after fitting all use
    the average, and a resumed run goes on with the raw weights beside it (Lightning's ``WeightAveraging``
    keeps them in the checkpoint). Its first updates are the plain mean of the weights so far
    (:func:`ema_decay_at`), so an early validation does not read a mixture with the random initial weights.
    ``decay: 0`` (the default in ``conf/callbacks/default.yaml``) builds no callback: see :func:`weight_ema`."""

    def __init__(self, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"callbacks.ema.decay={decay}: the average's decay must lie in (0, 1) "
                             "(0.995 keeps about the last 200 steps; 0 turns the average off)")
        self.decay = float(decay)
        d = self.decay

        def avg_fn(averaged, current, n_averaged):
            k = ema_decay_at(d, int(n_averaged))
            return averaged * k + current * (1.0 - k)

        super().__init__(avg_fn=avg_fn)

    def on_load_checkpoint(self, trainer, pl_module, checkpoint) -> None:
        # Lightning's callback loads a checkpoint's raw weights into the module whenever its average exists,
        # so trainer.test(ckpt_path=best) after fitting would score the raw weights. Only a resumed fit wants
        # them; every other stage keeps the averaged state_dict the checkpoint was loaded with.
        if trainer.state.fn == "fit":
            super().on_load_checkpoint(trainer, pl_module, checkpoint)


def weight_ema(decay: float = 0.0) -> WeightEMA | None:
    """``callbacks.ema`` of the configs: the moving average with this decay, or none for ``decay: 0``."""
    return WeightEMA(decay) if decay else None


class _DropAdverts(logging.Filter):
    """Drops Lightning's advertisement of its cloud logger ("Tip: ... litlogger ...")."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "litlogger" not in record.getMessage()


def quiet_console() -> None:
    """One line per log message, and no adverts.

    Lightning gives its loggers console handlers of their own when it is imported; under Hydra, whose
    handlers sit on the root logger, every Lightning INFO line was then printed twice (once bare, once
    through Hydra's format). Lightning's handlers are removed so that its messages reach the console
    once, through the root logger's handlers, where a filter also drops the litlogger tip. Call it
    after Hydra has configured logging (inside the task function); Lightning, imported at the top of this
    module, has installed its handlers by then.
    """
    for name in ("lightning", "lightning.pytorch", "lightning.fabric"):
        lg = logging.getLogger(name)
        lg.handlers.clear()
        lg.propagate = True
    root = logging.getLogger()
    for handler in root.handlers or [logging.lastResort]:
        if handler is not None and not any(isinstance(f, _DropAdverts) for f in handler.filters):
            handler.addFilter(_DropAdverts())
