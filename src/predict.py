"""Predict a grasp on your own RGB-D images: ``python -m src.predict ckpt=... rgb=... depth=...``.

The model and its preprocessing come from the checkpoint alone
(:func:`load_model`); the image goes through :func:`src.data.transforms.make_view`
exactly as in training, around a label-free crop centre
(:mod:`src.data.centers`): ``image`` (default), ``point`` (``point=[x,y]``) or
``depth`` (the object standing out of the table).

Inputs
------
* RGB: any image OpenCV reads (PNG, JPEG, ...), converted to 8-bit RGB.
* Depth: a float TIFF in metres, a 16-bit PNG in millimetres
  (``depth_scale=0.001`` turns its integers into metres), or a ``.npy`` array
  (float: metres; integer: times ``depth_scale``). Holes (0, NaN, inf) are
  inpainted as the Cornell reader does. Only the ``depth`` crop centre needs
  the units right: the network sees depth min-max normalised.
* Pairing (``rgb``/``depth`` may be files, folders or globs):

  - ``rgb=FILE depth=FILE``: one pair; ``depth`` may be left out for a
    Cornell-style ``<stem>r.png`` with a ``<stem>d.tiff`` (``.tif``, ``.png``,
    ``.npy``) beside it;
  - ``rgb=DIR|GLOB`` alone: every ``*r.<ext>`` image pairs with the
    ``<stem>d.<ext>`` beside it (Cornell's naming);
  - ``rgb=DIR|GLOB depth=DIR|GLOB``: matched by file stem (``a.png`` with
    ``a.tiff``), or by the Cornell stem (``pcd0100r`` with ``pcd0100d``).

  An RGB image without its depth is an error naming it.

On the command line ``depth=`` is renamed ``depth_file=`` before Hydra sees it
(``conf/depth/`` is the training's depth-placement group); in a composed config
the key is ``depth_file``.

Outputs, per image, in ``out`` (default ``outputs/predict``):
``<stem>_grasp.json`` (the rectangle ``x, y, theta, w, h`` and its four
corners in the original image's pixels, the crop centre and how it was found,
the view-space grasp and matrix, the latency) and ``<stem>_grasp.png`` (the
image with the rectangle, red, and the crop window). Both are written
atomically and only once the whole image has succeeded. A bad input (unreadable
file, RGB and depth of different sizes, no valid depth, a checkpoint that is
not a rectgrasp one) stops that image with an error naming the file; the exit
status is 2 when any image failed.
"""

from __future__ import annotations

import glob as globlib
import logging
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import DataError

log = logging.getLogger("src.predict")

RGB_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_EXTS = (".tiff", ".tif", ".png", ".npy", ".exr")
CROP_WINDOW_COLOUR = (255, 210, 0)  # yellow, RGB
REQUIRED_PREPROCESSING = ("input_size", "crop_size", "depth")
CONVENTIONS = ("pixels of the original image; x = column (right), y = row (down); theta = angle of the "
               "edge p0->p1 (the gripper opening) from +x, positive clockwise on screen, wrapped to "
               "[-90, 90) degrees; w = |p1 - p0| opening, h = |p2 - p1| jaw size (src/grasp.py)")


class PredictError(DataError):
    """A bad input the user can fix; the message names the file."""


class CheckpointError(PredictError):
    """A checkpoint that is missing, unreadable or not a rectgrasp GraspModule checkpoint."""


# --------------------------------------------------------------------------
# The model, from the checkpoint alone
# --------------------------------------------------------------------------

def inspect_checkpoint(path: str | Path) -> dict:
    """The checkpoint's contents (memory-mapped), checked to be a rectgrasp one."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be loaded safely (weights_only=True): it holds pickled Python "
            f"objects, which a rectgrasp checkpoint never does ({str(exc).splitlines()[0]})") from None
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} is not a readable PyTorch checkpoint (corrupt, truncated or "
                              f"another format: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
                              ) from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt or "hyper_parameters" not in ckpt:
        raise CheckpointError(f"checkpoint {path} is not a Lightning checkpoint of a rectgrasp GraspModule "
                              f"(no 'state_dict' / 'hyper_parameters')")
    hp = ckpt["hyper_parameters"]
    pre = hp.get("preprocessing") if isinstance(hp, dict) else None
    if not isinstance(pre, dict) or "backbone" not in hp or any(k not in pre for k in REQUIRED_PREPROCESSING):
        raise CheckpointError(f"checkpoint {path} is not a rectgrasp GraspModule checkpoint (its hyper-parameters "
                              f"lack 'backbone' / 'preprocessing' {list(REQUIRED_PREPROCESSING)})")
    keys = list(ckpt["state_dict"])
    if not any(k.startswith("head.") for k in keys) or not any(k.startswith("backbone.") for k in keys):
        raise CheckpointError(f"checkpoint {path} has no backbone./head. weights: not a rectgrasp GraspModule")
    return ckpt


def load_model(path: str | Path, device: str = "cpu"):
    """The :class:`~src.models.module.GraspModule` of a checkpoint, in eval mode.

    Loads with ``weights_only=True``; the backbone is rebuilt from its name
    with ``pretrained=False`` (every weight comes from the checkpoint, so no
    download is ever attempted).
    """
    from .models.backbones import BackboneError
    from .models.module import GraspModule

    path = Path(path)
    inspect_checkpoint(path)
    try:
        model = GraspModule.load_from_checkpoint(path, map_location=device, weights_only=True, pretrained=False)
    except BackboneError:
        raise
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} does not match the GraspModule it describes "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    return model.eval()


def preprocessing_of(model) -> dict:
    pre = dict(model.hparams.preprocessing)
    pre.setdefault("crop_center", "gt")
    return pre


# --------------------------------------------------------------------------
# Reading RGB-D
# --------------------------------------------------------------------------

def read_rgb(path: str | Path) -> np.ndarray:
    """``H x W x 3`` uint8 RGB; the project's one image reader (a bad file names itself)."""
    from .data.cornell import load_rgb

    return load_rgb(path)


def read_depth(path: str | Path, depth_scale: float = 0.001) -> tuple[np.ndarray, dict]:
    """Depth in metres (``H x W`` float32, holes inpainted) and facts about it.

    Float TIFF / float ``.npy``: metres. 16-bit PNG / integer ``.npy``: times
    ``depth_scale`` (0.001: millimetres). 0, NaN and inf are holes.
    """
    import cv2

    from .data.cornell import inpaint_depth

    path = Path(path)
    if not path.is_file():
        raise PredictError(f"depth image {path} does not exist")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise PredictError(f"depth file {path} cannot be read as a .npy array "
                               f"({type(exc).__name__}: {exc})") from None
    else:
        arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise PredictError(f"depth image {path} cannot be decoded (corrupt or not an image)")
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise PredictError(f"depth image {path} has shape {arr.shape}; expected one channel (H x W)")
    if arr.dtype.kind not in "uif":
        raise PredictError(f"depth image {path} holds {arr.dtype} values, not numbers")
    if arr.dtype == np.uint8:
        raise PredictError(f"depth image {path} is 8-bit: that is a visualisation, not depth. Give a float "
                           f"TIFF in metres, a 16-bit PNG in millimetres or a .npy array")
    if arr.dtype.kind in "ui":
        if not (depth_scale > 0 and math.isfinite(depth_scale)):
            raise PredictError(f"depth_scale must be a positive number, got {depth_scale}")
        depth = arr.astype(np.float64) * float(depth_scale)
        units = f"integers x depth_scale {depth_scale:g} -> metres"
    else:
        depth = arr.astype(np.float64)
        units = "metres (float)"
    depth = depth.astype(np.float32)
    holes = ~np.isfinite(depth) | (depth <= 0)
    if holes.all():
        raise PredictError(f"depth image {path} has no valid pixel (all NaN, infinite or <= 0)")
    median = float(np.median(depth[~holes]))
    if arr.dtype.kind == "f" and median > 20:
        warnings.warn(f"{path}: float depth has median {median:g}; float depth is read as metres, this looks "
                      f"like millimetres (only crop_center=depth depends on the units)", stacklevel=2)
    if holes.any():
        depth = inpaint_depth(depth, holes)
    return depth, {"units": units, "holes": round(float(holes.mean()), 5), "median_m": round(median, 4)}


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


def pair_inputs(rgb: str, depth: str | None) -> list[tuple[Path, Path]]:
    """``(rgb, depth)`` file pairs from files, folders or globs (rules in the module docstring)."""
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
            return [(r, d)]
        if _is_pattern(depth) or Path(depth).is_dir():
            raise PredictError(f"rgb={rgb} is one file but depth={depth} is a folder or pattern")
        return [(r, Path(depth))]
    if depth is None:
        rgbs = [p for p in _listing(rgb, RGB_EXTS, "RGB") if p.stem.endswith("r") and p.suffix.lower() != ".npy"]
        if not rgbs:
            raise PredictError(f"no Cornell-style <stem>r.png images in {rgb}; pass depth=DIR|GLOB to pair by stem")
        pairs = []
        for p in rgbs:
            d = _cornell_depth(p)
            if d is None:
                raise PredictError(f"RGB image {p} has no depth beside it ({p.stem[:-1]}d.tiff/.tif/.png/.npy)")
            pairs.append((p, d))
        return pairs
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
    pairs, missing = [], []
    rgb_set = set(rgbs)
    for p in rgbs:
        cands = [d for d in by_stem.get(p.stem, []) if d not in rgb_set]
        if not cands and p.stem.endswith("r"):
            cands = by_cornell.get(p.stem[:-1], [])
        if not cands:
            missing.append(p)
            continue
        if len(cands) > 1:
            raise PredictError(f"RGB image {p} matches several depth files: {', '.join(map(str, cands))}")
        pairs.append((p, cands[0]))
    if missing:
        raise PredictError(f"{len(missing)} RGB image(s) have no depth of the same stem in {depth}: "
                           + ", ".join(map(str, missing[:5])) + (" ..." if len(missing) > 5 else ""))
    return pairs


# --------------------------------------------------------------------------
# One prediction
# --------------------------------------------------------------------------

@dataclass
class Prediction:
    grasp: np.ndarray                 # (5,) x, y, theta, w, h in original image pixels
    corners: np.ndarray               # (4, 2) original image pixels
    view_grasp: np.ndarray            # (5,) in view (network input) pixels
    matrix: np.ndarray                # 2x3, original -> view
    center: Any                       # src.data.centers.Center
    raw: np.ndarray                   # (6,) head outputs
    latency_ms: dict = field(default_factory=dict)


def predict_arrays(model, rgb: np.ndarray, depth: np.ndarray, crop_center: str = "image",
                   point: Sequence[float] | None = None) -> Prediction:
    """Predict one grasp for an RGB-D pair in memory (depth in metres, no holes)."""
    import torch

    from .data import transforms as T
    from .data.centers import find_center
    from .grasp import grasps_to_corners, invert, transform_grasps

    if rgb.shape[:2] != depth.shape[:2]:
        raise PredictError(f"RGB is {rgb.shape[1]}x{rgb.shape[0]} but depth is {depth.shape[1]}x{depth.shape[0]}")
    pre = preprocessing_of(model)
    t0 = time.perf_counter()
    if crop_center == "gt":
        raise PredictError("crop_center=gt needs ground-truth labels; use image, point or depth")
    center = find_center(crop_center, rgb.shape, depth=depth, point=point)
    t1 = time.perf_counter()
    x, _, m = T.make_view(rgb, depth, np.zeros((0, 4, 2)), center.xy, int(pre["crop_size"]),
                          int(pre["input_size"]), str(pre["depth"]))
    xt = torch.from_numpy(x)[None]
    t2 = time.perf_counter()
    with torch.no_grad():
        out = model(xt)
    t3 = time.perf_counter()
    view = model.decode(out)[0].double().numpy()
    grasp = transform_grasps(view, invert(m))
    corners = grasps_to_corners(grasp)
    t4 = time.perf_counter()
    ms = lambda a, b: round((b - a) * 1000, 3)
    lat = {"center": ms(t0, t1), "preprocess": ms(t1, t2), "forward": ms(t2, t3), "decode": ms(t3, t4),
           "total": ms(t0, t4)}
    return Prediction(grasp, corners, view, m, center, out[0].float().numpy(), lat)


def grasp_dict(g: np.ndarray) -> dict:
    x, y, theta, w, h = (float(v) for v in g)
    return {"x": x, "y": y, "theta_rad": theta, "theta_deg": math.degrees(theta), "w": w, "h": h}


def record(pred: Prediction, rgb_path, depth_path, ckpt, shape, depth_info: dict, pre: dict) -> dict:
    h, w = shape[:2]
    return {
        "rgb": str(rgb_path), "depth": str(depth_path), "checkpoint": str(ckpt),
        "image_size": {"width": int(w), "height": int(h)},
        "grasp": grasp_dict(pred.grasp),
        "corners": [[float(a), float(b)] for a, b in pred.corners],
        "conventions": CONVENTIONS,
        "crop_center": pred.center.as_dict(),
        "view": {"grasp": grasp_dict(pred.view_grasp), "matrix_image_to_view": pred.matrix.tolist(),
                 "input_size": int(pre["input_size"]), "crop_size": int(pre["crop_size"]),
                 "head_outputs": [float(v) for v in pred.raw]},
        "preprocessing": {k: pre[k] for k in pre},
        "depth_info": depth_info,
        "latency_ms": pred.latency_ms,
    }


def overlay(rgb: np.ndarray, pred: Prediction, crop_size: int, input_size: int) -> np.ndarray:
    """The original image with the crop window (yellow), its centre and the grasp (red)."""
    import cv2

    from .grasp import PRED_COLOUR, draw_rectangles, invert, transform_points

    s = float(input_size)
    window = transform_points(np.array([[0, 0], [s, 0], [s, s], [0, s]], dtype=np.float64), invert(pred.matrix))
    out = draw_rectangles(rgb, window[None], CROP_WINDOW_COLOUR, 1)
    cx, cy = (int(round(v)) for v in pred.center.xy)
    cv2.drawMarker(out, (cx, cy), CROP_WINDOW_COLOUR, cv2.MARKER_CROSS, 12, 1)
    return draw_rectangles(out, pred.corners[None], PRED_COLOUR, 2)


def predict_pair(model, ckpt, rgb_path: Path, depth_path: Path, out: Path, crop_center: str,
                 point, depth_scale: float) -> dict:
    """Read, predict, and only then write ``<stem>_grasp.json`` and ``<stem>_grasp.png``."""
    import json

    from .data.centers import CenterError
    from .utils import atomic_write_bytes, atomic_write_text, encode_png

    t0 = time.perf_counter()
    rgb = read_rgb(rgb_path)
    depth, info = read_depth(depth_path, depth_scale)
    if rgb.shape[:2] != depth.shape[:2]:
        raise PredictError(f"RGB image {rgb_path} is {rgb.shape[1]}x{rgb.shape[0]} but depth image {depth_path} "
                           f"is {depth.shape[1]}x{depth.shape[0]}; they must have the same size")
    read_ms = round((time.perf_counter() - t0) * 1000, 3)
    try:
        pred = predict_arrays(model, rgb, depth, crop_center, point)
    except CenterError as exc:
        raise PredictError(f"{rgb_path}: {exc}") from None
    pred.latency_ms = {"read": read_ms, **pred.latency_ms}
    pre = preprocessing_of(model)
    rec = record(pred, rgb_path, depth_path, ckpt, rgb.shape, info, pre)
    png = encode_png(overlay(rgb, pred, int(pre["crop_size"]), int(pre["input_size"])))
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


def run(cfg) -> int:
    """Predict every pair of ``cfg``; returns the exit status (0, or 2 when an image failed)."""
    import torch

    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    crop_center = str(cfg.crop_center)
    if crop_center not in ("image", "point", "depth"):
        raise PredictError(f"crop_center must be image, point or depth, got {crop_center!r}"
                           + (" (gt needs ground-truth labels)" if crop_center == "gt" else ""))
    point = list(cfg.point) if cfg.get("point") is not None else None
    if crop_center == "point" and point is None:
        raise PredictError("crop_center=point needs point=[x,y] (original image pixels)")
    if cfg.get("rgb") is None:
        raise PredictError("pass rgb=FILE|DIR|GLOB (and depth=FILE|DIR|GLOB)")
    pairs = pair_inputs(str(cfg.rgb), cfg.get("depth_file"))
    stems = [p.stem for p, _ in pairs]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise PredictError(f"several RGB images share the stem(s) {', '.join(dup)}; their outputs would collide")
    model = load_model(cfg.ckpt)
    pre = preprocessing_of(model)
    with torch.no_grad():           # warm-up, so the reported latency is the steady-state one
        model(torch.zeros(1, 4 if pre["depth"] == "rgbd4" else 3, int(pre["input_size"]), int(pre["input_size"])))
    out = Path(cfg.out)
    failed = 0
    for rgb_path, depth_path in pairs:
        try:
            rec = predict_pair(model, cfg.ckpt, rgb_path, depth_path, out, crop_center, point,
                               float(cfg.depth_scale))
        except PredictError as exc:
            failed += 1
            print(f"error: {exc}", file=sys.stderr, flush=True)
            continue
        g, c, lat = rec["grasp"], rec["crop_center"], rec["latency_ms"]
        print(f"{rgb_path}: x={g['x']:.1f} y={g['y']:.1f} theta={g['theta_deg']:.1f} deg w={g['w']:.1f} "
              f"h={g['h']:.1f} | crop centre {c['method']} ({c['x']:.1f}, {c['y']:.1f}) | "
              f"{lat['total']:.1f} ms | {rec['files']['json']}", flush=True)
    if failed:
        print(f"error: {failed} of {len(pairs)} image(s) failed", file=sys.stderr, flush=True)
        return 2
    return 0


def user_errors() -> tuple[type[BaseException], ...]:
    from .data.centers import CenterError
    from .data.cornell import CornellFormatError
    from .models.backbones import BackboneError

    return (PredictError, CenterError, CornellFormatError, BackboneError, FileNotFoundError)


def _main(cfg) -> None:
    try:
        status = run(cfg)
    except user_errors() as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    if status:
        raise SystemExit(status)


def _rename_depth_argument(argv: list[str]) -> list[str]:
    """``depth=FILE`` -> ``depth_file=FILE``: ``conf/depth/`` is a config group (the depth placement of
    training), so Hydra would read ``depth=...`` as choosing one of its options."""
    return [("depth_file=" + a[len("depth="):]) if a.startswith("depth=") else a for a in argv]


def main() -> None:
    import hydra

    sys.argv = [sys.argv[0], *_rename_depth_argument(sys.argv[1:])]
    hydra.main(version_base="1.3", config_path="../conf", config_name="predict")(_main)()


if __name__ == "__main__":
    main()
