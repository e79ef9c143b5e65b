"""The geometry tests' shared cases (``from geometry_cases import ...``): each case in numpy and in torch,
an independent corner layout, random grasps, and two rectangles worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import torch

KINDS = ("numpy", "torch")


def as_kind(a, kind, dtype=torch.float64):
    a = np.asarray(a, dtype=np.float64)
    return torch.tensor(a, dtype=dtype) if kind == "torch" else a


def to_np(a):
    return a.detach().cpu().numpy().astype(np.float64) if isinstance(a, torch.Tensor) else np.asarray(a, np.float64)


def check_kind(out, kind):
    assert isinstance(out, torch.Tensor) if kind == "torch" else isinstance(out, np.ndarray)


def corners_by_edges(x, y, phi, w, h):
    """Independent corner layout: start at p0, walk w along the opening, h along the jaws.

    The centre is (x, y); the edge p0 -> p1 points at phi (any angle, not wrapped).
    """
    u = np.stack([np.cos(phi), np.sin(phi)], -1)
    v = np.stack([-np.sin(phi), np.cos(phi)], -1)
    c = np.stack([x, y], -1)
    w = np.asarray(w)[..., None]
    h = np.asarray(h)[..., None]
    p0 = c - 0.5 * w * u - 0.5 * h * v
    p1 = p0 + w * u
    p2 = p1 + h * v
    p3 = p0 + h * v
    return np.stack([p0, p1, p2, p3], -2)


def random_grasps(rng, n, margin=1e-6):
    return np.stack([rng.uniform(0, 224, n), rng.uniform(0, 224, n),
                     rng.uniform(-math.pi / 2 + margin, math.pi / 2 - margin, n),
                     rng.uniform(5, 80, n), rng.uniform(5, 40, n)], -1)


# axis-aligned: centre = mean = ((10+50+50+10)/4, (20+20+30+30)/4) = (30, 25);
# p0->p1 = (40, 0): theta = atan2(0, 40) = 0, w = 40; p1->p2 = (0, 10): h = 10
AXIS_CORNERS = [[10, 20], [50, 20], [50, 30], [10, 30]]
AXIS_GRASP = [30, 25, 0, 40, 10]

# 30 degrees, centre (100, 50), w = 40, h = 20:
#   w/2 u = 20 (cos30, sin30) = (10 sqrt3, 10);  h/2 v = 10 (-sin30, cos30) = (-5, 5 sqrt3)
#   p0 = c - w/2 u - h/2 v = (100 - 10 sqrt3 + 5, 50 - 10 - 5 sqrt3)
#   p1 = c + w/2 u - h/2 v = (100 + 10 sqrt3 + 5, 50 + 10 - 5 sqrt3)
#   p2 = c + w/2 u + h/2 v = (100 + 10 sqrt3 - 5, 50 + 10 + 5 sqrt3)
#   p3 = c - w/2 u + h/2 v = (100 - 10 sqrt3 - 5, 50 - 10 + 5 sqrt3)
# back: p1 - p0 = (20 sqrt3, 20): atan2(20, 20 sqrt3) = atan(1/sqrt3) = 30 deg,
#       |p1 - p0| = sqrt(1200 + 400) = 40; p2 - p1 = (-10, 10 sqrt3): sqrt(100 + 300) = 20
S3 = math.sqrt(3.0)
DEG30_CORNERS = [[105 - 10 * S3, 40 - 5 * S3], [105 + 10 * S3, 60 - 5 * S3],
                 [95 + 10 * S3, 60 + 5 * S3], [95 - 10 * S3, 40 + 5 * S3]]
DEG30_GRASP = [100, 50, math.pi / 6, 40, 20]
