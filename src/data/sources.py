"""Data sets behind one small interface, found by name (``data.source`` in ``conf/data/``).

A source lists samples and loads, for sample ``i``: the RGB image (uint8
``H x W x 3``), the depth in metres (float32 ``H x W``), the positive
rectangles (``(N, 4, 2)`` corners in the conventions of :mod:`src.grasp`) and
an object id (or ``None``). Everything downstream (splits, preprocessing,
caches, sweeps, reports, evaluation and prediction) talks only to this
interface.

``data.source`` is either a registered name (``cornell``, ``jacquard``,
``synthetic``, ``synthetic_jacquard``; see :func:`src.data.registry.list_sources`;
register one with :func:`register_source`) or the dotted import path of a
:class:`GraspSource` subclass, ``package.module.ClassName``, so a data set can
live outside ``src/`` (see ``examples/my_lab_dataset.py``).
The source is built as ``cls(root, **data.source_options)`` by
:func:`src.data.registry.build_source`.
"""

from __future__ import annotations

import logging
from typing import Hashable

import numpy as np

from . import cornell, jacquard
from ..errors import ConfigError
from ..utils import Registry

log = logging.getLogger(__name__)

#: registered name -> GraspSource subclass (looked up by :mod:`src.data.registry`, which imports every
#: module that registers one)
SOURCES: Registry = Registry("data source")


class SourceError(ConfigError):
    """A ``data.source`` / ``data.source_options`` that cannot be built; the message says why."""


def register_source(name: str):
    """Decorator: make a :class:`GraspSource` subclass available as ``data.source=<name>``."""
    return SOURCES.register(name)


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
        self.hole_pixels: dict[int, tuple[int, int]] = {}     # sample -> (hole pixels, pixels) of its depth

    def _rectangles(self, i: int) -> cornell.Rectangles:
        if i not in self._rects:
            self._rects[i] = cornell.read_rectangles(self.samples[i].pos, cornell.png_size(self.samples[i].rgb))
        return self._rects[i]

    def load_rgb(self, i):
        return cornell.load_rgb(self.samples[i].rgb)

    def load_depth(self, i):
        depth, holes = cornell.load_depth_holes(self.samples[i])
        self.hole_pixels[i] = (holes, depth.size)      # the data summary counts them
        return depth

    def positives(self, i):
        return self._rectangles(i).corners

    def dropped_nan(self, i) -> int:
        return self._rectangles(i).dropped_nan

    def dropped_counts(self, i) -> dict[str, int]:
        """The rectangles of sample ``i`` dropped on reading, by reason (the data summary counts them)."""
        r = self._rectangles(i)
        return {"with NaN coordinates": r.dropped_nan, "degenerate (no area, or corners that cross)":
                r.dropped_degenerate, "centred outside the image": r.dropped_outside}

    def object_id(self, i):
        return self._objects.get(self.samples[i].id)

    def files(self, i):
        s = self.samples[i]
        depth = s.depth_tiff if s.depth_tiff.is_file() else s.cloud
        # an RGB-only root (crops with depth in a colour channel) has no depth file: it is not part of the key
        return [s.pos, s.rgb] + ([depth] if depth.is_file() else [])


@register_source("jacquard")
class JacquardSource(GraspSource):
    """The Jacquard Grasp Dataset (and the synthetic set written in its layout); see :mod:`src.data.jacquard`.

    ``depth_kind``: ``perfect`` (the rendered depth, default) or ``stereo``
    (the simulated stereo reconstruction, noisier). Object id: the object
    folder's hash, so ``data.split=object`` keeps every view of an object on
    one side.
    """

    def __init__(self, root, depth_kind: str = "perfect"):
        if depth_kind not in jacquard.DEPTH_KINDS:
            raise SourceError(f"unknown data.source_options.depth_kind {depth_kind!r} for the Jacquard source; "
                              f"choose one of {', '.join(jacquard.DEPTH_KINDS)}")
        self.root, self.depth_kind = root, depth_kind
        self.samples = jacquard.discover(root)
        self.names = [s.name for s in self.samples]
        self._grasps: dict[int, jacquard.Grasps] = {}

    def _read(self, i: int) -> jacquard.Grasps:
        if i not in self._grasps:
            self._grasps[i] = jacquard.read_grasps(self.samples[i].grasps)
        return self._grasps[i]

    def load_rgb(self, i):
        return cornell.load_rgb(self.samples[i].rgb)

    def load_depth(self, i):
        return jacquard.load_depth(self.samples[i].depth(self.depth_kind))

    def load_mask(self, i) -> np.ndarray:
        return jacquard.load_mask(self.samples[i].mask)

    def grasps(self, i) -> np.ndarray:
        """The positives as ``(N, 5)`` grasps (project convention)."""
        return self._read(i).grasps

    def positives(self, i):
        return self._read(i).corners

    def dropped_nan(self, i) -> int:
        return self._read(i).dropped_nan

    def object_id(self, i):
        return self.samples[i].object

    def files(self, i):
        s = self.samples[i]
        return [s.grasps, s.rgb, s.depth(self.depth_kind)]
