"""Evaluate a trained detector: ``python -m src.evaluate ckpt=PATH [data=...] [split=val|test|train|all]``.

The model and its view (input size, crop size, crop centre, depth
placement) come from the checkpoint alone (:func:`src.inference.load_model`);
the images and the split come from the ``data`` config (``conf/data/``), built
into the same :class:`~src.data.datamodule.GraspDataModule` as training, so
``split=val`` on a run's own data reproduces the ``val/acc`` it logged for that
checkpoint (when training validated on the online pipeline or on a float32
feature cache; the default float16 cache can flip a borderline image).

``crop_center`` overrides the checkpoint's: ``gt`` (the mean of the
ground-truth centres: the literature's protocol, optimistic because it uses
the labels to place the crop), ``image`` (the image centre) or ``depth`` (the
object standing out of the table, :mod:`src.data.centers`); the last two use
no label.

Writes, atomically, into ``out`` (default ``<run>/eval/<ckpt>-<split>-<centre>/``):

* ``metrics.json``: accuracy (IoU > 0.25 and angle < 30 degrees) with its 95 %
  Wilson interval, accuracy at IoU 0.20 / 0.25 / 0.30 / 0.35 (angle 30) and at
  angle 10 / 20 / 30 degrees (IoU 0.25), mean best IoU, mean angle error,
  image count, crop centre, checkpoint, top-k accuracy, and the fixed-grasp
  floor (what one fixed grasp, the mean training target in the checkpoint's
  view, scores on the same images: on the run's validation split, the record's
  ``val/acc_constant`` at its own crop, ``val_labelfree/acc_constant`` or
  ``val_gt/acc_constant`` at the other), scored as a training scores its
  checkpoint after fit (:func:`src.scoring.score_detector`), and why the
  top-1 rectangles fail (``failures``: off every label, the angle, the size,
  both, or the centre's offset, :func:`src.metrics.failure_kinds`, and how
  many of them a lower-ranked rectangle of the top 5 gets right);
* ``predictions.csv``: per image, the predicted rectangle in original and in
  view pixels, its best IoU, angle error, success and failure kind;
* ``gallery.png``: correct predictions on the left, failures on the right
  (ground truth green, prediction red), like the paper's Fig. 5.

``jacquard_output=DIR`` also writes Jacquard's result format, the input of
its simulated grasp trial (what GR-ConvNet's ``--jacquard-output`` writes):
one ``<view>_<hash>_grasps.txt`` per image (``<name>_grasps.txt`` for a
sample that is not named ``<hash>/<view>``), lines ``x;y;theta;w;h``, theta
in degrees with Jacquard's sign (:func:`src.data.jacquard.format_grasps`),
the ``jacquard_grasps`` most confident rectangles first (default 1, the top
one, as GR-ConvNet; a rectangle the metric cannot match, non-finite or with
a side <= 0, is left out and counted, ``left_out``). Coordinates are in
Jacquard's 1024 x 1024 frame: Jacquard's images are already that size; any
other image is scaled to fit it, ``x, y, w, h`` times ``1024 / max(width,
height)`` about the top-left corner, theta unchanged (:func:`src.data.jacquard.frame_matrix`).
"""

from __future__ import annotations

import csv
import io
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import hydra
import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from . import renamed
from .data.jacquard import frame_matrix, grasps_file_name, write_grasps
from .errors import ConfigError, positive_int, run_or_exit
from .grasp import GT_COLOUR, PRED_COLOUR, draw_rectangles, grasps_to_corners, transform_grasps, transform_points
from .inference import Detector, to_image
from .models.dense_nets import AveragedNets
from .metrics import (FAILURE_KINDS, FAILURE_KINDS_NOTE, best_iou_and_angle, failure_kinds, pair_scores,
                      scorable, success_from_pairs, topk_success)
from .record import RECORD_NAME, write_record
from .scoring import floor_encoding, score_detector
from .utils import encode_png, instantiate, writable_folder

log = logging.getLogger("src.evaluate")

IOU_THRESHOLDS = (0.20, 0.25, 0.30, 0.35)
ANGLE_THRESHOLDS = (10.0, 20.0, 30.0)
TOP_K = (1, 5, 10)
PARTS = {"train": ("train",), "val": ("val",), "test": ("test",), "all": ("train", "val", "test")}
EVAL_CENTERS = ("gt", "image", "depth")
GT_STATEMENT = ("crop_center=gt centres the crop on the mean of the ground-truth rectangle centres: the "
                "literature's protocol, optimistic because the labels tell the network where the object is. "
                "image and depth use no label.")
FLOOR_STATEMENT = ("what one fixed grasp (the mean training target of the data's training split, in the "
                   "checkpoint's view) scores on the same images: the accuracy of a model that ignores its input")
SPLIT_KEYS = ("source", "root", "split", "val_fraction", "test_fraction", "folds", "fold", "max_images")


class EvaluateError(ConfigError):
    """A configuration the user can fix; the message names the key."""


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (95 % for the default ``z``)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _abs(path) -> str:
    return hydra.utils.to_absolute_path(str(path)) if HydraConfig.initialized() else str(Path(path).absolute())


def default_out(ckpt: Path, split: str, center: str) -> Path:
    run = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    return run / "eval" / f"{ckpt.stem}-{split}-{center}"


def training_config(ckpt: Path) -> dict | None:
    """The training run's composed config (``<run>/.hydra/config.yaml``), when it is there,
    with ``data.root`` made absolute against the run's working folder."""

    run = ckpt.parent.parent if ckpt.parent.name == "checkpoints" else ckpt.parent
    path = run / ".hydra" / "config.yaml"
    if not path.is_file():
        return None
    try:
        conf = OmegaConf.load(path)
        try:
            cfg = OmegaConf.to_container(conf, resolve=True)
        except Exception:  # e.g. an environment variable that is not set here
            cfg = OmegaConf.to_container(conf, resolve=False)
        cwd = OmegaConf.load(run / ".hydra" / "hydra.yaml").hydra.runtime.cwd
        root = cfg.get("data", {}).get("root")
        if isinstance(root, str) and "${" not in root and not Path(root).is_absolute():
            cfg["data"]["root"] = str(Path(cwd) / root)
        return cfg
    except Exception:  # an unreadable record only costs the comparison
        return None


def data_differences(train_cfg: dict | None, data: dict, seed: int) -> list[str]:
    """Split settings where this evaluation's data differ from the training run's."""
    if not train_cfg or not isinstance(train_cfg.get("data"), dict):
        return []
    tdata = train_cfg["data"]
    out = []
    for key in SPLIT_KEYS:
        if key not in tdata:
            continue
        a, b = tdata[key], data.get(key)
        if key == "root":
            if isinstance(a, str) and "${" in a:
                continue            # an interpolation: cannot compare without its context
            a, b = str(Path(a).resolve()) if a else a, str(Path(b).resolve()) if b else b
        if a != b:
            out.append(f"data.{key}={b!r} (training: {a!r})")
    if "seed" in train_cfg and data.get("split") != "sequential":
        ours, theirs = split_seed_of(data, seed), split_seed_of(tdata, train_cfg["seed"])
        if ours != theirs:
            out.append(f"split seed {ours} (training: {theirs}; the split's seed is data.split_seed, or seed= "
                       f"where that is null)")
    return out


def split_seed_of(data: dict, seed) -> int:
    """The seed a random split was drawn with: ``data.split_seed``, or the run's ``seed`` where it is null (or a
    run's record predates it)."""
    value = data.get("split_seed")
    return int(seed) if value is None else int(value)


def build_datamodule(cfg, view):
    """The training data module of ``cfg.data`` (its images and split) given ``view``: the checkpoint's own
    (with the evaluation's crop centre), as training gave the data module the run's view node."""
    data = OmegaConf.to_container(cfg.data, resolve=True)
    kw = {"view": view, "seed": int(cfg.seed)}
    if cfg.get("batch_size"):
        kw["val_batch_size"] = int(cfg.batch_size)
    dm = instantiate(cfg.data, _partial_=True)(**kw)      # partial: the View stays an object
    return dm, {**data, "seed": int(cfg.seed), "root": dm.root}


def average_networks(detector: Detector, ckpt: Path, members: list[Path]) -> None:
    """``ensemble=``: the networks of ``members`` (more checkpoints of the same dense recipe: the same view, the
    same maps) averaged with ``detector``'s, in place (:class:`src.models.dense_nets.AveragedNets`), each network
    weighing the same: a checkpoint of ``model.net.members: K`` counts as its K networks; the decoding stays
    ``detector``'s checkpoint's."""
    first = detector.model
    if first.family != "dense":
        raise EvaluateError(f"ensemble= averages dense grasp maps; ckpt={ckpt} is a {first.family} "
                            "checkpoint: drop ensemble=, or give dense checkpoints")
    nets = _networks(first.net)
    for path in members:
        if not path.is_file():
            raise EvaluateError(f"ensemble: checkpoint {path} does not exist")
        model = Detector.from_checkpoint(path).model
        if model.family != "dense":
            raise EvaluateError(f"ensemble: {path} is a {model.family} checkpoint; every member must be a dense one")
        theirs, ours = model.view.to_dict(), first.view.to_dict()
        differ = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
        if differ:
            raise EvaluateError(f"ensemble: {path} makes its views differently from ckpt's ("
                                + ", ".join(f"view.{k} {theirs.get(k)!r} against {ours.get(k)!r}" for k in differ)
                                + "): every member must see the same input")
        nets.extend(_networks(model.net))
    first.net = AveragedNets(nets).eval()


def keep_member(detector: Detector, ckpt: Path, member) -> None:
    """``member=k``: only the k-th network of a checkpoint trained with ``model.net.members`` > 1, in place."""
    net = getattr(detector.model, "net", None)
    if not isinstance(net, AveragedNets):
        raise EvaluateError(f"member={member}: ckpt={ckpt} holds one network (it was not trained with "
                            "model.net.members > 1); drop member=")
    if isinstance(member, bool) or not isinstance(member, int) or not 0 <= member < len(net.nets):
        raise EvaluateError(f"member={member!r}: ckpt={ckpt} holds {len(net.nets)} networks; give a whole number "
                            f"from 0 to {len(net.nets) - 1}")
    detector.model.net = net.nets[member].eval()


def _networks(net):
    """The networks a dense model averages: its members (``model.net.members``), or itself."""
    return list(net.nets) if isinstance(net, AveragedNets) else [net]


def evaluate(cfg) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt`` on ``cfg.split`` of ``cfg.data``; returns what ``metrics.json`` holds."""


    started = time.time()
    if cfg.get("threads") is not None:
        torch.set_num_threads(positive_int(cfg.threads, "threads"))
    split = str(cfg.split)
    if split not in PARTS:
        raise EvaluateError(f"split must be one of {', '.join(PARTS)}, got {split!r}")
    if cfg.get("jacquard_output") and int(cfg.get("jacquard_grasps", 1)) < 1:
        raise EvaluateError(f"jacquard_grasps must be at least 1, got {cfg.jacquard_grasps}")
    ckpt = Path(_abs(cfg.ckpt))
    detector = Detector.from_checkpoint(ckpt)
    if cfg.get("member") is not None:
        keep_member(detector, ckpt, cfg.member)
    members = cfg.get("ensemble") or []
    members = [Path(_abs(p)) for p in ([members] if isinstance(members, str) else members)]   # one path, or a list
    if members:
        average_networks(detector, ckpt, members)
    changes = {k: v for k, v in (cfg.get("decode") or {}).items() if v is not None}
    if changes:
        detector.model.set_decode(**changes)
    trained_view = detector.view
    crop = str(cfg.crop_center or trained_view.crop_center)
    if crop not in EVAL_CENTERS:
        raise EvaluateError(f"crop_center must be one of {', '.join(EVAL_CENTERS)} for a data set, got {crop!r}"
                            + (" (a point is one image's)" if crop == "point" else ""))
    view = trained_view.replace(crop_center=crop)
    out = Path(_abs(cfg.out)) if cfg.get("out") else default_out(ckpt, split, crop)
    writable_folder(out, "out")             # an output that cannot be written is found before the work
    if cfg.get("jacquard_output"):
        writable_folder(Path(_abs(cfg.jacquard_output)), "jacquard_output")
    dm, data = build_datamodule(cfg, view)
    diffs = data_differences(training_config(ckpt), data, int(cfg.seed))
    if diffs:
        log.warning("evaluation data differ from the training run's: %s; its logged val/acc is not comparable",
                    "; ".join(diffs))
    dm.setup("validate")
    parts = [p for p in PARTS[split] if p in dm.stores]
    if not parts:
        raise EvaluateError(f"there is no {split} split in {data['root']}: set data.{split}_fraction > 0"
                            if split in ("val", "test") else f"no images in split {split}")
    names, centers, positives, rgbs = [], [], [], _Images()
    for part in parts:
        store = dm.stores[part]
        names += list(store.names)
        centers += list(store.centers)
        positives += list(store.positives)
        rgbs.refs += [(store, i) for i in range(len(store))]   # decoded again only for the gallery
    # the scoring a training does after fit (src.scoring): top-k and the fixed-grasp floor of these images
    scored = score_detector(detector, dm, parts, view, TOP_K, floor_encoding(detector.model.hparams))
    grasps, gts = scored.grasps, scored.gts                     # N, K, 5 and N, G, 5 in view pixels
    preds = grasps[:, 0]
    scores = pair_scores(preds, gts)
    success = success_from_pairs(scores)
    best_iou, best_angle = best_iou_and_angle(scores)
    kinds = failure_kinds(preds, gts)
    recover_k = min(5, int(grasps.shape[1]))
    recovered = topk_success(grasps, gts, recover_k) & ~success
    top_q, label_q = (None, None) if scored.label_quality is None else (scored.scores[:, 0], scored.label_quality)
    n, k = len(success), int(success.sum())
    lo, hi = wilson_interval(k, n)
    metrics = {
        "checkpoint": str(ckpt),
        "ensemble": [str(p) for p in members],
        "member": cfg.get("member"),
        "checkpoint_epoch": None, "checkpoint_step": None,
        "split": split, "parts": parts, "n_images": n, "n_correct": k,
        "accuracy": k / n,
        "accuracy_ci95": [lo, hi], "ci_method": "Wilson score interval, 95 %",
        "criterion": "IoU > 0.25 with some ground truth whose angle differs by < 30 degrees (modulo 180)",
        "rectangles_per_image": int(grasps.shape[1]),
        "accuracy_top_k": {"1": scored.metrics["acc"], **{k.removeprefix("acc_top"): v for k, v in
                                                          scored.metrics.items() if k.startswith("acc_top")}},
        "fixed_grasp_floor": scored.floor and {**scored.floor, "note": FLOOR_STATEMENT},
        "accuracy_by_iou": {f"{t:.2f}": float(success_from_pairs(scores, t, 30.0).mean()) for t in IOU_THRESHOLDS},
        "accuracy_by_angle": {f"{a:g}": float(success_from_pairs(scores, 0.25, a).mean()) for a in ANGLE_THRESHOLDS},
        "mean_best_iou": float(np.nanmean(best_iou)),
        "loss": float(scored.losses.mean()),
        "loss_note": "mean over images of the loss to the nearest ground truth (training's val/loss)",
        "mean_angle_error_deg": float(np.degrees(np.nanmean(best_angle))),
        "angle_error": "per image, the smallest angle difference to any of its ground truths",
        "failures": {"n": n - k, "kinds": {c: int((kinds == c).sum()) for c in FAILURE_KINDS},
                     "recovered_by_top_k": {str(recover_k): int(recovered.sum())}, "note": FAILURE_KINDS_NOTE,
                     **near_ties(top_q, label_q, ~success)},
        "crop_center": crop,
        "crop_center_note": GT_STATEMENT,
        "checkpoint_crop_center": trained_view.crop_center,
        "preprocessing": view.to_dict(),
        "family": detector.model.family,
        "decode": dict(detector.model.hparams["decode"]) if "decode" in detector.model.hparams else None,
        "data": {**dm.describe(), "crop_center": crop, "images": {p: len(dm.stores[p]) for p in parts}},
        "data_differences_from_training": diffs,
    }
    meta = _checkpoint_meta(ckpt)
    metrics.update(checkpoint_epoch=meta.get("epoch"), checkpoint_step=meta.get("global_step"))

    # per image, in original and in view pixels
    orig = [to_image(p, view.matrix(c)) for p, c in zip(preds, centers)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["image", "x", "y", "theta_deg", "w", "h", "view_x", "view_y", "view_theta_deg", "view_w", "view_h",
                "crop_cx", "crop_cy", "best_iou", "angle_error_deg", "success", "failure", "top_quality",
                "label_quality"])
    qualities = zip(top_q, label_q) if top_q is not None else ((None, None) for _ in names)
    for name, o, v, c, iou, ang, ok, kind, (tq, lq) in zip(names, orig, preds, centers, best_iou, best_angle, success,
                                                            kinds, qualities):
        w.writerow([name, *_fmt_grasp(o), *_fmt_grasp(v), f"{c[0]:.3f}", f"{c[1]:.3f}", f"{iou:.5f}",
                    f"{math.degrees(ang):.4f}", int(ok), "" if ok else kind, _fmt_quality(tq), _fmt_quality(lq)])
    g = cfg.get("gallery", {}) or {}
    png = gallery_png(rgbs, positives, orig, centers, success, best_iou, best_angle, names, view,
                      int(g.get("correct", 6)), int(g.get("failures", 6)), int(g.get("columns", 3)),
                      int(g.get("tile", 200)))
    if cfg.get("jacquard_output"):
        metrics["jacquard_output"] = write_jacquard_output(
            Path(_abs(cfg.jacquard_output)), names, grasps, centers, rgbs, view, int(cfg.get("jacquard_grasps", 1)))
    metrics["wall_time_s"] = round(time.time() - started, 3)
    metrics["files"] = {"metrics": str(out / RECORD_NAME), "predictions": str(out / "predictions.csv"),
                        "gallery": str(out / "gallery.png")}
    # all three or none: a failed write (a full disk) leaves no predictions.csv without its metrics.json
    write_record(out, metrics, also={out / "predictions.csv": buf.getvalue().encode(), out / "gallery.png": png})
    return metrics


#: a failure is a near tie when its top peak's ranking quality is less than this above the best quality at a
#: ground-truth centre (quality is in [0, 1])
NEAR_TIE = 0.05
NEAR_TIE_NOTE = ("near_ties: failures whose top peak's quality (the one the peaks are ranked by, model.decode.rank) "
                 f"and the best quality at any of the image's ground-truth centres inside the view differ by less than "
                 f"{NEAR_TIE}, either way: the network rated a labelled place about as high as the place it chose; "
                 "label_rated_higher: failures whose best label centre the network rated above its top peak (possible "
                 "with rank=raw: that pixel is no peak of the smoothed map); median_gap: top peak minus label centre, "
                 "the median over the failures")


def near_ties(top_q: np.ndarray | None, label_q: np.ndarray | None, failed: np.ndarray) -> dict:
    """``failures``' near ties (:data:`NEAR_TIE_NOTE`); nothing for a family without a quality map."""
    if top_q is None or label_q is None:
        return {}
    gap = (top_q - label_q)[failed & np.isfinite(label_q)]
    return {"near_ties": {"margin": NEAR_TIE, "n": int((np.abs(gap) < NEAR_TIE).sum()),
                          "label_rated_higher": int((gap < 0).sum()),
                          "median_gap": float(np.median(gap)) if len(gap) else None, "note": NEAR_TIE_NOTE}}


def _fmt_quality(q) -> str:
    return "" if q is None or not np.isfinite(q) else f"{float(q):.5f}"


def write_jacquard_output(out: Path, names, view_grasps: np.ndarray, centers, rgbs, view, k: int) -> dict:
    """One Jacquard grasps file per image with its ``k`` most confident rectangles (module docstring)."""

    scales, left_out = set(), 0
    for i, (name, g, c) in enumerate(zip(names, view_grasps, centers)):
        m = frame_matrix(rgbs[i].shape)
        scales.add(round(float(m[0, 0]), 6))
        # a rectangle the metric cannot match in the view (a regressor's Tanh head can give a negative opening,
        # which the warp's corners would turn into its absolute value) is left out, so that the file scores as
        # predictions.csv's success does (a file may then hold fewer than k, or none)
        keep = scorable(g[:k])
        left_out += int((~keep).sum())
        write_grasps(out / grasps_file_name(name), transform_grasps(to_image(g[:k][keep], view.matrix(c)), m))
    return {"dir": str(out), "files": len(names), "grasps_per_file": min(k, view_grasps.shape[1]),
            "left_out": left_out, "frame_scale": sorted(scales),
            "format": "x;y;theta;w;h per line, most confident first; theta in degrees, Jacquard's sign; "
                      "1024 x 1024 frame: image pixels times 1024 / max(width, height)"}


class _Images:
    """The RGB of every evaluated image, fetched from its store on access (stores may decode lazily)."""

    def __init__(self):
        self.refs: list = []

    def __getitem__(self, k: int) -> np.ndarray:
        store, i = self.refs[k]
        return store.rgb[i]

    def __len__(self) -> int:
        return len(self.refs)


def _fmt_grasp(g) -> list[str]:
    x, y, t, w, h = (float(v) for v in g)
    return [f"{x:.3f}", f"{y:.3f}", f"{math.degrees(t):.3f}", f"{w:.3f}", f"{h:.3f}"]


def _checkpoint_meta(ckpt: Path) -> dict:
    c = torch.load(ckpt, map_location="cpu", weights_only=True, mmap=True)
    return {"epoch": c.get("epoch"), "global_step": c.get("global_step")}


# --------------------------------------------------------------------------
# The failure gallery (the paper's Fig. 5)
# --------------------------------------------------------------------------

def _tile(rgb, center, positives, pred_corners, view, size: int, label: str) -> np.ndarray:
    m = view.matrix(center, size=size)
    img = view.rgb(rgb, center, size=size)
    img = draw_rectangles(img, transform_points(positives, m), GT_COLOUR, 1)
    img = draw_rectangles(img, transform_points(pred_corners[None], m), PRED_COLOUR, 2)
    cv2.rectangle(img, (0, size - 16), (size - 1, size - 1), (255, 255, 255), -1)
    cv2.putText(img, label, (3, size - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _panel(tiles: list[np.ndarray], columns: int, rows: int, size: int, gap: int = 4) -> np.ndarray:
    panel = np.full((rows * (size + gap) - gap, columns * (size + gap) - gap, 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        panel[r * (size + gap):r * (size + gap) + size, c * (size + gap):c * (size + gap) + size] = t
    return panel


def gallery(rgbs, positives, grasps, centers, success, best_iou, best_angle, names, view,
            n_correct: int = 6, n_failures: int = 6, columns: int = 3, size: int = 200) -> np.ndarray:
    """Correct predictions (left) and failures (right), GT green and prediction red, as an RGB image.

    Shows the first ``n_correct`` successes and the ``n_failures`` failures
    with the lowest best IoU (the clearest misses), each as the crop the
    network saw, resampled to ``size`` pixels.
    """


    ok = np.flatnonzero(success)[:max(0, n_correct)]
    bad = np.flatnonzero(~success)
    bad = bad[np.argsort(np.nan_to_num(best_iou[bad], nan=0.0), kind="stable")][:max(0, n_failures)]

    def tiles(idx):
        return [_tile(rgbs[i], centers[i], positives[i], grasps_to_corners(grasps[i]), view, size,
                      f"{names[i]} IoU {np.nan_to_num(best_iou[i]):.2f} "
                      f"{math.degrees(np.nan_to_num(best_angle[i])):.0f}deg") for i in idx]

    columns = max(1, columns)
    rows = max(1, math.ceil(len(ok) / columns), math.ceil(len(bad) / columns))
    left, right = _panel(tiles(ok), columns, rows, size), _panel(tiles(bad), columns, rows, size)
    head, gap = 26, 24
    canvas = np.full((head + left.shape[0], left.shape[1] * 2 + gap, 3), 255, np.uint8)
    canvas[head:, :left.shape[1]] = left
    canvas[head:, left.shape[1] + gap:] = right
    n, k = len(success), int(np.sum(success))
    cv2.putText(canvas, f"correct ({k} of {n})", (4, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 120, 0), 1,
                cv2.LINE_AA)
    cv2.putText(canvas, f"failures ({n - k} of {n})", (left.shape[1] + gap + 4, 18), cv2.FONT_HERSHEY_SIMPLEX,
                0.55, (180, 0, 0), 1, cv2.LINE_AA)
    for idx, x0 in ((ok, 0), (bad, left.shape[1] + gap)):
        if len(idx) == 0:
            cv2.putText(canvas, "none", (x0 + 8, head + 24), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (90, 90, 90), 1,
                        cv2.LINE_AA)
    x = left.shape[1] + gap // 2
    canvas[:, x - 1:x + 1] = 160
    return canvas


def gallery_png(*args, **kwargs) -> bytes:
    return encode_png(gallery(*args, **kwargs))


# --------------------------------------------------------------------------

def _main(cfg) -> None:
    run_or_exit(renamed.check_config, cfg)     # an old key a data YAML of the user's still carries
    m = run_or_exit(evaluate, cfg)
    lo, hi = m["accuracy_ci95"]
    floor = f", one fixed grasp {m['fixed_grasp_floor']['acc']:.4f}" if m["fixed_grasp_floor"] else ""
    print(f"accuracy {m['accuracy']:.4f} (95% CI {lo:.3f}-{hi:.3f}{floor}) on {m['n_images']} {m['split']} images, "
          f"crop centre {m['crop_center']}; mean best IoU {m['mean_best_iou']:.3f}, mean angle error "
          f"{m['mean_angle_error_deg']:.1f} deg | {Path(m['files']['metrics']).parent}", flush=True)
    f = m["failures"]
    if f["n"]:
        kinds = ", ".join(f"{c} {v}" for c, v in f["kinds"].items() if v)
        (k, r), = f["recovered_by_top_k"].items()
        topk = f"; {r} of them right within the top {k}" if int(k) > 1 else ""    # a regressor gives one rectangle
        ties = (f"; {f['near_ties']['n']} near ties (a label's centre rated within {f['near_ties']['margin']} of the "
                f"top peak)") if "near_ties" in f else ""
        print(f"failures {f['n']}: {kinds}{topk}{ties}", flush=True)


def main() -> None:
    run_or_exit(renamed.check_evaluate_overrides, sys.argv[1:])
    hydra.main(version_base="1.3", config_path="../conf", config_name="evaluate")(_main)()


if __name__ == "__main__":
    main()
