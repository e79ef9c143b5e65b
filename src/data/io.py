"""Generic image and depth I/O, shared by every data set's reader (Cornell's, Jacquard's, predict's RGB-D
files): RGB images, float depth tiffs in metres, depth holes and their filling, a PNG's size from its
header. Its errors are :class:`DataFormatError`, the one base of every data-format error (Cornell's and
Jacquard's readers subclass it)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import torch

from ..errors import DataError
from ..utils import atomic_write_bytes
from . import viewops
from .viewops import MAX_DEPTH_M  # noqa: F401  (the readers' and messages' far limit, defined with the hole rule)


class DataFormatError(DataError):
    """A data file that cannot be read as its format says; the message names the file (and line)."""


def png_size(path: str | os.PathLike) -> tuple[int, int] | None:
    """``(width, height)`` from a PNG's header (no decoding), or None for a file that is not a PNG."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or not head.startswith(b"\x89PNG\r\n\x1a\n") or head[12:16] != b"IHDR":
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def read_image(path: str | os.PathLike, flags: int, what: str, missing: str = "does not exist",
               error: type[DataFormatError] | None = None) -> np.ndarray:
    """``cv2.imread(path, flags)``; a missing file is a :class:`FileNotFoundError` and an undecodable one an
    ``error`` (:class:`DataFormatError`), each naming ``what`` and the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} {missing}")
    img = cv2.imread(str(path), flags)
    if img is None:
        raise (error or DataFormatError)(f"{what} {path} cannot be decoded (corrupt or not an image)")
    return img


def load_rgb(path: str | os.PathLike) -> np.ndarray:
    """An RGB image as ``H x W x 3`` uint8; a missing or unreadable file names itself."""
    return cv2.cvtColor(read_image(path, cv2.IMREAD_COLOR, "RGB image"), cv2.COLOR_BGR2RGB)


#: the first bytes of a TIFF file (little- and big-endian)
TIFF_MAGIC = (b"II*\x00", b"MM\x00*")


def read_depth_tiff(path: str | os.PathLike) -> np.ndarray:
    """A float depth image in metres (``H x W`` float32).

    Refused, naming the file: a file that is not a TIFF (a PNG named ``.tiff``), integer pixels (uint8 cannot
    hold metres; uint16 is millimetres or raw sensor units), and float depth in millimetres (a median valid
    depth beyond :data:`MAX_DEPTH_M`): each would be read as metres and silently wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth image {path} is missing")
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic not in TIFF_MAGIC:
        kind = "a PNG" if magic == b"\x89PNG" else "not a TIFF"
        raise DataFormatError(f"depth image {path} is {kind} (its first bytes are {magic!r}); a Cornell "
                              f"pcdNNNNd.tiff is a float32 TIFF in metres (python -m src.data.prepare writes "
                              f"them from the point clouds)")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        raise DataFormatError(f"depth image {path} cannot be decoded as a single-channel float tiff")
    if not np.issubdtype(img.dtype, np.floating):
        raise DataFormatError(f"depth image {path} holds {img.dtype} integers, not float metres; a Cornell "
                              f"pcdNNNNd.tiff is float32 metres: convert it (millimetres / 1000), or let "
                              f"python -m src.data.prepare write it from the point cloud")
    depth = img.astype(np.float32)
    with np.errstate(invalid="ignore"):
        valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size and float(np.median(valid)) > MAX_DEPTH_M:
        raise DataFormatError(f"depth image {path}: median depth {float(np.median(valid)):.4g}, beyond "
                              f"{MAX_DEPTH_M:g} m, so it is not in metres (millimetres?); store metres "
                              f"(divide by 1000)")
    return depth


def write_depth_tiff(path: str | os.PathLike, depth: np.ndarray) -> None:
    """Write a float32 depth tiff atomically (temporary file, then rename)."""
    path = Path(path)
    ok, buf = cv2.imencode(".tiff", np.ascontiguousarray(depth, dtype=np.float32))
    if not ok:
        raise OSError(f"could not encode depth for {path}")
    atomic_write_bytes(path, buf.tobytes())


def depth_holes(depth: np.ndarray) -> np.ndarray:
    """Pixels without a usable depth (:func:`src.data.viewops.holes`: NaN, inf, zero or negative, or farther
    than :data:`MAX_DEPTH_M`)."""
    return viewops.holes(torch.from_numpy(np.ascontiguousarray(depth))).numpy()


def inpaint_depth(depth: np.ndarray, holes: np.ndarray) -> np.ndarray:
    """``depth`` (float32) with ``holes`` filled by push-pull (:func:`src.data.viewops.fill_holes`, the one
    hole filling: readers, the synthetic generator's stored depth and the exported model all use it).
    Valid pixels keep their values exactly. A depth with no valid pixel raises :class:`ValueError`."""
    if holes.all():
        raise ValueError("depth image has no valid pixel to fill holes from")
    d = np.ascontiguousarray(depth, dtype=np.float32)
    if not holes.any():
        return d
    return viewops.fill_holes(torch.from_numpy(d), torch.from_numpy(np.ascontiguousarray(holes))).numpy()


def fill_depth_holes(depth: np.ndarray, nothing: str,
                     error: type[DataFormatError] = DataFormatError) -> tuple[np.ndarray, int]:
    """``depth`` with its holes (:func:`depth_holes`) filled (:func:`inpaint_depth`; the exported model fills
    them the same way), and how many pixels were holes; a depth that is all holes raises ``error(nothing)``
    (``nothing`` names the file: no pixel could be filled from)."""
    holes = depth_holes(depth)
    if holes.all():
        raise error(nothing)
    return inpaint_depth(depth, holes), int(holes.sum())
