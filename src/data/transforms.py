"""Augmentation sets: the variants (rotation, zoom) a training image is seen in.

Sets are finite lists of ``(angle, zoom)`` variants (the paper's 8 rotations x
6 zooms), except ``random``, which draws a continuous angle and zoom per
sample, GG-CNN style. A variant is applied by :meth:`src.data.view.View.make`,
which moves the image and its rectangles through one matrix.

Any set can add a per-sample *jitter* on top of its variants: ``flip`` mirrors
half the views left-right (before the rotation, so with the 8 rotations it
gives every mirror image as well), and ``shift`` moves the crop's centre by up
to that fraction of the crop size along each axis (as crops placed by another
hand would be). A jittered set is drawn per sample, so the regressor's feature
cache (one feature per image and variant) does not apply to it.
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
    flip: bool = False
    shift: float = 0.0

    @property
    def discrete(self) -> bool:
        return self.variants is not None

    @property
    def jittered(self) -> bool:
        """Whether samples get a per-sample mirror or shift on top of their variant."""
        return self.flip or self.shift > 0

    def sample(self, rng: np.random.Generator) -> tuple[int, float, float]:
        """Draw one variant: ``(variant_index, angle, zoom)``; index -1 when continuous."""
        if self.variants is not None:
            k = int(rng.integers(len(self.variants)))
            return (k, *self.variants[k])
        angle = float(rng.uniform(0.0, 2 * math.pi))
        z = float(rng.uniform(*self.zoom_range))
        return -1, angle, z

    def sample_jitter(self, rng: np.random.Generator) -> tuple[bool, float, float]:
        """Draw one sample's ``(mirror, dx, dy)``, the shift as fractions of the crop size.

        Nothing is drawn from ``rng`` for a part that is off, so a set without
        jitter draws exactly what it drew before jitter existed."""
        mirror = bool(rng.random() < 0.5) if self.flip else False
        if self.shift > 0:
            dx, dy = (float(v) for v in rng.uniform(-self.shift, self.shift, size=2))
        else:
            dx = dy = 0.0
        return mirror, dx, dy


def make_augmentation(name: str, angles: Sequence[float] | None = None,
                      zooms: Sequence[float] | None = None,
                      zoom_range: Sequence[float] = (0.5, 1.0), flip: bool = False,
                      shift: float = 0.0) -> Augmentation:
    """Build an augmentation set. ``angles`` are in degrees (config-friendly); ``flip`` and
    ``shift`` add the per-sample jitter (module docstring)."""
    if not isinstance(flip, bool):
        raise ConfigError(f"augmentation.flip must be true or false, got {flip!r}")
    try:
        shift = float(shift)
    except (TypeError, ValueError):
        raise ConfigError(f"augmentation.shift must be a number, got {shift!r}") from None
    if not 0.0 <= shift < 0.5:
        raise ConfigError(f"augmentation.shift is a fraction of the crop size in [0, 0.5), got {shift}")
    if name == "random":
        lo, hi = (float(v) for v in zoom_range)
        if not 0 < lo <= hi:
            raise ConfigError(f"augmentation.zoom_range must satisfy 0 < min <= max, got {list(zoom_range)}")
        return Augmentation(name, None, (lo, hi), flip, shift)
    a = [math.radians(float(v)) for v in angles] if angles else [0.0]
    z = [float(v) for v in zooms] if zooms else [1.0]
    if any(v <= 0 for v in z):
        raise ConfigError(f"augmentation zoom factors must be positive, got {list(z)}")
    return Augmentation(name, tuple((ang, zf) for ang in a for zf in z), flip=flip, shift=shift)
