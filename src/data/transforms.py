"""Augmentation sets: the variants (rotation, zoom) a training image is seen in.

Sets are finite lists of ``(angle, zoom)`` variants (the paper's 8 rotations x
6 zooms), except ``random``, which draws a continuous angle and zoom per
sample, GG-CNN style. A variant is applied by :meth:`src.data.view.View.make`,
which moves the image and its rectangles through one matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import ConfigError

PAPER_ANGLES = tuple(k * math.pi / 4 for k in range(8))
PAPER_ZOOMS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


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
            raise ConfigError(f"augmentation.zoom_range must satisfy 0 < min <= max, got {list(zoom_range)}")
        return Augmentation(name, None, (lo, hi))
    a = [math.radians(float(v)) for v in angles] if angles else [0.0]
    z = [float(v) for v in zooms] if zooms else [1.0]
    if any(v <= 0 for v in z):
        raise ConfigError(f"augmentation zoom factors must be positive, got {list(z)}")
    return Augmentation(name, tuple((ang, zf) for ang in a for zf in z))
