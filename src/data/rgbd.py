"""Reading a user's RGB-D images: any RGB OpenCV reads, depth as float TIFF, 16-bit PNG or ``.npy``.

* RGB: converted to ``H x W x 3`` uint8 RGB (:func:`src.data.cornell.load_rgb`).
* Depth: a float TIFF in metres, a 16-bit PNG (integers times ``depth_scale``,
  default 0.001: millimetres to metres) or a ``.npy`` array (float: metres;
  integer: times ``depth_scale``). 0, NaN and inf are holes, filled as the
  Cornell reader and the exported model fill them (:func:`src.data.viewops.fill_holes`). An 8-bit "depth" is refused: it is a visualisation.

A file that cannot be read raises :class:`~src.errors.DataError` naming it.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataError
from .io import inpaint_depth, load_rgb

RGB_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_EXTS = (".tiff", ".tif", ".png", ".npy", ".exr")


def read_rgb(path: str | Path) -> np.ndarray:
    """``H x W x 3`` uint8 RGB; the project's one image reader (a bad file names itself)."""
    return load_rgb(path)


def read_depth(path: str | Path, depth_scale: float = 0.001) -> tuple[np.ndarray, dict, np.ndarray]:
    """Depth in metres (``H x W`` float32, holes filled), facts about it, and where the file itself
    held a measurement (``H x W`` bool: finite and > 0; the metric grasp's depth skips the rest).

    Float TIFF / float ``.npy``: metres. 16-bit PNG / integer ``.npy``: times
    ``depth_scale`` (0.001: millimetres). 0, NaN and inf are holes.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"depth image {path} does not exist")
    if path.suffix.lower() == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise DataError(f"depth file {path} cannot be read as a .npy array "
                               f"({type(exc).__name__}: {exc})") from None
    else:
        arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise DataError(f"depth image {path} cannot be decoded (corrupt or not an image)")
    arr = np.asarray(arr)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise DataError(f"depth image {path} has shape {arr.shape}; expected one channel (H x W)")
    if arr.dtype.kind not in "uif":
        raise DataError(f"depth image {path} holds {arr.dtype} values, not numbers")
    if arr.dtype == np.uint8:
        raise DataError(f"depth image {path} is 8-bit: that is a visualisation, not depth. Give a float "
                           f"TIFF in metres, a 16-bit PNG in millimetres or a .npy array")
    if arr.dtype.kind in "ui":
        if not (depth_scale > 0 and math.isfinite(depth_scale)):
            raise DataError(f"depth_scale must be a positive number, got {depth_scale}")
        depth = arr.astype(np.float64) * float(depth_scale)
        units = f"integers x depth_scale {depth_scale:g} -> metres"
    else:
        depth = arr.astype(np.float64)
        units = "metres (float)"
    depth = depth.astype(np.float32)
    holes = ~np.isfinite(depth) | (depth <= 0)
    if holes.all():
        raise DataError(f"depth image {path} has no valid pixel (all NaN, infinite or <= 0)")
    median = float(np.median(depth[~holes]))
    if arr.dtype.kind == "f" and median > 20:
        warnings.warn(f"{path}: float depth has median {median:g}; float depth is read as metres, this looks "
                      f"like millimetres (only crop_center=depth depends on the units)", stacklevel=2)
    if holes.any():      # filled as every reader and the exported model fill holes
        depth = inpaint_depth(depth, holes)
    info = {"units": units, "holes": round(float(holes.mean()), 5), "median_m": round(median, 4)}
    return depth, info, ~holes
