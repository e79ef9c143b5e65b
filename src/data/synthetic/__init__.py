"""The embedded default data set: synthetic tabletop scenes in the Cornell layout.

``python -m src.data.synthetic --out DIR --images 885 --seed 0`` writes a
folder that :mod:`src.data.cornell` reads exactly like the real Cornell Grasp
Dataset: ``01/`` .. ``NN/`` folders of up to 100 ids (folder ``k`` holds ids
``k*100 .. k*100+99``, the first id is 100), and per sample

* ``pcdNNNNr.png``: 640 x 480 RGB;
* ``pcdNNNNcpos.txt`` / ``pcdNNNNcneg.txt``: grasp rectangles (Cornell format);
* ``pcdNNNNd.tiff``: float32 depth in metres, holes already filled (what
  ``src.data.prepare`` makes of a point cloud) -- or, for every
  :data:`CLOUD_EVERY`-th id, *only* the point cloud ``pcdNNNN.txt`` (PCD v0.7
  ASCII, millimetres, holes are absent points), so the reader's point-cloud
  path is exercised;
* ``z.txt`` at the root: one ``image_id object_id description background``
  line per positive rectangle.

The registered data sources ``synthetic`` and ``synthetic_jacquard``
(:mod:`.source`) generate the set at their root on first use and read it.

Scenes
------
One labelled object per image, near the image centre (within +-94 px in x and
y, as spread as the real scenes' objects) and in a random in-plane rotation, on
a textured table (wood grain, granite-like noise or plain, with a lighting
gradient and a soft shadow). An object has a
fixed shape, size and colour and is seen in several views (1 to 6, mean
about 3.65, like Cornell's 885 images of 240 objects). Shapes
(:data:`SHAPE_TABLE`): bars (flat or round like a marker), boxes, cylinders
seen from above, mugs with a handle, rings, L-shapes, T-shapes and ellipses,
40 to about 210 px across.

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

Modules, lowest first: :mod:`.camera`, :mod:`.shapes` (the shape table),
:mod:`.objects`, :mod:`.textures`, :mod:`.plan`, :mod:`.scene` (``render``),
:mod:`.writers`, :mod:`.stats`, :mod:`.dataset` (``generate``,
``ensure_synthetic``), :mod:`.source`, :mod:`.cli`.
"""

from .camera import BASELINE, CENTRE, DISPARITY_K, FOCAL, REF_DEPTH, H, W, pixel_grid
from .cli import main
from .dataset import (DEFAULT_IMAGES, DEFAULT_SEED, FORMATS, SyntheticError, ensure_synthetic, generate,
                      is_complete, read_metadata, validate)
from .objects import (CAMOUFLAGE_BLOCK, CLOUD_EVERY, FIRST_ID, MAX_IMAGES, OBJECT_COLOURS, TABLE_COLOURS,
                      ObjectSpec, geometry, image_ids, is_camouflaged, object_of, object_spec)
from .plan import POSITIVES_RANGE, Plan, plan_image
from .scene import Scene, render
from .shapes import MAX_OPEN, SHAPE_TABLE, SHAPES, Geometry, NegSite, Prim, ShapeFamily, Site
from .source import SyntheticJacquardSource, SyntheticSource
from .stats import GENERATOR_VERSION, METADATA, compute_stats, grasps_from
from .textures import TEXTURE_TABLE, TEXTURES
from .writers import (GENERATOR, JACQUARD_CROP, JACQUARD_PART_OBJECTS, JACQUARD_SIZE, JAW_FACTORS, STEREO_NOISE,
                      jacquard_folder, jacquard_grasps, jacquard_matrix, object_hash, write_jacquard_scene,
                      write_scene, z_lines)

__all__ = [
    "BASELINE", "CAMOUFLAGE_BLOCK", "CENTRE", "CLOUD_EVERY", "DEFAULT_IMAGES", "DEFAULT_SEED", "DISPARITY_K",
    "FIRST_ID", "FOCAL", "FORMATS", "GENERATOR", "GENERATOR_VERSION", "Geometry", "H", "JACQUARD_CROP",
    "JACQUARD_PART_OBJECTS", "JACQUARD_SIZE", "JAW_FACTORS", "MAX_IMAGES", "MAX_OPEN", "METADATA", "NegSite",
    "OBJECT_COLOURS", "ObjectSpec", "POSITIVES_RANGE", "Plan", "Prim", "REF_DEPTH", "SHAPES", "SHAPE_TABLE",
    "STEREO_NOISE", "Scene", "ShapeFamily", "Site", "SyntheticError", "SyntheticJacquardSource",
    "SyntheticSource", "TABLE_COLOURS", "TEXTURES", "TEXTURE_TABLE", "W", "compute_stats", "ensure_synthetic",
    "generate", "geometry", "grasps_from", "image_ids", "is_camouflaged", "is_complete", "jacquard_folder",
    "jacquard_grasps", "jacquard_matrix", "main", "object_hash", "object_of", "object_spec", "pixel_grid",
    "plan_image", "read_metadata", "render", "validate", "write_jacquard_scene", "write_scene", "z_lines",
]
