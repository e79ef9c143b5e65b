"""Objects and ids: which images show which object, and each object's shape, size and colour.

Every random draw comes from a generator seeded by ``(seed, stream, index)``
(:func:`stream`), so an object's looks depend only on ``(seed, object_id)``
and an image's only on ``(seed, image_id)``: the first ``N`` images of a
bigger set are the set of ``N`` images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .shapes import SHAPE_P, SHAPE_TABLE, SHAPES, Geometry

FIRST_ID = 100                     # Cornell's first image id
MAX_IMAGES = 9900                  # ids stay four digits (0100 .. 9999)
CLOUD_EVERY = 10                   # ids divisible by this have only the point cloud
CAMOUFLAGE_BLOCK = 5               # one object in every 5 is camouflaged (20 %)
_VIEWS = np.array([1, 2, 3, 4, 5, 6])
_VIEWS_P = np.array([0.05, 0.15, 0.25, 0.30, 0.15, 0.10])        # mean 3.65 views per object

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

# the seeded streams, one generator per (seed, stream, object or image id); the numbers are part of every
# file's seed: never renumber them
STREAM_OBJECT, STREAM_VIEWS, STREAM_CAMO, STREAM_VIEW, STREAM_LABEL, STREAM_RENDER, STREAM_STEREO = 1, 2, 3, 4, 5, 6, 7


def stream(seed: int, kind: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), kind, int(index)]))


def image_ids(images: int) -> range:
    return range(FIRST_ID, FIRST_ID + images)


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
        views = int(stream(seed, STREAM_VIEWS, obj).choice(_VIEWS, p=_VIEWS_P))
        table.extend((obj, v) for v in range(views))
        obj += 1
    return table[index]


def is_camouflaged(object_id: int, seed: int = 0) -> bool:
    """Exactly one object of every block of :data:`CAMOUFLAGE_BLOCK` consecutive ids."""
    block = object_id // CAMOUFLAGE_BLOCK
    return object_id % CAMOUFLAGE_BLOCK == int(stream(seed, STREAM_CAMO, block).integers(CAMOUFLAGE_BLOCK))


def object_spec(object_id: int, seed: int = 0) -> ObjectSpec:
    rng = stream(seed, STREAM_OBJECT, object_id)
    shape = str(rng.choice(SHAPES, p=SHAPE_P))
    family = SHAPE_TABLE[shape]
    dims = family.dims(rng)
    camo = is_camouflaged(object_id, seed)
    palette = TABLE_COLOURS if camo else OBJECT_COLOURS
    name = str(rng.choice(list(palette)))
    colour = tuple(float(np.clip(c + rng.uniform(-18, 18), 0, 255)) for c in palette[name])
    glossy = float(rng.uniform(0.0, 0.35)) if rng.random() < 0.5 else 0.0
    print_colour = None
    if family.print_patch is not None and not camo and rng.random() < 0.5:
        other = str(rng.choice([k for k in OBJECT_COLOURS if k != name]))
        print_colour = tuple(float(c) for c in OBJECT_COLOURS[other])
    return ObjectSpec(object_id, shape, {k: (float(v) if not isinstance(v, bool) else v)
                                         for k, v in dims.items()},
                      colour, name, camo, glossy, print_colour)


def geometry(spec: ObjectSpec) -> Geometry:
    """Primitives and grasp sites of an object, centred on its bounding box."""
    return SHAPE_TABLE[spec.shape].geometry(spec.dims)
