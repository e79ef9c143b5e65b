"""Table textures (wood grain, granite-like noise, plain), lighting, and the band-limited noise behind them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from .camera import CENTRE, H, W, pixel_grid


def smooth_noise(rng: np.random.Generator, shape: tuple, cell: float) -> np.ndarray:
    """Band-limited noise with unit standard deviation and feature size ``cell`` px."""
    h, w = shape
    gh, gw = int(h / cell) + 3, int(w / cell) + 3
    coarse = rng.standard_normal((gh, gw)).astype(np.float32)
    fine = cv2.resize(coarse, (int(gw * cell), int(gh * cell)), interpolation=cv2.INTER_CUBIC)[:h, :w]
    out = fine - fine.mean()
    out /= fine.std() + 1e-6
    return out


_WOOD_TINT = np.array([1.0, 1.08, 1.2], dtype=np.float32)


def _wood(rng):
    g = pixel_grid()
    phi = rng.uniform(-math.pi, math.pi)
    t = g["u_row"] * math.cos(phi) + g["v_col"] * math.sin(phi)
    warp = smooth_noise(rng, (H, W), rng.uniform(90, 160))
    period = rng.uniform(18, 40)
    phase = t / period
    phase += 0.35 * warp
    phase *= 2 * math.pi
    rings = np.sin(phase, out=phase).astype(np.float32)
    lut = cv2.GaussianBlur(rng.standard_normal((1, 1600)).astype(np.float32), (0, 0), 1.2).ravel()
    lut /= lut.std() + 1e-6
    t += 4 * warp
    t += 800
    streak = lut[np.clip(t.astype(np.int64), 0, 1599)]
    tex = 0.55 * rings
    tex += 0.45 * streak
    tex += 0.25 * smooth_noise(rng, (H, W), 6)
    return tex, rng.uniform(0.05, 0.11), _WOOD_TINT


def _granite(rng):
    tex = (0.5 * smooth_noise(rng, (H, W), rng.uniform(40, 80)) + 0.35 * smooth_noise(rng, (H, W), 10)
           + 0.35 * smooth_noise(rng, (H, W), 2.5))
    return tex, rng.uniform(0.05, 0.10), None


def _plain(rng):
    tex = 0.6 * smooth_noise(rng, (H, W), 120) + 0.3 * smooth_noise(rng, (H, W), 2)
    return tex, rng.uniform(0.02, 0.05), None


@dataclass(frozen=True)
class Texture:
    """A table texture: ``pattern(rng)`` is ``(tex, amp, tint)``, the relative brightness
    ``1 + amp * tex * tint`` (tex H x W, about unit spread; tint per RGB channel, None: 1)."""

    name: str
    probability: float              # share of images
    pattern: Callable[[np.random.Generator], tuple]


TEXTURE_TABLE: dict[str, Texture] = {t.name: t for t in (
    Texture("wood", 0.40, _wood), Texture("granite", 0.35, _granite), Texture("plain", 0.25, _plain))}
TEXTURES = tuple(TEXTURE_TABLE)
TEXTURE_P = [t.probability for t in TEXTURE_TABLE.values()]


def table_rgb(colour: tuple, texture: str, rng: np.random.Generator) -> np.ndarray:
    """The table's RGB (float32, before lighting), H x W x 3."""
    base = np.asarray(colour, dtype=np.float32)
    tex, amp, tint = TEXTURE_TABLE[texture].pattern(rng)
    rel = amp * tex
    if tint is None:
        rel += 1
    out = np.empty((H, W, 3), np.float32)
    for c in range(3):              # plane by plane: a broadcast over a last axis of 3 is several times slower
        plane = out[..., c]
        if tint is None:
            np.multiply(rel, base[c], out=plane)
        else:
            np.multiply(rel, tint[c], out=plane)
            plane += 1
            plane *= base[c]
    return out


def lighting(light: tuple, rng: np.random.Generator) -> np.ndarray:
    """Relative brightness, H x W float32: a gradient towards the light ``(lx, ly)`` and a vignette."""
    g = pixel_grid()
    lx, ly = light
    du, dv = g["u_row"] - CENTRE[0], g["v_col"] - CENTRE[1]
    strength = rng.uniform(0.06, 0.16)
    grad = lx * du / CENTRE[0] + ly * dv / CENTRE[1]
    grad *= strength
    np.negative(grad, out=grad)
    out = rng.uniform(0.92, 1.05) + grad
    r2 = (du / CENTRE[0]) ** 2 + (dv / CENTRE[1]) ** 2
    r2 *= rng.uniform(0.0, 0.08)
    out -= r2
    return out.astype(np.float32)
