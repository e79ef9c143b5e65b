"""Predict grasps on your own RGB-D images: ``python -m src.predict ckpt=... rgb=... depth=...``.

The model and its view come from the checkpoint alone; each image goes
through :class:`src.inference.Detector` (crop centre -> view -> forward ->
decode -> image pixels) around a label-free crop centre: ``image``
(default), ``point`` (``point=[x,y]``) or ``depth`` (the object standing out
of the table, :mod:`src.data.centers`). Reading the files is
:mod:`src.data.rgbd`'s; this module pairs them, runs the detector and writes
the outputs.

Pairing (``rgb``/``depth`` may be files, folders or globs):

* ``rgb=FILE depth=FILE``: one pair; ``depth`` may be left out for a
  Cornell-style ``<stem>r.png`` with a ``<stem>d.tiff`` (``.tif``, ``.png``,
  ``.npy``) beside it;
* ``rgb=DIR|GLOB`` alone: every ``*r.<ext>`` image pairs with the
  ``<stem>d.<ext>`` beside it (Cornell's naming);
* ``rgb=DIR|GLOB depth=DIR|GLOB``: matched by file stem (``a.png`` with
  ``a.tiff``), or by the Cornell stem (``pcd0100r`` with ``pcd0100d``).

In a folder run an image without its depth is reported and skipped, an image
that fails (unreadable, sizes that differ, no valid depth) is reported and
the others go on; the run ends with ``N of M images failed`` and exit status
1 when any did. A bad checkpoint or setting stops the run at once (status 2).

This command's config (``conf/predict/predict.yaml``) has no depth-placement
group: here ``depth=`` is the depth image; the placement comes from the
checkpoint.

Outputs, per image, in ``out`` (default ``outputs/predict``):
``<stem>_grasp.json`` (the ``K`` rectangles, most confident first, with
``x, y, theta, w, h``, their corners in the original image's pixels and
their scores; the first is also ``grasp``; the crop centre and how it was
found; the view-space grasps and matrix; the latency) and ``<stem>_grasp.png``
(the image with the best rectangle bold in red, the others thin, and the crop
window). Both are written atomically and only once the whole image has
succeeded.
"""

from __future__ import annotations

import glob as globlib
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .data.rgbd import DEPTH_EXTS, RGB_EXTS, read_depth, read_rgb
from .errors import DataError, run_or_exit
from .grasp import draw_detections, draw_rectangles, invert, transform_points
from .inference import Detection, Detector
from .utils import atomic_write_bytes, atomic_write_text, encode_png

log = logging.getLogger("src.predict")

CROP_WINDOW_COLOUR = (255, 210, 0)  # yellow, RGB
CONVENTIONS = ("pixels of the original image; x = column (right), y = row (down); theta = angle of the "
               "edge p0->p1 (the gripper opening) from +x, positive clockwise on screen, wrapped to "
               "[-90, 90) degrees; w = |p1 - p0| opening, h = |p2 - p1| jaw size (src/grasp.py)")
LABEL_FREE = ("image", "point", "depth")


class PredictError(DataError):
    """A bad input the user can fix; the message names the file."""


# --------------------------------------------------------------------------
# Pairing RGB with depth
# --------------------------------------------------------------------------

def _is_pattern(spec: str) -> bool:
    return any(c in spec for c in "*?[")


def _listing(spec: str, exts: Sequence[str], what: str) -> list[Path]:
    if _is_pattern(spec):
        files = [Path(p) for p in sorted(globlib.glob(spec)) if Path(p).is_file()]
    elif Path(spec).is_dir():
        files = sorted(p for p in Path(spec).iterdir() if p.is_file() and p.suffix.lower() in exts)
    else:
        raise PredictError(f"{what} {spec} does not exist")
    if not files:
        raise PredictError(f"no {what} files match {spec}")
    return files


def _cornell_depth(rgb: Path) -> Path | None:
    """``<stem>d.<ext>`` beside a Cornell-style ``<stem>r.<ext>``."""
    if not rgb.stem.endswith("r"):
        return None
    for ext in (".tiff", ".tif", ".png", ".npy"):
        cand = rgb.with_name(rgb.stem[:-1] + "d" + ext)
        if cand.is_file():
            return cand
    return None


def pair_inputs(rgb: str, depth: str | None) -> tuple[list[tuple[Path, Path]], list[str]]:
    """``(rgb, depth)`` file pairs from files, folders or globs (rules in the module docstring),
    and a message for each RGB image of a folder or pattern that has no single depth to pair with.

    A single file that cannot be paired, or a folder or pattern with no RGB image at all, raises
    :class:`PredictError`: there is nothing to go on with."""
    rgb, depth = str(rgb), (None if depth in (None, "") else str(depth))
    single = not _is_pattern(rgb) and not Path(rgb).is_dir()
    if single:
        r = Path(rgb)
        if not r.is_file():
            raise PredictError(f"RGB image {r} does not exist")
        if depth is None:
            d = _cornell_depth(r)
            if d is None:
                raise PredictError(f"no depth given for {r}: pass depth=FILE (or name them <stem>r.png / "
                                   f"<stem>d.tiff side by side)")
            return [(r, d)], []
        if _is_pattern(depth) or Path(depth).is_dir():
            raise PredictError(f"rgb={rgb} is one file but depth={depth} is a folder or pattern")
        return [(r, Path(depth))], []
    if depth is None:
        rgbs = [p for p in _listing(rgb, RGB_EXTS, "RGB") if p.stem.endswith("r") and p.suffix.lower() != ".npy"]
        if not rgbs:
            raise PredictError(f"no Cornell-style <stem>r.png images in {rgb}; pass depth=DIR|GLOB to pair by stem")
        pairs, unmatched = [], []
        for p in rgbs:
            d = _cornell_depth(p)
            if d is None:
                unmatched.append(f"RGB image {p} has no depth beside it ({p.stem[:-1]}d.tiff/.tif/.png/.npy)")
            else:
                pairs.append((p, d))
        return pairs, unmatched
    if not (_is_pattern(depth) or Path(depth).is_dir()):
        raise PredictError(f"rgb={rgb} is a folder or pattern but depth={depth} is not")
    rgbs = _listing(rgb, RGB_EXTS, "RGB")
    depths = _listing(depth, DEPTH_EXTS, "depth")
    by_stem: dict[str, list[Path]] = {}
    by_cornell: dict[str, list[Path]] = {}
    for d in depths:
        by_stem.setdefault(d.stem, []).append(d)
        if d.stem.endswith("d"):
            by_cornell.setdefault(d.stem[:-1], []).append(d)
    pairs, unmatched = [], []
    rgb_set = set(rgbs)
    for p in rgbs:
        cands = [d for d in by_stem.get(p.stem, []) if d not in rgb_set]
        if not cands and p.stem.endswith("r"):
            cands = by_cornell.get(p.stem[:-1], [])
        if not cands:
            unmatched.append(f"RGB image {p} has no depth of the same stem in {depth}")
        elif len(cands) > 1:
            unmatched.append(f"RGB image {p} matches several depth files: {', '.join(map(str, cands))}")
        else:
            pairs.append((p, cands[0]))
    return pairs, unmatched


# --------------------------------------------------------------------------
# One image
# --------------------------------------------------------------------------

def grasp_dict(g: np.ndarray) -> dict:
    x, y, theta, w, h = (float(v) for v in g)
    return {"x": x, "y": y, "theta_rad": theta, "theta_deg": math.degrees(theta), "w": w, "h": h}


def record(det: Detection, rgb_path, depth_path, ckpt, shape, depth_info: dict, view) -> dict:
    h, w = shape[:2]
    rects = [{**grasp_dict(g), "score": float(s), "corners": [[float(a), float(b)] for a, b in c]}
             for g, s, c in zip(det.grasps, det.scores, det.corners)]
    return {
        "rgb": str(rgb_path), "depth": str(depth_path), "checkpoint": str(ckpt),
        "image_size": {"width": int(w), "height": int(h)},
        "grasp": grasp_dict(det.grasp),
        "corners": rects[0]["corners"],
        "score": rects[0]["score"],
        "grasps": rects,
        "conventions": CONVENTIONS,
        "crop_center": det.center.as_dict(),
        "view": {"grasp": grasp_dict(det.view_grasps[0]), "grasps": [grasp_dict(g) for g in det.view_grasps],
                 "matrix_image_to_view": det.matrix.tolist(), "input_size": view.input_size,
                 "crop_size": view.crop_size, "raw_outputs": [float(v) for v in np.ravel(det.raw)[:64]]},
        "preprocessing": view.to_dict(),
        "depth_info": depth_info,
        "latency_ms": det.latency_ms,
    }


def overlay(rgb: np.ndarray, det: Detection, input_size: int) -> np.ndarray:
    """The original image with the crop window (yellow), its centre, the other rectangles (thin)
    and the most confident one (bold red)."""
    import cv2

    s = float(input_size)
    window = transform_points(np.array([[0, 0], [s, 0], [s, s], [0, s]], dtype=np.float64), invert(det.matrix))
    out = draw_rectangles(rgb, window[None], CROP_WINDOW_COLOUR, 1)
    cx, cy = (int(round(v)) for v in det.center.xy)
    cv2.drawMarker(out, (cx, cy), CROP_WINDOW_COLOUR, cv2.MARKER_CROSS, 12, 1)
    return draw_detections(out, det.grasps)


def predict_pair(detector: Detector, ckpt, rgb_path: Path, depth_path: Path, out: Path, crop_center: str,
                 point, depth_scale: float) -> dict:
    """Read, detect, and only then write ``<stem>_grasp.json`` and ``<stem>_grasp.png``."""
    t0 = time.perf_counter()
    rgb = read_rgb(rgb_path)
    depth, info = read_depth(depth_path, depth_scale)
    if rgb.shape[:2] != depth.shape[:2]:
        raise PredictError(f"RGB image {rgb_path} is {rgb.shape[1]}x{rgb.shape[0]} but depth image {depth_path} "
                           f"is {depth.shape[1]}x{depth.shape[0]}; they must have the same size")
    read_ms = round((time.perf_counter() - t0) * 1000, 3)
    try:
        det = detector.detect(rgb, depth, crop_center, point)
    except DataError as exc:
        raise PredictError(f"{rgb_path}: {exc}") from None
    det.latency_ms = {"read": read_ms, **det.latency_ms}
    rec = record(det, rgb_path, depth_path, ckpt, rgb.shape, info, detector.view)
    png = encode_png(overlay(rgb, det, detector.view.input_size))
    text = json.dumps(rec, indent=2) + "\n"
    stem = rgb_path.stem
    json_path, png_path = out / f"{stem}_grasp.json", out / f"{stem}_grasp.png"
    for p in (json_path, png_path):
        if p.resolve() in (rgb_path.resolve(), depth_path.resolve()):
            raise PredictError(f"output {p} would overwrite an input; choose another out=")
    atomic_write_bytes(png_path, png)
    atomic_write_text(json_path, text)
    rec["files"] = {"json": str(json_path), "png": str(png_path)}
    return rec


def summary_line(path, rec: dict) -> str:
    g, c, lat = rec["grasp"], rec["crop_center"], rec["latency_ms"]
    more = f" (+{len(rec['grasps']) - 1} more)" if len(rec["grasps"]) > 1 else ""
    return (f"{path}: x={g['x']:.1f} y={g['y']:.1f} theta={g['theta_deg']:.1f} deg w={g['w']:.1f} "
            f"h={g['h']:.1f}{more} | crop centre {c['method']} ({c['x']:.1f}, {c['y']:.1f}) | "
            f"{lat['total']:.1f} ms | {rec['files']['json']}")


# --------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------

def check_settings(cfg) -> tuple[str, list | None]:
    crop_center = str(cfg.crop_center)
    if crop_center not in LABEL_FREE:
        raise PredictError(f"crop_center must be one of {', '.join(LABEL_FREE)}, got {crop_center!r}"
                           + (" (gt needs ground-truth labels)" if crop_center == "gt" else ""))
    point = list(cfg.point) if cfg.get("point") is not None else None
    if crop_center == "point" and point is None:
        raise PredictError("crop_center=point needs point=[x,y] (original image pixels)")
    return crop_center, point


def run(cfg) -> int:
    """Predict every pair of ``cfg``; returns the exit status (0, or 1 when an image failed)."""
    import torch

    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    crop_center, point = check_settings(cfg)
    if cfg.get("rgb") is None:
        raise PredictError("pass rgb=FILE|DIR|GLOB (and depth=FILE|DIR|GLOB)")
    pairs, unmatched = pair_inputs(str(cfg.rgb), cfg.get("depth"))
    stems = [p.stem for p, _ in pairs]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise PredictError(f"several RGB images share the stem(s) {', '.join(dup)}; their outputs would collide")
    detector = Detector.from_checkpoint(cfg.ckpt)
    detector.warm_up()
    out = Path(cfg.out)
    failed = len(unmatched)
    for message in unmatched:
        print(f"error: {message}", file=sys.stderr, flush=True)
    for rgb_path, depth_path in pairs:
        try:
            rec = predict_pair(detector, cfg.ckpt, rgb_path, depth_path, out, crop_center, point,
                               float(cfg.depth_scale))
        except DataError as exc:
            failed += 1
            print(f"error: {exc}", file=sys.stderr, flush=True)
            continue
        print(summary_line(rgb_path, rec), flush=True)
    total = len(pairs) + len(unmatched)
    if failed:
        print(f"error: {failed} of {total} images failed", file=sys.stderr, flush=True)
        return 1
    return 0


def _main(cfg) -> None:
    status = run_or_exit(run, cfg)
    if status:
        raise SystemExit(status)


def main() -> None:
    import hydra

    hydra.main(version_base="1.3", config_path="../conf/predict", config_name="predict")(_main)()


if __name__ == "__main__":
    main()
