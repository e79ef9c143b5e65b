"""The synthetic camera: image size, pinhole model, the depth sensor's constants, the pixel grid."""

from __future__ import annotations

import numpy as np

from ..cornell import IMAGE_SHAPE

H, W = IMAGE_SHAPE                 # 480 rows, 640 columns
FOCAL = 525.0                      # pinhole focal length, pixels
CENTRE = (320.0, 240.0)            # principal point (x, y)
REF_DEPTH = 0.70                   # object sizes are given in pixels at this depth
BASELINE = 0.075                   # projector-camera baseline (m), for the IR shadow
DISPARITY_K = 350.0                # depth quantisation: step = z^2 / K (1.4 mm at 0.7 m)

_GRID: dict[str, np.ndarray] = {}


def pixel_grid() -> dict[str, np.ndarray]:
    """Full-frame ``u`` (column) and ``v`` (row) coordinates, and ``ray``: the Euclidean depth of a
    point per unit of z, ``sqrt(1 + ((u - cx) / f)^2 + ((v - cy) / f)^2)``. Computed once, read-only."""
    if not _GRID:
        v, u = np.mgrid[0:H, 0:W].astype(np.float64)
        ray = np.sqrt(1 + ((u - CENTRE[0]) / FOCAL) ** 2 + ((v - CENTRE[1]) / FOCAL) ** 2)
        for a in (u, v, ray):
            a.flags.writeable = False
        _GRID.update(u=u, v=v, ray=ray)
    return _GRID
