"""One image without its pixels: the object's pose, the table, the light and the grasp labels.

Labels are computed analytically in the object frame and mapped to the image
with :mod:`src.grasp`: positives across the graspable parts of the object's
:class:`~.shapes.Site` list, with an opening a little wider than the part;
negatives that would collide (opening narrower than the part, closing along a
long axis, :class:`~.shapes.NegSite`) or miss (off the object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...grasp import chain, grasps_to_corners, rotation, scaling, transform_points, translation, wrap_angle
from .camera import CENTRE, REF_DEPTH
from .objects import (CLOUD_EVERY, STREAM_LABEL, STREAM_VIEW, TABLE_COLOURS, ObjectSpec, geometry, object_of,
                      object_spec, stream)
from .shapes import Geometry, Site
from .textures import TEXTURE_P, TEXTURES

_NEG_COUNTS = np.array([1, 2, 3, 4, 5])
_NEG_P = np.array([0.10, 0.20, 0.35, 0.20, 0.15])                # mean 3.1 negatives per image
POSITIVES_RANGE = (1, 15)          # 1 + Poisson(4), clipped: mean about 5
_MIN_CONTRAST = 90.0               # RGB distance between a visible object and its table


def _positive(site: Site, rng: np.random.Generator) -> np.ndarray:
    """One positive grasp ``(x, y, theta, w, h)`` in the object frame."""
    jaw = rng.uniform(10, 28)
    margin = rng.uniform(*site.margin)
    if site.kind == "line":
        p, q = np.asarray(site.p), np.asarray(site.q)
        c = p + rng.uniform() * (q - p)
        # jitter across the part (along the closing direction), as a human labeller would
        c = c + np.clip(rng.normal(0, 0.8), -1.5, 1.5) * np.array([math.cos(site.theta), math.sin(site.theta)])
        width = site.width
        if site.ell:
            width *= math.sqrt(max(0.05, 1 - (c[0] / site.ell) ** 2))
        theta = site.theta
    elif site.kind == "disc":
        c = np.asarray(site.p) + np.clip(rng.normal(0, 1.0, 2), -2, 2)
        theta, width = rng.uniform(site.lo, site.hi), site.width
    else:  # rim
        phi = rng.uniform(site.lo, site.hi)
        radius = site.r + np.clip(rng.normal(0, 0.5), -1, 1)
        c = np.asarray(site.p) + radius * np.array([math.cos(phi), math.sin(phi)])
        theta, width = phi, site.width
        jaw = rng.uniform(8, 20)
    theta += rng.normal(0, 0.05)
    return np.array([c[0], c[1], wrap_angle(theta), width + margin, jaw])


def _negative(geo: Geometry, rng: np.random.Generator) -> np.ndarray:
    """One negative grasp in the object frame: colliding, or off the object."""
    if rng.random() < 0.35 or not geo.negs:
        for _ in range(20):
            psi = rng.uniform(-math.pi, math.pi)
            target = rng.uniform(6, 25)
            r = np.arange(0.0, geo.extent + 60, 1.0)
            xs, ys = r * math.cos(psi), r * math.sin(psi)
            ok = np.nonzero(geo.sdf(xs, ys) >= target)[0]
            if ok.size:
                i = ok[0]
                return np.array([xs[i], ys[i], wrap_angle(rng.uniform(-math.pi, math.pi)),
                                 rng.uniform(25, 70), rng.uniform(10, 28)])
    neg = geo.negs[int(rng.integers(len(geo.negs)))]
    theta = rng.uniform(-math.pi / 2, math.pi / 2) if neg.theta is None else neg.theta + rng.normal(0, 0.05)
    c = np.asarray(neg.c) + np.clip(rng.normal(0, 1.5, 2), -3, 3)
    return np.array([c[0], c[1], wrap_angle(theta), neg.extent * rng.uniform(neg.lo, neg.hi),
                     rng.uniform(10, 28)])


def _labels(geo: Geometry, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    weights = np.array([s.weight for s in geo.sites], dtype=float)
    n_pos = int(np.clip(1 + rng.poisson(4.0), *POSITIVES_RANGE))
    pos = [_positive(geo.sites[int(rng.choice(len(geo.sites), p=weights / weights.sum()))], rng)
           for _ in range(n_pos)]
    n_neg = int(rng.choice(_NEG_COUNTS, p=_NEG_P))
    neg = [_negative(geo, rng) for _ in range(n_neg)]
    return np.array(pos), np.array(neg)


@dataclass
class Plan:
    """Everything about one image that does not need pixels."""

    image_id: int
    object: ObjectSpec
    view: int
    geometry: Geometry
    matrix: np.ndarray              # object frame -> image, 2x3
    scale: float
    centre: tuple
    angle: float
    table_depth: float              # z of the table at the principal point, metres
    tilt: tuple                     # z change (m) from centre to the right / bottom edge
    table_name: str
    table_colour: tuple
    texture: str
    light: tuple                    # (lx, ly): direction the light comes from, on screen
    pos: np.ndarray                 # (N, 4, 2) image corners
    neg: np.ndarray                 # (M, 4, 2)

    @property
    def cloud_only(self) -> bool:
        return self.image_id % CLOUD_EVERY == 0

    @property
    def folder(self) -> str:
        return f"{self.image_id // 100:02d}"

    @property
    def background(self) -> str:
        return f"table_{self.texture}"


def _table_colour(spec: ObjectSpec, rng: np.random.Generator) -> tuple[str, tuple]:
    """The table's colour: the object's own when it is camouflaged, else one far from it."""
    if spec.camouflaged:
        return spec.colour_name, tuple(float(np.clip(c + rng.uniform(-4, 4), 0, 255)) for c in spec.colour)
    names = list(TABLE_COLOURS)
    far = [n for n in names if np.linalg.norm(np.subtract(TABLE_COLOURS[n], spec.colour)) >= _MIN_CONTRAST + 25]
    name = str(rng.choice(far or [max(names, key=lambda n: np.linalg.norm(
        np.subtract(TABLE_COLOURS[n], spec.colour)))]))
    return name, tuple(float(np.clip(c + rng.uniform(-12, 12), 0, 255)) for c in TABLE_COLOURS[name])


def plan_image(image_id: int, seed: int = 0) -> Plan:
    obj_id, view = object_of(image_id, seed)
    spec = object_spec(obj_id, seed)
    geo = geometry(spec)
    rng = stream(seed, STREAM_VIEW, image_id)
    d0 = rng.uniform(0.60, 0.75)
    tilt = (rng.uniform(-0.012, 0.012), rng.uniform(-0.010, 0.010))
    cx, cy = CENTRE[0] + rng.uniform(-60, 60), CENTRE[1] + rng.uniform(-45, 45)
    angle = rng.uniform(-math.pi, math.pi)
    texture = str(rng.choice(TEXTURES, p=TEXTURE_P))
    table_name, table_colour = _table_colour(spec, rng)
    lang = rng.uniform(-math.pi, math.pi)
    light = (math.cos(lang), math.sin(lang))
    z_here = d0 + tilt[0] * (cx - CENTRE[0]) / CENTRE[0] + tilt[1] * (cy - CENTRE[1]) / CENTRE[1]
    scale = REF_DEPTH / z_here
    m = chain(scaling(scale), rotation(angle), translation(cx, cy))
    pos, neg = _labels(geo, stream(seed, STREAM_LABEL, image_id))
    to_image = lambda g: transform_points(grasps_to_corners(g), m) if len(g) else np.zeros((0, 4, 2))
    return Plan(image_id, spec, view, geo, m, scale, (cx, cy), angle, d0, tilt, table_name, table_colour,
                texture, light, to_image(pos), to_image(neg))
