"""Data sets behind one small interface, found by name (``data.source`` in ``conf/data/``).

A source lists samples and loads, for sample ``i``: the RGB image (uint8
``H x W x 3``), the depth in metres (float32 ``H x W``), the positive
rectangles (``(N, 4, 2)`` corners in the conventions of :mod:`src.grasp`) and
an object id (or ``None``). Everything downstream (splits, preprocessing,
caches, sweeps, reports, evaluation and prediction) talks only to this
interface. Register a new one with :func:`register_source`.
"""

from __future__ import annotations

import logging
from typing import Callable, Hashable

import numpy as np

from . import cornell

log = logging.getLogger(__name__)

_SOURCES: dict[str, Callable[..., "GraspSource"]] = {}


def register_source(name: str):
    def deco(cls):
        _SOURCES[name] = cls
        return cls
    return deco


def list_sources() -> list[str]:
    return sorted(_SOURCES)


def build_source(name: str, root, **options) -> "GraspSource":
    if name not in _SOURCES:
        raise ValueError(f"unknown data.source {name!r}; registered sources: {', '.join(list_sources())}")
    return _SOURCES[name](root, **options)


class GraspSource:
    """Interface of a grasp data set. ``names`` are stable sample names, in the set's order."""

    names: list[str]

    def __len__(self) -> int:
        return len(self.names)

    def load_rgb(self, i: int) -> np.ndarray:
        raise NotImplementedError

    def load_depth(self, i: int) -> np.ndarray:
        raise NotImplementedError

    def positives(self, i: int) -> np.ndarray:
        raise NotImplementedError

    def object_id(self, i: int) -> Hashable | None:
        return None

    def files(self, i: int) -> list:
        """The files sample ``i`` is read from (for cache keys)."""
        return []


@register_source("cornell")
class CornellSource(GraspSource):
    """The Cornell Grasp Dataset (and the synthetic set, written in its format)."""

    def __init__(self, root, **_):
        self.root = root
        self.samples = cornell.discover(root)
        self.names = [s.name for s in self.samples]
        self._objects = cornell.read_object_ids(root)
        self._rects: dict[int, cornell.Rectangles] = {}

    def _rectangles(self, i: int) -> cornell.Rectangles:
        if i not in self._rects:
            self._rects[i] = cornell.read_rectangles(self.samples[i].pos)
        return self._rects[i]

    def load_rgb(self, i):
        return cornell.load_rgb(self.samples[i].rgb)

    def load_depth(self, i):
        return cornell.load_depth(self.samples[i])

    def positives(self, i):
        return self._rectangles(i).corners

    def dropped_nan(self, i) -> int:
        return self._rectangles(i).dropped_nan

    def object_id(self, i):
        return self._objects.get(self.samples[i].id)

    def files(self, i):
        s = self.samples[i]
        depth = s.depth_tiff if s.depth_tiff.is_file() else s.cloud
        return [s.pos, s.rgb, depth]
