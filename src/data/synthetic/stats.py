"""A set's statistics and its ``synthetic.json`` metadata, from the plans alone (no pixels needed)."""

from __future__ import annotations

from collections import Counter
from typing import Sequence

import numpy as np

from ...grasp import corners_to_grasps
from .. import jacquard
from .camera import CENTRE, FOCAL, H, W
from .objects import CAMOUFLAGE_BLOCK, CLOUD_EVERY, image_ids
from .plan import Plan, plan_image
from .writers import (GENERATOR, JACQUARD_CROP, JACQUARD_SIZE, JAW_FACTORS, STEREO_NOISE, jacquard_folder,
                      jacquard_matrix, object_hash)

GENERATOR_VERSION = 5      # 2: labels cover every grasp mode, laid out as Cornell's (plan.draw_labels);
                           # 3: clouds written as rint(mm * 1e4) / 1e4, so that a reader gets the writer's
                           # values (cornell.write_pcd); 4: depth holes filled as the readers and the
                           # exported model fill them (push-pull, viewops.fill_holes), not by OpenCV's
                           # Navier-Stokes inpainting; 5: objects placed within +-94 px of the principal point
                           # (was +-60 x +-45), as spread as the real scenes' (plan.PLACEMENT_HALF_RANGE)
METADATA = "synthetic.json"


def params(images: int, seed: int, format: str) -> dict:
    """The ``params`` of a set's metadata."""
    out = {"images": int(images), "seed": int(seed)}
    if format != "cornell":          # a Cornell set's metadata is unchanged from before formats existed
        out["format"] = format
    return out


def grasps_from(corners: np.ndarray) -> np.ndarray:
    return corners_to_grasps(np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2))


def _summary(values: Sequence[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": round(float(a.mean()), 3), "min": round(float(a.min()), 3), "max": round(float(a.max()), 3)}


def _share(count: int, total: int) -> float:
    return round(count / total, 4)


def cornell_stats(plans: Sequence[Plan]) -> dict:
    objects = {p.object.id: p.object for p in plans}
    views = Counter(p.object.id for p in plans)
    n_pos = [len(p.pos) for p in plans]
    n_neg = [len(p.neg) for p in plans]
    grasps = np.concatenate([grasps_from(p.pos) for p in plans])
    camo_objects = sum(o.camouflaged for o in objects.values())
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
        "camouflaged_objects": camo_objects,
        "camouflaged_object_share": _share(camo_objects, len(objects)),
        "camouflaged_image_share": _share(sum(p.object.camouflaged for p in plans), len(plans)),
        "point_cloud_only_images": sum(p.cloud_only for p in plans),
        "point_cloud_only_share": _share(sum(p.cloud_only for p in plans), len(plans)),
        "shapes_objects": dict(sorted(Counter(o.shape for o in objects.values()).items())),
        "shapes_images": dict(sorted(Counter(p.object.shape for p in plans).items())),
        "textures_images": dict(sorted(Counter(p.texture for p in plans).items())),
        "opening_w_px": _summary(grasps[:, 3]),
        "jaw_h_px": _summary(grasps[:, 4]),
        "table_depth_m": _summary([p.table_depth for p in plans]),
    }


def jacquard_stats(plans: Sequence[Plan], seed: int) -> dict:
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
        "camouflaged_image_share": _share(sum(p.object.camouflaged for p in plans), len(plans)),
        "shapes_objects": dict(sorted(Counter(o.shape for o in objects.values()).items())),
    }


def compute_stats(images: int, seed: int = 0) -> dict:
    """The set's statistics from the plans alone (no rendering): fast for any size."""
    return cornell_stats([plan_image(i, seed) for i in image_ids(images)])


def _camouflaged_ids(plans: Sequence[Plan]) -> list[int]:
    return sorted({p.object.id for p in plans if p.object.camouflaged})


def cornell_metadata(plans: Sequence[Plan], seed: int, stats: dict) -> dict:
    return {
        "generator": GENERATOR,
        "version": GENERATOR_VERSION,
        "params": params(len(plans), seed, "cornell"),
        "camera": {"focal_px": FOCAL, "centre_px": list(CENTRE), "depth": "Euclidean distance, metres"},
        "rules": {"point_cloud_only": f"image_id % {CLOUD_EVERY} == 0",
                  "camouflaged": f"one object in every {CAMOUFLAGE_BLOCK} consecutive object ids"},
        "stats": stats,
        "camouflaged_object_ids": _camouflaged_ids(plans),
    }


def jacquard_metadata(plans: Sequence[Plan], seed: int, stats: dict) -> dict:
    return {
        "generator": GENERATOR,
        "version": GENERATOR_VERSION,
        "params": params(len(plans), seed, "jacquard"),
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
        "camouflaged_object_ids": _camouflaged_ids(plans),
    }
