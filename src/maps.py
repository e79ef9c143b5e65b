"""Dense grasp maps: rectangles -> per-pixel targets, and per-pixel predictions -> rectangles.

The dense family (GG-CNN, Morrison et al. RSS 2018; GR-ConvNet, Kumra et al.
IROS 2020) predicts four maps over a view, one value per pixel:

* **quality** ``q``: 1 where a grasp centred at that pixel succeeds, else 0;
* **cos 2θ** and **sin 2θ**: the grasp angle, doubled so that θ and θ + π
  (the same parallel-jaw grasp) have one code;
* **width**: the gripper opening ``w`` divided by the input size.

Targets (:func:`rasterise`) are drawn from a view's positive rectangles in
view pixels, i.e. *after* the view's warp (:meth:`src.data.view.View.make`
moves the rectangles with the image through :mod:`src.grasp`), so maps and
rectangles cannot disagree. A pixel belongs to a rectangle when its centre
(pixel ``(row, col)`` sits at ``x = col, y = row``, OpenCV's convention) lies
in the rectangle's middle ``quality_fraction`` along the opening (GG-CNN uses
the central third: grasps near the rectangle's ends would close on an edge)
and within its full jaw size across it. Where rectangles overlap, the later
one in the label order sets angle and width (as GG-CNN paints them in turn).
With ``shape="gaussian"`` (after the Gaussian grasp representations of Cao et
al., 2022) quality is instead a soft peak at each rectangle's centre,
``exp(-(a / sa)² / 2 - (c / sc)² / 2)`` for a pixel ``a`` along the opening and
``c`` across it, ``sa = quality_fraction · w / 2`` and ``sc = h / 2`` (so the
box's edge sits at one standard deviation), the maximum over the rectangles; the
rectangle with the highest value at a pixel sets its angle and width (the later
one on a tie), and pixels below :data:`GAUSSIAN_CUTOFF` are background.

Decoding (:func:`decode_maps`): the quality map is smoothed with a Gaussian
(``sigma`` px), peaks are kept by non-maximum suppression (a local maximum in
a ``(2 d + 1)``-pixel window, ``d = min_distance``, at least ``threshold``)
and the ``k`` highest become rectangles (``rank="smoothed"``: highest on the smoothed map; ``"raw"``: by
the network's own quality at the peak pixel, so that a sharp confident peak outranks a broad weak blob
that smoothing favours; the peaks are found on the smoothed map either way): the centre is the peak pixel,
θ = ½·atan2(sin 2θ, cos 2θ), ``w`` = width map × input size (with ``angle_sigma`` > 0 both are
read from the maps averaged around the peak, each pixel weighted by its grasp quality and a Gaussian of
``angle_sigma`` px, so that the grasp pixels nearby vote and the unsupervised background does not), and the jaw size
by ``jaw_rule``: ``ratio`` gives ``h = jaw_value · w`` (GG-CNN's ``w / 2`` is
``jaw_value = 0.5``), ``fixed`` gives ``h = jaw_value`` pixels. The most
quality-rich pixel is always a candidate, so there is always a first
rectangle; where fewer than ``k`` peaks pass, the rest are NaN with score 0.
Everything is torch, batched, and traceable (for :mod:`src.export`).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .grasp import grasp_frame, wrap_angle

#: the maps, in channel order
MAPS = ("quality", "cos2", "sin2", "width")
JAW_RULES = ("ratio", "fixed")
#: the quality target's shapes (:func:`rasterise`): the box region, or a Gaussian at each rectangle's centre
QUALITY_SHAPES = ("box", "gaussian")
EDGE_TOL = 1e-4    # pixels
#: a Gaussian target's pixels below this value are background (quality, angle and width 0): three standard
#: deviations out
GAUSSIAN_CUTOFF = math.exp(-4.5)
#: the most negative exponent the Gaussian target computes (:func:`rasterise`): exp(-10) < GAUSSIAN_CUTOFF
GAUSSIAN_MIN_EXPONENT = -10.0


def pixel_grid(size: int, device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """``(x, y)`` coordinates of every pixel centre of a ``size`` square, each ``(size, size)``."""
    r = torch.arange(size, device=device, dtype=dtype)
    return r[None, :].expand(size, size), r[:, None].expand(size, size)


def rasterise(grasps: torch.Tensor, size: int, quality_fraction: float = 1 / 3,
              shape: str = "box", union: float = 0.0) -> dict[str, torch.Tensor]:
    """Per-pixel targets of ``(B, M, 5)`` grasps in view pixels (NaN rows are padding).

    Returns ``quality`` (0/1 for ``shape="box"``, in [0, 1] for ``"gaussian"``), ``cos2``, ``sin2`` and
    ``width`` (``w / size``), each ``(B, size, size)`` float; angle and width are 0 where quality is 0.
    ``weight`` is the rectangles' maximum (the quality itself for ``union=0``): what the masked angle and width
    losses weigh each pixel by.

    ``union`` > 0 makes the quality a consensus of the labels: each rectangle's own value ``v`` (its box or
    Gaussian) counts as the chance ``union · v`` that a grasp at the pixel succeeds, and the rectangles are
    combined as independent chances, ``1 − ∏ (1 − union · v)``: a pixel that one label covers gets ``union``, one that
    n labels cover at their centres ``1 − (1 − union)ⁿ``, so the places several annotators marked rank above a place
    only one did. The support (where quality, angle and width are set) is the same as with the maximum.
    """
    if shape not in QUALITY_SHAPES:
        raise ValueError(f"unknown quality shape {shape!r}; choose one of {', '.join(QUALITY_SHAPES)}")
    if not 0 <= union <= 1:
        raise ValueError(f"the quality union's per-label chance must lie in [0, 1], got {union}")
    g = grasps.float()
    b = g.shape[0]
    valid = torch.isfinite(g).all(-1)                                        # B, M
    # padding rows (all NaN) come last: only the batch's largest real count is rasterised
    m = int(valid.sum(1).max()) if valid.numel() and valid.any() else 0
    if m == 0:
        zero = g.new_zeros(b, size, size)
        return {"quality": zero, "cos2": zero.clone(), "sin2": zero.clone(), "width": zero.clone(),
                "weight": zero.clone()}
    g, valid = torch.nan_to_num(g[:, :m], nan=0.0), valid[:, :m]
    x, y, theta, w, h = (g[..., i, None, None] for i in range(5))             # B, M, 1, 1
    r = torch.arange(size, device=g.device, dtype=torch.float32)
    # one rectangle at a time over the batch, painted in label order: the grasp frame of a pixel row and a
    # pixel column is a (1, S) term plus an (S, 1) term, so each pass touches (B, S, S) values that stay in
    # cache (a (B, M, S, S) block at once was 5-7x slower at batch 32, 112 px, for the same numbers)
    last = torch.zeros(b, size, size, dtype=torch.long, device=g.device)
    quality = torch.zeros(b, size, size, device=g.device)
    miss = torch.ones(b, size, size, device=g.device) if union else None     # the union's ∏ (1 − union · v)
    for k in range(m):
        along, across = grasp_frame(r[None, :], r[:, None], x[:, k], y[:, k], theta[:, k])   # B, S, S
        if shape == "gaussian":
            sa = (quality_fraction * w[:, k] / 2).clamp(min=EDGE_TOL)
            sc = (h[:, k] / 2).clamp(min=EDGE_TOL)
            exponent = -0.5 * ((along / sa) ** 2 + (across / sc) ** 2)
            # clamped at -10 (exp(-10) is far under the cutoff, so those pixels are 0 either way): exp of the far
            # pixels' large negative arguments takes its slow underflow path, 3-4x slower on an AVX2 CPU whether
            # or not subnormals are flushed (36 ms of a 440-ms step; docs/results.md, "Where a training step goes")
            value = torch.exp(exponent.clamp_(min=GAUSSIAN_MIN_EXPONENT)) * valid[:, k, None, None]
            # the highest rectangle at a pixel (the later on a tie) sets angle and width
            last.masked_fill_((value >= quality) & (value > 0), k)
            quality = torch.maximum(quality, value)
            if union:
                miss.mul_(1 - union * torch.where(value >= GAUSSIAN_CUTOFF, value, torch.zeros_like(value)))
        else:
            # a pixel centre on the boundary is inside (EDGE_TOL absorbs float rounding of cos/sin at right angles)
            inside = ((along.abs() <= quality_fraction * w[:, k] / 2 + EDGE_TOL)
                      & (across.abs() <= h[:, k] / 2 + EDGE_TOL) & valid[:, k, None, None])
            last.masked_fill_(inside, k)     # the last rectangle (in label order) covering a pixel sets angle and width
            quality.masked_fill_(inside, 1.0)
            if union:
                miss.mul_(1 - union * inside.float())
    if shape == "gaussian":
        quality = torch.where(quality >= GAUSSIAN_CUTOFF, quality, torch.zeros_like(quality))
    support = (quality > 0).float()
    weight = quality
    if union:
        quality = (1 - miss) * support

    def pick(v):                                                               # v: B, M, 1, 1
        return v[:, :, 0, 0].gather(1, last.reshape(b, -1)).reshape(b, size, size) * support

    return {"quality": quality, "cos2": pick(torch.cos(2 * theta)), "sin2": pick(torch.sin(2 * theta)),
            "width": pick(w / size), "weight": weight}


def gaussian_taps(sigma: float) -> torch.Tensor:
    """The normalised 1-D Gaussian of ``sigma`` pixels, ``k = 2 ceil(2 sigma) + 1`` taps."""
    r = max(1, math.ceil(2 * sigma))
    t = torch.arange(-r, r + 1, dtype=torch.float32)
    g = torch.exp(-t ** 2 / (2 * sigma ** 2))
    return g / g.sum()


def gaussian_kernel(sigma: float) -> torch.Tensor:
    """The normalised ``(1, 1, k, k)`` Gaussian that :func:`smooth` applies (the outer product of the taps)."""
    g = gaussian_taps(sigma)
    return (g[:, None] * g[None, :])[None, None]


def smooth(q: torch.Tensor, sigma: float) -> torch.Tensor:
    """``(B, S, S)`` maps blurred by a Gaussian of ``sigma`` pixels (replicated borders); none for 0.
    Separable: a row pass and a column pass, the same blur as the 2-D kernel in a fraction of the time."""
    if sigma <= 0:
        return q
    g = gaussian_taps(sigma).to(q)
    r = g.shape[0] // 2
    x = F.pad(q[:, None], (r, r, r, r), mode="replicate")
    x = F.conv2d(x, g.view(1, 1, 1, -1))
    return F.conv2d(x, g.view(1, 1, -1, 1))[:, 0]


def _running_max(x: torch.Tensor, n: int, dim: int) -> torch.Tensor:
    """``y[i] = max(x[i:i+n])`` along ``dim`` (length ``L - n + 1``), by doubling windows: max of two
    shifted slices per step, so it traces to plain slices for TorchScript and ONNX."""
    w = 1
    while 2 * w <= n:                   # y[i] = max over x[i : i + 2w]
        length = x.shape[dim] - w
        x = torch.maximum(x.narrow(dim, 0, length), x.narrow(dim, w, length))
        w *= 2
    if w < n:                           # [i, i + w) and [i + n - w, i + n) cover [i, i + n), as n - w < w
        length = x.shape[dim] - (n - w)
        x = torch.maximum(x.narrow(dim, 0, length), x.narrow(dim, n - w, length))
    return x


def window_max(q: torch.Tensor, radius: int) -> torch.Tensor:
    """``(B, S, S)`` -> the maximum over each pixel's ``(2r+1)²`` window (what ``max_pool2d`` with stride 1
    gives), as running maxima along rows then columns: several times faster than ``max_pool2d`` on a CPU."""
    if radius <= 0:
        return q
    n = 2 * radius + 1
    x = F.pad(q, (radius, radius, radius, radius), value=float("-inf"))
    return _running_max(_running_max(x, n, 2), n, 1)


#: how decode_maps orders its peaks: by the smoothed quality map, or by the raw quality at the peak pixel
RANKS = ("smoothed", "raw")


def ranking_quality(maps: torch.Tensor, sigma: float, rank: str, smoothed: torch.Tensor | None = None) -> torch.Tensor:
    """``(B, S, S)``: the quality :func:`decode_maps` orders its peaks by, ``rank``'s (the quality map smoothed by
    ``sigma`` px, or the network's raw one); ``smoothed``: that smoothing, where the caller has it already."""
    if rank == "raw":
        return maps[:, 0].float()
    return smooth(maps[:, 0].float(), sigma) if smoothed is None else smoothed


def quality_at(quality: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """``(B,)``: the highest of ``quality`` (``B x S x S``) at each view's ``points`` (``B x G x 2``, x and y in
    view pixels), each read at its nearest pixel (pixel ``(row, col)`` at ``x = col, y = row``); NaN rows and points
    whose nearest pixel lies outside the view are ignored (no peak can be there), and a view without a point left
    gives NaN."""
    b, size = quality.shape[0], quality.shape[-1]
    r = points.round()
    ok = torch.isfinite(points).all(-1) & ((r >= 0) & (r <= size - 1)).all(-1)
    p = torch.where(ok[..., None], r, torch.zeros_like(r)).long()
    values = quality.reshape(b, -1).gather(1, p[..., 1] * size + p[..., 0])
    best = torch.where(ok, values, torch.full_like(values, -math.inf)).amax(1) if p.shape[1] else \
        torch.full((b,), -math.inf, dtype=quality.dtype)
    return torch.where(torch.isinf(best), torch.full_like(best, math.nan), best)


def decode_maps(maps: torch.Tensor, k: int = 5, sigma: float = 2.0, min_distance: int = 4,
                threshold: float = 0.1, jaw_rule: str = "ratio", jaw_value: float = 0.5, angle_sigma: float = 0.0,
                rank: str = "smoothed") -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, 4, S, S)`` maps (quality in [0, 1], cos 2θ, sin 2θ, width / S) -> ``(grasps (B, k, 5),
    scores (B, k))`` in view pixels, most quality first (``rank``'s quality; see the module docstring)."""
    if jaw_rule not in JAW_RULES:
        raise ValueError(f"unknown jaw rule {jaw_rule!r}; choose one of {', '.join(JAW_RULES)}")
    if rank not in RANKS:
        raise ValueError(f"unknown peak ranking {rank!r}; choose one of {', '.join(RANKS)}")
    b, _, size, _ = maps.shape
    q = smooth(maps[:, 0].float(), sigma)
    d = max(0, int(min_distance))
    local_max = window_max(q, d)
    flat = q.reshape(b, -1)
    best = flat.argmax(1, keepdim=True)
    peak = ((q >= local_max) & (q >= threshold)).reshape(b, -1)
    peak = peak.scatter(1, best, torch.ones_like(best, dtype=torch.bool))     # the top pixel always counts
    order = ranking_quality(maps, sigma, rank, smoothed=q).reshape(b, -1)
    score = torch.where(peak, order, torch.full_like(order, -1.0))
    top, idx = score.topk(min(k, size * size), dim=1)
    row, col = torch.div(idx, size, rounding_mode="floor"), idx % size

    rest = maps[:, 1:4].float()
    if angle_sigma > 0:         # quality-weighted local means of cos 2θ, sin 2θ and width
        weight = maps[:, 0].float()
        norm = smooth(weight, angle_sigma).clamp(min=1e-6)
        rest = torch.stack([smooth(weight * rest[:, c], angle_sigma) / norm for c in range(3)], 1)

    def at(channel: int) -> torch.Tensor:
        return rest[:, channel - 1].reshape(b, -1).gather(1, idx)

    theta = wrap_angle(0.5 * torch.atan2(at(2), at(1)))
    w = at(3).clamp(min=0) * size
    h = w * jaw_value if jaw_rule == "ratio" else torch.full_like(w, float(jaw_value))
    grasps = torch.stack([col.float(), row.float(), theta, w, h], -1)
    ok = top >= 0
    grasps = torch.where(ok[..., None], grasps, torch.full_like(grasps, float("nan")))
    return grasps, torch.where(ok, top, torch.zeros_like(top))
