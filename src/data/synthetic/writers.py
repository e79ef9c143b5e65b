"""One rendered scene's files: the Cornell layout, or the Jacquard layout.

Cornell: ``NN/pcdNNNNr.png``, ``pcdNNNNcpos.txt`` / ``cneg.txt`` and either
the depth tiff ``pcdNNNNd.tiff`` or, for point-cloud-only ids, the PCD v0.7
cloud ``pcdNNNN.txt`` (millimetres, holes are absent points); ``z.txt``
lines come from :func:`z_lines`.

Jacquard: the central :data:`JACQUARD_CROP` square of the scene resampled to
1024 x 1024 (:func:`jacquard_matrix`), in ``Jacquard_Dataset_N/<hash>/``
(:data:`JACQUARD_PART_OBJECTS` objects per part, ``<hash>`` =
:func:`object_hash`), five files per view.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ...grasp import chain, corners_to_grasps, scaling, transform_points, translation, warp_image
from ...utils import atomic_write_bytes, encode_png
from .. import jacquard
from ..cornell import fill_cloud_holes, points_depth, write_pcd, write_rectangles
from ..io import write_depth_tiff
from .camera import CENTRE, FOCAL, H, W, pixel_grid
from .objects import STREAM_STEREO, stream
from .plan import Plan
from .scene import Scene
from .textures import smooth_noise

GENERATOR = "rectgrasp.synthetic"

JACQUARD_SIZE = jacquard.IMAGE_SHAPE[0]   # 1024: Jacquard images are square
JACQUARD_CROP = 400                # the central 400 x 400 square of a scene becomes a Jacquard view
JAW_FACTORS = (0.5, 1.0, 1.5)      # each positive is listed with these multiples of its jaw size
JACQUARD_PART_OBJECTS = 100        # objects per Jacquard_Dataset_N/ part folder
STEREO_NOISE = 0.002               # extra stereo-matching error (m, smooth), on top of the Kinect-like noise


# --------------------------------------------------------------------------
# Cornell layout
# --------------------------------------------------------------------------

def write_scene(root: str | os.PathLike, scene: Scene, depth_tiffs: bool = False) -> None:
    """Write one sample's files in the Cornell layout under ``root``. ``depth_tiffs``: a point-cloud-only
    sample also gets the ``pcdNNNNd.tiff`` that ``python -m src.data.prepare`` would make of its cloud
    (computed from the points as written, so the same to the bit, without parsing them again)."""
    plan = scene.plan
    folder = Path(root) / plan.folder
    folder.mkdir(parents=True, exist_ok=True)
    stem = folder / f"pcd{plan.image_id:04d}"
    atomic_write_bytes(f"{stem}r.png", encode_png(scene.rgb))
    write_rectangles(f"{stem}cpos.txt", plan.pos)
    write_rectangles(f"{stem}cneg.txt", plan.neg)
    if plan.cloud_only:
        g = pixel_grid()
        valid = ~scene.holes
        zz = scene.z[valid]
        xyz = np.stack([(g["u"][valid] - CENTRE[0]) / FOCAL * zz, (g["v"][valid] - CENTRE[1]) / FOCAL * zz, zz],
                       -1) * 1000.0
        c = scene.rgb[valid].astype(np.int64)
        packed = (c[:, 0] << 16 | c[:, 1] << 8 | c[:, 2]).astype(np.float64)
        index = np.flatnonzero(valid.ravel())
        written = write_pcd(f"{stem}.txt", xyz, packed, index)
        if depth_tiffs:
            write_depth_tiff(f"{stem}d.tiff", fill_cloud_holes(points_depth(written, index), f"{stem}.txt"))
    else:
        write_depth_tiff(f"{stem}d.tiff", scene.depth)


def z_lines(plan: Plan) -> list[str]:
    """The image's ``z.txt`` lines: one per positive rectangle."""
    return [f"{plan.image_id} {plan.object.id} {plan.object.description} {plan.background}\n"] * len(plan.pos)


# --------------------------------------------------------------------------
# Jacquard layout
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
    rng = stream(seed, STREAM_STEREO, plan.image_id)
    stereo = scene.depth_raw + STEREO_NOISE * smooth_noise(rng, (H, W), 4.0)
    stereo = np.where(scene.holes, 0.0, stereo).astype(np.float32)
    stereo = warp_image(stereo, m, n, cv2.INTER_NEAREST)
    mask = warp_image(scene.mask.astype(np.uint8) * 255, m, n, cv2.INTER_NEAREST)
    atomic_write_bytes(f"{stem}RGB.png", encode_png(rgb))
    atomic_write_bytes(f"{stem}perfect_depth.tiff", _encode(".tiff", perfect.astype(np.float32), _TIFF_DEFLATE))
    atomic_write_bytes(f"{stem}stereo_depth.tiff", _encode(".tiff", stereo, _TIFF_DEFLATE))
    atomic_write_bytes(f"{stem}mask.png", encode_png(mask))
    jacquard.write_grasps(f"{stem}grasps.txt", jacquard_grasps(plan))
