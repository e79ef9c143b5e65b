"""The camera: pinhole intrinsics, what a depth image's numbers mean, and a grasp in metres.

Frame and units
---------------
Camera-frame grasps are in the **OpenCV / ROS optical frame** of the camera
(ROS REP 103's ``*_optical_frame``): ``x`` right, ``y`` down, ``z`` forward
along the optical axis, in metres. Pixel ``(u, v)`` is (column, row) with
pixel centres at integer coordinates, the convention of ROS ``camera_info``'s
``K`` and of :mod:`src.grasp`. A point at depth ``z`` seen at pixel ``(u, v)``
is ``((u - cx) z / fx, (v - cy) z / fy, z)``. Images are taken as rectified:
lens distortion is not modelled (a ``camera_info`` with non-zero ``D`` is
accepted with a warning; give the ``image_rect`` stream's intrinsics).

What a depth image holds (:data:`DEPTH_KINDS`)
----------------------------------------------
* ``z``: the distance along the optical axis. ROS depth images (REP 118),
  RealSense, Kinect and most RGB-D drivers write this.
* ``euclidean``: the distance from the camera centre, ``|(x, y, z)|``. The
  Cornell depth images this project makes from the point clouds
  (:func:`src.data.cornell.read_pcd_depth`, GG-CNN's preprocessing) and the
  synthetic set (:mod:`src.data.synthetic.camera`) hold this. Its ``z`` is
  ``d / sqrt(1 + ((u - cx) / fx)^2 + ((v - cy) / fy)^2)``: up to 25 % less in
  the corners of a 640 x 480 image at f = 525 px.

A grasp in metres (:func:`camera_grasp`)
----------------------------------------
The depth of a rectangle is the **median of the valid depths, each turned
into z, over the central part of the rectangle** (:data:`DEPTH_REGION` of
the opening times that of the jaw, about the centre; holes are skipped).
The middle of a grasp rectangle lies on the object, its ends beside it; the
median ignores speckle and the odd table pixel. When the central part has no
valid depth the whole rectangle is used, and the record says so. From that
``z``: the centre back-projected; the in-plane rotation about the optical
axis, which is the rectangle's ``theta`` itself (both turn ``+x`` towards
``+y``: clockwise on screen is a positive rotation about ``+z``); the opening
``w`` and jaw ``h`` in metres, the pixel lengths at that depth; the approach
(top-down: the camera's ``+z``, ``[0, 0, 1]``).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from .errors import ConfigError, DataError
from .grasp import grasp_frame

log = logging.getLogger(__name__)

DEPTH_KINDS = ("z", "euclidean")
#: the depth statistic is taken over this fraction of the opening times this fraction of the jaw
DEPTH_REGION = 0.5
FRAME = ("camera optical frame (OpenCV / ROS *_optical_frame): x right, y down, z forward along the "
         "optical axis; metres")
APPROACH = (0.0, 0.0, 1.0)
INTRINSICS = ("fx", "fy", "cx", "cy")
#: the largest image side and focal length a camera file may give, pixels
MAX_IMAGE_SIDE, MAX_FOCAL_PX = 100_000, 1e8


class CameraError(ConfigError):
    """Intrinsics that cannot be used; the message names the file or key."""


class DepthError(DataError):
    """A rectangle without a valid depth under it."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: focal lengths and principal point in pixels, and the image size it is for."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None
    source: str = "settings"

    def __post_init__(self):
        for key in INTRINSICS:
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise CameraError(f"camera {key} must be a number, got {v!r} ({self.source})")
        if self.fx <= 0 or self.fy <= 0:
            raise CameraError(f"camera focal lengths must be positive, got fx={self.fx} fy={self.fy} "
                              f"({self.source})")
        for key in ("width", "height"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, int) and 1 <= v <= MAX_IMAGE_SIDE):
                raise CameraError(f"camera {key} must be a whole number of pixels, 1 to {MAX_IMAGE_SIDE}, got "
                                  f"{v!r} ({self.source})")
        # a focal length beyond every real lens (in pixels: f = side / (2 tan(fov / 2)); a 0.1-degree field
        # of view on a 100,000-pixel side is 5.7e7) is a unit or typing mistake, not a camera
        if max(self.fx, self.fy) > MAX_FOCAL_PX:
            raise CameraError(f"camera focal length fx={self.fx} fy={self.fy} is beyond {MAX_FOCAL_PX:g} pixels: "
                              f"give it in pixels ({self.source})")

    def check_size(self, width: int, height: int, what: str) -> None:
        """Refuse an image of another size than the camera's (when the camera states one)."""
        if self.width is None or self.height is None:
            return
        if (int(width), int(height)) != (self.width, self.height):
            raise DataError(f"{what} is {width}x{height} but the camera ({self.source}) is for {self.width}x"
                            f"{self.height} images: give the intrinsics of the stream these images come from "
                            f"(scale K with the image when it was resized)")

    def ray(self, u, v):
        """``|(x, y, z)| / z`` of the ray through pixel ``(u, v)``: Euclidean depth per unit of z."""
        return np.sqrt(1 + ((np.asarray(u, np.float64) - self.cx) / self.fx) ** 2
                       + ((np.asarray(v, np.float64) - self.cy) / self.fy) ** 2)

    def z_of(self, depth, u, v, kind: str):
        """The z of depth values ``depth`` at pixels ``(u, v)``, for a depth image of ``kind``."""
        check_depth_kind(kind)
        depth = np.asarray(depth, np.float64)
        return depth / self.ray(u, v) if kind == "euclidean" else depth

    def back_project(self, u: float, v: float, z: float) -> np.ndarray:
        """The camera-frame point ``(x, y, z)`` seen at pixel ``(u, v)`` at depth ``z``."""
        return np.array([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], np.float64)

    def metres_along(self, pixels: float, angle: float, z: float) -> float:
        """The length in metres, at depth ``z``, of ``pixels`` image pixels in direction ``angle``."""
        return float(pixels * z * math.hypot(math.cos(angle) / self.fx, math.sin(angle) / self.fy))

    def to_dict(self) -> dict[str, Any]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width,
                "height": self.height, "source": self.source}


def check_depth_kind(kind: str) -> None:
    if kind not in DEPTH_KINDS:
        raise CameraError(f"depth_kind must be one of {', '.join(DEPTH_KINDS)} (z: distance along the optical "
                          f"axis, as ROS depth images; euclidean: distance from the camera, as Cornell's and "
                          f"the synthetic set's), got {kind!r}")


# --------------------------------------------------------------------------
# Intrinsics from a file or from settings
# --------------------------------------------------------------------------

def _matrix(value, what: str) -> np.ndarray:
    try:
        k = np.asarray(value, dtype=np.float64).reshape(3, 3)
    except (TypeError, ValueError):
        raise CameraError(f"{what} must be 9 numbers or a 3x3 matrix (row-major), got {value!r}") from None
    if not np.allclose(k[2], [0, 0, 1]) or k[1, 0] != 0:
        raise CameraError(f"{what} is not a pinhole camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]: {k.tolist()}")
    if k[0, 1] != 0:
        raise CameraError(f"{what} has a skew of {k[0, 1]}; only skew-free cameras are supported")
    return k


def _size(fields: Mapping, source: str, *keys) -> int | None:
    for key in keys:
        value = fields.get(key)
        if value is not None:
            if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                    or value != int(value)):
                raise CameraError(f"camera {key} in {source} must be a whole number of pixels, got {value!r}")
            return int(value)
    return None


def _number(fields: Mapping, key: str, source: str) -> float:
    value = fields[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CameraError(f"camera {key} in {source} must be a number, got {value!r}")
    return float(value)


def camera_from_fields(fields: Mapping, source: str) -> Camera:
    """A camera from ROS ``camera_info`` fields: ``K`` (or ROS 2's ``k``) with ``width`` / ``height``;
    also the calibration file's ``camera_matrix.data`` with ``image_width`` / ``image_height``, or
    plain ``fx``, ``fy``, ``cx``, ``cy``."""
    if not isinstance(fields, Mapping):
        raise CameraError(f"camera file {source} does not hold a mapping of camera_info fields")
    key = next((k for k in ("K", "k") if fields.get(k) is not None), None)
    if key is not None:
        k = _matrix(fields[key], f"{key} in {source}")
    elif isinstance(fields.get("camera_matrix"), Mapping):
        k = _matrix(fields["camera_matrix"].get("data"), f"camera_matrix.data in {source}")
    elif all(fields.get(k) is not None for k in INTRINSICS):
        fx, fy, cx, cy = (_number(fields, name, source) for name in ("fx", "fy", "cx", "cy"))
        k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)
    else:
        raise CameraError(f"camera file {source} has no intrinsics: give K (9 numbers, row-major, as ROS "
                          f"camera_info), camera_matrix.data, or fx, fy, cx, cy")
    dist = fields.get("D", fields.get("d"))
    if dist is None and isinstance(fields.get("distortion_coefficients"), Mapping):
        dist = fields["distortion_coefficients"].get("data")
    try:
        distorted = dist is not None and bool(np.any(np.asarray(dist, dtype=np.float64) != 0))
    except (TypeError, ValueError):
        raise CameraError(f"distortion coefficients in {source} must be numbers, got {dist!r}") from None
    if distorted:
        log.warning("%s: the distortion coefficients are ignored; the images are taken as rectified", source)
    return Camera(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                  _size(fields, source, "width", "image_width"), _size(fields, source, "height", "image_height"),
                  source)


def load_camera(path: str | Path) -> Camera:
    """A camera from a YAML or JSON file of ROS ``camera_info`` fields (see :func:`camera_from_fields`)."""
    path = Path(path)
    if not path.is_file():
        raise CameraError(f"camera file {path} does not exist")
    try:
        text = path.read_text()
        docs = [json.loads(text)] if path.suffix.lower() == ".json" else list(yaml.safe_load_all(text))
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise CameraError(f"camera file {path} cannot be read as {path.suffix.lstrip('.').upper() or 'YAML'}: "
                          f"{str(exc).splitlines()[0]}") from None
    fields = next((d for d in docs if d), None)      # `rostopic echo` output ends with a '---' document
    return camera_from_fields(fields, str(path))


def camera_from_setting(setting) -> Camera | None:
    """``camera=FILE``, or ``camera.fx/fy/cx/cy`` (with optional ``width``/``height``), or ``camera.file``;
    ``None`` when no intrinsics are given."""
    if setting is None:
        return None
    if isinstance(setting, (str, Path)):
        return load_camera(setting)
    fields = {k: setting.get(k) for k in ("file", *INTRINSICS, "width", "height")}
    given = [k for k in INTRINSICS if fields[k] is not None]
    if fields["file"] is not None:
        if given:
            raise CameraError(f"give the camera as camera.file or as camera.{'/'.join(INTRINSICS)}, not both "
                              f"(got camera.file and camera.{', camera.'.join(given)})")
        return load_camera(fields["file"])
    if not given:
        return None
    missing = [k for k in INTRINSICS if fields[k] is None]
    if missing:
        raise CameraError(f"camera intrinsics need all of camera.fx, camera.fy, camera.cx, camera.cy; missing "
                          f"camera.{', camera.'.join(missing)}")
    try:
        values = {k: float(fields[k]) for k in INTRINSICS}
    except (TypeError, ValueError):
        raise CameraError(f"camera.fx/fy/cx/cy must be numbers, got {[fields[k] for k in INTRINSICS]}") from None
    size = [None if fields[k] is None else int(fields[k]) for k in ("width", "height")]
    return Camera(**values, width=size[0], height=size[1], source="camera.fx/fy/cx/cy")


# --------------------------------------------------------------------------
# A grasp in metres
# --------------------------------------------------------------------------

def rectangle_pixels(grasp, shape, fraction: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Columns and rows of the pixels whose centres lie in the central ``fraction`` (of the opening and of
    the jaw) of a grasp rectangle; at least the pixel under the centre when that is in the image."""
    x, y, theta, w, h = (float(v) for v in grasp)
    a = max(abs(w) * fraction / 2, 0.5)
    b = max(abs(h) * fraction / 2, 0.5)
    r = math.hypot(a, b)
    rows, cols = shape[:2]
    u0, u1 = max(0, math.floor(x - r)), min(cols - 1, math.ceil(x + r))
    v0, v1 = max(0, math.floor(y - r)), min(rows - 1, math.ceil(y + r))
    if u0 > u1 or v0 > v1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    v, u = np.mgrid[v0:v1 + 1, u0:u1 + 1]
    along, across = grasp_frame(u, v, x, y, theta)
    inside = (np.abs(along) <= a) & (np.abs(across) <= b)
    return u[inside], v[inside]


def grasp_depth(grasp, depth: np.ndarray, valid: np.ndarray, camera: Camera, kind: str,
                fraction: float = DEPTH_REGION) -> dict[str, Any]:
    """The rectangle's depth: the median z of the valid pixels in its central part (see the module
    docstring), with the pixels used, the holes skipped and the region; :class:`DepthError` when the
    whole rectangle has no valid depth."""
    for region, frac in (("central", fraction), ("whole rectangle", 1.0)):
        u, v = rectangle_pixels(grasp, depth.shape, frac)
        ok = valid[v, u]
        if ok.any():
            z = camera.z_of(depth[v[ok], u[ok]], u[ok], v[ok], kind)
            return {"statistic": "median", "z_m": float(np.median(z)), "region": region,
                    "region_fraction": frac, "pixels": int(ok.sum()), "holes_skipped": int((~ok).sum()),
                    "depth_kind": kind}
    raise DepthError("no valid depth under the rectangle")


def camera_grasp(grasp, depth: np.ndarray, valid: np.ndarray, camera: Camera, kind: str,
                 fraction: float = DEPTH_REGION) -> dict[str, Any]:
    """One image-pixel grasp ``(x, y, theta, w, h)`` in the camera frame (module docstring)."""
    x, y, theta, w, h = (float(v) for v in grasp)
    d = grasp_depth(grasp, depth, valid, camera, kind, fraction)
    z = d["z_m"]
    c, s = math.cos(theta), math.sin(theta)
    return {
        "position_m": [float(v) for v in camera.back_project(x, y, z)],
        "rotation_z_rad": theta,
        "rotation_z_deg": math.degrees(theta),
        # rotation about +z by theta: columns are the opening axis, the jaw axis and the approach
        "rotation_matrix": [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        "quaternion_xyzw": [0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)],
        "opening_axis": [c, s, 0.0],
        "approach": list(APPROACH),
        "width_m": camera.metres_along(w, theta, z),
        "jaw_m": camera.metres_along(h, theta + math.pi / 2, z),
        "depth": d,
    }


def camera_record(camera: Camera, kind: str, fraction: float = DEPTH_REGION) -> dict[str, Any]:
    """What a prediction record says about its camera-frame grasps, once per image."""
    return {**camera.to_dict(), "frame": FRAME, "depth_kind": kind,
            "depth_statistic": (f"median of the valid depths (as z) over the central {fraction:.0%} of the "
                                f"opening x {fraction:.0%} of the jaw of each rectangle, holes skipped; the whole "
                                f"rectangle when that has none"),
            "rotation": "rotation_z about the optical axis (+z), from +x towards +y: the rectangle's theta; "
                        "a parallel-jaw grasp is the same after a half turn",
            "approach": "top-down along the camera's +z"}
