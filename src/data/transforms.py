"""Preprocessing shared by training, validation, testing, evaluation and prediction.

One view of an image is made in three steps, always the same:

1. **Geometry.** :func:`src.grasp.view_matrix` crops ``crop_size`` pixels
   around a centre, rotates by the variant's angle, zooms by its factor and
   resizes to ``input_size``; RGB, depth and rectangles go through that one
   matrix (:func:`src.grasp.warp_sample`). Borders replicate the nearest
   source pixel (see :func:`src.grasp.warp_image`).
2. **Depth placement** (``depth=``): ``blue`` replaces the blue channel with
   depth (the paper); ``red`` / ``green`` replace those; ``none`` keeps RGB;
   ``only`` repeats depth to three channels; ``rgbd4`` stacks RGB and depth
   as four channels (the backbone's first convolution is widened).
3. **Normalisation** (Eq. 4): each channel of the view is min-max scaled to
   ``[-1, 1]`` on its own. A constant channel becomes 0 rather than dividing
   by zero.

Views are ``C x S x S`` float32 arrays throughout.

Augmentation sets are finite lists of ``(angle, zoom)`` variants (the
paper's 8 rotations x 6 zooms), except ``random``, which draws a continuous
angle and zoom per sample, GG-CNN style.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..grasp import view_matrix, warp_sample

DEPTH_MODES = ("blue", "red", "green", "none", "only", "rgbd4")
CROP_CENTERS = ("gt", "image", "depth", "point")

PAPER_ANGLES = tuple(k * math.pi / 4 for k in range(8))
PAPER_ZOOMS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def in_channels(depth: str) -> int:
    check_depth_mode(depth)
    return 4 if depth == "rgbd4" else 3


def check_depth_mode(depth: str) -> None:
    if depth not in DEPTH_MODES:
        raise ValueError(f"unknown depth placement {depth!r}; choose one of {', '.join(DEPTH_MODES)}")


@dataclass(frozen=True)
class Augmentation:
    """A named augmentation set: a finite variant list, or continuous sampling.

    ``variants`` lists ``(angle_radians, zoom)``; the first one is always the
    identity-free view used nowhere special. ``random`` sets have no variant
    list and draw ``angle ~ U[0, 2pi)``, ``zoom ~ U[zoom_min, zoom_max]``.
    """

    name: str
    variants: tuple[tuple[float, float], ...] | None = None
    zoom_range: tuple[float, float] = (0.5, 1.0)

    @property
    def discrete(self) -> bool:
        return self.variants is not None

    def sample(self, rng: np.random.Generator) -> tuple[int, float, float]:
        """Draw one variant: ``(variant_index, angle, zoom)``; index -1 when continuous."""
        if self.variants is not None:
            k = int(rng.integers(len(self.variants)))
            return (k, *self.variants[k])
        angle = float(rng.uniform(0.0, 2 * math.pi))
        z = float(rng.uniform(*self.zoom_range))
        return -1, angle, z


def make_augmentation(name: str, angles: Sequence[float] | None = None,
                      zooms: Sequence[float] | None = None,
                      zoom_range: Sequence[float] = (0.5, 1.0)) -> Augmentation:
    """Build an augmentation set. ``angles`` are in degrees (config-friendly)."""
    if name == "random":
        lo, hi = (float(v) for v in zoom_range)
        if not 0 < lo <= hi:
            raise ValueError(f"augmentation.zoom_range must satisfy 0 < min <= max, got {list(zoom_range)}")
        return Augmentation(name, None, (lo, hi))
    a = [math.radians(float(v)) for v in angles] if angles else [0.0]
    z = [float(v) for v in zooms] if zooms else [1.0]
    if any(v <= 0 for v in z):
        raise ValueError(f"augmentation zoom factors must be positive, got {list(z)}")
    return Augmentation(name, tuple((ang, zf) for ang in a for zf in z))


def place_depth(rgb: np.ndarray, depth: np.ndarray, mode: str) -> np.ndarray:
    """Stack colour and depth as the network's channels, ``C x H x W`` float32."""
    order = {"blue": "rgd", "red": "dgb", "green": "rdb", "none": "rgb", "only": "ddd", "rgbd4": "rgbd"}
    if mode not in order:
        check_depth_mode(mode)
    planes = {"r": rgb[..., 0], "g": rgb[..., 1], "b": rgb[..., 2], "d": depth}
    out = np.empty((len(order[mode]),) + depth.shape[:2], dtype=np.float32)
    for i, ch in enumerate(order[mode]):
        out[i] = planes[ch]
    return out


def minmax_channels(x: np.ndarray) -> np.ndarray:
    """Eq. 4: scale each channel (first axis) of one view to ``[-1, 1]``; constants -> 0. In place."""
    flat = x.reshape(x.shape[0], -1)
    lo, hi = flat.min(1), flat.max(1)
    span = hi - lo
    scale = np.where(span > 0, 2.0 / np.where(span > 0, span, 1.0), 0.0).astype(np.float32)
    flat -= lo[:, None]
    flat *= scale[:, None]
    flat -= (span > 0).astype(np.float32)[:, None]
    return x


def gt_center(corners: np.ndarray, shape: tuple[int, int]) -> tuple[float, float]:
    """The literature's crop centre: the mean of the ground-truth rectangle centres."""
    if len(corners) == 0:
        return image_center(shape)
    c = corners.reshape(-1, 4, 2).mean(1).mean(0)
    return float(c[0]), float(c[1])


def image_center(shape: tuple[int, int]) -> tuple[float, float]:
    h, w = shape[:2]
    return w / 2.0, h / 2.0


def crop_center(kind: str, corners: np.ndarray, shape: tuple[int, int], depth: np.ndarray | None = None,
                point: Sequence[float] | None = None) -> tuple[float, float]:
    """Where to centre the crop.

    ``gt`` uses the labels (the literature's optimistic protocol); the others
    use none (:mod:`src.data.centers`): ``image`` is the image centre,
    ``depth`` the centroid of the largest region standing above the table in
    ``depth`` (metres), ``point`` the given ``point=(x, y)``.
    """
    if kind == "gt":
        return gt_center(corners, shape)
    if kind == "image":
        return image_center(shape)
    if kind in ("depth", "point"):
        from .centers import find_center
        return find_center(kind, shape, depth=depth, point=point).xy
    raise ValueError(f"unknown crop centre {kind!r}; choose one of {', '.join(CROP_CENTERS)}")


def make_view(rgb: np.ndarray, depth: np.ndarray, corners: np.ndarray, center: Sequence[float],
              crop_size: int, input_size: int, depth_mode: str, angle: float = 0.0,
              zoom: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One network input and its rectangles.

    Returns ``(x, corners_in_view, matrix)``: ``x`` is ``C x S x S`` float32
    in ``[-1, 1]``, the corners are in view pixels, and ``matrix`` maps
    original image pixels to view pixels (invert it to go back).
    """
    m = view_matrix(center, crop_size, input_size, angle, zoom)
    (rgb_v, depth_v), corners_v = warp_sample([rgb, depth], corners, m, input_size)
    x = minmax_channels(place_depth(rgb_v, depth_v, depth_mode))
    return x, corners_v, m


def view_rgb(rgb: np.ndarray, center: Sequence[float], crop_size: int, input_size: int,
             angle: float = 0.0, zoom: float = 1.0) -> np.ndarray:
    """The RGB of a view, uint8, for drawing (same geometry as :func:`make_view`)."""
    m = view_matrix(center, crop_size, input_size, angle, zoom)
    return warp_sample([rgb], np.zeros((0, 4, 2)), m, input_size)[0][0]
