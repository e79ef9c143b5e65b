"""Reading (and, for the synthetic set, writing) the Cornell Grasp Dataset's files.

Layout: a sample is ``pcdNNNN`` (four-digit id), found anywhere under the root
by its positive-label file ``pcdNNNNcpos.txt``. That accepts the official
``01/`` .. ``10/`` folders, a flat folder, and mirrors that nest them deeper
(``archive/01/...``). Beside it:

* ``pcdNNNNr.png``: the RGB image (640 x 480);
* ``pcdNNNNd.tiff``: depth in metres, float32 (written by ``python -m
  src.data.prepare`` from the point cloud, as the GG-CNN preprocessing does);
* ``pcdNNNN.txt``: the point cloud, PCD v0.7 ASCII, rows ``x y z rgb index``
  where ``index`` is the pixel (row = index // 640, col = index % 640);
* ``pcdNNNNcpos.txt`` / ``pcdNNNNcneg.txt``: rectangles, four ``x y`` lines
  each (x = column, y = row).

``z.txt`` files under the root map images to objects, one line per labelled
rectangle: ``image_id object_id description background``.
"""

from __future__ import annotations

import logging
import os
import re
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..utils import atomic_write_bytes
from . import pcdtext
from .io import (MAX_DEPTH_M, TIFF_MAGIC, DataFormatError, depth_holes, fill_depth_holes, inpaint_depth,  # noqa: F401
                 load_rgb, png_size, read_depth_tiff, write_depth_tiff)  # (the readers' image and depth I/O, from io)

log = logging.getLogger(__name__)

IMAGE_SHAPE = (480, 640)  # rows, cols of every Cornell image
_POS_RE = re.compile(r"^pcd(\d{4})cpos\.txt$")


class CornellFormatError(DataFormatError):
    """A Cornell file that cannot be read; the message names the file (and line)."""


@dataclass(frozen=True)
class CornellSample:
    """One image of the data set: its id and the paths of its files."""

    id: int
    folder: Path

    def _path(self, suffix: str) -> Path:
        return self.folder / f"pcd{self.id:04d}{suffix}"

    @property
    def name(self) -> str:
        return f"pcd{self.id:04d}"

    @property
    def pos(self) -> Path:
        return self._path("cpos.txt")

    @property
    def neg(self) -> Path:
        return self._path("cneg.txt")

    @property
    def rgb(self) -> Path:
        return self._path("r.png")

    @property
    def depth_tiff(self) -> Path:
        return self._path("d.tiff")

    @property
    def cloud(self) -> Path:
        return self._path(".txt")


def discover(root: str | os.PathLike) -> list[CornellSample]:
    """All samples under ``root``, sorted by id.

    Raises :class:`FileNotFoundError` when the root is missing or holds no
    ``pcd*cpos.txt``, and :class:`CornellFormatError` when one id appears in
    two folders (two copies of the data set under one root).
    """
    root = Path(root).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(
            f"Cornell root {str(root)!r} is not a folder. Point data.root (or $CORNELL_ROOT) at the "
            f"folder that holds the 01/ .. 10/ folders; see docs/data.md, 'Getting the Cornell data set'")
    found: dict[int, CornellSample] = {}
    for path in root.rglob("pcd*cpos.txt"):
        m = _POS_RE.match(path.name)
        if not m:
            continue
        sample = CornellSample(int(m.group(1)), path.parent)
        if sample.id in found and found[sample.id].folder != sample.folder:
            raise CornellFormatError(
                f"sample {sample.name} appears twice under {root}: in {found[sample.id].folder} and "
                f"{sample.folder}. Keep one copy of the data set under data.root")
        found[sample.id] = sample
    if not found:
        raise FileNotFoundError(
            f"no pcdNNNNcpos.txt files under {str(root)!r}: this is not a Cornell data set folder. "
            f"Point data.root at the unpacked data set, or use data=synthetic")
    return [found[k] for k in sorted(found)]


# --------------------------------------------------------------------------
# Rectangles
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Rectangles:
    """The rectangles of one label file: corners ``(N, 4, 2)``, how many NaN ones were dropped and how
    many degenerate ones (no area, or corners that do not go round a convex quadrilateral)."""

    corners: np.ndarray
    dropped_nan: int
    dropped_degenerate: int = 0
    dropped_outside: int = 0        # centres beyond the image and its margin (OUTSIDE_MARGIN)


#: how far outside the image a rectangle's centre may lie and still be kept, as a fraction of the image's
#: size (a grasp on an object cut by the frame's edge); farther, the label is a typo (1e30, 4e9) and dropped
OUTSIDE_MARGIN = 0.5


#: a coordinate as Cornell writes one: an optional sign, ASCII digits with an optional fraction and
#: exponent, or NaN (a missing rectangle); Python's float() would also take "3_0_0", "inf" and
#: non-ASCII digits, which no label file means
_NUMBER = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$|^[+-]?nan$", re.IGNORECASE | re.ASCII)
#: the smallest rectangle area kept, square pixels
MIN_RECTANGLE_AREA = 1.0


def proper_rectangles(corners: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: each ``(4, 2)`` corner set goes round a convex quadrilateral (the four turns have
    one sign) of at least :data:`MIN_RECTANGLE_AREA`; a zero-area or self-crossing (bow-tie) one fails."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    e = np.roll(c, -1, axis=1) - c                                    # edges p0->p1, p1->p2, p2->p3, p3->p0
    turns = e[:, :, 0] * np.roll(e, -1, axis=1)[:, :, 1] - e[:, :, 1] * np.roll(e, -1, axis=1)[:, :, 0]
    area = 0.5 * np.abs((c[:, :, 0] * np.roll(c, -1, axis=1)[:, :, 1]
                         - np.roll(c, -1, axis=1)[:, :, 0] * c[:, :, 1]).sum(1))
    return ((turns > 0).all(1) | (turns < 0).all(1)) & (area >= MIN_RECTANGLE_AREA)


def read_rectangles(path: str | os.PathLike, image_size: tuple[int, int] | None = None) -> Rectangles:
    """Parse a ``pcdNNNNc{pos,neg}.txt`` file.

    Blank lines, trailing or repeated whitespace and a UTF-8 byte-order mark are
    tolerated. A rectangle with any NaN coordinate is dropped and counted
    (logged once per file), and so is a degenerate one (:func:`proper_rectangles`)
    and, given the image's ``(width, height)``, one whose centre lies farther outside
    the image than :data:`OUTSIDE_MARGIN` of its size; a coordinate too large for a float (``1e400``) drops its
    rectangle as outside with or without the size (a finite typo like ``1e30`` only with it).
    A line count that is not a multiple of four, or a token that is not a plain
    decimal number (``inf``, ``3_0_0`` and non-ASCII digits are not), raises
    :class:`CornellFormatError` naming the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise CornellFormatError(f"cannot read rectangle file {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError:
        raise CornellFormatError(f"{path}: not a text file; expected four 'x y' lines per rectangle") from None
    points: list[tuple[float, float]] = []
    line_numbers: list[int] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 2:
            raise CornellFormatError(
                f"{path}:{lineno}: expected two numbers 'x y', found {len(tokens)} fields: {line.strip()!r}")
        if not all(_NUMBER.match(t) for t in tokens):
            raise CornellFormatError(f"{path}:{lineno}: not a number in {line.strip()!r}")
        points.append((float(tokens[0]), float(tokens[1])))
        line_numbers.append(lineno)
    if len(points) % 4:
        raise CornellFormatError(
            f"{path}:{line_numbers[-1]}: {len(points)} point lines is not a multiple of 4 "
            f"(each rectangle is four 'x y' lines); the last rectangle is incomplete")
    corners = np.asarray(points, dtype=np.float64).reshape(-1, 4, 2)
    missing = np.isnan(corners).any(axis=(1, 2))
    finite = np.isfinite(corners).all(axis=(1, 2))
    # a coordinate too large for a float (1e400 reads as inf) is a typo like 1e30: centred outside any image
    overflow = ~missing & ~finite
    with np.errstate(invalid="ignore", over="ignore"):
        proper = finite & proper_rectangles(np.nan_to_num(corners))
    inside = proper.copy()
    if image_size is not None:
        w, h = image_size
        with np.errstate(invalid="ignore", over="ignore"):
            c = np.nan_to_num(corners).mean(axis=1)
            inside &= ((c[:, 0] >= -OUTSIDE_MARGIN * w) & (c[:, 0] <= (1 + OUTSIDE_MARGIN) * w)
                       & (c[:, 1] >= -OUTSIDE_MARGIN * h) & (c[:, 1] <= (1 + OUTSIDE_MARGIN) * h))
    dropped, degenerate = int(missing.sum()), int((finite & ~proper).sum())
    outside = int((proper & ~inside).sum() + overflow.sum())
    if dropped:
        log.info("%s: dropped %d rectangle(s) with NaN coordinates", path, dropped)
    if degenerate:
        log.warning("%s: dropped %d degenerate rectangle(s) (no area, or corners that cross)", path, degenerate)
    if outside:
        where = (f"outside the {image_size[0]}x{image_size[1]} image (beyond {round(100 * OUTSIDE_MARGIN)} % of its size)"
                 if image_size is not None else "outside any image (a coordinate too large for a float)")
        log.warning("%s: dropped %d rectangle(s) centred %s", path, outside, where)
    return Rectangles(corners[inside], dropped, degenerate, outside)


def write_rectangles(path: str | os.PathLike, corners: np.ndarray) -> None:
    """Write rectangles in Cornell's format (four ``x y`` lines each), atomically."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    text = "".join(f"{x:.6g} {y:.6g}\n" for x, y in corners.reshape(-1, 2))
    atomic_write_bytes(path, text.encode())


# --------------------------------------------------------------------------
# Depth: point clouds (images and depth tiffs are read by src.data.io)
# --------------------------------------------------------------------------

def _numbers(line: str) -> bool:
    try:
        [float(t) for t in line.split()]
    except ValueError:
        return False
    return True


def pcd_raw_depth(path: str | os.PathLike, shape: tuple[int, int] = IMAGE_SHAPE) -> np.ndarray:
    """Depth image (metres, float32) from a Cornell PCD v0.7 ASCII point cloud, holes (0) not yet filled.

    Each point row ``x y z rgb index`` lands on pixel ``(index // W, index % W)``
    with depth ``|(x, y, z)| / 1000`` (the cloud is in millimetres; the
    Euclidean norm follows the widely used GG-CNN preprocessing). Pixels no
    point reaches are holes, filled by :func:`fill_depth_holes`.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"point cloud {path} is missing (and no pcdNNNNd.tiff beside it)")
    fields: list[str] = []
    sizes: dict[str, int] = {}
    try:
        with open(path, "r") as fh:
            text = fh.read()
    except UnicodeDecodeError:
        raise CornellFormatError(f"{path}: not a text file; expected a PCD v0.7 ASCII point cloud") from None
    # the header, line by line, up to DATA; the point rows are then parsed in one go
    pos, line_no, data_line = 0, 0, None
    while pos < len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        tokens = text[pos:end].split()
        line_no += 1
        pos = end + 1
        if not tokens or tokens[0].startswith("#"):
            continue
        if tokens[0] == "FIELDS":
            fields = tokens[1:]
        if tokens[0] in ("WIDTH", "HEIGHT", "POINTS"):
            if len(tokens) != 2 or not tokens[1].isdigit():
                raise CornellFormatError(f"{path}:{line_no}: {tokens[0]} must be one whole number, found "
                                         f"{' '.join(tokens[1:])!r}")
            sizes[tokens[0]] = int(tokens[1])
        if tokens[0] == "DATA":
            if len(tokens) < 2 or tokens[1] != "ascii":
                raise CornellFormatError(f"{path}:{line_no}: only 'DATA ascii' point clouds are supported")
            data_line = line_no
            break
    if data_line is None:
        raise CornellFormatError(f"{path}: no 'DATA ascii' line; not a PCD v0.7 ASCII point cloud")
    if fields and fields[:3] != ["x", "y", "z"]:
        raise CornellFormatError(f"{path}: expected FIELDS to start with 'x y z', found {' '.join(fields)}")
    ncols = len(fields) if fields else 5
    body = text[pos:]
    n_rows = sum(1 for ln in body.splitlines() if ln.strip())
    # the header's own counts: a cloud cut short (a copy that stopped half-way) would otherwise be read as a
    # frame half of whose pixels are holes, and silently filled
    if "POINTS" in sizes and sizes["POINTS"] != n_rows:
        raise CornellFormatError(f"{path}: the header says POINTS {sizes['POINTS']} but the file has {n_rows} "
                                 f"point rows ({'truncated' if n_rows < sizes['POINTS'] else 'extra rows'}); "
                                 f"copy the point cloud again")
    if "WIDTH" in sizes and "HEIGHT" in sizes and "POINTS" in sizes and \
            sizes["WIDTH"] * sizes["HEIGHT"] != sizes["POINTS"]:
        raise CornellFormatError(f"{path}: the header says WIDTH {sizes['WIDTH']} x HEIGHT {sizes['HEIGHT']} "
                                 f"but POINTS {sizes['POINTS']}; the header is inconsistent")
    depth = np.zeros(shape, dtype=np.float32)
    if n_rows:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")     # older NumPy only warns where a malformed row stops the parse
                values = np.fromstring(body, sep=" ")
        except ValueError:                          # NumPy 2 raises there
            values = np.zeros(0)
        if values.size != n_rows * ncols:
            rows = [ln for ln in body.splitlines() if ln.strip()]
            bad = next((i for i, ln in enumerate(rows) if len(ln.split()) != ncols or not _numbers(ln)), 0)
            raise CornellFormatError(f"{path}: point rows must be {ncols} numbers "
                                     f"({' '.join(fields) or 'x y z rgb index'}); row {bad + 1} is {rows[bad]!r}")
        pts = values.reshape(n_rows, ncols)
        col = fields.index("index") if "index" in fields else ncols - 1
        index = pts[:, col].astype(np.int64)
        inside = (index >= 0) & (index < shape[0] * shape[1])
        if not inside.all():
            raise CornellFormatError(
                f"{path}: {int((~inside).sum())} point index(es) fall outside a {shape[1]}x{shape[0]} image")
        depth = points_depth(pts[:, :3], index, shape)
    return depth


def points_depth(xyz_mm: np.ndarray, index: np.ndarray, shape: tuple[int, int] = IMAGE_SHAPE) -> np.ndarray:
    """Depth image (metres, float32, holes 0) of cloud points: point ``k`` (millimetres) lands on pixel
    ``(index[k] // W, index[k] % W)`` with depth ``|xyz_mm[k]| / 1000`` (the one place both the cloud
    reader and the synthetic writer compute it)."""
    depth = np.zeros(shape, dtype=np.float32)
    dist = np.sqrt((np.asarray(xyz_mm, dtype=np.float64) ** 2).sum(1)) / 1000.0
    index = np.asarray(index, dtype=np.int64)
    depth[index // shape[1], index % shape[1]] = dist
    return depth


def read_pcd_depth(path: str | os.PathLike, shape: tuple[int, int] = IMAGE_SHAPE) -> np.ndarray:
    """:func:`pcd_raw_depth` with its holes (pixels no point reaches) filled."""
    return fill_cloud_holes(pcd_raw_depth(path, shape), path)


def fill_cloud_holes(depth: np.ndarray, path: str | os.PathLike) -> np.ndarray:
    """A cloud's raw depth (:func:`pcd_raw_depth`, :func:`points_depth`) with its holes filled; a cloud
    with no valid point is a :class:`CornellFormatError` naming ``path``."""
    return fill_depth_holes(depth, f"point cloud {Path(path)} has no valid point", CornellFormatError)[0]


#: decimals of millimetre a written cloud keeps (0.1 micrometre)
PCD_DECIMALS = 4


def write_pcd(path: str | os.PathLike, xyz_mm: np.ndarray, rgb: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Write a Cornell-style PCD v0.7 ASCII cloud (``x y z rgb index``), atomically, and return the points as
    written: ``xyz_mm`` rounded to :data:`PCD_DECIMALS` decimals (``q / 10**4`` for integers ``q``, the double
    nearest to the decimal written), so that a reader parses exactly the returned values and
    :func:`points_depth` of them is the depth :func:`pcd_raw_depth` reads back, to the bit. Packed RGB
    integers in the array formatter's range take it (:mod:`src.data.pcdtext`); any other points Python's, same bytes."""
    q = np.rint(np.asarray(xyz_mm, dtype=np.float64).reshape(-1, 3) * 10 ** PCD_DECIMALS).astype(np.int64)
    written = q.astype(np.float64) / 10 ** PCD_DECIMALS
    rgb = np.asarray(rgb, dtype=np.float64).ravel()
    index = np.asarray(index).ravel()
    n = len(index)
    header = (
        "# .PCD v.7 - Point Cloud Data file format\nVERSION .7\nFIELDS x y z rgb index\n"
        "SIZE 4 4 4 4 4\nTYPE F F F F U\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    packed = rgb.size == n and bool(np.all((rgb == np.rint(rgb)) & (rgb >= 0) & (rgb < 1e8)))
    if packed and pcdtext.fits(q, PCD_DECIMALS, rgb_i := rgb.astype(np.int64), index_i := index.astype(np.int64)):
        rows = pcdtext.cloud_rows(q, PCD_DECIMALS, rgb_i, index_i)
    else:
        rows = "".join(map("%.4f %.4f %.4f %.6e %d\n".__mod__,
                           zip(*(written[:, k].tolist() for k in range(3)), rgb.tolist(), index.tolist()))).encode()
    atomic_write_bytes(path, b"".join((header.encode(), rows)))   # one copy of the rows, not two
    return written


def load_depth(sample: CornellSample) -> np.ndarray:
    """Depth in metres: the ``d.tiff`` when present, else computed from the point cloud (:func:`load_depth_holes`)."""
    return load_depth_holes(sample)[0]


def load_depth_holes(sample: CornellSample) -> tuple[np.ndarray, int]:
    """Depth in metres with its holes filled, and how many pixels were holes: non-finite, non-positive or
    implausibly far (:data:`MAX_DEPTH_M`) pixels of the ``d.tiff``, or those no point of the cloud reaches."""
    if sample.depth_tiff.is_file():
        return fill_depth_holes(read_depth_tiff(sample.depth_tiff), f"depth image {sample.depth_tiff} has no valid "
                                f"pixel (finite, positive, at most {MAX_DEPTH_M:g} m)", CornellFormatError)
    return fill_depth_holes(pcd_raw_depth(sample.cloud), f"point cloud {sample.cloud} has no valid point",
                            CornellFormatError)


# --------------------------------------------------------------------------
# Objects (z.txt)
# --------------------------------------------------------------------------

def read_object_ids(root: str | os.PathLike) -> dict[int, int]:
    """Image id -> object id from every ``z.txt`` under ``root`` (empty when there is none).

    Each line is ``image_id object_id description background`` for one
    labelled rectangle, so an image appears on several lines; its object is
    the id most of its lines give.
    """
    votes: dict[int, Counter] = {}
    for path in sorted(Path(root).rglob("z.txt")):
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            raise CornellFormatError(f"{path}: not a text file") from None
        for lineno, line in enumerate(text.splitlines(), 1):
            tokens = line.split()
            if not tokens:
                continue
            try:
                image_id, object_id = int(tokens[0]), int(tokens[1])
            except (ValueError, IndexError):
                raise CornellFormatError(
                    f"{path}:{lineno}: expected 'image_id object_id description background', "
                    f"found {line.strip()!r}") from None
            votes.setdefault(image_id, Counter())[object_id] += 1
    out = {}
    for image_id, counter in votes.items():
        if len(counter) > 1:
            log.warning("z.txt gives image %d several object ids %s; using the most common",
                        image_id, dict(counter))
        out[image_id] = counter.most_common(1)[0][0]
    return out
