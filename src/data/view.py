"""The view: how one network input is made from an RGB-D image, as one frozen spec.

A :class:`View` holds everything that turns an image into the network's
input: the crop size and how its centre is chosen, the input size, where
depth goes and how borders are filled. It is saved in every checkpoint (the
``preprocessing`` hyper-parameter) and read back by every tool, so training,
validation, the feature cache, evaluation, prediction, the latency benchmark
and export all make the same input. This module is the one place that lists
the depth placements and the crop-centre kinds.

One view is made in three steps, always the same:

1. **Geometry.** :func:`src.grasp.view_matrix` crops ``crop_size`` pixels
   around a centre, rotates by the variant's angle, zooms by its factor and
   resizes to ``input_size``; RGB, depth and rectangles go through that one
   matrix (the pixels by :func:`src.data.viewops.warp_planes`, bilinear; the
   rectangles by :func:`src.grasp.transform_points`). Borders (``border``)
   replicate the nearest source pixel, or are black (``constant``).
2. **Depth placement** (``depth=``): ``blue`` replaces the blue channel with
   depth (the paper); ``red`` / ``green`` replace those; ``none`` keeps RGB;
   ``only`` repeats depth to three channels; ``only1`` is depth alone as one
   channel (GG-CNN); ``rgbd4`` stacks RGB and depth as four channels.
3. **Normalisation** (Eq. 4): each channel of the view is min-max scaled to
   ``[-1, 1]`` on its own. A constant channel becomes 0 rather than dividing
   by zero.

The pixel work is :mod:`src.data.viewops`, in torch, the same functions the
exported model runs, so an export makes this input to float rounding. Depth
reaches a view with its holes filled (:func:`src.data.viewops.fill_holes`, by
every reader). Views are ``C x S x S`` float32 arrays throughout.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from ..errors import ConfigError
from ..grasp import BORDER_MODES, invert, transform_points, view_inverse
from . import viewops
from .centers import Center, CenterError, depth_center, image_center, point_center

#: depth placement -> the network's channels, each one of r, g, b or d(epth)
DEPTH_PLACEMENTS: dict[str, str] = {"blue": "rgd", "red": "dgb", "green": "rdb", "none": "rgb",
                                    "only": "ddd", "only1": "d", "rgbd4": "rgbd"}
#: where a crop is centred: on the labels (the literature's, optimistic) or by none
CROP_CENTERS = ("gt", "image", "depth", "point")
LABEL_FREE_CENTERS = ("image", "depth", "point")
BORDERS = tuple(BORDER_MODES)
NORMALISATION = "per-channel min-max to [-1, 1] (Eq. 4)"
#: the view of checkpoints written before the view carried its crop centre
LEGACY_CROP_CENTER = "gt"


def _plane_index(ch: str) -> int:
    return "rgbd".index(ch)


@dataclass(frozen=True)
class View:
    """How an input is made: crop ``crop_size`` px around a centre of kind
    ``crop_center``, resize to ``input_size``, place ``depth``, min-max."""

    input_size: int = 224
    crop_size: int = 300
    crop_center: str = "image"
    depth: str = "blue"
    border: str = "replicate"

    def __post_init__(self):
        for key in ("input_size", "crop_size"):
            v = getattr(self, key)
            try:
                ok = not isinstance(v, bool) and int(v) == v and int(v) >= 1
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ConfigError(f"view.{key} must be a positive integer, got {v!r}")
            object.__setattr__(self, key, int(v))
        if self.crop_center not in CROP_CENTERS:
            raise ConfigError(f"unknown view.crop_center {self.crop_center!r}; choose one of "
                              f"{', '.join(CROP_CENTERS)}")
        if self.depth not in DEPTH_PLACEMENTS:
            raise ConfigError(f"unknown depth placement {self.depth!r}; choose one of "
                              f"{', '.join(DEPTH_PLACEMENTS)}")
        if self.border not in BORDERS:
            raise ConfigError(f"unknown view border {self.border!r}; choose one of {', '.join(BORDERS)}")

    # ------------------------------------------------------------ the spec
    @property
    def channels(self) -> str:
        """The network's channels, each ``r``, ``g``, ``b`` or ``d``."""
        return DEPTH_PLACEMENTS[self.depth]

    @property
    def in_channels(self) -> int:
        return len(self.channels)

    @property
    def channel_sources(self) -> list[int]:
        """For each network channel, its source plane among ``(r, g, b, depth)``."""
        return [_plane_index(c) for c in self.channels]

    @property
    def needs_depth(self) -> bool:
        """Whether making this view reads depth: a depth channel, or a crop centred by depth.

        A view that needs none is made from RGB alone, so a root without depth files
        (RGB-only crops such as the "RGD" preprocessings, which carry depth in a colour
        channel) loads with ``depth=none``."""
        return "d" in self.channels or self.crop_center == "depth"

    @property
    def label_free(self) -> bool:
        return self.crop_center in LABEL_FREE_CENTERS

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "normalisation": NORMALISATION}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "View":
        """A view from a saved ``preprocessing`` dict; keys that are not part of a view are ignored."""
        d = dict(d or {})
        fields = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in fields}
        kw.setdefault("crop_center", LEGACY_CROP_CENTER)
        return cls(**kw)

    def replace(self, **changes) -> "View":
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------ centres
    def center(self, shape: Sequence[int], corners: np.ndarray | None = None, depth: np.ndarray | None = None,
               point: Sequence[float] | None = None, kind: str | None = None) -> Center:
        """The crop centre of kind ``kind`` (default: the view's own) for one image.

        ``gt`` is the mean of the ground-truth rectangle centres (the image
        centre when there is none); ``image``, ``point`` and ``depth`` use no
        label (:mod:`src.data.centers`).
        """
        kind = kind or self.crop_center
        if kind == "gt":
            corners = np.zeros((0, 4, 2)) if corners is None else np.asarray(corners)
            if len(corners) == 0:
                return image_center(shape)
            c = corners.reshape(-1, 4, 2).mean(1).mean(0)
            return Center(float(c[0]), float(c[1]), "gt", "the mean of the ground-truth rectangle centres")
        if kind == "image":
            return image_center(shape)
        if kind == "point":
            return point_center(point, shape)
        if kind == "depth":
            if depth is None:
                raise CenterError("crop centre 'depth' needs the depth image")
            if tuple(np.shape(depth)[:2]) != tuple(shape[:2]):
                raise CenterError(f"depth is {np.shape(depth)[1]}x{np.shape(depth)[0]} but the image is "
                                  f"{shape[1]}x{shape[0]}")
            return depth_center(depth)
        raise ConfigError(f"unknown crop centre {kind!r}; choose one of {', '.join(CROP_CENTERS)}")

    # --------------------------------------------------------- the input
    def matrix(self, center: Sequence[float], angle: float = 0.0, zoom: float = 1.0,
               size: int | None = None, mirror: bool = False, shift: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
        """Original image pixels -> view pixels (``size`` defaults to the input size).

        ``mirror`` and ``shift`` are an augmentation's per-sample jitter
        (:meth:`src.data.transforms.Augmentation.sample_jitter`): a left-right
        mirror, and the crop's centre moved by ``shift`` x the crop size."""
        return invert(self.inverse(center, angle, zoom, size, mirror, shift).numpy())

    def inverse(self, center: Sequence[float], angle: float = 0.0, zoom: float = 1.0, size: int | None = None,
                mirror: bool = False, shift: Sequence[float] = (0.0, 0.0)) -> torch.Tensor:
        """View pixels -> original image pixels, ``2 x 3`` float64 (:func:`src.grasp.view_inverse`): what the
        pixels are sampled through, here and in the exported model."""
        if zoom <= 0:
            raise ValueError(f"zoom factor must be positive, got {zoom}")
        c = torch.tensor([float(center[0]) + shift[0] * self.crop_size, float(center[1]) + shift[1] * self.crop_size],
                         dtype=torch.float64)
        return view_inverse(c, float(self.crop_size), size or self.input_size, float(angle), float(zoom), bool(mirror))

    def make(self, rgb: np.ndarray, depth: np.ndarray | None, corners: np.ndarray | None, center: Sequence[float],
             angle: float = 0.0, zoom: float = 1.0, mirror: bool = False,
             shift: Sequence[float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One network input and its rectangles.

        Returns ``(x, corners_in_view, matrix)``: ``x`` is ``C x S x S``
        float32 in ``[-1, 1]``, the corners are in view pixels, and
        ``matrix`` maps original image pixels to view pixels (invert it to go
        back). ``depth`` may be ``None`` when the view :attr:`needs_depth` not.
        """
        x, corners_v, ms = self.make_batch([rgb], [depth], [corners], [center], [(angle, zoom, mirror, shift)])
        return x[0].numpy(), corners_v[0], ms[0]

    def make_batch(self, rgbs: Sequence[np.ndarray], depths: Sequence[np.ndarray | None],
                   corners: Sequence[np.ndarray | None], centers: Sequence[Sequence[float]],
                   variants: Sequence[tuple]) -> tuple[torch.Tensor, list[np.ndarray], list[np.ndarray]]:
        """:meth:`make` for a batch of views in one call: ``variants[k]`` is ``(angle, zoom)`` or
        ``(angle, zoom, mirror, shift)``. Returns ``(x, corners_in_view, matrices)``: ``x`` a
        ``B x C x S x S`` float32 tensor, the corners and matrices as lists (the images may differ in
        size). The pixel work is :func:`src.data.viewops.make_input`, view by view."""
        needs = "d" in self.channels
        if needs and any(d is None for d in depths):
            raise ConfigError(f"depth placement {self.depth!r} needs a depth image, and none was read")
        invs = [self.inverse(c, v[0], v[1], mirror=bool(v[2]) if len(v) > 2 else False,
                             shift=v[3] if len(v) > 3 else (0.0, 0.0)) for c, v in zip(centers, variants)]
        ms = [invert(inv.numpy()) for inv in invs]
        grid, size, constant = _grid(self.input_size), self.input_size, self.border == "constant"
        x = torch.stack([viewops.make_input(_tensor(r), _tensor(d) if needs else None, inv, grid, size,
                                            self.channel_sources, constant)
                         for r, d, inv in zip(rgbs, depths, invs)])
        out = [transform_points(np.zeros((0, 4, 2)) if c is None else c, m) for c, m in zip(corners, ms)]
        return x, out, ms

    def rgb(self, rgb: np.ndarray, center: Sequence[float], angle: float = 0.0, zoom: float = 1.0,
            size: int | None = None) -> np.ndarray:
        """The RGB of a view, uint8, for drawing (same geometry and resampling as :meth:`make`)."""
        size = size or self.input_size
        planes = viewops.warp(_tensor(rgb), self.inverse(center, angle, zoom, size), size, self.border == "constant")
        return planes.round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0).contiguous().numpy()


@functools.lru_cache(maxsize=8)
def _grid(size: int) -> torch.Tensor:
    """:func:`src.data.viewops.pixel_grid`, made once per size (it is never written to)."""
    return viewops.pixel_grid(size)


def _tensor(a: np.ndarray) -> torch.Tensor:
    """A numpy image as a tensor without a copy where it can be (a read-only array, e.g. a memory map, is copied)."""
    a = np.ascontiguousarray(a)
    return torch.from_numpy(a if a.flags.writeable else a.copy())


def minmax_channels(x: np.ndarray) -> np.ndarray:
    """Eq. 4 on a numpy ``C x H x W`` array (:func:`src.data.viewops.minmax`)."""
    return viewops.minmax(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))).numpy()
