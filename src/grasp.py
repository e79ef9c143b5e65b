"""Grasp-rectangle geometry: the one source of truth.

Every part of rectgrasp (the Cornell reader, the synthetic generator, the
preprocessing, the rectangle metric, drawing and prediction) calls this module;
none of them re-derives a corner, an angle or a transform.

Conventions
-----------
* Image coordinates: ``x`` is the column, growing to the right; ``y`` is the
  row, growing downwards. Units are pixels, floats.
* A rectangle is four corners ``p0, p1, p2, p3`` in the order Cornell's
  ``pcdNNNNcpos.txt`` lists them, stored as an array of shape ``(..., 4, 2)``
  holding ``(x, y)``.
* A grasp is the paper's five numbers ``(x, y, theta, w, h)`` (Eq. 1):

  - ``(x, y)`` is the centre, the mean of the four corners;
  - ``theta`` is the angle of the edge ``p0 -> p1`` from the ``+x`` axis,
    ``atan2(dy, dx)`` in y-down coordinates (so a positive angle turns
    clockwise on screen), wrapped to ``[-pi/2, pi/2)`` because a parallel-jaw
    grasp is the same grasp after a half turn;
  - ``w = |p1 - p0|`` is the gripper opening (the direction the jaws close);
  - ``h = |p2 - p1|`` is the jaw (plate) size.

  :func:`grasps_to_corners` lays the corners out as
  ``p0 = c - w/2 u - h/2 v``, ``p1 = c + w/2 u - h/2 v``,
  ``p2 = c + w/2 u + h/2 v``, ``p3 = c - w/2 u + h/2 v`` with
  ``u = (cos theta, sin theta)`` and ``v = (-sin theta, cos theta)``.
* A transform is a 2x3 affine matrix ``M`` that maps a source pixel
  coordinate to a destination one, ``p' = M[:, :2] @ p + M[:, 2]``. This is
  the matrix :func:`cv2.warpAffine` takes (without ``WARP_INVERSE_MAP``); a
  view's pixels (:func:`src.data.viewops.warp`, through its inverse) and its
  rectangles (:func:`transform_points`) move with the same numbers.

Functions accept numpy arrays or torch tensors and return the same kind,
vectorised over any leading dimensions.
"""

from __future__ import annotations

import math
from typing import Sequence

import cv2
import numpy as np
import torch

ANGLE_ENCODINGS = ("sincos", "sincos2")


def _xp(a):
    return torch if isinstance(a, torch.Tensor) else np


def wrap_angle(theta):
    """Wrap angles to ``[-pi/2, pi/2)``: a grasp is unchanged by a half turn."""
    r = (theta + math.pi / 2) % math.pi
    # a tiny negative value modulo pi rounds up to exactly pi; fold it back to 0
    r = r * (r < math.pi)
    return r - math.pi / 2


def angle_difference(a, b):
    """Smallest difference between two grasp angles, in ``[0, pi/2]`` radians.

    Taken modulo pi (theta and theta + pi are the same grasp) and folded, so
    that 170 degrees apart counts as 10.
    """
    d = (a - b) % math.pi
    xp = _xp(d)
    return xp.minimum(d, math.pi - d)


def corners_to_grasps(corners):
    """``(..., 4, 2)`` corners -> ``(..., 5)`` grasps ``(x, y, theta, w, h)``."""
    xp = _xp(corners)
    centre = corners.mean(-2)
    d01 = corners[..., 1, :] - corners[..., 0, :]
    d12 = corners[..., 2, :] - corners[..., 1, :]
    theta = wrap_angle(xp.arctan2(d01[..., 1], d01[..., 0]))
    # sqrt of squares rather than hypot: the same at pixel scales, and it exports to ONNX
    w = xp.sqrt(d01[..., 0] ** 2 + d01[..., 1] ** 2)
    h = xp.sqrt(d12[..., 0] ** 2 + d12[..., 1] ** 2)
    return xp.stack([centre[..., 0], centre[..., 1], theta, w, h], -1)


def grasps_to_corners(grasps):
    """``(..., 5)`` grasps -> ``(..., 4, 2)`` corners, in the layout of the module docstring."""
    xp = _xp(grasps)
    x, y, theta, w, h = (grasps[..., i] for i in range(5))
    c, s = xp.cos(theta), xp.sin(theta)
    # half-extent vectors along the opening (u) and along the jaws (v)
    ux, uy = c * w / 2, s * w / 2
    vx, vy = -s * h / 2, c * h / 2
    xs = xp.stack([x - ux - vx, x + ux - vx, x + ux + vx, x - ux + vx], -1)
    ys = xp.stack([y - uy - vy, y + uy - vy, y + uy + vy, y - uy + vy], -1)
    return xp.stack([xs, ys], -1)


def grasp_frame(px, py, x, y, theta):
    """Points ``(px, py)`` in a grasp's own axes: ``(along, across)``, the pixel offsets from its centre
    ``(x, y)`` along the opening (angle ``theta``) and along the jaws. A point is in the rectangle when
    ``|along| <= w/2`` and ``|across| <= h/2``; the dense targets and the metric grasp's depth use it."""
    xp = _xp(theta)
    c, s = xp.cos(theta), xp.sin(theta)
    dx, dy = px - x, py - y
    return dx * c + dy * s, -dx * s + dy * c


# --------------------------------------------------------------------------
# Affine transforms (2x3, source -> destination)
# --------------------------------------------------------------------------

def _as3(m: np.ndarray) -> np.ndarray:
    return np.vstack([np.asarray(m, dtype=np.float64), [0.0, 0.0, 1.0]])


def chain(*matrices: np.ndarray) -> np.ndarray:
    """Compose transforms, applied in the order given (the first acts first)."""
    out = np.eye(3)
    for m in matrices:
        out = _as3(m) @ out
    return out[:2]


def translation(dx: float, dy: float) -> np.ndarray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])


def rotation(angle: float, center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Rotate by ``angle`` radians about ``center``; a grasp's theta grows by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    cx, cy = center
    return np.array([[c, -s, cx - c * cx + s * cy], [s, c, cy - s * cx - c * cy]])


def scaling(factor: float, center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """Scale lengths by ``factor`` about ``center`` (factor > 1 enlarges)."""
    cx, cy = center
    return np.array([[factor, 0.0, cx * (1 - factor)], [0.0, factor, cy * (1 - factor)]])


def zoom(factor: float, center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """The paper's zoom: keep the central ``factor`` of the field of view.

    ``zoom(0.5)`` shows half the width and height, so lengths double.
    """
    if factor <= 0:
        raise ValueError(f"zoom factor must be positive, got {factor}")
    return scaling(1.0 / factor, center)


def mirror_x(center_x: float) -> np.ndarray:
    """Mirror left-right about the vertical line ``x = center_x``; a grasp's theta becomes -theta."""
    return np.array([[-1.0, 0.0, 2.0 * center_x], [0.0, 1.0, 0.0]])


def view_inverse(center: torch.Tensor, crop_size: float, out_size: int, angle: float = 0.0,
                 zoom_factor: float = 1.0, mirror: bool = False) -> torch.Tensor:
    """View pixels -> image pixels: the inverse of :func:`view_matrix`, ``2 x 3`` float64, in closed form.

    :func:`view_matrix` is ``p' = (S / C) (R M (p - c) / z + C / 2)`` (crop ``C`` around ``c``, mirror
    ``M = diag(-1, 1)`` or the identity, rotation ``R`` by ``angle``, zoom ``z``, output ``S``), so a view
    pixel comes from ``p = c + z M R^T (p' C / S - C / 2)``. This is the one definition of the view's
    geometry: :func:`view_matrix` inverts it, and the view's pixels (:mod:`src.data.viewops`, the
    exported model included) are sampled through it, so every path computes the same numbers.
    ``center`` is a tensor (x, y): TorchScript-compatible, and traced for ONNX with the centre an input.
    """
    c = center.to(torch.float64)
    cs, sn = math.cos(angle), math.sin(angle)
    m = -1.0 if mirror else 1.0
    k = zoom_factor * crop_size / out_size
    half = crop_size / 2.0
    zero = c[0] * 0.0
    row0 = torch.stack([zero + k * m * cs, zero + k * m * sn, c[0] - zoom_factor * half * m * (cs + sn)])
    row1 = torch.stack([zero - k * sn, zero + k * cs, c[1] - zoom_factor * half * (cs - sn)])
    return torch.stack([row0, row1])


def view_matrix(center: Sequence[float], crop_size: float, out_size: int,
                angle: float = 0.0, zoom_factor: float = 1.0, mirror: bool = False) -> np.ndarray:
    """The preprocessing view: crop, (mirror,) rotate, zoom and resize, in one transform (image -> view).

    Takes the ``crop_size`` square centred on ``center``, mirrors it left-right
    when ``mirror``, rotates it by ``angle`` about its centre, keeps the central
    ``zoom_factor`` of it and resizes that to ``out_size`` pixels: the chain
    ``translation(C/2 - c)``, :func:`mirror_x` about ``C/2``, :func:`rotation` and
    :func:`zoom` about ``C/2``, :func:`scaling` by ``S/C``, computed as the inverse of
    :func:`view_inverse` (the one definition). One transform, so that the image is
    resampled once and never rotated with a corner cut off: the rotated window
    reads real pixels from the full image where they exist.
    """
    if zoom_factor <= 0:
        raise ValueError(f"zoom factor must be positive, got {zoom_factor}")
    c = torch.tensor([float(center[0]), float(center[1])], dtype=torch.float64)
    return invert(view_inverse(c, float(crop_size), out_size, float(angle), float(zoom_factor), bool(mirror)).numpy())


def invert(m: np.ndarray) -> np.ndarray:
    """The inverse transform (destination -> source)."""
    return np.linalg.inv(_as3(m))[:2]


def transform_points(points, m: np.ndarray):
    """Apply a 2x3 transform to ``(..., 2)`` points (numpy or torch)."""
    if isinstance(points, torch.Tensor):
        if not points.is_floating_point():
            points = points.to(torch.get_default_dtype())
        mt = torch.as_tensor(m, dtype=points.dtype, device=points.device)
        return points @ mt[:, :2].T + mt[:, 2]
    m = np.asarray(m, dtype=np.float64)
    return points @ m[:, :2].T + m[:, 2]


def transform_grasps(grasps, m: np.ndarray):
    """Apply a 2x3 transform to ``(..., 5)`` grasps, through their corners."""
    return corners_to_grasps(transform_points(grasps_to_corners(grasps), m))


#: how a warp fills pixels outside the source: the nearest border pixel, or zeros (black; depth 0)
BORDER_MODES = {"replicate": cv2.BORDER_REPLICATE, "constant": cv2.BORDER_CONSTANT}


def warp_image(image: np.ndarray, m: np.ndarray, out_size: int,
               interpolation: int = cv2.INTER_LINEAR, border: str = "replicate") -> np.ndarray:
    """Resample ``image`` (H x W or H x W x C) through ``m`` into an ``out_size`` square.

    ``border="replicate"``: pixels that fall outside the source replicate its
    nearest border pixel (``cv2.BORDER_REPLICATE``), so depth keeps the table's
    value rather than a fake zero-distance edge. ``"constant"``: they are 0
    (black), which is how Cornell crops made by rotating the frame already look
    at their corners (the preprocessing of Chu et al. leaves black wedges), so
    a rotated view adds no streaks of stretched edge pixels that no real input has.
    """
    m = np.asarray(m, dtype=np.float64)
    # Only the source region the view reads is touched (and converted, for
    # float16 depth): the bounding box of the back-projected output square,
    # plus a margin for the interpolation kernel. Where the box leaves the
    # image it is clamped to the image edge, so border replication is unchanged.
    h, w = image.shape[:2]
    corners = np.array([[0, 0], [out_size, 0], [out_size, out_size], [0, out_size]], dtype=np.float64)
    src = transform_points(corners, invert(m))
    x0 = max(int(np.floor(src[:, 0].min())) - 2, 0)
    y0 = max(int(np.floor(src[:, 1].min())) - 2, 0)
    x1 = min(int(np.ceil(src[:, 0].max())) + 3, w)
    y1 = min(int(np.ceil(src[:, 1].max())) + 3, h)
    if x1 <= x0 or y1 <= y0:     # the view lies wholly outside: replicate from the full image
        x0, y0, x1, y1 = 0, 0, w, h
    roi = image[y0:y1, x0:x1]
    if roi.dtype == np.float16:
        roi = roi.astype(np.float32)
    m_roi = m.copy()
    m_roi[:, 2] += m[:, :2] @ np.array([x0, y0], dtype=np.float64)
    return cv2.warpAffine(roi, m_roi, (out_size, out_size), flags=interpolation,
                          borderMode=BORDER_MODES[border], borderValue=0)


# --------------------------------------------------------------------------
# The network's target: (x, y, sin, cos, w, h), Eq. 2 and Eq. 6 of the paper
# --------------------------------------------------------------------------

def encode_grasps(grasps, input_size: int, output_norm: bool = True, angle: str = "sincos"):
    """``(..., 5)`` grasps in input pixels -> ``(..., 6)`` regression targets.

    ``angle='sincos'`` is the paper's ``(sin theta, cos theta)``; with theta in
    ``[-pi/2, pi/2)`` its cos is never negative, and a grasp near +-90 degrees
    has two distant codes. ``'sincos2'`` uses ``(sin 2theta, cos 2theta)``,
    which is continuous over the half turn. With ``output_norm`` (Eq. 6), x, y,
    w and h are divided by the input size and the angle pair maps to
    ``(v + 1) / 2``; without it they stay in pixels and in ``[-1, 1]``.
    """
    xp = _xp(grasps)
    k = _angle_multiplier(angle)
    x, y, theta, w, h = (grasps[..., i] for i in range(5))
    s, c = xp.sin(k * theta), xp.cos(k * theta)
    if output_norm:
        x, y, w, h = x / input_size, y / input_size, w / input_size, h / input_size
        s, c = (s + 1) / 2, (c + 1) / 2
    return xp.stack([x, y, s, c, w, h], -1)


def decode_grasps(targets, input_size: int, output_norm: bool = True, angle: str = "sincos"):
    """Inverse of :func:`encode_grasps`: ``(..., 6)`` network outputs -> ``(..., 5)`` grasps.

    The angle comes from ``atan2`` of the (possibly unnormalised) pair, so a
    prediction off the unit circle still decodes to the nearest angle.
    """
    xp = _xp(targets)
    k = _angle_multiplier(angle)
    x, y, s, c, w, h = (targets[..., i] for i in range(6))
    if output_norm:
        x, y, w, h = x * input_size, y * input_size, w * input_size, h * input_size
        s, c = 2 * s - 1, 2 * c - 1
    theta = wrap_angle(xp.arctan2(s, c) / k)
    return xp.stack([x, y, theta, w, h], -1)


def _angle_multiplier(angle: str) -> int:
    if angle not in ANGLE_ENCODINGS:
        raise ValueError(f"unknown angle encoding {angle!r}; choose one of {', '.join(ANGLE_ENCODINGS)}")
    return 1 if angle == "sincos" else 2


# --------------------------------------------------------------------------
# Drawing (the one place rectangles are drawn)
# --------------------------------------------------------------------------

GT_COLOUR = (0, 200, 0)       # green, RGB
PRED_COLOUR = (230, 0, 0)     # red, RGB: the most confident prediction
OTHER_COLOUR = (255, 140, 140)  # light red, RGB: the less confident ones


def draw_rectangles(image: np.ndarray, corners, colour=PRED_COLOUR, thickness: int = 1) -> np.ndarray:
    """Draw rectangles on a copy of an RGB uint8 image.

    The jaw edges (p1-p2 and p3-p0, where the plates sit) are drawn in
    ``colour``; the opening edges (p0-p1, p2-p3) half as bright, so the grasp
    direction is readable at a glance.
    """
    out = np.ascontiguousarray(image.copy())
    pts = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    dim = tuple(int(v * 0.5) for v in colour)
    for rect in pts:
        if not np.all(np.isfinite(rect)):
            continue
        p = np.round(rect).astype(np.int32)
        for i in range(4):
            col = colour if i in (1, 3) else dim
            cv2.line(out, tuple(map(int, p[i])), tuple(map(int, p[(i + 1) % 4])), col, thickness, cv2.LINE_AA)
    return out


def draw_detections(image: np.ndarray, grasps, best_colour=PRED_COLOUR, others_colour=OTHER_COLOUR) -> np.ndarray:
    """Draw a detector's grasps ``(K, 5)`` (most confident first): the first bold, the others thin."""
    g = np.asarray(grasps, dtype=np.float64).reshape(-1, 5)
    out = image
    if len(g) > 1:
        out = draw_rectangles(out, grasps_to_corners(g[1:]), others_colour, 1)
    return draw_rectangles(out, grasps_to_corners(g[:1]), best_colour, 2)


def draw_heatmap(values: np.ndarray, size: int | None = None) -> np.ndarray:
    """A map of values in [0, 1] (e.g. a grasp-quality map) as an RGB uint8 image (OpenCV's viridis)."""
    v = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float32)), 0.0, 1.0)
    img = cv2.applyColorMap(np.round(v * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if size is not None and img.shape[:2] != (size, size):
        img = cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST)
    return img
