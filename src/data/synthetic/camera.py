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
    """Pixel coordinates, computed once, read-only: ``u`` (column) and ``v`` (row) as full H x W frames
    and as a 1 x W row ``u_row`` and an H x 1 column ``v_col`` (a term that depends on one axis is
    computed on it and broadcast: the same numbers for a fraction of the work), and ``ray``: the
    Euclidean depth of a point per unit of z, ``sqrt(1 + ((u - cx) / f)^2 + ((v - cy) / f)^2)``."""
    if not _GRID:
        v, u = np.mgrid[0:H, 0:W].astype(np.float64)
        ray = np.sqrt(1 + ((u - CENTRE[0]) / FOCAL) ** 2 + ((v - CENTRE[1]) / FOCAL) ** 2)
        _GRID.update(u=u, v=v, ray=ray, u_row=u[:1].copy(), v_col=v[:, :1].copy())
        for a in _GRID.values():
            a.flags.writeable = False
    return _GRID
