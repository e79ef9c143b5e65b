"""One inference path: checkpoint -> view -> forward -> decode -> image pixels.

Every tool that runs a trained detector goes through this module:
:mod:`src.predict` (your own RGB-D images), :mod:`src.evaluate` (a data set
split, batched), :mod:`src.latency` (the batch-1 benchmark) and
:mod:`src.export` (its Python reference). Training's validation uses the same
batched core, :meth:`src.models.family.GraspModel.detect`.

* :func:`inspect_checkpoint` / :func:`load_model`: a rectgrasp checkpoint,
  checked and loaded with ``weights_only=True`` (no pickled code), its family
  found by name (:mod:`src.models.family`), the backbone rebuilt with
  ``pretrained=False`` (every weight comes from the checkpoint, so nothing is
  downloaded).
* :class:`Detector`: the model and its :class:`~src.data.view.View`. For one
  image, :meth:`Detector.detect` finds the crop centre, makes the view,
  runs the network, decodes its ``K`` rectangles (sorted by confidence) and
  maps them back to the original image's pixels through the inverse of the
  view matrix, timing each stage; :meth:`Detector.detect_views` is the
  batched form on views already made.
"""

from __future__ import annotations

import contextlib
import pickle
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader

from .data.centers import Center
from .data.io import MAX_DEPTH_M, fill_depth_holes
from .data.view import View
from .errors import CheckpointError, ConfigError, DataError, RectgraspError
from .grasp import grasps_to_corners, invert, transform_grasps
from .models import family_class
from .models.family import GraspModel


# --------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------

def inspect_checkpoint(path: str | Path) -> dict:
    """The checkpoint's contents (memory-mapped), checked to be a rectgrasp one; else :class:`CheckpointError`."""
    path = Path(path)
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.ckpt")) + sorted(
            f"checkpoints/{p.name}" for p in (path / "checkpoints").glob("*.ckpt"))
        hint = f"; it holds {', '.join(found[:4])}" if found else ""
        raise CheckpointError(f"checkpoint {path} is a folder, not a checkpoint file{hint}: give the file, "
                              f"e.g. <run>/checkpoints/best.ckpt")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(exc))
        plain = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip().splitlines()     # no terminal escape codes
        what = f" (one of them: {found.group(1)})" if found else (f" ({plain[0]})" if plain else "")
        raise CheckpointError(
            f"checkpoint {path} cannot be loaded safely (weights_only=True): it holds pickled Python "
            f"objects{what}, which a rectgrasp checkpoint never does; do not load it unless you made it") from None
    except Exception as exc:
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise CheckpointError(f"checkpoint {path} is not a readable PyTorch checkpoint (corrupt, truncated or "
                              f"another format: {type(exc).__name__}: {first})") from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt or "hyper_parameters" not in ckpt:
        raise CheckpointError(f"checkpoint {path} is not a Lightning checkpoint of a rectgrasp model "
                              f"(no 'state_dict' / 'hyper_parameters')")
    hp = ckpt["hyper_parameters"]
    pre = hp.get("preprocessing") if isinstance(hp, dict) else None
    if not isinstance(pre, dict) or "backbone" not in hp or any(k not in pre for k in ("input_size", "crop_size",
                                                                                        "depth")):
        raise CheckpointError(f"checkpoint {path} is not a rectgrasp checkpoint (its hyper-parameters lack "
                              f"'backbone' / 'preprocessing' with input_size, crop_size and depth)")
    try:
        cls = family_class(hp.get("family"))
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path}: {exc}") from None
    keys = list(ckpt["state_dict"])
    missing = [p for p in cls.checkpoint_prefixes if not any(k.startswith(p) for k in keys)]
    if missing:
        raise CheckpointError(f"checkpoint {path} has no {'/'.join(missing)} weights: not a rectgrasp "
                              f"{cls.family} checkpoint")
    return ckpt


def load_model(path: str | Path, device: str = "cpu") -> GraspModel:
    """The model of a rectgrasp checkpoint, in eval mode (see the module docstring)."""
    path = Path(path)
    ckpt = inspect_checkpoint(path)
    cls = family_class(ckpt["hyper_parameters"].get("family"))
    try:
        hp = cls.upgrade_hparams(dict(ckpt["hyper_parameters"]))
        hp["pretrained"] = False
        model = cls(**hp)
        model.load_state_dict(cls.upgrade_state_dict(dict(ckpt["state_dict"]), hp))
    except ConfigError as exc:          # a setting the checkpoint holds that this version refuses: name the file
        raise CheckpointError(f"checkpoint {path}: {exc}") from None
    except RectgraspError:
        raise
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} does not match the {cls.family} model it describes "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    model.on_load_checkpoint(ckpt)
    return model.to(device).eval()


# --------------------------------------------------------------------------
# Detection
# --------------------------------------------------------------------------

@dataclass
class Detection:
    """A detector's rectangles for one image, most confident first."""

    grasps: np.ndarray                # (K, 5) x, y, theta, w, h in original image pixels
    scores: np.ndarray                # (K,) confidence, decreasing
    view_grasps: np.ndarray           # (K, 5) in view (network input) pixels
    matrix: np.ndarray                # 2 x 3, original image -> view
    center: Center
    raw: np.ndarray                   # the network's raw outputs for this view
    latency_ms: dict = field(default_factory=dict)

    @property
    def grasp(self) -> np.ndarray:
        return self.grasps[0]

    @property
    def corners(self) -> np.ndarray:
        """``(K, 4, 2)`` corners in original image pixels."""
        return grasps_to_corners(self.grasps)


def to_image(view_grasps, matrix: np.ndarray) -> np.ndarray:
    """Grasps in view pixels -> original image pixels, through the inverse of the view matrix."""
    return transform_grasps(np.asarray(view_grasps, dtype=np.float64), invert(matrix))


class Detector:
    """A trained model and its view: image in, rectangles in image pixels out.

    ``forward`` replaces the model's forward (a compiled one, say) and ``amp``
    gives the context it runs in (bf16 autocast, say); by default the model
    runs as it is.
    """

    def __init__(self, model: GraspModel, forward: Callable | None = None,
                 amp: Callable[[], Any] | None = None):
        self.model = model.eval()
        self.view: View = model.view
        # `is None`, not `or`: a compiled module answers truth tests through its model's __len__
        self.forward = model if forward is None else forward
        self.amp = contextlib.nullcontext if amp is None else amp

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu") -> "Detector":
        return cls(load_model(path, device))

    def warm_up(self) -> None:
        """One forward pass on a blank view, so that later timings are the steady-state ones."""
        s = self.view.input_size
        self.detect_views(torch.zeros(1, self.view.in_channels, s, s))

    def center(self, rgb: np.ndarray, depth: np.ndarray, crop_center: str | None = None,
               point: Sequence[float] | None = None) -> Center:
        kind = crop_center or ("image" if self.view.crop_center == "gt" else self.view.crop_center)
        if kind == "gt":
            raise DataError("crop_center=gt needs ground-truth labels; use image, point or depth")
        return self.view.center(rgb.shape, None, depth, point, kind)

    @torch.no_grad()
    def run(self, x: torch.Tensor) -> torch.Tensor:
        """The network's raw outputs for ``(B, C, S, S)`` views."""
        with self.amp():
            return self.forward(x)

    def detect_views(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Batched: ``(B, C, S, S)`` views -> ``(grasps (B, K, 5) in view pixels, scores (B, K))``."""
        return self.model.decode(self.run(x))

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, depth: np.ndarray, crop_center: str | None = None,
               point: Sequence[float] | None = None, center: Center | None = None) -> Detection:
        """Detect grasps in one RGB-D image (depth in metres; holes, if any, are filled as the readers and
        the exported model fill them), timing each stage."""
        if rgb.shape[:2] != depth.shape[:2]:
            raise DataError(f"RGB is {rgb.shape[1]}x{rgb.shape[0]} but depth is "
                            f"{depth.shape[1]}x{depth.shape[0]}")
        t0 = time.perf_counter()
        if self.view.needs_depth:      # the readers' own hole filling (and refusal of an all-holes depth)
            depth = fill_depth_holes(np.asarray(depth, dtype=np.float32), "the depth image has no valid pixel "
                                     f"(all NaN, infinite, <= 0 or beyond {MAX_DEPTH_M:g} m)", DataError)[0]
        center = center or self.center(rgb, depth, crop_center, point)
        t1 = time.perf_counter()
        x, _, m = self.view.make(rgb, depth, None, center.xy)
        xt = torch.from_numpy(x)[None]
        t2 = time.perf_counter()
        raw = self.run(xt)
        t3 = time.perf_counter()
        grasps, scores = self.model.decode(raw)
        view_grasps = grasps[0].double().cpu().numpy()
        image_grasps = to_image(view_grasps, m)
        t4 = time.perf_counter()

        def ms(a, b):
            return round((b - a) * 1000, 3)

        lat = {"center": ms(t0, t1), "preprocess": ms(t1, t2), "forward": ms(t2, t3), "decode": ms(t3, t4),
               "total": ms(t0, t4)}
        return Detection(image_grasps, scores[0].float().cpu().numpy(), view_grasps, m, center,
                         raw[0].float().cpu().numpy(), lat)


@dataclass
class SplitDetections:
    """A detector's rectangles for every view of an evaluation dataset, in view pixels."""

    grasps: np.ndarray                # (N, K, 5), most confident first
    scores: np.ndarray                # (N, K)
    gts: np.ndarray                   # (N, M, 5), NaN-padded ground truths of each view
    losses: np.ndarray                # (N,) the model's eval_loss (val/loss) per view
    images: np.ndarray                # (N,) index of each view's image in its store
    label_quality: np.ndarray | None = None   # (N,) the ranking quality at the best ground-truth centre (dense)


@torch.no_grad()
def detect_dataset(detector: Detector, dataset, batch_size: int = 64,
                   label_quality: bool = True) -> SplitDetections:
    """Run ``detector`` over an evaluation dataset of :mod:`src.data.sampling` (``x``, ``gts``, ``image``);
    ``label_quality=False`` skips reading the quality at the ground-truth centres (``SplitDetections.label_quality``
    is then None), for a caller that reports no near ties."""
    grasps, scores, gts, losses, images, label_q = [], [], [], [], [], []
    model = detector.model
    # the dense family's; a regressor ranks nothing
    at_labels = getattr(model, "label_quality", None) if label_quality else None
    for batch in DataLoader(dataset, batch_size=batch_size, shuffle=False):
        raw = detector.run(batch["x"])
        g, s = model.decode(raw)
        grasps.append(g.double().cpu().numpy())
        scores.append(s.float().cpu().numpy())
        gts.append(batch["gts"].double().numpy())
        losses.append(model.eval_loss(raw, batch).float().cpu().numpy())
        images.append(np.asarray(batch["image"]))
        if at_labels is not None:
            label_q.append(at_labels(raw, batch["gts"].to(raw.device)).float().cpu().numpy())
    if not grasps:
        raise DataError("the evaluation split has no image")
    return SplitDetections(np.concatenate(grasps), np.concatenate(scores), np.concatenate(gts),
                           np.concatenate(losses), np.concatenate(images),
                           np.concatenate(label_q) if label_q else None)


@torch.no_grad()
def forward_latency_ms(detector: Detector, runs: int = 10) -> dict[str, float]:
    """Batch-1 forward + decode time of ``detector`` on a blank view, in ms (median and minimum over
    ``runs`` after one warm-up), for run records; ``src.bench latency`` gives the full breakdown."""
    s = detector.view.input_size
    x = torch.zeros(1, detector.view.in_channels, s, s)
    detector.detect_views(x)
    times = []
    for _ in range(max(1, runs)):
        t = time.perf_counter()
        detector.detect_views(x)
        times.append((time.perf_counter() - t) * 1000)
    return {"batch1_forward_median": round(float(np.median(times)), 3), "batch1_forward_min": round(min(times), 3),
            "runs": len(times), "threads": torch.get_num_threads()}


# --------------------------------------------------------------------------
# Resuming a training: the checkpoint checked before any data work
# --------------------------------------------------------------------------

@dataclass
class ResumePoint:
    """The checkpoint a run resumes from: its path, the config key that named it, its contents."""

    path: str
    key: str
    ckpt: dict = field(repr=False)

    def check_model(self, model) -> None:
        """The configured model has every weight of the checkpoint, in the same shapes; else a user error
        saying so, rather than Lightning's state-dict traceback halfway through the restore."""
        mine = {k: tuple(v.shape) for k, v in model.state_dict().items()}
        theirs = {k: tuple(getattr(v, "shape", ())) for k, v in self.ckpt["state_dict"].items()}
        diffs = ([f"{k} is {theirs[k]} there, {mine[k]} here" for k in mine if k in theirs and mine[k] != theirs[k]]
                 + [f"{k} only here" for k in mine if k not in theirs]
                 + [f"{k} only there" for k in theirs if k not in mine])
        if diffs:
            more = f" and {len(diffs) - 3} more" if len(diffs) > 3 else ""
            raise CheckpointError(f"{self.key}: checkpoint {self.path} does not fit the configured model "
                                  f"({'; '.join(diffs[:3])}{more}); resume with the settings it was trained with")


def _identity(family, backbone, net) -> str:
    """A model's identity as the command line that picks it: ``model=dense model/net=unet backbone=none``."""
    return f"model={family}" + (f" model/net={net}" if net else "") + f" backbone={backbone}"


def resume_point(ckpt_path: str | None, resume: bool, run_dir: Path, family: str, backbone: str,
                 max_epochs: int | None, net: str | None = None) -> ResumePoint | None:
    """The checkpoint a training resumes from: ``ckpt_path`` (as the user gave it), or with ``resume`` the run
    folder's ``checkpoints/last.ckpt``; None for a fresh run. Checked as predict checks one
    (:func:`inspect_checkpoint`), against the configured ``family``, ``backbone`` and dense ``net`` (an older
    checkpoint's hyper-parameters upgraded first, as :func:`load_model` does), and against
    ``max_epochs`` (something left to train); before any data work, so that a wrong file costs no data set
    decoding. Every refusal names the key that chose the file."""
    if ckpt_path:
        key, p = f"ckpt_path={ckpt_path}", Path(ckpt_path).expanduser().absolute()
        if not p.is_file():
            raise ConfigError(f"{key}: no such checkpoint file")
    elif resume:
        key, p = "resume=true", Path(run_dir) / "checkpoints" / "last.ckpt"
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
    cls = family_class(ckpt["hyper_parameters"].get("family"))
    hp = cls.upgrade_hparams(dict(ckpt["hyper_parameters"]))
    theirs = _identity(cls.family, hp.get("backbone"), (hp.get("net") or {}).get("name"))
    ours = _identity(family, backbone, net if family == "dense" else None)
    if theirs != ours:
        raise CheckpointError(
            f"{key}: checkpoint {p} is a {theirs} model, but this run is configured as a {ours} model; resume "
            f"with the settings it was trained with ({theirs}) or start a new run without {key.split('=')[0]}")
    loop = (ckpt.get("loops") or {}).get("fit_loop") or {}
    done = int(ckpt.get("epoch", 0)) + bool((loop.get("epoch_loop.batch_progress") or {}).get("is_last_batch"))
    if max_epochs is not None and done >= int(max_epochs):
        # Lightning would restore it, train nothing and leave a record without metrics in place of the run's
        raise ConfigError(f"{key}: checkpoint {p} has trained {done} epoch(s) and trainer.max_epochs={max_epochs}, "
                          f"so nothing is left to train; set trainer.max_epochs above {done} to train on")
    return ResumePoint(str(p), key, ckpt)
