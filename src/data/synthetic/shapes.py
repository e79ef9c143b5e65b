"""The shape table: one :class:`ShapeFamily` per family of objects, and the geometry they are made of.

A family holds everything the generator knows about its objects: how often
it is drawn, how its sizes are drawn, the solid primitives it is made of
(seen from above, in the object frame, centred on its bounding box), where
positive grasps go (:class:`Site`) and where negatives go (:class:`NegSite`),
and, for boxes, where a printed patch may sit. :data:`SHAPE_TABLE` lists the
families in drawing order; :data:`SHAPES` is its keys.

Sizes are pixels at :data:`~.camera.REF_DEPTH`, heights metres above the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .camera import FOCAL, REF_DEPTH

MAX_OPEN = 150.0                   # widest gripper opening a positive may need, px at REF_DEPTH


@dataclass(frozen=True)
class Prim:
    """A solid part seen from above. ``box``: half sizes ``a, b``; ``disc``: radius ``a``;
    ``annulus``: radii ``a > b``; ``ellipse``: semi-axes ``a, b``."""

    kind: str
    cx: float
    cy: float
    a: float
    b: float = 0.0
    height: float = 0.03            # metres above the table
    profile: str = "flat"           # 'flat', 'round' (lying cylinder along x), 'dome'
    part: int = 0                   # 0 body, 1 inside of a mug, 2 handle

    def sdf(self, x, y):
        dx, dy = x - self.cx, y - self.cy
        if self.kind == "box":
            qx, qy = np.abs(dx) - self.a, np.abs(dy) - self.b
            return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
        r = np.hypot(dx, dy)
        if self.kind == "disc":
            return r - self.a
        if self.kind == "annulus":
            return np.maximum(r - self.a, self.b - r)
        k = np.sqrt((dx / self.a) ** 2 + (dy / self.b) ** 2)
        g = np.sqrt((dx / self.a ** 2) ** 2 + (dy / self.b ** 2) ** 2)
        return np.where(g > 1e-9, k * (k - 1) / np.maximum(g, 1e-9), -min(self.a, self.b))

    def heights(self, x, y):
        dx, dy = x - self.cx, y - self.cy
        if self.profile == "round":
            return self.height * (0.5 + 0.5 * np.sqrt(np.clip(1 - (dy / self.b) ** 2, 0, 1)))
        if self.profile == "dome":
            k2 = (dx / self.a) ** 2 + (dy / (self.b or self.a)) ** 2
            return self.height * (0.55 + 0.45 * np.sqrt(np.clip(1 - k2, 0, 1)))
        return np.full(np.shape(x), self.height)

    def extent(self) -> float:
        if self.kind == "box":
            return math.hypot(abs(self.cx) + self.a, abs(self.cy) + self.b)
        return math.hypot(self.cx, self.cy) + self.a


@dataclass(frozen=True)
class Site:
    """Where positives go. ``line``: centres on p..q, closing at ``theta``, part ``width``
    (times ``sqrt(1-(x/ell)^2)`` when ``ell``); ``disc``: centre p, any angle in
    ``[lo, hi]``, width = diameter; ``rim``: centre p, radius ``r``, wall ``width``,
    angles ``[lo, hi]``, closing radially."""

    kind: str
    p: tuple
    q: tuple = (0.0, 0.0)
    theta: float = 0.0
    width: float = 0.0
    r: float = 0.0
    lo: float = -math.pi
    hi: float = math.pi
    ell: float = 0.0
    weight: float = 1.0
    margin: tuple = (8.0, 28.0)     # opening = width + U(margin)


@dataclass(frozen=True)
class NegSite:
    """A negative: centre ``c``, closing angle ``theta`` (None: any), opening U(lo, hi) * extent,
    narrower than the solid it would close on (or grasping air inside a hole)."""

    c: tuple
    theta: float | None
    extent: float
    lo: float = 0.35
    hi: float = 0.8


@dataclass(frozen=True)
class Geometry:
    prims: tuple
    sites: tuple
    negs: tuple
    extent: float

    def sdf(self, x, y):
        return np.min([p.sdf(x, y) for p in self.prims], axis=0)


Parts = tuple[list[Prim], list[Site], list[NegSite]]


@dataclass(frozen=True)
class ShapeFamily:
    """One family of objects. ``dims(rng)`` draws an object's sizes (once per object);
    ``parts(dims)`` gives its primitives, grasp sites and negative sites; ``print_patch(dims, x, y)``,
    where a family has one, is the part of the top (object-frame points) a printed patch covers."""

    name: str
    probability: float              # share of objects; the table's shares sum to 1
    dims: Callable[[np.random.Generator], dict]
    parts: Callable[[dict], Parts]
    print_patch: Callable[[dict, np.ndarray, np.ndarray], np.ndarray] | None = None

    def geometry(self, dims: dict) -> Geometry:
        """Primitives and grasp sites of an object of this family, centred on its bounding box."""
        prims, sites, negs = self.parts(dims)
        return Geometry(tuple(prims), tuple(sites), tuple(negs), max(p.extent() for p in prims))


# --------------------------------------------------------------------------
# The families: sizes, then parts. Every dims() draws in a fixed order (the
# files of a seed depend on it).
# --------------------------------------------------------------------------

def _bar_dims(rng):
    u = rng.uniform
    width = u(12, 30)
    round_ = bool(rng.random() < 0.5)               # round like a marker, or flat
    return dict(length=u(90, 180), width=width, round=round_,
                height=width * REF_DEPTH / FOCAL if round_ else u(0.015, 0.05))


def _bar_parts(d) -> Parts:
    L, Wd, Hh = d["length"], d["width"], d["height"]
    prims = [Prim("box", 0, 0, L / 2, Wd / 2, Hh, "round" if d["round"] else "flat")]
    sites = [Site("line", (-L / 2 + 6, 0), (L / 2 - 6, 0), math.pi / 2, Wd)]
    negs = [NegSite((0, 0), 0.0, L, 0.3, 0.7), NegSite((0, 0), math.pi / 2, Wd, 0.35, 0.7)]
    return prims, sites, negs


def _box_dims(rng):
    u = rng.uniform
    a = u(50, 150)
    return dict(a=a, b=u(35, min(a, 110)), height=u(0.02, 0.10))


def _box_parts(d) -> Parts:
    A, B, Hh = d["a"], d["b"], d["height"]
    prims = [Prim("box", 0, 0, A / 2, B / 2, Hh)]
    sites = [Site("line", (-A / 2 + 8, 0), (A / 2 - 8, 0), math.pi / 2, B)]
    if A + 10 <= MAX_OPEN:
        sites.append(Site("line", (0, -B / 2 + 8), (0, B / 2 - 8), 0.0, A, weight=0.5))
    negs = [NegSite((0, 0), math.pi / 2, B), NegSite((0, 0), 0.0, A),
            NegSite((0, 0), math.atan2(B, A), math.hypot(A, B), 0.4, 0.85)]
    return prims, sites, negs


def _box_print_patch(d, x, y):
    return (np.abs(x) < d["a"] * 0.3) & (np.abs(y) < d["b"] * 0.3)


def _cylinder_dims(rng):
    u = rng.uniform
    return dict(radius=u(20, 55), height=u(0.04, 0.16))


def _cylinder_parts(d) -> Parts:
    R, Hh = d["radius"], d["height"]
    prims = [Prim("disc", 0, 0, R, 0, Hh)]
    sites = [Site("disc", (0, 0), width=2 * R, lo=-math.pi / 2, hi=math.pi / 2)]
    negs = [NegSite((0, 0), None, 2 * R, 0.35, 0.75)]
    return prims, sites, negs


def _mug_dims(rng):
    u = rng.uniform
    return dict(radius=u(28, 50), wall=u(7, 11), height=u(0.07, 0.12), handle_out=u(18, 32),
                handle_span=u(26, 42), handle_thick=u(6.5, 10), handle_height=u(0.6, 0.85))


def _mug_parts(d) -> Parts:
    R, wall, Hh = d["radius"], d["wall"], d["height"]
    ho, span, th = d["handle_out"], d["handle_span"], d["handle_thick"]
    hh = Hh * d["handle_height"]
    ox = -ho / 2                                       # body centre, so the bbox is centred
    prims = [Prim("annulus", ox, 0, R, R - wall, Hh),
             Prim("disc", ox, 0, R - wall + 0.5, 0, 0.012, part=1)]
    x0, x1 = ox + R - 3, ox + R + ho                   # handle: two arms and an outer bar
    prims += [Prim("box", (x0 + x1) / 2, sgn * (span / 2 - th / 2), (x1 - x0) / 2, th / 2, hh, part=2)
              for sgn in (-1, 1)]
    prims.append(Prim("box", x1 - th / 2, 0, th / 2, span / 2, hh, part=2))
    avoid = math.asin(min(1.0, (span / 2 + 6) / R))
    sites = [Site("rim", (ox, 0), r=R - wall / 2, width=wall, lo=avoid, hi=2 * math.pi - avoid,
                  weight=2.0, margin=(10.0, 22.0)),
             Site("line", (x1 - th / 2, -span / 2 + th + 2), (x1 - th / 2, span / 2 - th - 2),
                  0.0, th, margin=(6.0, 10.0))]
    if 2 * R + 10 <= MAX_OPEN:
        sites.append(Site("disc", (ox, 0), width=2 * R, lo=math.pi / 2 - 0.5, hi=math.pi / 2 + 0.5, weight=0.7))
    negs = [NegSite((ox, 0), None, 2 * (R - wall), 0.3, 0.8), NegSite((0, 0), 0.0, 2 * R + ho, 0.4, 0.8)]
    return prims, sites, negs


def _ring_dims(rng):
    u = rng.uniform
    return dict(radius=u(25, 65), wall=u(8, 16), height=u(0.015, 0.05))


def _ring_parts(d) -> Parts:
    R, wall, Hh = d["radius"], d["wall"], d["height"]
    prims = [Prim("annulus", 0, 0, R, R - wall, Hh)]
    sites = [Site("rim", (0, 0), r=R - wall / 2, width=wall, weight=2.0, margin=(10.0, 22.0))]
    if 2 * R + 10 <= MAX_OPEN:
        sites.append(Site("disc", (0, 0), width=2 * R, lo=-math.pi / 2, hi=math.pi / 2, weight=0.4))
    negs = [NegSite((0, 0), None, 2 * R, 0.3, 0.85)]
    return prims, sites, negs


def _lshape_dims(rng):
    u = rng.uniform
    return dict(width=u(14, 30), l1=u(60, 150), l2=u(50, 120), height=u(0.015, 0.05))


def _lshape_parts(d) -> Parts:
    Wd, l1, l2, Hh = d["width"], d["l1"], d["l2"], d["height"]
    ox, oy = -l1 / 2, -l2 / 2
    prims = [Prim("box", ox + l1 / 2, oy + Wd / 2, l1 / 2, Wd / 2, Hh),
             Prim("box", ox + Wd / 2, oy + l2 / 2, Wd / 2, l2 / 2, Hh)]
    sites = []
    if l1 - Wd > 16:
        sites.append(Site("line", (ox + Wd + 6, oy + Wd / 2), (ox + l1 - 6, oy + Wd / 2), math.pi / 2, Wd))
    if l2 - Wd > 16:
        sites.append(Site("line", (ox + Wd / 2, oy + Wd + 6), (ox + Wd / 2, oy + l2 - 6), 0.0, Wd))
    negs = [NegSite((ox + l1 / 2, oy + Wd / 2), 0.0, l1, 0.3, 0.7),
            NegSite((ox + Wd / 2, oy + l2 / 2), math.pi / 2, l2, 0.3, 0.7),
            NegSite((ox + Wd / 2, oy + Wd / 2), math.pi / 4, Wd * math.sqrt(2), 0.4, 0.7)]
    return prims, sites, negs


def _tshape_dims(rng):
    u = rng.uniform
    return dict(l1=u(70, 160), w1=u(14, 28), l2=u(40, 110), w2=u(14, 28), height=u(0.015, 0.05))


def _tshape_parts(d) -> Parts:
    l1, w1, l2, w2, Hh = d["l1"], d["w1"], d["l2"], d["w2"], d["height"]
    oy = -(w1 + l2) / 2
    prims = [Prim("box", 0, oy + w1 / 2, l1 / 2, w1 / 2, Hh),
             Prim("box", 0, oy + w1 + l2 / 2, w2 / 2, l2 / 2 + 1, Hh)]
    sites = []
    for sgn in (-1, 1):
        if l1 / 2 - w2 / 2 > 16:
            sites.append(Site("line", (sgn * (w2 / 2 + 6), oy + w1 / 2), (sgn * (l1 / 2 - 6), oy + w1 / 2),
                              math.pi / 2, w1, weight=0.5))
    if l2 > 16:
        sites.append(Site("line", (0, oy + w1 + 6), (0, oy + w1 + l2 - 6), 0.0, w2))
    negs = [NegSite((0, oy + w1 / 2), 0.0, l1, 0.3, 0.7), NegSite((0, oy + w1 + l2 / 2), math.pi / 2, l2, 0.3, 0.7)]
    return prims, sites, negs


def _ellipse_dims(rng):
    u = rng.uniform
    a = u(35, 95)
    return dict(a=a, b=u(18, min(0.75 * a, 50)), height=u(0.02, 0.06))


def _ellipse_parts(d) -> Parts:
    a, b, Hh = d["a"], d["b"], d["height"]
    prims = [Prim("ellipse", 0, 0, a, b, Hh, "dome")]
    sites = [Site("line", (-0.7 * a, 0), (0.7 * a, 0), math.pi / 2, 2 * b, ell=a)]
    negs = [NegSite((0, 0), 0.0, 2 * a, 0.3, 0.7), NegSite((0, 0), math.pi / 2, 2 * b, 0.35, 0.7)]
    return prims, sites, negs


SHAPE_TABLE: dict[str, ShapeFamily] = {f.name: f for f in (
    ShapeFamily("bar", 0.14, _bar_dims, _bar_parts),
    ShapeFamily("box", 0.16, _box_dims, _box_parts, print_patch=_box_print_patch),
    ShapeFamily("cylinder", 0.14, _cylinder_dims, _cylinder_parts),    # seen from above
    ShapeFamily("mug", 0.14, _mug_dims, _mug_parts),                   # with a handle
    ShapeFamily("ring", 0.10, _ring_dims, _ring_parts),
    ShapeFamily("lshape", 0.11, _lshape_dims, _lshape_parts),
    ShapeFamily("tshape", 0.09, _tshape_dims, _tshape_parts),
    ShapeFamily("ellipse", 0.12, _ellipse_dims, _ellipse_parts),
)}
SHAPES = tuple(SHAPE_TABLE)
SHAPE_P = np.array([f.probability for f in SHAPE_TABLE.values()])
