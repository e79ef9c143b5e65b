"""Rendering one image from its plan: the object's footprint and heights, the depth camera, the RGB.

Depth follows a pinhole camera (:data:`~.camera.FOCAL`, :data:`~.camera.CENTRE`):
the table plane with its tilt, objects standing on it, Kinect-like noise
growing with depth squared, disparity quantisation, and missing-depth holes
(blobs, the projector's shadow beside tall edges, drop-outs along object
edges). Depth is the Euclidean distance of the 3-D point, the value
:func:`src.data.cornell.read_pcd_depth` computes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ...grasp import invert, transform_points
from ..io import inpaint_depth
from .camera import BASELINE, CENTRE, DISPARITY_K, FOCAL, REF_DEPTH, H, W, pixel_grid
from .objects import STREAM_RENDER, stream
from .plan import Plan, plan_image
from .shapes import SHAPE_TABLE
from .textures import lighting, smooth_noise, table_rgb


@dataclass
class Scene:
    """A rendered image: what the files hold, and the ground truth behind them."""

    plan: Plan
    rgb: np.ndarray                 # H x W x 3 uint8, RGB
    depth: np.ndarray               # H x W float32 metres, holes filled (the tiff)
    depth_raw: np.ndarray           # measured depth, 0 at holes
    holes: np.ndarray               # bool
    depth_clean: np.ndarray         # noise-free Euclidean depth
    table_depth: np.ndarray         # Euclidean depth of the bare table
    mask: np.ndarray                # bool, object footprint (anything above the table)
    z: np.ndarray                   # measured z (m) along the optical axis, 0 at holes


@dataclass
class _Footprint:
    """The object inside its region of interest ``roi`` of the image."""

    roi: tuple
    reach: float                    # half size of the region, px
    ox: np.ndarray                  # object-frame coordinates of the region's pixels
    oy: np.ndarray
    height: np.ndarray              # metres above the table, 0 off the object
    part: np.ndarray                # Prim.part of the highest primitive
    inside: np.ndarray              # bool
    alpha: np.ndarray               # anti-aliased coverage, float32


def _footprint(plan: Plan) -> _Footprint:
    g = pixel_grid()
    s = plan.scale
    reach = plan.geometry.extent * s + 20
    cx, cy = plan.centre
    x0, x1 = max(0, int(cx - reach)), min(W, int(cx + reach) + 1)
    y0, y1 = max(0, int(cy - reach)), min(H, int(cy + reach) + 1)
    roi = (slice(y0, y1), slice(x0, x1))
    pix = np.stack([g["u"][roi], g["v"][roi]], -1)
    ob = transform_points(pix, invert(plan.matrix))
    ox, oy = ob[..., 0], ob[..., 1]
    prims = plan.geometry.prims
    sds = np.array([p.sdf(ox, oy) for p in prims])
    hts = np.array([np.where(sd <= 0, p.heights(ox, oy), 0.0) for p, sd in zip(prims, sds)])
    sd = sds.min(0) * s                                  # signed distance in image pixels
    height = hts.max(0)
    part = np.array([p.part for p in prims])[hts.argmax(0)]
    alpha = np.clip(0.5 - sd, 0, 1).astype(np.float32)
    return _Footprint(roi, reach, ox, oy, height, part, sd <= 0, alpha)


def _holes(plan: Plan, fp: _Footprint, rng: np.random.Generator) -> np.ndarray:
    """Missing depth, bool H x W: blobs, the projector's shadow, drop-outs along the object's edges."""
    cx, cy = plan.centre
    reach, hr, d0 = fp.reach, fp.height, plan.table_depth
    holes = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.integers(2, 11))):            # blobs anywhere, some on the object
        near = rng.random() < 0.4
        bx = cx + rng.uniform(-reach, reach) if near else rng.uniform(0, W)
        by = cy + rng.uniform(-reach, reach) if near else rng.uniform(0, H)
        axes = (int(rng.uniform(1.5, 6)), int(rng.uniform(1.5, 6)))
        cv2.ellipse(holes, (int(bx), int(by)), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    ir_shadow = np.zeros(hr.shape, bool)                 # the projector's shadow left of tall edges
    px_per_m = FOCAL * BASELINE / (d0 * (d0 - 0.05))
    for k in range(1, 10):
        ahead = np.zeros_like(hr)
        ahead[:, :-k] = hr[:, k:]
        ir_shadow |= (ahead - hr) * px_per_m > k
    clump = smooth_noise(rng, hr.shape, 3)
    ir_shadow &= clump > -0.6
    er = cv2.erode(fp.inside.astype(np.uint8), np.ones((3, 3), np.uint8))
    di = cv2.dilate(fp.inside.astype(np.uint8), np.ones((3, 3), np.uint8))
    edge = (di != er) & (clump > 0.9)
    holes[fp.roi] |= (ir_shadow | edge).astype(np.uint8)
    return holes.astype(bool)


def _rgb(plan: Plan, fp: _Footprint, rng: np.random.Generator) -> np.ndarray:
    """The camera image: lit table, shaded object (or the table's own texture), its shadow, sensor noise."""
    roi, height, inside, alpha = fp.roi, fp.height, fp.inside, fp.alpha
    d0 = plan.table_depth
    table = table_rgb(plan.table_colour, plan.texture, rng)
    light = lighting(plan.light, rng)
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
        obj = colours[fp.part] * shade[..., None]
        if spec.print_colour is not None:
            patch = SHAPE_TABLE[spec.shape].print_patch(spec.dims, fp.ox, fp.oy)
            obj[patch] = np.asarray(spec.print_colour, np.float32) * shade[patch][..., None]
        obj = obj * (1 + 0.03 * smooth_noise(rng, height.shape, 3))[..., None]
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
    img = cv2.GaussianBlur(img, (0, 0), 0.7)
    noise = rng.standard_normal(img.shape).astype(np.float32)
    noise *= 2.0
    img += noise
    np.round(img, out=img)
    np.clip(img, 0, 255, out=img)
    return img.astype(np.uint8)


def render(image_id: int, seed: int = 0) -> Scene:
    """Render one image (RGB, depth, holes) from its plan."""
    plan = plan_image(image_id, seed)
    rng = stream(seed, STREAM_RENDER, image_id)
    g = pixel_grid()
    d0, (tx, ty) = plan.table_depth, plan.tilt
    z_table = d0 + tx * (g["u_row"] - CENTRE[0]) / CENTRE[0] + ty * (g["v_col"] - CENTRE[1]) / CENTRE[1]
    fp = _footprint(plan)
    roi, ray = fp.roi, g["ray"]
    mask = np.zeros((H, W), bool)
    mask[roi] = fp.inside & (fp.height > 0.004)

    # depth: z along the optical axis, noise, disparity quantisation, Euclidean distance; the object
    # only changes the region of interest (in place on full frames: the same numbers, less memory traffic)
    z = z_table.copy()
    z[roi] -= fp.height
    depth_clean = (z * ray).astype(np.float32)
    table_depth = depth_clean.copy()
    table_depth[roi] = (z_table[roi] * ray[roi]).astype(np.float32)
    sigma = z / REF_DEPTH
    np.square(sigma, out=sigma)
    sigma *= 0.0015
    z_meas = rng.standard_normal((H, W))
    z_meas *= sigma
    z_meas += z
    np.divide(DISPARITY_K, z_meas, out=z_meas)
    np.round(z_meas, out=z_meas)
    np.divide(DISPARITY_K, z_meas, out=z_meas)     # quantised by disparity steps
    holes = _holes(plan, fp, rng)
    z_meas[holes] = 0.0
    depth_raw = (z_meas * ray).astype(np.float32)
    depth = inpaint_depth(depth_raw, holes)

    rgb = _rgb(plan, fp, rng)
    return Scene(plan, rgb, depth, depth_raw, holes, depth_clean, table_depth, mask, z_meas)
