"""Predict grasps on your own RGB-D images: ``python -m src.predict ckpt=... rgb=... depth=...``.

The model and its view come from the checkpoint alone; each image goes
through :class:`src.inference.Detector` (crop centre -> view -> forward ->
decode -> image pixels) around a label-free crop centre: ``image``
(default), ``point`` (``point=[x,y]``) or ``depth`` (the object standing out
of the table, :mod:`src.data.centers`). Where the frames come from (files,
a folder as it fills, a video device) and how RGB pairs with depth is
:mod:`src.stream`'s; the grasp in metres is :mod:`src.camera`'s; this module
runs the detector on each frame and writes the outputs.

Inputs (``rgb``/``depth`` may be files, folders or globs):

* ``rgb=FILE depth=FILE``: one pair; ``depth`` may be left out for a
  Cornell-style ``<stem>r.png`` with a ``<stem>d.tiff`` (``.tif``, ``.png``,
  ``.npy``) beside it;
* ``rgb=DIR|GLOB`` alone: every ``*r.<ext>`` image pairs with the
  ``<stem>d.<ext>`` beside it (Cornell's naming);
* ``rgb=DIR|GLOB depth=DIR|GLOB``: matched by file stem (``a.png`` with
  ``a.tiff``), or by the Cornell stem (``pcd0100r`` with ``pcd0100d``);
* ``rgb=watch:DIR|GLOB [depth=DIR|GLOB]``: the same pairing on a folder as it
  fills, until Ctrl-C, ``max_frames`` or ``idle_timeout``;
* ``rgb=video:N|PATH``: RGB frames from OpenCV (checkpoints that use no depth).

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
their scores; the first is also ``grasp``; with ``camera`` intrinsics, each
rectangle in metres in the camera frame, ``camera_frame``; the crop centre
and how it was found; the view-space grasps and matrix; the latency) and
``<stem>_grasp.png`` (the image with the best rectangle bold in red, the
others thin, and the crop window; ``overlay=false`` skips it). Both are
written atomically and only once the whole image has succeeded.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import cv2
import hydra
import numpy as np
import torch

from .camera import DEPTH_REGION, Camera, DepthError, camera_from_setting, camera_grasp, camera_record, \
    check_depth_kind
from .errors import DataError, positive_int, run_or_exit
from .grasp import draw_detections, draw_rectangles, invert, transform_points
from .inference import Detection, Detector
from .stream import FolderWatch, Frame, PredictError, open_frames, pair_inputs
from .utils import atomic_write_many, encode_png, writable_folder

__all__ = ["PredictError", "pair_inputs", "predict_frame", "record", "run", "main"]

log = logging.getLogger("src.predict")

CROP_WINDOW_COLOUR = (255, 210, 0)  # yellow, RGB
CONVENTIONS = ("pixels of the original image; x = column (right), y = row (down); theta = angle of the "
               "edge p0->p1 (the gripper opening) from +x, positive clockwise on screen, wrapped to "
               "[-90, 90) degrees; w = |p1 - p0| opening, h = |p2 - p1| jaw size (src/grasp.py)")
LABEL_FREE = ("image", "point", "depth")


# --------------------------------------------------------------------------
# One frame
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Settings:
    """What every frame is predicted with."""

    crop_center: str
    point: list | None
    camera: Camera | None
    depth_kind: str
    depth_region: float
    overlay: bool


def grasp_dict(g: np.ndarray) -> dict:
    x, y, theta, w, h = (float(v) for v in g)
    return {"x": x, "y": y, "theta_rad": theta, "theta_deg": math.degrees(theta), "w": w, "h": h}


def camera_grasps(det: Detection, frame: Frame, settings: Settings) -> list[dict]:
    """Each rectangle in the camera frame (:func:`src.camera.camera_grasp`); a rectangle with no valid
    depth under it gets ``None`` and the reason."""
    out = []
    for g in det.grasps:
        try:
            out.append({"camera_frame": camera_grasp(g, frame.depth, frame.valid, settings.camera,
                                                     settings.depth_kind, settings.depth_region)})
        except DepthError as exc:
            out.append({"camera_frame": None, "camera_frame_error": str(exc)})
    return out


def record(det: Detection, frame: Frame, ckpt, view, settings: Settings) -> dict:
    h, w = frame.rgb.shape[:2]
    rects = [{**grasp_dict(g), "score": float(s), "corners": [[float(a), float(b)] for a, b in c]}
             for g, s, c in zip(det.grasps, det.scores, det.corners)]
    rec = {
        "rgb": frame.rgb_source, "depth": frame.depth_source, "checkpoint": str(ckpt),
        "image_size": {"width": int(w), "height": int(h)},
        "grasp": grasp_dict(det.grasp),
        "corners": rects[0]["corners"],
        "score": rects[0]["score"],
        "grasps": rects,
        "conventions": CONVENTIONS,
        # a grasp centred off the image (an image far smaller than the checkpoint's crop: the view is mostly
        # border) is reported, not hidden
        "grasp_inside_image": bool(0 <= det.grasp[0] < w and 0 <= det.grasp[1] < h),
    }
    if settings.camera is not None:
        t = time.perf_counter()
        for r, m in zip(rects, camera_grasps(det, frame, settings)):
            r.update(m)
        rec["camera_frame"] = rects[0]["camera_frame"]
        rec["camera"] = camera_record(settings.camera, settings.depth_kind, settings.depth_region)
        det.latency_ms["camera"] = round((time.perf_counter() - t) * 1000, 3)
    rec.update({
        "crop_center": det.center.as_dict(),
        "view": {"grasp": grasp_dict(det.view_grasps[0]), "grasps": [grasp_dict(g) for g in det.view_grasps],
                 "matrix_image_to_view": det.matrix.tolist(), "input_size": view.input_size,
                 "crop_size": view.crop_size, "raw_outputs": [float(v) for v in np.ravel(det.raw)[:64]]},
        "preprocessing": view.to_dict(),
        "depth_info": frame.depth_info,
        "latency_ms": det.latency_ms,
    })
    return rec


def overlay(rgb: np.ndarray, det: Detection, input_size: int) -> np.ndarray:
    """The original image with the crop window (yellow), its centre, the other rectangles (thin)
    and the most confident one (bold red)."""
    s = float(input_size)
    window = transform_points(np.array([[0, 0], [s, 0], [s, s], [0, s]], dtype=np.float64), invert(det.matrix))
    out = draw_rectangles(rgb, window[None], CROP_WINDOW_COLOUR, 1)
    cx, cy = (int(round(v)) for v in det.center.xy)
    cv2.drawMarker(out, (cx, cy), CROP_WINDOW_COLOUR, cv2.MARKER_CROSS, 12, 1)
    return draw_detections(out, det.grasps)


def predict_frame(detector: Detector, ckpt, frame: Frame, out: Path, settings: Settings) -> dict:
    """Detect (and place in the camera frame), and only then write ``<stem>_grasp.json`` (and ``.png``)."""
    t0 = time.perf_counter()
    if settings.camera is not None:
        settings.camera.check_size(frame.rgb.shape[1], frame.rgb.shape[0], f"image {frame.rgb_source}")
    try:
        det = detector.detect(frame.rgb, frame.depth, settings.crop_center, settings.point)
    except DataError as exc:
        raise PredictError(f"{frame.rgb_source}: {exc}") from None
    det.latency_ms = {"read": frame.read_ms, **det.latency_ms}
    rec = record(det, frame, ckpt, detector.view, settings)
    if not rec["grasp_inside_image"]:
        h, w = frame.rgb.shape[:2]
        print(f"warning: {frame.rgb_source}: the grasp's centre ({det.grasp[0]:.1f}, {det.grasp[1]:.1f}) lies "
              f"outside the {w}x{h} image" + (f" (the checkpoint's crop is {detector.view.crop_size:g} px, so "
                                             f"its view of this image is mostly border)"
                                             if min(w, h) < detector.view.crop_size / 2 else ""),
              file=sys.stderr, flush=True)
    json_path, png_path = out / f"{frame.name}_grasp.json", out / f"{frame.name}_grasp.png"
    written = [json_path] + ([png_path] if settings.overlay else [])
    inputs = {p.resolve() for p in frame.inputs}
    for p in written:
        if p.resolve() in inputs:
            raise PredictError(f"output {p} would overwrite an input; choose another out=")
    png = encode_png(overlay(frame.rgb, det, detector.view.input_size)) if settings.overlay else None
    lat = det.latency_ms
    lat["end_to_end"] = round(frame.read_ms + (time.perf_counter() - t0) * 1000, 3)
    if frame.arrived is not None:
        lat["since_arrival"] = round((time.time() - frame.arrived) * 1000, 3)
    # both or neither: a full disk leaves no overlay without its record
    atomic_write_many({**({png_path: png} if png is not None else {}),
                       json_path: (json.dumps(rec, indent=2) + "\n").encode()})
    rec["files"] = {"json": str(json_path), "png": str(png_path) if png is not None else None}
    return rec


def summary_line(rec: dict) -> str:
    g, c, lat = rec["grasp"], rec["crop_center"], rec["latency_ms"]
    more = f" (+{len(rec['grasps']) - 1} more)" if len(rec["grasps"]) > 1 else ""
    metric = ""
    if rec.get("camera_frame"):
        m = rec["camera_frame"]
        metric = (" | camera (%.3f, %.3f, %.3f) m, w %.1f mm" % (*m["position_m"], m["width_m"] * 1000))
    return (f"{rec['rgb']}: x={g['x']:.1f} y={g['y']:.1f} theta={g['theta_deg']:.1f} deg w={g['w']:.1f} "
            f"h={g['h']:.1f}{more}{metric} | crop centre {c['method']} ({c['x']:.1f}, {c['y']:.1f}) | "
            f"{lat['total']:.1f} ms | {rec['files']['json']}")


# --------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------

def check_settings(cfg) -> Settings:
    crop_center = str(cfg.crop_center)
    if crop_center not in LABEL_FREE:
        raise PredictError(f"crop_center must be one of {', '.join(LABEL_FREE)}, got {crop_center!r}"
                           + (" (gt needs ground-truth labels)" if crop_center == "gt" else ""))
    point = cfg.get("point")
    if point is not None:
        # checked once here, as a setting (exit 2), rather than failing on every image (exit 1)
        try:
            point = [float(v) for v in point]
        except (TypeError, ValueError):
            point = None
        if point is None or len(point) != 2 or not all(math.isfinite(v) and v >= 0 for v in point):
            raise PredictError(f"point must be [x, y], two finite image pixel coordinates >= 0, "
                               f"got {cfg.get('point')!r}")
    if crop_center == "point" and point is None:
        raise PredictError("crop_center=point needs point=[x,y] (original image pixels)")
    try:
        scale = float(cfg.get("depth_scale", 0.001))
    except (TypeError, ValueError):
        scale = math.nan
    if not (math.isfinite(scale) and scale > 0):
        raise PredictError(f"depth_scale must be a positive number (metres per unit of integer depth; "
                           f"0.001 for millimetres), got {cfg.get('depth_scale')!r}")
    kind = str(cfg.get("depth_kind", "z"))
    check_depth_kind(kind)
    region = float(cfg.get("depth_region", DEPTH_REGION))
    if not 0 < region <= 1:
        raise PredictError(f"depth_region must be in (0, 1] (a fraction of the rectangle), got {region}")
    return Settings(crop_center, point, camera_from_setting(cfg.get("camera")), kind, region,
                    bool(cfg.get("overlay", True)))


def _optional(cfg, key: str) -> float | None:
    v = cfg.get(key)
    return None if v is None else float(v)


def _seconds(cfg, key: str, default: float) -> float:
    """``cfg[key]`` as a finite number of seconds >= 0 (a setting: exit 2 naming the key)."""
    value = cfg.get(key, default)
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise PredictError(f"{key}={value!r}: must be a number of seconds >= 0")
    return v


def run(cfg) -> int:
    """Predict every frame of ``cfg``; returns the exit status (0, or 1 when a frame failed)."""
    if cfg.get("threads") is not None:
        torch.set_num_threads(positive_int(cfg.threads, "threads"))
    settings = check_settings(cfg)
    if cfg.get("rgb") is None:
        raise PredictError("pass rgb=FILE|DIR|GLOB (and depth=FILE|DIR|GLOB), rgb=watch:DIR or rgb=video:N")
    frames = open_frames(str(cfg.rgb), cfg.get("depth"), float(cfg.depth_scale), float(cfg.get("poll", 0.05)),
                         _optional(cfg, "idle_timeout"), _seconds(cfg, "watch_settle", 0.2),
                         _seconds(cfg, "watch_complete_timeout", 3.0))
    out = Path(cfg.out)
    if isinstance(frames, FolderWatch) and out.resolve() in {f.resolve() for f in frames.folders()}:
        raise PredictError(f"out={out} is the watched folder: its outputs would be read as inputs; choose "
                           f"another out=")
    writable_folder(out, "out")             # a setting to fix (exit 2), not a failure of every frame (exit 1)
    max_frames = int(cfg.max_frames) if cfg.get("max_frames") is not None else None
    detector = Detector.from_checkpoint(cfg.ckpt)
    needs_depth = (detector.view.replace(crop_center=settings.crop_center).needs_depth
                   or settings.camera is not None)
    frames.check(needs_depth)
    detector.warm_up()
    failed = total = 0
    stopped = ""
    try:
        with closing(iter(frames)) as it:
            for item in it:                    # a Frame, or the DataError of one that could not be read
                total += 1
                try:
                    if isinstance(item, DataError):
                        raise item
                    print(summary_line(predict_frame(detector, cfg.ckpt, item, out, settings)), flush=True)
                except DataError as exc:           # reported; the next frame goes on
                    failed += 1
                    print(f"error: {exc}", file=sys.stderr, flush=True)
                if max_frames is not None and total >= max_frames:
                    stopped = f"max_frames={max_frames} reached"
                    break
            stopped = stopped or frames.stopped_because
    except KeyboardInterrupt:
        stopped = "interrupted (Ctrl-C)"
    if frames.unit == "frames" or stopped:
        print(f"stopped: {stopped or 'end of the stream'} after {total} {frames.unit} ({failed} failed) | {out}",
              file=sys.stderr, flush=True)
    if failed:
        print(f"error: {failed} of {total} {frames.unit} failed", file=sys.stderr, flush=True)
        return 1
    return 0


def _main(cfg) -> None:
    status = run_or_exit(run, cfg)
    if status:
        raise SystemExit(status)


def main() -> None:
    hydra.main(version_base="1.3", config_path="../conf/predict", config_name="predict")(_main)()


if __name__ == "__main__":
    main()
