"""Decoded images of a data set part: in memory, or decoded on access for sets larger than memory.

:func:`load_store` decodes the samples of a part once (threads: OpenCV
releases the GIL) into an :class:`ImageStore` of uint8 RGB, float16 depth
(metres), the positive rectangles and each image's crop centre. With
``in_memory=auto`` the images stay in memory unless they would take more than
half of the free memory; then they are decoded on access
(:class:`LazyImages`), the most recent few kept.
"""

from __future__ import annotations

import logging
import os
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, DataError
from .sources import GraspSource
from .view import View

log = logging.getLogger(__name__)


"""A data setting that cannot work; the message names the key."""


@dataclass
class ImageStore:
    """Decoded images of a set of samples: in memory, or decoded on access (``LazyImages``)."""

    names: list[str]
    rgb: Sequence[np.ndarray]            # uint8 H x W x 3
    depth: Sequence[np.ndarray | None]   # float16 H x W, metres; None where the view needs no depth
    positives: list[np.ndarray]          # (M_i, 4, 2) corners
    centers: Sequence[tuple[float, float]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.names)


class LazyImages:
    """Images decoded on access, the most recent ``keep`` kept: for sets larger than memory.

    ``planes(k)`` gives a read-only sequence view of plane ``k`` (0 RGB, 1 depth).
    """

    def __init__(self, decode, n: int, keep: int = 64):
        self.decode, self.n, self.keep = decode, n, keep
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def get(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        if j in self._cache:
            self._cache.move_to_end(j)
            return self._cache[j]
        item = self.decode(j)
        self._cache[j] = item
        if len(self._cache) > self.keep:
            self._cache.popitem(last=False)
        return item

    def planes(self, k: int) -> "_Plane":
        return _Plane(self, k)


class _Plane(Sequence):
    def __init__(self, lazy: LazyImages, k: int):
        self.lazy, self.k = lazy, k

    def __len__(self):
        return self.lazy.n

    def __getitem__(self, j):
        return self.lazy.get(j)[self.k]


class _LazyCenters(Sequence):
    def __init__(self, lazy: LazyImages, positives, view: View):
        self.lazy, self.positives, self.view = lazy, positives, view
        self._done: dict[int, tuple[float, float]] = {}

    def __len__(self):
        return self.lazy.n

    def __getitem__(self, j):
        if j not in self._done:
            rgb, d = self.lazy.get(j)
            self._done[j] = self.view.center(rgb.shape, self.positives[j], d).xy
        return self._done[j]


IN_MEMORY = ("auto", "true", "false")


def _available_memory() -> int:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def load_store(source: GraspSource, indices: Sequence[int], view: View, workers: int = 2,
               in_memory: str = "auto") -> ImageStore:
    """Decode ``indices`` of ``source`` once, with each image's crop centre of ``view``'s kind.

    ``in_memory=auto`` keeps every image in memory unless the set would take
    more than half of the available memory; then images are decoded on access
    (the feature cache reads each one once; online training reads from disk).
    """
    def one(i):
        rgb = source.load_rgb(i)
        if not view.needs_depth:     # RGB-only roots load; depth files are neither read nor required
            return rgb, None
        depth = source.load_depth(i)
        if rgb.shape[:2] != depth.shape[:2]:
            raise DataError(
                f"sample {source.names[i]}: RGB is {rgb.shape[1]}x{rgb.shape[0]} but depth is "
                f"{depth.shape[1]}x{depth.shape[0]}; both must have the same size")
        return rgb, depth.astype(np.float16)

    indices = list(indices)
    names = [source.names[i] for i in indices]
    pos = [source.positives(i) for i in indices]
    mode = str(in_memory).lower()
    if mode not in IN_MEMORY:
        raise ConfigError(f"data.in_memory must be one of {', '.join(IN_MEMORY)}, got {in_memory!r}")
    if mode == "auto" and indices:
        rgb0, depth0 = one(indices[0])
        need = (rgb0.nbytes + (0 if depth0 is None else depth0.nbytes)) * len(indices)
        mode = "true" if need <= _available_memory() // 2 else "false"
        if mode == "false":
            log.warning("%d images need %.1f GiB decoded, more than half the free memory: decoding on "
                        "access instead (data.in_memory=false)", len(indices), need / 2**30)
    if mode == "false":
        lazy = LazyImages(lambda j: one(indices[j]), len(indices))
        return ImageStore(names, lazy.planes(0), lazy.planes(1), pos, _LazyCenters(lazy, pos, view))
    with ThreadPoolExecutor(max(1, workers)) as pool:
        decoded = list(pool.map(one, indices))
    centers = [view.center(rgb.shape, p, d).xy for p, (rgb, d) in zip(pos, decoded)]
    return ImageStore(names, [d[0] for d in decoded], [d[1] for d in decoded], pos, centers)
