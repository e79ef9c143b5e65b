"""Reading (and, for the synthetic set, writing) the Jacquard Grasp Dataset's files.

Layout (Depierre, Dellandrea and Chen, "Jacquard: A Large Scale Dataset for
Robotic Grasp Detection", IROS 2018): one folder per object, named by a hash,
holding for each view ``k`` (0, 1, ...)

* ``k_<hash>_RGB.png``: the RGB image, 1024 x 1024;
* ``k_<hash>_perfect_depth.tiff``: the rendered depth, float, metres;
* ``k_<hash>_stereo_depth.tiff``: depth from simulated stereo matching, noisier;
* ``k_<hash>_mask.png``: the object's mask;
* ``k_<hash>_grasps.txt``: the grasps, one per line, ``x;y;theta;w;h``.

The object folders sit inside ``Jacquard_Dataset_N/`` parts (the download), or
directly under the root, or under ``Samples/`` (the published subset): a
sample is found anywhere under the root by its ``*_grasps.txt`` file, so all
of these read the same. A sample is named ``<hash>/<k>``; samples are sorted
by ``(hash, k)``, independently of the parts they were unpacked into.

Grasps
------
A line ``x;y;theta;w;h`` is the centre ``(x, y)`` (x the column, y the row, in
pixels), the angle ``theta`` in **degrees**, the gripper opening ``w`` and the
jaw (plate) size ``h``: the project's ``(x, y, theta, w, h)`` of
:mod:`src.grasp` once theta is in radians and has the project's sign. A
grasp is usually listed several times with the same centre, angle and
opening and different jaw sizes; every line is a positive rectangle.

The sign of theta (:data:`JACQUARD_THETA_SIGN`): Jacquard's angles are given
in image coordinates, y down, like ours, so a positive file angle turns the
opening direction *clockwise on screen*, and the project's theta is the file's
angle in radians, unchanged (sign ``+1``). The widely used loader of GG-CNN
(and GR-ConvNet, which copies it) does negate the file's angle, but only
because its own ``Grasp`` angle is counter-clockwise on screen ("positive
angle means rotate anti-clockwise from horizontal"; its rectangle angle is
``atan2(-dy, dx)``): file angle -> its angle is ``-theta``, and its writer
``to_jacquard`` negates back. Rectangles drawn by that loader and by this one
are the same on the image. :func:`theta_from_jacquard` and
:func:`theta_to_jacquard` are the only places the sign is applied.
"""

from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..grasp import grasps_to_corners, scaling, wrap_angle
from ..utils import atomic_write_bytes
from .io import DataFormatError, fill_depth_holes, read_depth_tiff, read_image

log = logging.getLogger(__name__)

IMAGE_SHAPE = (1024, 1024)            # rows, cols of every Jacquard image
DEPTH_KINDS = ("perfect", "stereo")
PART_PREFIX = "Jacquard_Dataset_"     # the download's parts: Jacquard_Dataset_1/ .. _11/

#: Jacquard's theta read in the project's y-down image coordinates:
#: ``theta_ours = JACQUARD_THETA_SIGN * radians(theta_file)``. ``+1``: a positive
#: file angle is clockwise on screen, as a positive project theta is.
JACQUARD_THETA_SIGN = 1

_GRASPS_RE = re.compile(r"^(\d+)_(.+)_grasps\.txt$")


class JacquardFormatError(DataFormatError):
    """A Jacquard file that cannot be read; the message names the file (and line).

    A :class:`~src.data.io.DataFormatError`, the one base of the data-format errors, so that every place
    that reports one to the user handles it too.
    """


def theta_from_jacquard(theta_deg):
    """A Jacquard file angle (degrees) -> the project's theta (radians, wrapped to ``[-pi/2, pi/2)``)."""
    return wrap_angle(JACQUARD_THETA_SIGN * np.deg2rad(theta_deg))


def theta_to_jacquard(theta):
    """The project's theta (radians) -> a Jacquard file angle (degrees)."""
    return JACQUARD_THETA_SIGN * np.rad2deg(theta)


@dataclass(frozen=True)
class JacquardSample:
    """One view of one object: the object's hash, the view index and the folder of its files."""

    object: str
    view: int
    folder: Path

    def _path(self, suffix: str) -> Path:
        return self.folder / f"{self.view}_{self.object}_{suffix}"

    @property
    def name(self) -> str:
        return f"{self.object}/{self.view}"

    @property
    def grasps(self) -> Path:
        return self._path("grasps.txt")

    @property
    def rgb(self) -> Path:
        return self._path("RGB.png")

    @property
    def mask(self) -> Path:
        return self._path("mask.png")

    def depth(self, kind: str = "perfect") -> Path:
        check_depth_kind(kind)
        return self._path(f"{kind}_depth.tiff")


def check_depth_kind(kind: str) -> None:
    if kind not in DEPTH_KINDS:
        raise ValueError(f"unknown Jacquard depth_kind {kind!r} (data.source_options.depth_kind); "
                         f"choose one of {', '.join(DEPTH_KINDS)}")


def discover(root: str | os.PathLike) -> list[JacquardSample]:
    """All samples under ``root``, sorted by ``(hash, view)``.

    Raises :class:`FileNotFoundError` when the root is missing or holds no
    ``*_grasps.txt``, and :class:`JacquardFormatError` when one view appears
    in two folders (two copies of a part under one root).
    """
    root = Path(root).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(
            f"Jacquard root {str(root)!r} is not a folder. Point data.root (or $JACQUARD_ROOT) at the folder "
            f"that holds the Jacquard_Dataset_N/ parts, the object folders, or Samples/; see docs/data.md, 'Jacquard'")
    found: dict[tuple[str, int], JacquardSample] = {}
    for path in root.rglob("*_grasps.txt"):
        m = _GRASPS_RE.match(path.name)
        if not m or not path.is_file():
            continue
        sample = JacquardSample(m.group(2), int(m.group(1)), path.parent)
        key = (sample.object, sample.view)
        if key in found and found[key].folder != sample.folder:
            raise JacquardFormatError(
                f"sample {sample.name} appears twice under {root}: in {found[key].folder} and {sample.folder}. "
                f"Keep one copy of each part under data.root")
        found[key] = sample
    if not found:
        raise FileNotFoundError(
            f"no <k>_<hash>_grasps.txt files under {str(root)!r}: this is not a Jacquard data set folder. "
            f"Point data.root at the unpacked data set, or use data=synthetic_jacquard")
    return [found[k] for k in sorted(found)]


# --------------------------------------------------------------------------
# Grasps
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Grasps:
    """The grasps of one file, in the project's convention: ``(N, 5)`` and their ``(N, 4, 2)`` corners."""

    grasps: np.ndarray
    dropped_nan: int

    @property
    def corners(self) -> np.ndarray:
        return grasps_to_corners(self.grasps) if len(self.grasps) else np.zeros((0, 4, 2))


def read_grasps(path: str | os.PathLike) -> Grasps:
    """Parse a ``*_grasps.txt`` file into the project's grasps (theta in radians, our sign).

    Blank lines and surrounding whitespace are tolerated. A line with a NaN is
    dropped and counted; a line that is not five ``;``-separated numbers, or
    whose opening or jaw size is not positive, raises
    :class:`JacquardFormatError` naming the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise JacquardFormatError(f"cannot read grasps file {path}: {exc.strerror or exc}") from exc
    rows: list[list[float]] = []
    dropped = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        fields = line.split(";")
        if len(fields) != 5:
            raise JacquardFormatError(
                f"{path}:{lineno}: expected five ';'-separated numbers 'x;y;theta;w;h', "
                f"found {len(fields)} field(s): {line!r}")
        try:
            row = [float(f) for f in fields]
        except ValueError:
            raise JacquardFormatError(f"{path}:{lineno}: not a number in {line!r}") from None
        if not all(math.isfinite(v) for v in row):
            dropped += 1
            continue
        if row[3] <= 0 or row[4] <= 0:
            raise JacquardFormatError(
                f"{path}:{lineno}: the opening w and the jaw size h must be positive, got {line!r}")
        rows.append(row)
    if dropped:
        log.info("%s: dropped %d grasp(s) with non-finite values", path, dropped)
    g = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
    g[:, 2] = theta_from_jacquard(g[:, 2])
    return Grasps(g, dropped)


def format_grasps(grasps: np.ndarray) -> str:
    """Project grasps ``(N, 5)`` -> the text of a Jacquard grasps file (theta in degrees, Jacquard's sign)."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    return "".join(f"{x:.2f};{y:.2f};{theta_to_jacquard(t):.2f};{w:.2f};{h:.2f}\n" for x, y, t, w, h in g)


def write_grasps(path: str | os.PathLike, grasps: np.ndarray) -> None:
    """Write a Jacquard grasps file atomically."""
    atomic_write_bytes(path, format_grasps(grasps).encode())


def grasps_file_name(sample_name: str) -> str:
    """The grasps file of a sample: ``<view>_<hash>_grasps.txt`` for a Jacquard name ``<hash>/<view>``
    (:attr:`JacquardSample.name`), ``<name>_grasps.txt`` (``/`` as ``_``) for another data set's."""
    obj, _, view = sample_name.rpartition("/")
    if obj and "/" not in obj and view.isdigit():
        return f"{int(view)}_{obj}_grasps.txt"
    return f"{sample_name.replace('/', '_')}_grasps.txt"


def frame_matrix(shape) -> np.ndarray:
    """Image pixels -> Jacquard's 1024 x 1024 frame: the image scaled to fit, about its top-left corner,
    so rectangles stay rectangles and theta is unchanged (the identity for Jacquard's own images)."""
    return scaling(IMAGE_SHAPE[0] / max(shape[:2]))


# --------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------

def load_depth(path: str | os.PathLike) -> np.ndarray:
    """A Jacquard depth tiff in metres (float32); non-finite or non-positive pixels are filled (:func:`src.data.io.fill_depth_holes`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth image {path} is missing")
    return fill_depth_holes(read_depth_tiff(path), f"depth image {path} has no valid (finite, positive) pixel",
                            JacquardFormatError)[0]


def load_mask(path: str | os.PathLike) -> np.ndarray:
    """The object mask as a bool ``H x W`` array."""
    return read_image(path, cv2.IMREAD_GRAYSCALE, "mask image", "is missing", JacquardFormatError) > 0
