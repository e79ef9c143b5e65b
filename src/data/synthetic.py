"""The embedded default data set: synthetic tabletop scenes in the Cornell layout.

``python -m src.data.synthetic --out DIR --images 885 --seed 0`` writes a
folder that :mod:`src.data.cornell` reads exactly like the real Cornell Grasp
Dataset: ``01/`` .. ``NN/`` folders of up to 100 ids (folder ``k`` holds ids
``k*100 .. k*100+99``, the first id is 100), and per sample

* ``pcdNNNNr.png``: 640 x 480 RGB;
* ``pcdNNNNcpos.txt`` / ``pcdNNNNcneg.txt``: grasp rectangles (Cornell format);
* ``pcdNNNNd.tiff``: float32 depth in metres, holes already inpainted (what
  ``src.data.prepare`` makes of a point cloud) -- or, for every
  :data:`CLOUD_EVERY`-th id, *only* the point cloud ``pcdNNNN.txt`` (PCD v0.7
  ASCII, millimetres, holes are absent points), so the reader's point-cloud
  path is exercised;
* ``z.txt`` at the root: one ``image_id object_id description background``
  line per positive rectangle.

Scenes
------
One labelled object per image, near the image centre (within +-60 px) and in
a random in-plane rotation, on a textured table (wood grain, granite-like
noise or plain, with a lighting gradient and a soft shadow). An object has a
fixed shape, size and colour and is seen in several views (1 to 6, mean
about 3.65, like Cornell's 885 images of 240 objects). Shapes: bars (flat
or round like a marker), boxes, cylinders seen from above, mugs with a
handle, rings, L-shapes, T-shapes and ellipses, 40 to about 210 px across.

Exactly one object in every :data:`CAMOUFLAGE_BLOCK` (20 %) is *camouflaged*:
its top carries the table's own texture and colour and casts no shadow, so it
is nearly invisible in RGB but stands out in depth -- the case where depth
input must help.

Labels are computed analytically in the object frame and mapped to the image
with :mod:`src.grasp`: positives (1 to 15, mean about 5) across graspable
parts -- across a bar or box at several places, across a disc at any angle,
across the wall of a mug or ring, across a mug's handle, across each arm of an
L or T -- with an opening a little wider than the part; negatives (1 to 5,
mean about 3) that would collide (opening narrower than the part, closing
along a long axis) or miss (off the object, in a ring's hole).

Depth follows a pinhole camera (:data:`FOCAL` px, centre :data:`CENTRE`): a
table plane 0.60-0.75 m away with a slight tilt, objects 1.5-16 cm tall,
Kinect-like noise (about 1.1-1.7 mm, growing with depth squared) and disparity
quantisation, and missing-depth holes (blobs, the projector's shadow beside
tall edges, drop-outs along object edges). Depth is the Euclidean distance of
the 3-D point, the value :func:`src.data.cornell.read_pcd_depth` computes.

Everything is deterministic: each object draws from a generator seeded by
``(seed, object_id)`` and each image from ``(seed, image_id)``, so the first
``N`` images of a bigger set are byte-identical to a set of ``N`` images.

Jacquard layout
---------------
``--format jacquard`` writes the same scenes in the Jacquard Grasp Dataset's
layout (:mod:`src.data.jacquard`): the central 400 x 400 square of each
scene, resampled to 1024 x 1024 (:func:`jacquard_matrix`), in
``Jacquard_Dataset_N/<hash>/`` folders (:data:`JACQUARD_PART_OBJECTS` objects
per part, ``<hash>`` a digest of ``(seed, object_id)``, view ``k`` the
object's view index), per view ``k_<hash>_RGB.png``,
``k_<hash>_perfect_depth.tiff`` (the noise-free depth),
``k_<hash>_stereo_depth.tiff`` (the Kinect-like measurement plus smooth
stereo-matching error, holes as 0), ``k_<hash>_mask.png`` and
``k_<hash>_grasps.txt``: every positive once per jaw size in
:data:`JAW_FACTORS`, with theta in degrees in Jacquard's sign
(:func:`src.data.jacquard.theta_to_jacquard`). Jacquard has no negatives
and no ``z.txt`` (the object is the folder).
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import math
import os
import shutil
import sys
import time
import uuid
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np

from ..errors import RectgraspError
from ..grasp import (chain, corners_to_grasps, grasps_to_corners, invert, rotation, scaling, transform_points,
                     translation, warp_image, wrap_angle)
from ..utils import atomic_write_bytes, atomic_write_json, file_lock
from . import jacquard
from .cornell import IMAGE_SHAPE, inpaint_depth, write_depth_tiff, write_pcd, write_rectangles

GENERATOR = "rectgrasp.synthetic"
GENERATOR_VERSION = 1
METADATA = "synthetic.json"

H, W = IMAGE_SHAPE                 # 480 rows, 640 columns
FOCAL = 525.0                      # pinhole focal length, pixels
CENTRE = (320.0, 240.0)            # principal point (x, y)
FIRST_ID = 100                     # Cornell's first image id
MAX_IMAGES = 9900                  # ids stay four digits (0100 .. 9999)
CLOUD_EVERY = 10                   # ids divisible by this have only the point cloud
CAMOUFLAGE_BLOCK = 5               # one object in every 5 is camouflaged (20 %)
REF_DEPTH = 0.70                   # object sizes are given in pixels at this depth
MAX_OPEN = 150.0                   # widest gripper opening a positive may need, px at REF_DEPTH
BASELINE = 0.075                   # projector-camera baseline (m), for the IR shadow
DISPARITY_K = 350.0                # depth quantisation: step = z^2 / K (1.4 mm at 0.7 m)

SHAPES = ("bar", "box", "cylinder", "mug", "ring", "lshape", "tshape", "ellipse")
_SHAPE_P = np.array([0.14, 0.16, 0.14, 0.14, 0.10, 0.11, 0.09, 0.12])
_VIEWS = np.array([1, 2, 3, 4, 5, 6])
_VIEWS_P = np.array([0.05, 0.15, 0.25, 0.30, 0.15, 0.10])        # mean 3.65 views per object
_NEG_COUNTS = np.array([1, 2, 3, 4, 5])
_NEG_P = np.array([0.10, 0.20, 0.35, 0.20, 0.15])                # mean 3.1 negatives per image
POSITIVES_RANGE = (1, 15)          # 1 + Poisson(4), clipped: mean about 5

OBJECT_COLOURS = {
    "red": (200, 35, 35), "orange": (235, 125, 30), "yellow": (232, 200, 45),
    "green": (50, 160, 60), "blue": (40, 80, 200), "cyan": (40, 180, 205),
    "purple": (130, 50, 160), "pink": (232, 120, 170), "black": (35, 35, 38),
    "white": (240, 240, 236), "grey": (125, 125, 128), "brown": (120, 70, 35),
    "navy": (30, 40, 105), "teal": (20, 120, 120), "lime": (160, 212, 60),
    "maroon": (120, 25, 42),
}
TABLE_COLOURS = {
    "lightwood": (196, 154, 108), "darkwood": (124, 82, 50), "white": (226, 224, 218),
    "grey": (150, 150, 146), "beige": (210, 196, 166), "bluegrey": (118, 134, 152),
    "green": (98, 130, 102), "charcoal": (64, 62, 60),
}
TEXTURES = ("wood", "granite", "plain")
_MIN_CONTRAST = 90.0               # RGB distance between a visible object and its table

# stream ids for the seeded generators
_K_OBJECT, _K_VIEWS, _K_CAMO, _K_VIEW, _K_LABEL, _K_RENDER = 1, 2, 3, 4, 5, 6
_K_STEREO = 7

FORMATS = ("cornell", "jacquard")  # layouts the generator writes
JACQUARD_SIZE = jacquard.IMAGE_SHAPE[0]   # 1024: Jacquard images are square
JACQUARD_CROP = 400                # the central 400 x 400 square of a scene becomes a Jacquard view
JAW_FACTORS = (0.5, 1.0, 1.5)      # each positive is listed with these multiples of its jaw size
JACQUARD_PART_OBJECTS = 100        # objects per Jacquard_Dataset_N/ part folder
STEREO_NOISE = 0.002               # extra stereo-matching error (m, smooth), on top of the Kinect-like noise


def _rng(seed: int, kind: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), kind, int(index)]))


# --------------------------------------------------------------------------
# Objects: shape, size, colour; which images show which object
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class ObjectSpec:
    """One physical object: fixed for all its views."""

    id: int
    shape: str
    dims: dict                      # sizes in px at REF_DEPTH, heights in metres
    colour: tuple                   # RGB 0-255 (the table colour for a camouflaged object)
    colour_name: str
    camouflaged: bool
    glossy: float                   # specular strength
    print_colour: tuple | None      # a printed patch on a box's top

    @property
    def description(self) -> str:
        return f"{self.shape}_{'camouflaged' if self.camouflaged else self.colour_name}"


_ASSIGNMENT: dict[int, list[tuple[int, int]]] = {}


def object_of(image_id: int, seed: int = 0) -> tuple[int, int]:
    """``(object_id, view_index)`` of an image; independent of how many images a set has."""
    index = int(image_id) - FIRST_ID
    if not 0 <= index < MAX_IMAGES:
        raise ValueError(f"image id {image_id} is outside {FIRST_ID} .. {FIRST_ID + MAX_IMAGES - 1}")
    table = _ASSIGNMENT.setdefault(int(seed), [])
    obj = table[-1][0] + 1 if table else 0
    while len(table) <= index:
        views = int(_rng(seed, _K_VIEWS, obj).choice(_VIEWS, p=_VIEWS_P))
        table.extend((obj, v) for v in range(views))
        obj += 1
    return table[index]


def is_camouflaged(object_id: int, seed: int = 0) -> bool:
    """Exactly one object of every block of :data:`CAMOUFLAGE_BLOCK` consecutive ids."""
    block = object_id // CAMOUFLAGE_BLOCK
    return object_id % CAMOUFLAGE_BLOCK == int(_rng(seed, _K_CAMO, block).integers(CAMOUFLAGE_BLOCK))


def object_spec(object_id: int, seed: int = 0) -> ObjectSpec:
    rng = _rng(seed, _K_OBJECT, object_id)
    shape = str(rng.choice(SHAPES, p=_SHAPE_P))
    u = rng.uniform
    if shape == "bar":
        width = u(12, 30)
        round_ = bool(rng.random() < 0.5)
        dims = dict(length=u(90, 180), width=width, round=round_,
                    height=width * REF_DEPTH / FOCAL if round_ else u(0.015, 0.05))
    elif shape == "box":
        a = u(50, 150)
        dims = dict(a=a, b=u(35, min(a, 110)), height=u(0.02, 0.10))
    elif shape == "cylinder":
        dims = dict(radius=u(20, 55), height=u(0.04, 0.16))
    elif shape == "mug":
        dims = dict(radius=u(28, 50), wall=u(7, 11), height=u(0.07, 0.12), handle_out=u(18, 32),
                    handle_span=u(26, 42), handle_thick=u(6.5, 10), handle_height=u(0.6, 0.85))
    elif shape == "ring":
        dims = dict(radius=u(25, 65), wall=u(8, 16), height=u(0.015, 0.05))
    elif shape == "lshape":
        dims = dict(width=u(14, 30), l1=u(60, 150), l2=u(50, 120), height=u(0.015, 0.05))
    elif shape == "tshape":
        dims = dict(l1=u(70, 160), w1=u(14, 28), l2=u(40, 110), w2=u(14, 28), height=u(0.015, 0.05))
    else:  # ellipse
        a = u(35, 95)
        dims = dict(a=a, b=u(18, min(0.75 * a, 50)), height=u(0.02, 0.06))
    camo = is_camouflaged(object_id, seed)
    palette = TABLE_COLOURS if camo else OBJECT_COLOURS
    name = str(rng.choice(list(palette)))
    colour = tuple(float(np.clip(c + rng.uniform(-18, 18), 0, 255)) for c in palette[name])
    glossy = float(rng.uniform(0.0, 0.35)) if rng.random() < 0.5 else 0.0
    print_colour = None
    if shape == "box" and not camo and rng.random() < 0.5:
        other = str(rng.choice([k for k in OBJECT_COLOURS if k != name]))
        print_colour = tuple(float(c) for c in OBJECT_COLOURS[other])
    return ObjectSpec(object_id, shape, {k: (float(v) if not isinstance(v, bool) else v)
                                         for k, v in dims.items()},
                      colour, name, camo, glossy, print_colour)


# --------------------------------------------------------------------------
# Geometry in the object frame: primitives, grasp sites
# --------------------------------------------------------------------------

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


def geometry(spec: ObjectSpec) -> Geometry:
    """Primitives and grasp sites of an object, centred on its bounding box."""
    d, s = spec.dims, spec.shape
    prims: list[Prim] = []
    sites: list[Site] = []
    negs: list[NegSite] = []
    if s == "bar":
        L, Wd, Hh = d["length"], d["width"], d["height"]
        prims.append(Prim("box", 0, 0, L / 2, Wd / 2, Hh, "round" if d["round"] else "flat"))
        sites.append(Site("line", (-L / 2 + 6, 0), (L / 2 - 6, 0), math.pi / 2, Wd))
        negs += [NegSite((0, 0), 0.0, L, 0.3, 0.7), NegSite((0, 0), math.pi / 2, Wd, 0.35, 0.7)]
    elif s == "box":
        A, B, Hh = d["a"], d["b"], d["height"]
        prims.append(Prim("box", 0, 0, A / 2, B / 2, Hh))
        sites.append(Site("line", (-A / 2 + 8, 0), (A / 2 - 8, 0), math.pi / 2, B))
        if A + 10 <= MAX_OPEN:
            sites.append(Site("line", (0, -B / 2 + 8), (0, B / 2 - 8), 0.0, A, weight=0.5))
        negs += [NegSite((0, 0), math.pi / 2, B), NegSite((0, 0), 0.0, A),
                 NegSite((0, 0), math.atan2(B, A), math.hypot(A, B), 0.4, 0.85)]
    elif s == "cylinder":
        R, Hh = d["radius"], d["height"]
        prims.append(Prim("disc", 0, 0, R, 0, Hh))
        sites.append(Site("disc", (0, 0), width=2 * R, lo=-math.pi / 2, hi=math.pi / 2))
        negs.append(NegSite((0, 0), None, 2 * R, 0.35, 0.75))
    elif s == "mug":
        R, wall, Hh = d["radius"], d["wall"], d["height"]
        ho, span, th = d["handle_out"], d["handle_span"], d["handle_thick"]
        hh = Hh * d["handle_height"]
        ox = -ho / 2                                       # body centre, so the bbox is centred
        prims += [Prim("annulus", ox, 0, R, R - wall, Hh),
                  Prim("disc", ox, 0, R - wall + 0.5, 0, 0.012, part=1)]
        x0, x1 = ox + R - 3, ox + R + ho                   # handle: two arms and an outer bar
        prims += [Prim("box", (x0 + x1) / 2, sgn * (span / 2 - th / 2), (x1 - x0) / 2, th / 2, hh, part=2)
                  for sgn in (-1, 1)]
        prims.append(Prim("box", x1 - th / 2, 0, th / 2, span / 2, hh, part=2))
        avoid = math.asin(min(1.0, (span / 2 + 6) / R))
        sites.append(Site("rim", (ox, 0), r=R - wall / 2, width=wall, lo=avoid, hi=2 * math.pi - avoid,
                          weight=2.0, margin=(10.0, 22.0)))
        sites.append(Site("line", (x1 - th / 2, -span / 2 + th + 2), (x1 - th / 2, span / 2 - th - 2),
                          0.0, th, margin=(6.0, 10.0)))
        if 2 * R + 10 <= MAX_OPEN:
            sites.append(Site("disc", (ox, 0), width=2 * R, lo=math.pi / 2 - 0.5, hi=math.pi / 2 + 0.5,
                              weight=0.7))
        negs += [NegSite((ox, 0), None, 2 * (R - wall), 0.3, 0.8), NegSite((0, 0), 0.0, 2 * R + ho, 0.4, 0.8)]
    elif s == "ring":
        R, wall, Hh = d["radius"], d["wall"], d["height"]
        prims.append(Prim("annulus", 0, 0, R, R - wall, Hh))
        sites.append(Site("rim", (0, 0), r=R - wall / 2, width=wall, weight=2.0, margin=(10.0, 22.0)))
        if 2 * R + 10 <= MAX_OPEN:
            sites.append(Site("disc", (0, 0), width=2 * R, lo=-math.pi / 2, hi=math.pi / 2, weight=0.4))
        negs.append(NegSite((0, 0), None, 2 * R, 0.3, 0.85))
    elif s == "lshape":
        Wd, l1, l2, Hh = d["width"], d["l1"], d["l2"], d["height"]
        ox, oy = -l1 / 2, -l2 / 2
        prims += [Prim("box", ox + l1 / 2, oy + Wd / 2, l1 / 2, Wd / 2, Hh),
                  Prim("box", ox + Wd / 2, oy + l2 / 2, Wd / 2, l2 / 2, Hh)]
        if l1 - Wd > 16:
            sites.append(Site("line", (ox + Wd + 6, oy + Wd / 2), (ox + l1 - 6, oy + Wd / 2), math.pi / 2, Wd))
        if l2 - Wd > 16:
            sites.append(Site("line", (ox + Wd / 2, oy + Wd + 6), (ox + Wd / 2, oy + l2 - 6), 0.0, Wd))
        negs += [NegSite((ox + l1 / 2, oy + Wd / 2), 0.0, l1, 0.3, 0.7),
                 NegSite((ox + Wd / 2, oy + l2 / 2), math.pi / 2, l2, 0.3, 0.7),
                 NegSite((ox + Wd / 2, oy + Wd / 2), math.pi / 4, Wd * math.sqrt(2), 0.4, 0.7)]
    elif s == "tshape":
        l1, w1, l2, w2, Hh = d["l1"], d["w1"], d["l2"], d["w2"], d["height"]
        oy = -(w1 + l2) / 2
        prims += [Prim("box", 0, oy + w1 / 2, l1 / 2, w1 / 2, Hh),
                  Prim("box", 0, oy + w1 + l2 / 2, w2 / 2, l2 / 2 + 1, Hh)]
        for sgn in (-1, 1):
            if l1 / 2 - w2 / 2 > 16:
                sites.append(Site("line", (sgn * (w2 / 2 + 6), oy + w1 / 2), (sgn * (l1 / 2 - 6), oy + w1 / 2),
                                  math.pi / 2, w1, weight=0.5))
        if l2 > 16:
            sites.append(Site("line", (0, oy + w1 + 6), (0, oy + w1 + l2 - 6), 0.0, w2))
        negs += [NegSite((0, oy + w1 / 2), 0.0, l1, 0.3, 0.7),
                 NegSite((0, oy + w1 + l2 / 2), math.pi / 2, l2, 0.3, 0.7)]
    else:  # ellipse
        a, b, Hh = d["a"], d["b"], d["height"]
        prims.append(Prim("ellipse", 0, 0, a, b, Hh, "dome"))
        sites.append(Site("line", (-0.7 * a, 0), (0.7 * a, 0), math.pi / 2, 2 * b, ell=a))
        negs += [NegSite((0, 0), 0.0, 2 * a, 0.3, 0.7), NegSite((0, 0), math.pi / 2, 2 * b, 0.35, 0.7)]
    return Geometry(tuple(prims), tuple(sites), tuple(negs), max(p.extent() for p in prims))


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
        c = np.asarray(site.p) + (site.r + np.clip(rng.normal(0, 0.5), -1, 1)) * np.array([math.cos(phi), math.sin(phi)])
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


# --------------------------------------------------------------------------
# One image: its plan (pose, table, labels) and its rendering
# --------------------------------------------------------------------------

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


def plan_image(image_id: int, seed: int = 0) -> Plan:
    obj_id, view = object_of(image_id, seed)
    spec = object_spec(obj_id, seed)
    geo = geometry(spec)
    rng = _rng(seed, _K_VIEW, image_id)
    d0 = rng.uniform(0.60, 0.75)
    tilt = (rng.uniform(-0.012, 0.012), rng.uniform(-0.010, 0.010))
    cx, cy = CENTRE[0] + rng.uniform(-60, 60), CENTRE[1] + rng.uniform(-45, 45)
    angle = rng.uniform(-math.pi, math.pi)
    texture = str(rng.choice(TEXTURES, p=[0.4, 0.35, 0.25]))
    if spec.camouflaged:
        table_name = spec.colour_name
        table_colour = tuple(float(np.clip(c + rng.uniform(-4, 4), 0, 255)) for c in spec.colour)
    else:
        names = list(TABLE_COLOURS)
        far = [n for n in names
               if np.linalg.norm(np.subtract(TABLE_COLOURS[n], spec.colour)) >= _MIN_CONTRAST + 25]
        table_name = str(rng.choice(far or [max(names, key=lambda n: np.linalg.norm(
            np.subtract(TABLE_COLOURS[n], spec.colour)))]))
        table_colour = tuple(float(np.clip(c + rng.uniform(-12, 12), 0, 255)) for c in TABLE_COLOURS[table_name])
    lang = rng.uniform(-math.pi, math.pi)
    light = (math.cos(lang), math.sin(lang))
    z_here = d0 + tilt[0] * (cx - CENTRE[0]) / CENTRE[0] + tilt[1] * (cy - CENTRE[1]) / CENTRE[1]
    scale = REF_DEPTH / z_here
    m = chain(scaling(scale), rotation(angle), translation(cx, cy))
    pos, neg = _labels(geo, _rng(seed, _K_LABEL, image_id))
    to_image = lambda g: transform_points(grasps_to_corners(g), m) if len(g) else np.zeros((0, 4, 2))
    return Plan(image_id, spec, view, geo, m, scale, (cx, cy), angle, d0, tilt, table_name, table_colour,
                texture, light, to_image(pos), to_image(neg))


_GRID: dict[str, np.ndarray] = {}


def _grid() -> dict[str, np.ndarray]:
    if not _GRID:
        v, u = np.mgrid[0:H, 0:W].astype(np.float64)
        _GRID.update(u=u, v=v, ray=np.sqrt(1 + ((u - CENTRE[0]) / FOCAL) ** 2 + ((v - CENTRE[1]) / FOCAL) ** 2))
    return _GRID


def _smooth_noise(rng: np.random.Generator, shape: tuple, cell: float) -> np.ndarray:
    """Band-limited noise with unit standard deviation and feature size ``cell`` px."""
    h, w = shape
    gh, gw = int(h / cell) + 3, int(w / cell) + 3
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    fine = cv2.resize(coarse, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)[:h, :w]
    return (fine - fine.mean()) / (fine.std() + 1e-6)


def _table_texture(plan: Plan, rng: np.random.Generator) -> np.ndarray:
    """The table's RGB (float, before lighting), H x W x 3."""
    g = _grid()
    base = np.asarray(plan.table_colour, dtype=np.float32)
    tint = np.ones(3, dtype=np.float32)
    if plan.texture == "wood":
        phi = rng.uniform(-math.pi, math.pi)
        t = g["u"] * math.cos(phi) + g["v"] * math.sin(phi)
        warp = _smooth_noise(rng, (H, W), rng.uniform(90, 160))
        period = rng.uniform(18, 40)
        rings = np.sin(2 * math.pi * (t / period + 0.35 * warp)).astype(np.float32)
        lut = cv2.GaussianBlur(rng.standard_normal((1, 1600)).astype(np.float32), (0, 0), 1.2).ravel()
        lut /= lut.std() + 1e-6
        streak = lut[np.clip((t + 4 * warp + 800).astype(np.int64), 0, 1599)]
        tex = 0.55 * rings + 0.45 * streak + 0.25 * _smooth_noise(rng, (H, W), 6)
        amp = rng.uniform(0.05, 0.11)
        tint = np.array([1.0, 1.08, 1.2], dtype=np.float32)
    elif plan.texture == "granite":
        tex = (0.5 * _smooth_noise(rng, (H, W), rng.uniform(40, 80)) + 0.35 * _smooth_noise(rng, (H, W), 10)
               + 0.35 * _smooth_noise(rng, (H, W), 2.5))
        amp = rng.uniform(0.05, 0.10)
    else:
        tex = 0.6 * _smooth_noise(rng, (H, W), 120) + 0.3 * _smooth_noise(rng, (H, W), 2)
        amp = rng.uniform(0.02, 0.05)
    return base * (1 + amp * tex[..., None] * tint)


def _lighting(plan: Plan, rng: np.random.Generator) -> np.ndarray:
    g = _grid()
    lx, ly = plan.light
    strength = rng.uniform(0.06, 0.16)
    grad = strength * (lx * (g["u"] - CENTRE[0]) / CENTRE[0] + ly * (g["v"] - CENTRE[1]) / CENTRE[1]) * -1
    r2 = ((g["u"] - CENTRE[0]) / CENTRE[0]) ** 2 + ((g["v"] - CENTRE[1]) / CENTRE[1]) ** 2
    return (rng.uniform(0.92, 1.05) + grad - rng.uniform(0.0, 0.08) * r2).astype(np.float32)


@dataclass
class Scene:
    """A rendered image: what the files hold, and the ground truth behind them."""

    plan: Plan
    rgb: np.ndarray                 # H x W x 3 uint8, RGB
    depth: np.ndarray               # H x W float32 metres, holes inpainted (the tiff)
    depth_raw: np.ndarray           # measured depth, 0 at holes
    holes: np.ndarray               # bool
    depth_clean: np.ndarray         # noise-free Euclidean depth
    table_depth: np.ndarray         # Euclidean depth of the bare table
    mask: np.ndarray                # bool, object footprint (anything above the table)
    z: np.ndarray                   # measured z (m) along the optical axis, 0 at holes


def render(image_id: int, seed: int = 0) -> Scene:
    """Render one image (RGB, depth, holes) from its plan."""
    plan = plan_image(image_id, seed)
    rng = _rng(seed, _K_RENDER, image_id)
    g = _grid()
    d0, (tx, ty) = plan.table_depth, plan.tilt
    z_table = d0 + tx * (g["u"] - CENTRE[0]) / CENTRE[0] + ty * (g["v"] - CENTRE[1]) / CENTRE[1]

    # ---- object geometry inside a region of interest
    s = plan.scale
    reach = plan.geometry.extent * s + 20
    cx, cy = plan.centre
    x0, x1 = max(0, int(cx - reach)), min(W, int(cx + reach) + 1)
    y0, y1 = max(0, int(cy - reach)), min(H, int(cy + reach) + 1)
    roi = (slice(y0, y1), slice(x0, x1))
    pix = np.stack([g["u"][roi], g["v"][roi]], -1)
    ob = transform_points(pix, invert(plan.matrix))
    ox, oy = ob[..., 0], ob[..., 1]
    sds = np.array([p.sdf(ox, oy) for p in plan.geometry.prims])
    hts = np.array([np.where(sd <= 0, p.heights(ox, oy), 0.0) for p, sd in zip(plan.geometry.prims, sds)])
    sd = sds.min(0) * s                                  # signed distance in image pixels
    height = hts.max(0)
    part = np.array([p.part for p in plan.geometry.prims])[hts.argmax(0)]
    inside = sd <= 0
    alpha = np.clip(0.5 - sd, 0, 1).astype(np.float32)

    height_full = np.zeros((H, W))
    height_full[roi] = height
    mask = np.zeros((H, W), bool)
    mask[roi] = inside & (height > 0.004)

    # ---- depth: z along the optical axis, noise, disparity quantisation, Euclidean distance
    z = z_table - height_full
    ray = g["ray"]
    depth_clean = (z * ray).astype(np.float32)
    sigma = 0.0015 * (z / REF_DEPTH) ** 2
    zn = z + rng.standard_normal((H, W)) * sigma
    zq = DISPARITY_K / np.round(DISPARITY_K / zn)

    holes = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.integers(2, 11))):            # blobs anywhere, some on the object
        near = rng.random() < 0.4
        bx = cx + rng.uniform(-reach, reach) if near else rng.uniform(0, W)
        by = cy + rng.uniform(-reach, reach) if near else rng.uniform(0, H)
        axes = (int(rng.uniform(1.5, 6)), int(rng.uniform(1.5, 6)))
        cv2.ellipse(holes, (int(bx), int(by)), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    hr = height
    ir_shadow = np.zeros(hr.shape, bool)                 # the projector's shadow left of tall edges
    px_per_m = FOCAL * BASELINE / (d0 * (d0 - 0.05))
    for k in range(1, 10):
        ahead = np.zeros_like(hr)
        ahead[:, :-k] = hr[:, k:]
        ir_shadow |= (ahead - hr) * px_per_m > k
    clump = _smooth_noise(rng, hr.shape, 3)
    ir_shadow &= clump > -0.6
    er = cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8))
    di = cv2.dilate(inside.astype(np.uint8), np.ones((3, 3), np.uint8))
    edge = (di != er) & (clump > 0.9)
    holes[roi] |= (ir_shadow | edge).astype(np.uint8)
    holes = holes.astype(bool)
    z_meas = np.where(holes, 0.0, zq)
    depth_raw = (z_meas * ray).astype(np.float32)
    depth = inpaint_depth(depth_raw, holes)

    # ---- RGB
    table = _table_texture(plan, rng)
    light = _lighting(plan, rng)
    lx, ly = plan.light
    img = table * light[..., None]
    spec = plan.object
    hpx = (height * FOCAL / d0).astype(np.float32)       # height in pixels, for normals
    hb = cv2.GaussianBlur(hpx, (0, 0), 1.0)
    gy_, gx_ = np.gradient(hb)
    lvec = np.array([lx, ly, 1.6]) / math.hypot(math.hypot(lx, ly), 1.6)
    nrm = np.sqrt(gx_ ** 2 + gy_ ** 2 + 1)
    ndotl = (-gx_ * lvec[0] - gy_ * lvec[1] + lvec[2]) / nrm
    shade = np.clip(0.3 + 0.7 * ndotl / lvec[2], 0.25, 1.35).astype(np.float32)
    tab_roi = table[roi]
    if spec.camouflaged:
        jitter = 1 + rng.uniform(-0.02, 0.02, 3).astype(np.float32)
        obj = tab_roi * jitter * (1 + 0.08 * (shade - 1))[..., None]
    else:
        colours = np.array([spec.colour, np.multiply(spec.colour, 0.5), spec.colour], np.float32)
        obj = colours[part] * shade[..., None]
        if spec.print_colour is not None:
            dd = spec.dims
            patch = (np.abs(ox) < dd["a"] * 0.3) & (np.abs(oy) < dd["b"] * 0.3)
            obj[patch] = np.asarray(spec.print_colour, np.float32) * shade[patch][..., None]
        obj = obj * (1 + 0.03 * _smooth_noise(rng, hr.shape, 3))[..., None]
        if spec.glossy:
            hv = lvec + np.array([0, 0, 1.0])
            hv /= np.linalg.norm(hv)
            ndoth = np.clip((-gx_ * hv[0] - gy_ * hv[1] + hv[2]) / nrm, 0, 1)
            obj = obj + (255 * spec.glossy * ndoth ** 30)[..., None]
        # soft shadow on the table, away from the light
        mean_h = float(np.mean(hpx[inside])) if inside.any() else 0.0
        off = 0.12 * mean_h + 2
        shift = np.array([[1, 0, -lx * off], [0, 1, -ly * off]], np.float32)
        shadow = cv2.warpAffine(alpha, shift, (alpha.shape[1], alpha.shape[0]), borderValue=0)
        shadow = cv2.GaussianBlur(shadow, (0, 0), 2.5 + 0.08 * mean_h)
        strength = rng.uniform(0.25, 0.45)
        img[roi] *= (1 - strength * shadow)[..., None]
    a3 = alpha[..., None]
    img[roi] = img[roi] * (1 - a3) + obj * light[roi][..., None] * a3
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7)
    img += rng.standard_normal(img.shape).astype(np.float32) * 2.0
    rgb = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return Scene(plan, rgb, depth, depth_raw, holes, depth_clean, (z_table * ray).astype(np.float32),
                 mask, z_meas.astype(np.float64))


# --------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------

def image_ids(images: int) -> range:
    return range(FIRST_ID, FIRST_ID + images)


def write_scene(root: str | os.PathLike, scene: Scene) -> None:
    """Write one sample's files in the Cornell layout under ``root``."""
    plan = scene.plan
    folder = Path(root) / plan.folder
    folder.mkdir(parents=True, exist_ok=True)
    stem = folder / f"pcd{plan.image_id:04d}"
    ok, buf = cv2.imencode(".png", cv2.cvtColor(scene.rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError(f"could not encode {stem}r.png")
    atomic_write_bytes(f"{stem}r.png", buf.tobytes())
    write_rectangles(f"{stem}cpos.txt", plan.pos)
    write_rectangles(f"{stem}cneg.txt", plan.neg)
    if plan.cloud_only:
        g = _grid()
        valid = ~scene.holes
        zz = scene.z[valid]
        xyz = np.stack([(g["u"][valid] - CENTRE[0]) / FOCAL * zz, (g["v"][valid] - CENTRE[1]) / FOCAL * zz, zz],
                       -1) * 1000.0
        c = scene.rgb[valid].astype(np.int64)
        packed = (c[:, 0] << 16 | c[:, 1] << 8 | c[:, 2]).astype(np.float64)
        index = np.flatnonzero(valid.ravel())
        gc_was_on = gc.isenabled()
        gc.disable()                     # 300k small lists: the collector would only slow this down
        try:
            write_pcd(f"{stem}.txt", xyz.tolist(), packed.tolist(), index.tolist())
        finally:
            if gc_was_on:
                gc.enable()
    else:
        write_depth_tiff(f"{stem}d.tiff", scene.depth)


def z_lines(plan: Plan) -> list[str]:
    """The image's ``z.txt`` lines: one per positive rectangle."""
    return [f"{plan.image_id} {plan.object.id} {plan.object.description} {plan.background}\n"] * len(plan.pos)


# --------------------------------------------------------------------------
# Files, Jacquard layout
# --------------------------------------------------------------------------

def object_hash(object_id: int, seed: int = 0) -> str:
    """The object's folder name in the Jacquard layout: a digest of ``(seed, object_id)``."""
    return hashlib.sha1(f"{GENERATOR}:{int(seed)}:{int(object_id)}".encode()).hexdigest()[:12]


def jacquard_matrix() -> np.ndarray:
    """Scene pixels -> Jacquard pixels: the central ``JACQUARD_CROP`` square, resampled to 1024."""
    return chain(translation(-(W - JACQUARD_CROP) / 2.0, -(H - JACQUARD_CROP) / 2.0),
                 scaling(JACQUARD_SIZE / JACQUARD_CROP))


def jacquard_folder(plan: Plan, seed: int = 0) -> str:
    """``Jacquard_Dataset_N/<hash>``, relative to the root."""
    part = 1 + plan.object.id // JACQUARD_PART_OBJECTS
    return f"{jacquard.PART_PREFIX}{part}/{object_hash(plan.object.id, seed)}"


def jacquard_grasps(plan: Plan) -> np.ndarray:
    """The positives in Jacquard pixels as project grasps ``(N * len(JAW_FACTORS), 5)``: each grasp
    once per jaw size, consecutively (the file's lines, before the angle is written in degrees)."""
    g = corners_to_grasps(transform_points(np.asarray(plan.pos, dtype=np.float64), jacquard_matrix()))
    out = np.repeat(g, len(JAW_FACTORS), axis=0)
    out[:, 4] *= np.tile(np.asarray(JAW_FACTORS), len(g))
    return out


def _encode(ext: str, image: np.ndarray, params: Sequence[int] = ()) -> bytes:
    ok, buf = cv2.imencode(ext, image, list(params))
    if not ok:
        raise OSError(f"could not encode a {ext} image")
    return buf.tobytes()


_TIFF_DEFLATE = (cv2.IMWRITE_TIFF_COMPRESSION, cv2.IMWRITE_TIFF_COMPRESSION_ADOBE_DEFLATE,
                 cv2.IMWRITE_TIFF_PREDICTOR, cv2.IMWRITE_TIFF_PREDICTOR_FLOATINGPOINT)


def write_jacquard_scene(root: str | os.PathLike, scene: Scene, seed: int = 0) -> None:
    """Write one view's five files in the Jacquard layout under ``root``."""
    plan = scene.plan
    folder = Path(root) / jacquard_folder(plan, seed)
    folder.mkdir(parents=True, exist_ok=True)
    stem = folder / f"{plan.view}_{object_hash(plan.object.id, seed)}_"
    m, n = jacquard_matrix(), JACQUARD_SIZE
    rgb = warp_image(scene.rgb, m, n, cv2.INTER_LINEAR)
    perfect = warp_image(scene.depth_clean, m, n, cv2.INTER_LINEAR)
    rng = _rng(seed, _K_STEREO, plan.image_id)
    stereo = scene.depth_raw + STEREO_NOISE * _smooth_noise(rng, (H, W), 4.0)
    stereo = np.where(scene.holes, 0.0, stereo).astype(np.float32)
    stereo = warp_image(stereo, m, n, cv2.INTER_NEAREST)
    mask = warp_image(scene.mask.astype(np.uint8) * 255, m, n, cv2.INTER_NEAREST)
    atomic_write_bytes(f"{stem}RGB.png", _encode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)))
    atomic_write_bytes(f"{stem}perfect_depth.tiff", _encode(".tiff", perfect.astype(np.float32), _TIFF_DEFLATE))
    atomic_write_bytes(f"{stem}stereo_depth.tiff", _encode(".tiff", stereo, _TIFF_DEFLATE))
    atomic_write_bytes(f"{stem}mask.png", _encode(".png", mask))
    jacquard.write_grasps(f"{stem}grasps.txt", jacquard_grasps(plan))


def _jacquard_stats(plans: Sequence[Plan], seed: int) -> dict:
    objects = {p.object.id: p.object for p in plans}
    views = Counter(p.object.id for p in plans)
    n_pos = [len(p.pos) for p in plans]
    return {
        "images": len(plans),
        "first_id": plans[0].image_id,
        "last_id": plans[-1].image_id,
        "image_size": [JACQUARD_SIZE, JACQUARD_SIZE],
        "parts": len({jacquard_folder(p, seed).split("/")[0] for p in plans}),
        "objects": len(objects),
        "views_per_object": _summary(list(views.values())),
        "positives_per_image": _summary(n_pos),
        "grasp_lines_per_image": _summary([n * len(JAW_FACTORS) for n in n_pos]),
        "grasp_lines_total": int(sum(n_pos) * len(JAW_FACTORS)),
        "jaw_factors": list(JAW_FACTORS),
        "camouflaged_objects": sum(o.camouflaged for o in objects.values()),
        "camouflaged_image_share": round(sum(p.object.camouflaged for p in plans) / len(plans), 4),
        "shapes_objects": dict(sorted(Counter(o.shape for o in objects.values()).items())),
    }


def compute_stats(images: int, seed: int = 0) -> dict:
    """The set's statistics from the plans alone (no rendering): fast for any size."""
    return _stats([plan_image(i, seed) for i in image_ids(images)])


def _summary(values: Sequence[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": round(float(a.mean()), 3), "min": round(float(a.min()), 3), "max": round(float(a.max()), 3)}


def _stats(plans: Sequence[Plan]) -> dict:
    objects = {p.object.id: p.object for p in plans}
    views = Counter(p.object.id for p in plans)
    n_pos = [len(p.pos) for p in plans]
    n_neg = [len(p.neg) for p in plans]
    grasps = np.concatenate([grasps_from(p.pos) for p in plans])
    return {
        "images": len(plans),
        "first_id": plans[0].image_id,
        "last_id": plans[-1].image_id,
        "folders": len({p.folder for p in plans}),
        "objects": len(objects),
        "views_per_object": _summary(list(views.values())),
        "positives_per_image": _summary(n_pos),
        "positives_total": int(sum(n_pos)),
        "negatives_per_image": _summary(n_neg),
        "negatives_total": int(sum(n_neg)),
        "camouflaged_objects": sum(o.camouflaged for o in objects.values()),
        "camouflaged_object_share": round(sum(o.camouflaged for o in objects.values()) / len(objects), 4),
        "camouflaged_image_share": round(sum(p.object.camouflaged for p in plans) / len(plans), 4),
        "point_cloud_only_images": sum(p.cloud_only for p in plans),
        "point_cloud_only_share": round(sum(p.cloud_only for p in plans) / len(plans), 4),
        "shapes_objects": dict(sorted(Counter(o.shape for o in objects.values()).items())),
        "shapes_images": dict(sorted(Counter(p.object.shape for p in plans).items())),
        "textures_images": dict(sorted(Counter(p.texture for p in plans).items())),
        "opening_w_px": _summary(grasps[:, 3]),
        "jaw_h_px": _summary(grasps[:, 4]),
        "table_depth_m": _summary([p.table_depth for p in plans]),
    }


def grasps_from(corners: np.ndarray) -> np.ndarray:
    return corners_to_grasps(np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2))


# --------------------------------------------------------------------------
# The whole set, atomically
# --------------------------------------------------------------------------

class SyntheticError(RectgraspError, RuntimeError):
    """The output folder cannot take a synthetic set (it holds something else)."""


def read_metadata(out: str | os.PathLike) -> dict | None:
    """The ``synthetic.json`` of a finished set, or None (missing, unreadable, not ours)."""
    path = Path(out) / METADATA
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("generator") == GENERATOR else None


def _params(images: int, seed: int, format: str) -> dict:
    params = {"images": int(images), "seed": int(seed)}
    if format != "cornell":          # a Cornell set's metadata is unchanged from before formats existed
        params["format"] = format
    return params


def is_complete(out: str | os.PathLike, images: int, seed: int, format: str = "cornell") -> bool:
    """A finished set of exactly these parameters, this layout and this generator version is at ``out``."""
    meta = read_metadata(out)
    if not meta or meta.get("version") != GENERATOR_VERSION:
        return False
    if meta.get("params") != _params(images, seed, format):
        return False
    if format == "jacquard":
        return sum(1 for _ in Path(out).rglob("*_grasps.txt")) == int(images)
    return sum(1 for _ in Path(out).glob("[0-9][0-9]/pcd*cpos.txt")) == int(images)


def _check_target(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise SyntheticError(f"{out} exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()) and read_metadata(out) is None:
        raise SyntheticError(
            f"refusing to overwrite {out}: it is not empty and holds no {METADATA} (it is not a synthetic "
            f"set made by this generator). Choose an empty or new folder, or remove it yourself")


def _clean_stale(out: Path) -> None:
    """Remove temporary siblings left by killed runs (their process is gone)."""
    for tmp in out.parent.glob(f".{out.name}.tmp-*"):
        try:
            pid = int(tmp.name.split("-")[-2])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(tmp, ignore_errors=True)
        except (ValueError, IndexError, PermissionError, OSError):
            pass


def _work(job: tuple[str, int, int, str]) -> int:
    root, seed, image_id, format = job
    if format == "jacquard":
        write_jacquard_scene(root, render(image_id, seed), seed)
    else:
        write_scene(root, render(image_id, seed))
    return image_id


def _init_worker() -> None:
    cv2.setNumThreads(1)


def _validate(images: int, seed: int, format: str = "cornell") -> None:
    if format not in FORMATS:
        raise ValueError(f"unknown synthetic format {format!r}; choose one of {', '.join(FORMATS)}")
    if not 1 <= int(images) <= MAX_IMAGES:
        raise ValueError(f"images must be between 1 and {MAX_IMAGES}, got {images}")
    if int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")


def generate(out: str | os.PathLike, images: int = 885, seed: int = 0, progress: bool = True,
             workers: int | None = None, format: str = "cornell") -> dict:
    """Write a synthetic set of ``images`` images to ``out``; returns its statistics.

    ``format``: ``cornell`` (the Cornell layout) or ``jacquard`` (the Jacquard
    layout, see the module docstring); the scenes are the same.

    Files are written into a temporary sibling folder; ``synthetic.json`` is
    written last, and the folder is then renamed onto ``out``, so a killed run
    never leaves a set that looks complete. An existing synthetic set at
    ``out`` is replaced; any other non-empty folder is refused. ``workers``
    processes render in parallel (default: the CPU count, one for small sets);
    the files do not depend on it.
    """
    _validate(images, seed, format)
    images, seed = int(images), int(seed)
    out = Path(out).expanduser().absolute()
    _check_target(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _clean_stale(out)
    if workers is None:
        workers = min(os.cpu_count() or 1, 8) if images >= 40 else 1
    start = time.perf_counter()
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        ids = list(image_ids(images))
        jobs = [(str(tmp), seed, i, format) for i in ids]
        bar = _progress(len(ids), progress)
        if workers > 1:
            import multiprocessing as mp
            with mp.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
                for _ in pool.imap_unordered(_work, jobs, chunksize=2):
                    bar.update(1)
        else:
            for job in jobs:
                _work(job)
                bar.update(1)
        bar.close()
        plans = [plan_image(i, seed) for i in ids]
        if format == "jacquard":
            stats = _jacquard_stats(plans, seed)
            meta = _jacquard_metadata(plans, seed, stats)
            atomic_write_json(tmp / METADATA, meta)
            _replace(tmp, out)
            return dict(stats, seconds=round(time.perf_counter() - start, 1))
        atomic_write_bytes(tmp / "z.txt", "".join(line for p in plans for line in z_lines(p)).encode())
        stats = _stats(plans)
        meta = {
            "generator": GENERATOR,
            "version": GENERATOR_VERSION,
            "params": {"images": images, "seed": seed},
            "camera": {"focal_px": FOCAL, "centre_px": list(CENTRE), "depth": "Euclidean distance, metres"},
            "rules": {"point_cloud_only": f"image_id % {CLOUD_EVERY} == 0",
                      "camouflaged": f"one object in every {CAMOUFLAGE_BLOCK} consecutive object ids"},
            "stats": stats,
            "camouflaged_object_ids": sorted({p.object.id for p in plans if p.object.camouflaged}),
        }
        atomic_write_json(tmp / METADATA, meta)
        _replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    stats = dict(stats, seconds=round(time.perf_counter() - start, 1))
    return stats


def _jacquard_metadata(plans: Sequence[Plan], seed: int, stats: dict) -> dict:
    return {
        "generator": GENERATOR,
        "version": GENERATOR_VERSION,
        "params": _params(len(plans), seed, "jacquard"),
        "layout": "Jacquard_Dataset_N/<hash>/<k>_<hash>_{RGB.png,perfect_depth.tiff,stereo_depth.tiff,"
                  "mask.png,grasps.txt}",
        "view": {"scene_crop_px": [(W - JACQUARD_CROP) // 2, (H - JACQUARD_CROP) // 2, JACQUARD_CROP],
                 "size_px": JACQUARD_SIZE, "scene_to_view_matrix": jacquard_matrix().tolist()},
        "grasps": {"line": "x;y;theta;w;h", "theta": "degrees, theta_to_jacquard (sign "
                   f"{jacquard.JACQUARD_THETA_SIGN:+d}: positive is clockwise on screen)",
                   "jaw_factors": list(JAW_FACTORS)},
        "depth": {"perfect": "noise-free Euclidean distance, metres",
                  "stereo": f"Kinect-like noise and quantisation plus {STEREO_NOISE} m smooth error, holes 0"},
        "camera": {"focal_px": FOCAL * JACQUARD_SIZE / JACQUARD_CROP,
                   "centre_px": [JACQUARD_SIZE / 2, JACQUARD_SIZE / 2]},
        "objects": {object_hash(o, seed): o for o in sorted({p.object.id for p in plans})},
        "stats": stats,
        "camouflaged_object_ids": sorted({p.object.id for p in plans if p.object.camouflaged}),
    }


def _replace(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` onto ``out``; an old set there is moved aside first and then deleted."""
    old = None
    if out.exists():
        _check_target(out)
        if any(out.iterdir()):
            old = out.parent / f".{out.name}.old-{os.getpid()}-{uuid.uuid4().hex[:8]}"
            os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm
    return tqdm(total=total, desc="synthetic", unit="img", dynamic_ncols=True)


def ensure_synthetic(out: str | os.PathLike, images: int = 885, seed: int = 0, progress: bool = True,
                     workers: int | None = None, format: str = "cornell") -> Path:
    """``out`` when a complete set of these parameters and this ``format`` is there, else generate it first.

    Concurrent callers (several training processes) are serialised with a
    lock file beside ``out``, so the set is generated once. A set of another
    format at ``out`` is replaced (it is a synthetic set too).
    """
    _validate(images, seed, format)
    out = Path(out).expanduser().absolute()
    if is_complete(out, images, seed, format):
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with file_lock(out.parent / f".{out.name}.lock"):
        if not is_complete(out, images, seed, format):
            generate(out, images, seed, progress=progress, workers=workers, format=format)
    return out


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------

def main(argv: Iterable[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m src.data.synthetic",
        description="Generate the synthetic tabletop grasp data set in the Cornell Grasp Dataset's layout "
                    "(01/ .. NN/ folders, pcdNNNNr.png, pcdNNNNcpos.txt/cneg.txt, pcdNNNNd.tiff or the point "
                    "cloud pcdNNNN.txt, z.txt), or with --format jacquard in the Jacquard layout "
                    "(Jacquard_Dataset_N/<hash>/<k>_<hash>_RGB.png, _perfect_depth.tiff, _stereo_depth.tiff, "
                    "_mask.png, _grasps.txt; 1024 x 1024). Deterministic per seed.")
    parser.add_argument("--out", required=True, help="output folder (new, empty, or an earlier synthetic set)")
    parser.add_argument("--images", type=int, default=885, help="number of images (default 885, as Cornell)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--format", choices=FORMATS, default="cornell",
                        help="layout to write: cornell (default) or jacquard")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel processes (default: the CPU count); the files do not depend on it")
    parser.add_argument("--force", action="store_true",
                        help="regenerate even when a complete set of these parameters is already there")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        _validate(args.images, args.seed, args.format)
        if not args.force and is_complete(args.out, args.images, args.seed, args.format):
            layout = "" if args.format == "cornell" else f" in the {args.format} layout"
            print(f"{args.out}: a complete synthetic set ({args.images} images, seed {args.seed}){layout} is "
                  f"already there; use --force to regenerate")
            return 0
        stats = generate(args.out, args.images, args.seed, progress=not args.no_progress, workers=args.workers,
                         format=args.format)
    except (SyntheticError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.format == "jacquard":
        pos, lines = stats["positives_per_image"], stats["grasp_lines_per_image"]
        print(f"wrote {stats['images']} Jacquard-layout views ({JACQUARD_SIZE}x{JACQUARD_SIZE}) of "
              f"{stats['objects']} objects in {stats['parts']} part(s) to {args.out} in {stats['seconds']} s")
        print(f"  views/object {stats['views_per_object']['mean']:.2f}; grasps/image {pos['mean']:.2f} "
              f"({pos['min']:.0f}-{pos['max']:.0f}), each at {len(JAW_FACTORS)} jaw sizes: "
              f"{lines['mean']:.1f} lines/image")
        return 0
    pos, neg = stats["positives_per_image"], stats["negatives_per_image"]
    print(f"wrote {stats['images']} images (ids {stats['first_id']:04d}..{stats['last_id']:04d}, "
          f"{stats['folders']} folders) of {stats['objects']} objects to {args.out} in {stats['seconds']} s")
    print(f"  views/object {stats['views_per_object']['mean']:.2f}; positives/image {pos['mean']:.2f} "
          f"({pos['min']:.0f}-{pos['max']:.0f}); negatives/image {neg['mean']:.2f}")
    print(f"  camouflaged: {stats['camouflaged_object_share']:.0%} of objects, "
          f"{stats['camouflaged_image_share']:.0%} of images; point cloud only: "
          f"{stats['point_cloud_only_share']:.0%} of images")
    print("  shapes (objects): " + ", ".join(f"{k} {v}" for k, v in stats["shapes_objects"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
