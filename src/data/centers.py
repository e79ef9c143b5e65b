"""Label-free crop centres: where to look when there is no ground truth.

The literature crops around the mean of the ground-truth rectangle centres
(``crop_center=gt``), which a robot does not have. These centres use no label:

* ``image``: the image centre;
* ``point``: a pixel the caller gives (``(x, y)``, e.g. from a detector or a
  click);
* ``depth``: the centroid of the largest region standing above the dominant
  (table) surface, found from depth alone by :func:`depth_center`.

Finding the object from depth
-----------------------------
1. **Table surface.** A Cornell-style depth image holds the *Euclidean*
   distance of each 3-D point, so even a flat table is not linear in pixel
   coordinates (the distance grows like ``sqrt(1 + r^2)`` towards the
   corners: 0.1 m over a 640 x 480 Kinect frame). The table is therefore fit
   as a low-order polynomial surface ``d(u, v)`` (degree 2 by default: a
   plane plus its curvature; exact to a few mm) by least squares on a pixel
   grid, made robust by iterative trimming: after each fit the pixels whose
   residual exceeds ``trim`` robust standard deviations (1.4826 x MAD) are
   dropped, so the objects stop pulling the fit after the first pass.
2. **Height.** ``height = table(u, v) - depth`` (positive towards the camera);
   a pixel stands out when its height exceeds ``max(min_height, k sigma)``
   where ``sigma`` is the table's robust residual (sensor noise plus fit
   error).
3. **Region.** A 3 x 3 opening removes speckle, then
   :func:`cv2.connectedComponentsWithStats` (8-connectivity) labels the
   regions; the largest one of at least ``min_area`` pixels wins and its
   centroid is the centre.
4. **Fallback.** When nothing stands out (no valid depth, a flat scene), the
   image centre is returned, with a warning.

Units: depth in metres (``min_height`` is in metres); the polynomial fit is
unit-free otherwise.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass, field
from typing import Sequence

import cv2
import numpy as np

from ..errors import DataError

log = logging.getLogger(__name__)

class CenterError(DataError):
    """A crop centre that cannot be computed as asked (bad point, no depth)."""


@dataclass(frozen=True)
class Center:
    """A crop centre ``(x, y)`` in image pixels, how it was found, and the evidence."""

    x: float
    y: float
    method: str                     # image | point | depth | image (fallback)
    detail: str = ""
    info: dict = field(default_factory=dict)

    @property
    def xy(self) -> tuple[float, float]:
        return float(self.x), float(self.y)

    def as_dict(self) -> dict:
        return {"x": float(self.x), "y": float(self.y), "method": self.method, "detail": self.detail,
                **{k: v for k, v in self.info.items()}}


def image_center(shape: Sequence[int]) -> Center:
    h, w = shape[:2]
    return Center(w / 2.0, h / 2.0, "image", "the image centre")


def point_center(point: Sequence[float] | None, shape: Sequence[int]) -> Center:
    """A given ``(x, y)``; it must be finite and inside the image."""
    if point is None:
        raise CenterError("crop centre 'point' needs the point: pass point=[x,y] (image pixels)")
    try:
        x, y = (float(v) for v in point)
    except (TypeError, ValueError):
        raise CenterError(f"point must be two numbers [x, y], got {point!r}") from None
    h, w = shape[:2]
    if not (math.isfinite(x) and math.isfinite(y) and 0 <= x <= w and 0 <= y <= h):
        raise CenterError(f"point ({x:g}, {y:g}) is outside the {w}x{h} image")
    return Center(x, y, "point", "given by the caller")


def _design(u: np.ndarray, v: np.ndarray, degree: int) -> np.ndarray:
    """Monomials ``u^i v^j``, ``i + j <= degree``, of normalised coordinates (columns)."""
    cols = [u ** i * v ** j for i in range(degree + 1) for j in range(degree + 1 - i)]
    return np.stack(cols, -1)


def fit_table(depth: np.ndarray, valid: np.ndarray | None = None, degree: int = 2, stride: int = 8,
              iterations: int = 6, trim: float = 2.5) -> tuple[np.ndarray, float, np.ndarray]:
    """Robust polynomial fit of the dominant surface of ``depth`` (see the module docstring).

    Returns ``(surface, sigma, inliers)``: the fitted surface at every pixel
    (``H x W`` float64), the robust standard deviation of the inliers'
    residuals and the inlier mask of the fitting grid. Raises
    :class:`CenterError` when there are too few valid pixels.
    """
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    if valid is None:
        valid = np.isfinite(d) & (d > 0)
    ys, xs = np.mgrid[0:h:stride, 0:w:stride]
    keep = valid[ys, xs]
    ys, xs = ys[keep], xs[keep]
    n_terms = (degree + 1) * (degree + 2) // 2
    if len(xs) < 10 * n_terms:
        raise CenterError(f"too few valid depth pixels ({len(xs)} on the fitting grid) to fit the table")
    su, sv = 2.0 / w, 2.0 / h
    a = _design(xs * su - 1, ys * sv - 1, degree)
    b = d[ys, xs]
    inl = np.ones(len(b), dtype=bool)
    sigma = float("inf")
    for _ in range(iterations):
        coef, *_ = np.linalg.lstsq(a[inl], b[inl], rcond=None)
        r = b - a @ coef
        mad = np.median(np.abs(r[inl] - np.median(r[inl])))
        sigma = max(1.4826 * float(mad), 1e-6)
        new = np.abs(r) < trim * sigma
        if new.sum() < 10 * n_terms or np.array_equal(new, inl):
            break
        inl = new
    # evaluate on the full grid term by term (outer products: no H*W x terms matrix)
    un, vn = np.arange(w) * su - 1, np.arange(h) * sv - 1
    surface = np.zeros((h, w))
    k = 0
    for i in range(degree + 1):
        for j in range(degree + 1 - i):
            surface += coef[k] * np.outer(vn ** j, un ** i)
            k += 1
    return surface, sigma, inl


def depth_center(depth: np.ndarray, min_height: float = 0.005, k_sigma: float = 4.0,
                 min_area: int | None = None, degree: int = 2, warn: bool = True) -> Center:
    """The centroid of the largest region standing above the table, from depth (metres) alone.

    ``min_area`` defaults to 0.05 % of the image (154 px for 640 x 480).
    Falls back to the image centre, with a warning, when nothing stands out.
    """
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise CenterError(f"depth must be a single-channel H x W image, got shape {d.shape}")
    h, w = d.shape
    valid = np.isfinite(d) & (d > 0)
    if min_area is None:
        min_area = max(16, int(round(0.0005 * h * w)))

    def fallback(why: str) -> Center:
        c = image_center(d.shape)
        msg = f"depth crop centre: {why}; using the image centre ({c.x:g}, {c.y:g})"
        if warn:
            warnings.warn(msg, stacklevel=3)
            log.warning(msg)
        return Center(c.x, c.y, "image (fallback)", msg)

    try:
        surface, sigma, _ = fit_table(d, valid, degree)
    except CenterError as exc:
        return fallback(str(exc))
    height = np.where(valid, surface - d, 0.0)
    thr = max(float(min_height), k_sigma * sigma)
    above = (height > thr).astype(np.uint8)
    above = cv2.morphologyEx(above, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(above, connectivity=8)
    if n <= 1:
        return fallback(f"nothing stands more than {thr * 1000:.1f} mm above the table")
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = int(np.argmax(areas)) + 1
    area = int(stats[best, cv2.CC_STAT_AREA])
    if area < min_area:
        return fallback(f"the largest region above the table has {area} px (< min_area {min_area})")
    cx, cy = (float(v) for v in centroids[best])
    region = labels == best
    top = float(np.max(height[region]))
    detail = (f"centroid of the largest region standing above the fitted table surface "
              f"({area} px, up to {top * 100:.1f} cm high; threshold {thr * 1000:.1f} mm)")
    return Center(cx, cy, "depth", detail, {"area_px": area, "max_height_m": round(top, 4),
                                             "threshold_m": round(thr, 4), "table_sigma_m": round(sigma, 5),
                                             "regions": int(n - 1)})
