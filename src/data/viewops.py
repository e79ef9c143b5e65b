"""The view's pixel operations in torch: one implementation for training, inference and export.

:meth:`src.data.view.View.make` (training, validation, the feature cache,
prediction) and the exported model (:mod:`src.export`, TorchScript and ONNX)
both call these functions, so an exported detector makes the very input the
Python pipeline makes, to float rounding, on any image, holes in its depth
included (``tests/integration/test_export.py``). Every function here is
TorchScript-compatible and traces to ONNX.

* :func:`fill_holes` fills depth holes (NaN, inf, zero or negative, farther
  than :data:`MAX_DEPTH_M`) by *push-pull*: the valid pixels are averaged
  into a pyramid of half resolutions (each level's pixel the mean of the valid
  pixels under it), and every hole takes the bilinear upsampling of the next
  coarser level, from the top down. Valid pixels keep their value exactly; a
  hole's fill is a smooth blend of its surroundings, farther ones weighing
  less, and never leaves the range of the valid depths.
* :func:`warp_planes` resamples planes through the inverse of a view matrix,
  bilinear (``grid_sample``), with OpenCV's pixel convention (pixel centres
  at integer coordinates) and border rules (``replicate``: the nearest edge
  pixel; ``constant``: taps outside are 0). Source positions are computed in
  float64, and only the part of the image a view reads is converted.
* :func:`minmax` is Eq. 4: each channel of a view scaled to ``[-1, 1]``, a
  constant channel to 0.
"""

from __future__ import annotations

import math
from typing import List, Optional

import torch
import torch.nn.functional as F

#: the farthest depth (metres) a tabletop RGB-D camera reports; beyond it a pixel is a hole. It also keeps
#: every depth inside float16's range (65504), in which the data module stores decoded depth: one 7e4 pixel
#: (or a uint16 tiff's 65535 "no reading" read as metres) would otherwise become inf and poison training
MAX_DEPTH_M = 20.0


def holes(depth: torch.Tensor, max_depth: float = MAX_DEPTH_M) -> torch.Tensor:
    """Pixels without a usable depth: NaN, inf, zero or negative, or farther than ``max_depth``
    (:data:`MAX_DEPTH_M`; an argument, so that TorchScript reads it)."""
    return ~torch.isfinite(depth) | (depth <= 0) | (depth > max_depth)


def pyramid_levels(h: int, w: int) -> int:
    """How many halvings (rounding up) take an ``h x w`` image to one pixel (at least 1)."""
    side = max(h, w, 2)
    n = 0
    while side > 1:
        side = (side + 1) // 2
        n += 1
    return n


def fill_holes(depth: torch.Tensor, bad: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``depth`` (H x W) as float32 with its holes (``bad``; default :func:`holes`) filled by push-pull
    (module docstring). A depth without any valid pixel comes back as zeros: the callers that read files
    refuse it first, naming the file."""
    d = depth.to(torch.float32)
    if bad is None:
        bad = holes(d)
    valid = (~bad).to(torch.float32)
    v = torch.where(bad, torch.zeros_like(d), d)
    h, w = d.shape[0], d.shape[1]
    # push: level l+1's pixel is the mean of the valid pixels of level l under it
    sums: List[torch.Tensor] = [v.unsqueeze(0).unsqueeze(0)]
    counts: List[torch.Tensor] = [valid.unsqueeze(0).unsqueeze(0)]
    for _ in range(pyramid_levels(h, w)):
        sums.append(F.avg_pool2d(sums[-1], 2, 2, ceil_mode=True, count_include_pad=False) * 4.0)
        counts.append(F.avg_pool2d(counts[-1], 2, 2, ceil_mode=True, count_include_pad=False) * 4.0)
    # pull: from the top down, a pixel with no valid pixel under it takes the coarser level's fill
    n = len(sums)
    filled = sums[n - 1] / counts[n - 1].clamp(min=1e-12)
    for k in range(n - 2, -1, -1):
        s, c = sums[k], counts[k]
        up = F.interpolate(filled, size=[s.shape[2], s.shape[3]], mode="bilinear", align_corners=False)
        filled = torch.where(c > 0, s / c.clamp(min=1e-12), up)
    # every fill is a weighted mean of valid pixels; the clamp keeps float rounding inside their range too
    lo = torch.where(bad, torch.full_like(d, float("inf")), d).amin()
    hi = torch.where(bad, torch.full_like(d, -float("inf")), d).amax()
    out = torch.minimum(torch.maximum(filled[0, 0], lo), hi)
    out = torch.where(torch.isfinite(out), out, torch.zeros_like(out))     # no valid pixel: zeros
    return torch.where(bad, out, d)


def pixel_grid(size: int) -> torch.Tensor:
    """The homogeneous coordinates ``(x, y, 1)`` of every pixel of a ``size`` square, row-major: ``3 x size^2``
    float64 (what :func:`warp_planes` multiplies by the inverse view matrix)."""
    r = torch.arange(size, dtype=torch.float64)
    xs = r.repeat(size)
    ys = r.repeat_interleave(size)
    return torch.stack([xs, ys, torch.ones_like(xs)])


def _window(inv: torch.Tensor, size: int, h: int, w: int) -> List[int]:
    """``[x0, y0, x1, y1]``: the part of an ``h x w`` image that a ``size`` view through ``inv`` reads (the
    bounding box of the back-projected output square, 2 px of margin for the bilinear taps, within the
    image; the whole image when the view lies wholly outside it). Where the box meets the image's edge
    it is the image's edge, so both borders give what they give on the whole image."""
    a, b, c = float(inv[0, 0]), float(inv[0, 1]), float(inv[0, 2])
    d, e, f = float(inv[1, 0]), float(inv[1, 1]), float(inv[1, 2])
    s = float(size)
    xs = [c, a * s + c, a * s + b * s + c, b * s + c]
    ys = [f, d * s + f, d * s + e * s + f, e * s + f]
    x0 = max(int(math.floor(min(xs))) - 2, 0)
    y0 = max(int(math.floor(min(ys))) - 2, 0)
    x1 = min(int(math.ceil(max(xs))) + 3, w)
    y1 = min(int(math.ceil(max(ys))) + 3, h)
    if x1 <= x0 or y1 <= y0:
        return [0, 0, w, h]
    return [x0, y0, x1, y1]


def warp_planes(planes: List[torch.Tensor], inv: torch.Tensor, grid: torch.Tensor, size: int, constant: bool,
                window: bool) -> torch.Tensor:
    """Resample ``planes`` (each ``C_k x H x W``, any dtype, one image's) into one ``sum(C_k) x size x size``
    float32 view through ``inv`` (view pixels -> image pixels, 2 x 3; ``grid``: :func:`pixel_grid` of
    ``size``).

    Bilinear with OpenCV's pixel convention (pixel centres at integers): ``grid_sample`` with
    ``align_corners=False``, its sampling positions computed in float64; ``constant``: taps outside the
    image are 0 (``padding_mode="zeros"``), else they take the nearest edge pixel (``"border"``, which
    is OpenCV's ``BORDER_REPLICATE`` for bilinear taps). ``window``: only the part of the image the view
    reads is converted and sampled (:func:`_window`; training and inference). Without it the whole image
    is (the exported ONNX graph, whose shapes cannot depend on the data); the two differ by float
    rounding of the normalised positions (about 1e-5 px)."""
    h, w = planes[0].shape[1], planes[0].shape[2]
    if window:
        box = _window(inv, size, h, w)
        hh, ww = box[3] - box[1], box[2] - box[0]
        # converted into one buffer in one pass (a cat of converted planes makes two)
        sub = torch.empty(sum([p.shape[0] for p in planes]), hh, ww, dtype=torch.float32)
        k = 0
        for p in planes:
            sub[k:k + p.shape[0]].copy_(p[:, box[1]:box[3], box[0]:box[2]])
            k += p.shape[0]
    else:
        box = [0, 0, w, h]
        hh, ww = h, w
        sub = torch.cat([p.to(torch.float32) for p in planes], 0)
    # grid_sample's normalised position of source pixel x in the window: (2 (x - x0) + 1) / ww - 1,
    # folded into the inverse view matrix (float64) so that one product gives every position
    inv = inv.to(torch.float64)
    # (torch.full, not torch.tensor of a list: TorchScript builds the latter through float32)
    scale = torch.stack([torch.full([1], 2.0 / ww, dtype=torch.float64),
                         torch.full([1], 2.0 / hh, dtype=torch.float64)])
    offset = torch.stack([torch.full([1], (1.0 - 2.0 * box[0]) / ww - 1.0, dtype=torch.float64),
                          torch.full([1], (1.0 - 2.0 * box[1]) / hh - 1.0, dtype=torch.float64)])
    theta = torch.cat([inv[:, :2] * scale, inv[:, 2:] * scale + offset], 1)
    g = (theta @ grid).t().to(torch.float32).reshape(1, size, size, 2)
    out = F.grid_sample(sub.unsqueeze(0), g, mode="bilinear", padding_mode="zeros" if constant else "border",
                        align_corners=False)
    return out[0]


def warp(image: torch.Tensor, inv: torch.Tensor, size: int, constant: bool) -> torch.Tensor:
    """Resample ``image`` (H x W x C, any dtype) into a ``C x size x size`` float32 view (:func:`warp_planes`)."""
    return warp_planes([image.permute(2, 0, 1)], inv, pixel_grid(size), size, constant, True)


#: a channel whose values span less than this fraction of their magnitude is constant (0 after Eq. 4): the
#: bilinear weights of a float warp sum to 1 only to float rounding, so a constant image comes out of it
#: varying by ~1e-7 of its value, which min-max would blow up to [-1, 1]
CONSTANT_SPAN = 1e-5


def minmax(x: torch.Tensor, constant_span: float = CONSTANT_SPAN) -> torch.Tensor:
    """Eq. 4: each channel of ``x`` (``... x H x W``: a ``C x H x W`` view or a ``B x C x H x W`` batch) scaled
    to ``[-1, 1]`` over its ``H x W`` pixels; a constant channel (:data:`CONSTANT_SPAN`, an argument so that
    TorchScript reads it) becomes 0."""
    flat = x.flatten(-2)
    lo = flat.amin(-1, keepdim=True)
    hi = flat.amax(-1, keepdim=True)
    span = hi - lo
    ok = span > constant_span * torch.maximum(lo.abs(), hi.abs())
    scaled = (flat - lo) * (2.0 / torch.where(ok, span, torch.ones_like(span))) - 1.0
    return torch.where(ok, scaled, torch.zeros_like(flat)).reshape(x.shape)


def make_input(rgb: torch.Tensor, depth: Optional[torch.Tensor], inv: torch.Tensor, grid: torch.Tensor, size: int,
               channels: List[int], constant: bool, window: bool = True) -> torch.Tensor:
    """One network input, ``C x size x size`` float32 in ``[-1, 1]``: ``rgb`` (H x W x 3) and ``depth``
    (H x W, holes already filled; ``None`` when no channel reads it) warped through ``inv`` (``grid``:
    :func:`pixel_grid` of ``size``; ``window``: :func:`warp_planes`), the ``channels`` (each a source
    plane: 0-2 = r, g, b, 3 = depth) stacked, then :func:`minmax`."""
    planes = [rgb.permute(2, 0, 1)]
    if depth is not None:
        planes.append(depth.unsqueeze(0))
    return minmax(warp_planes(planes, inv, grid, size, constant, window)[channels])
