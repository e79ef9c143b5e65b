"""One image without its pixels: the object's pose, the table, the light and the grasp labels.

Labels are computed analytically in the object frame and mapped to the image
with :mod:`src.grasp`: positives covering every graspable part of the object's
:class:`~.shapes.Site` list, with an opening a little wider than the part, laid
out and jittered as measured on real Cornell labels (:func:`draw_labels`);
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
_MIN_CONTRAST = 90.0               # RGB distance between a visible object and its table

# The labeller, as measured on real Cornell with `python -m src.data.synthetic.labelstats <root>` on 637 real
# scenes (224 crops of a public Faster-RCNN-style preprocessing; the project's README names the set):
#: positives per image: count -> images (mean 5.8, median 5, 2 to 25)
CORNELL_POSITIVES = {2: 37, 3: 96, 4: 143, 5: 97, 6: 86, 7: 47, 8: 37, 9: 21, 10: 22, 11: 12, 12: 5, 13: 8,
                     14: 10, 15: 3, 16: 4, 17: 1, 18: 1, 19: 1, 20: 4, 23: 1, 25: 1}
_COUNT_VALUES = np.array(list(CORNELL_POSITIVES))
_COUNT_P = np.array(list(CORNELL_POSITIVES.values()), dtype=float) / sum(CORNELL_POSITIVES.values())
POSITIVES_RANGE = (1, 40)          # every grasp mode covered (below), at least a Cornell count
#: jaw / opening: median 0.595 (10th and 90th percentiles 0.37 and 1.06): a log-normal about the median
JAW_RATIO_MEDIAN, JAW_RATIO_LOG_STD = 0.595, 0.41
#: the angle's spread within one position: 5.6 degrees measured, of which the set's 10-degree angle classes
#: (a uniform +-5 degrees) make 2.9: the labeller's own is about 4.8
ANGLE_JITTER = math.radians(4.8)
#: one label per this much of a site's extent (object-frame px: a line's length, a rim's arc), so that any
#: valid grasp on the site overlaps a label (the mode coverage Cornell's annotators give a part)
COVER_SPACING = 24.0
#: one label per this much of a disc site's angle range
COVER_ANGLE = math.radians(50.0)
#: where the object stands: the object's centre is drawn uniformly within this many px of the principal point,
#: in x and in y. On the real scenes each image's mean label centre spreads by 0.942 of the mean opening
#: (labelstats' placement_over_opening: 32.1 px over 34.1 px); the synthetic openings average 59.4 px, and
#: +-94 px gives 0.943 on the default 885-image set (56.0 px; the labels' offsets within an object add to the
#: placement's own 54 px). Version 4's +-60 x +-45 px gave 0.54, and one fixed grasp then scored 0.20
#: label-free, where it scores 0.083 over the real crops' five image-wise folds; version 5: 0.067
#: (docs/results.md, "Synthetic against real").
PLACEMENT_HALF_RANGE = (94.0, 94.0)


def slots(site: Site) -> int:
    """How many labels cover ``site``: its extent over :data:`COVER_SPACING` (or its angle range over
    :data:`COVER_ANGLE`), at least one."""
    if site.kind == "line":
        extent = math.hypot(site.q[0] - site.p[0], site.q[1] - site.p[1]) / COVER_SPACING
    elif site.kind == "rim":
        extent = site.r * (site.hi - site.lo) / COVER_SPACING
    else:
        extent = (site.hi - site.lo) / COVER_ANGLE
    return max(1, int(math.ceil(extent - 1e-9)))


def site_positive(site: Site, rng: np.random.Generator, u: float | None = None) -> np.ndarray:
    """One positive grasp ``(x, y, theta, w, h)`` in the object frame; ``u`` in [0, 1) places it along the
    site (a line's length, a rim's arc, a disc's angle range), uniformly when None."""
    u = rng.uniform() if u is None else float(u)
    margin = rng.uniform(*site.margin)
    if site.kind == "line":
        p, q = np.asarray(site.p), np.asarray(site.q)
        c = p + u * (q - p)
        # jitter across the part (along the closing direction), as a human labeller would
        c = c + np.clip(rng.normal(0, 0.8), -1.5, 1.5) * np.array([math.cos(site.theta), math.sin(site.theta)])
        width = site.width
        if site.ell:
            width *= math.sqrt(max(0.05, 1 - (c[0] / site.ell) ** 2))
        theta = site.theta
    elif site.kind == "disc":
        c = np.asarray(site.p) + np.clip(rng.normal(0, 1.0, 2), -2, 2)
        theta, width = site.lo + u * (site.hi - site.lo), site.width
    else:  # rim
        phi = site.lo + u * (site.hi - site.lo)
        radius = site.r + np.clip(rng.normal(0, 0.5), -1, 1)
        c = np.asarray(site.p) + radius * np.array([math.cos(phi), math.sin(phi)])
        theta, width = phi, site.width
    theta += rng.normal(0, ANGLE_JITTER)
    opening = width + margin
    jaw = float(np.clip(opening * JAW_RATIO_MEDIAN * math.exp(rng.normal(0, JAW_RATIO_LOG_STD)), 6.0, 60.0))
    return np.array([c[0], c[1], wrap_angle(theta), opening, jaw])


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


def draw_labels(geo: Geometry, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positives as Cornell's annotators give them: every graspable mode labelled (each site cut into
    :func:`slots` along its extent, one jittered label placed in each), and at least as many labels as a
    real image's count drawn from :data:`CORNELL_POSITIVES`: the extra ones repeat a random slot, with a
    labeller's jitter, as Cornell's overlapping rectangles do. Then the negatives."""
    cells = [(s, k, slots(s)) for s in geo.sites for k in range(slots(s))]
    n_pos = int(np.clip(max(len(cells), int(rng.choice(_COUNT_VALUES, p=_COUNT_P))), *POSITIVES_RANGE))
    weights = np.array([s.weight / n for s, _, n in cells], dtype=float)
    chosen = list(range(min(len(cells), n_pos)))
    chosen += [int(i) for i in rng.choice(len(cells), size=n_pos - len(chosen), p=weights / weights.sum())]
    pos = [site_positive(cells[i][0], rng, (cells[i][1] + rng.uniform()) / cells[i][2]) for i in chosen]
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
    (ax, ay) = PLACEMENT_HALF_RANGE
    cx, cy = CENTRE[0] + rng.uniform(-ax, ax), CENTRE[1] + rng.uniform(-ay, ay)
    angle = rng.uniform(-math.pi, math.pi)
    texture = str(rng.choice(TEXTURES, p=TEXTURE_P))
    table_name, table_colour = _table_colour(spec, rng)
    lang = rng.uniform(-math.pi, math.pi)
    light = (math.cos(lang), math.sin(lang))
    z_here = d0 + tilt[0] * (cx - CENTRE[0]) / CENTRE[0] + tilt[1] * (cy - CENTRE[1]) / CENTRE[1]
    scale = REF_DEPTH / z_here
    m = chain(scaling(scale), rotation(angle), translation(cx, cy))
    pos, neg = draw_labels(geo, stream(seed, STREAM_LABEL, image_id))
    to_image = lambda g: transform_points(grasps_to_corners(g), m) if len(g) else np.zeros((0, 4, 2))
    return Plan(image_id, spec, view, geo, m, scale, (cx, cy), angle, d0, tilt, table_name, table_colour,
                texture, light, to_image(pos), to_image(neg))
