"""Property-based fuzzing of every file reader (issue #21 item 8): for any generated file, a reader either
returns data that passes validation (finite, in range, the right shape) or raises a ``RectgraspError`` that
names the file. Never another exception, never a non-finite value. Bounded (``max_examples``, no deadline)
so that the whole suite runs over a thousand generated files in well under a minute."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in the dev extra")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from src.camera import load_camera  # noqa: E402
from src.data import cornell, jacquard  # noqa: E402
from src.errors import RectgraspError  # noqa: E402
from src.grasp import grasps_to_corners  # noqa: E402

FUZZ = settings(max_examples=250, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SCRATCH = Path(tempfile.mkdtemp(prefix="rectgrasp-fuzz-"))

number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(repr),
    st.integers(-10 ** 12, 10 ** 12).map(str),
    st.sampled_from(["NaN", "nan", "inf", "-inf", "1e30", "4e9", "3_0_0", "１２", "0x10", "", "--1", "1e", ".",
                     "12.5.3", "\u00a0", "٣"]),
)
line = st.one_of(
    st.tuples(number, number).map(" ".join),
    st.tuples(number, number).map(lambda t: f"  {t[0]}\t{t[1]}  "),
    st.lists(number, max_size=4).map(" ".join),
    st.text(max_size=12),
)


def _check_error(exc: RectgraspError, path: Path) -> None:
    assert str(path) in str(exc), f"the error does not name the file: {exc}"
    assert "\n" not in str(exc).strip()


def _write(name: str, data: bytes) -> Path:
    path = SCRATCH / name
    path.write_bytes(data)
    return path


#: a real-looking rectangle: four corner lines of a grasp somewhere near a 640 x 480 image
rectangle = st.tuples(st.floats(-400, 1100), st.floats(-400, 900), st.floats(-3.2, 3.2), st.floats(0, 90),
                      st.floats(0, 60)).map(
    lambda g: [f"{x:.2f} {y:.2f}" for x, y in grasps_to_corners(np.asarray([g], dtype=np.float64))[0]])
cpos_lines = st.lists(st.one_of(rectangle, rectangle, line.map(lambda t: [t])), max_size=5).map(
    lambda groups: [ln for g in groups for ln in g])


@FUZZ
@given(lines=cpos_lines, bom=st.booleans(), size=st.sampled_from([None, (640, 480), (224, 224)]))
def test_cpos_reader(lines, bom, size):
    path = _write("pcd0100cpos.txt", (("\ufeff" if bom else "") + "\n".join(lines)).encode("utf-8", "replace"))
    try:
        r = cornell.read_rectangles(path, size)
    except RectgraspError as exc:
        _check_error(exc, path)
        return
    c = r.corners
    assert c.ndim == 3 and c.shape[1:] == (4, 2) and np.isfinite(c).all()
    assert (cornell.proper_rectangles(c) if len(c) else np.ones(0, bool)).all()
    if size is not None and len(c):
        centre = c.mean(axis=1)
        assert (np.abs(centre) <= 2 * max(size)).all()


depth_array = st.tuples(
    st.sampled_from([np.uint8, np.uint16, np.float32, np.float64, np.int32]),
    st.integers(1, 12), st.integers(1, 12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=1, max_size=8),
)


@FUZZ
@given(spec=depth_array, garbage=st.one_of(st.none(), st.binary(max_size=64)))
def test_depth_tiff_reader(spec, garbage):
    dtype, h, w, values = spec
    if garbage is not None:
        path = _write("pcd0100d.tiff", garbage)
    else:
        arr = np.resize(np.asarray(values, dtype=np.float64), h * w).reshape(h, w)
        with np.errstate(invalid="ignore", over="ignore"):
            arr = np.nan_to_num(arr, nan=0, posinf=0, neginf=0).clip(0, 60000).astype(dtype) \
                if np.issubdtype(dtype, np.integer) else arr.astype(dtype)
        ok, buf = cv2.imencode(".tiff", arr)
        if not ok:
            return
        path = _write("pcd0100d.tiff", buf.tobytes())
    try:
        depth = cornell.read_depth_tiff(path)
    except RectgraspError as exc:
        _check_error(exc, path)
        return
    assert depth.dtype == np.float32 and depth.ndim == 2
    holes = cornell.depth_holes(depth)
    if not holes.all():
        filled = cornell.inpaint_depth(depth, holes)
        assert np.isfinite(filled).all() and (filled > 0).all() and (filled <= cornell.MAX_DEPTH_M).all()


# the reader takes any image shape: a 24 x 32 one parses, bounds-checks and fills exactly as 480 x 640 does,
# and fills its holes in a fraction of the time (250 examples: 0.7 s here, against 3.2 s at 480 x 640)
PCD_SHAPE = (24, 32)
pcd_row = st.tuples(st.floats(-2e3, 2e3, width=32), st.floats(-2e3, 2e3, width=32), st.floats(-2e3, 3e3, width=32),
                    st.integers(-5, PCD_SHAPE[0] * PCD_SHAPE[1] + 5))


@FUZZ
@given(rows=st.lists(pcd_row, max_size=12), points=st.one_of(st.none(), st.integers(0, 20)),
       width=st.one_of(st.none(), st.integers(0, 20)), junk=st.lists(line, max_size=2),
       data=st.sampled_from(["DATA ascii", "DATA binary", "", "DATA"]))
def test_pcd_reader(rows, points, width, junk, data):
    header = ["# .PCD v.7", "VERSION .7", "FIELDS x y z rgb index"]
    if width is not None:
        header += [f"WIDTH {width}", "HEIGHT 1"]
    if points is not None:
        header.append(f"POINTS {points}")
    header.append(data)
    body = [f"{x} {y} {z} 4.2e+06 {i}" for x, y, z, i in rows] + list(junk)
    path = _write("pcd0100.txt", "\n".join(header + body).encode("utf-8", "replace"))
    try:
        depth = cornell.read_pcd_depth(path, PCD_SHAPE)
    except RectgraspError as exc:
        _check_error(exc, path)
        return
    assert depth.shape == PCD_SHAPE and np.isfinite(depth).all() and (depth > 0).all()


grasp_field = st.one_of(number, st.floats(-500, 500).map(lambda v: f"{v:.2f}"))


@FUZZ
@given(lines=st.lists(st.one_of(st.lists(grasp_field, min_size=5, max_size=5).map(";".join),
                                st.lists(grasp_field, max_size=7).map(";".join), st.text(max_size=10)),
                      max_size=10))
def test_jacquard_grasps_reader(lines):
    path = _write("0_abc_grasps.txt", "\n".join(lines).encode("utf-8", "replace"))
    try:
        g = jacquard.read_grasps(path)
    except RectgraspError as exc:
        _check_error(exc, path)
        return
    assert g.grasps.shape[1:] == (5,) and np.isfinite(g.grasps).all()
    assert (g.grasps[:, 3] > 0).all() and (g.grasps[:, 4] > 0).all()
    assert np.isfinite(g.corners).all()


yaml_value = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10 ** 9, 10 ** 9).map(str),
                       st.sampled_from(["null", "[]", "[1, 2]", "'x'", "1e308", "-5", "0", "[525, 0, 320, 0, 525, 240, 0, 0, 1]"]))


VALID_CAMERA = {"fx": "525", "fy": "525", "cx": "319.5", "cy": "239.5", "width": "640", "height": "480"}


@FUZZ
@given(fields=st.dictionaries(st.sampled_from(["K", "k", "fx", "fy", "cx", "cy", "width", "height", "image_width",
                                               "image_height", "camera_matrix", "other"]), yaml_value, max_size=3),
       drop=st.lists(st.sampled_from(sorted(VALID_CAMERA)), max_size=2),
       garbage=st.one_of(st.none(), st.none(), st.text(max_size=30)))
def test_camera_reader(fields, drop, garbage):
    """A valid camera file with up to three fields replaced or added and up to two removed, or garbage."""
    merged = {k: v for k, v in VALID_CAMERA.items() if k not in drop} | fields
    text = garbage if garbage is not None else "\n".join(f"{k}: {v}" for k, v in merged.items())
    path = _write("camera.yaml", text.encode("utf-8", "replace"))
    try:
        cam = load_camera(path)
    except RectgraspError as exc:
        _check_error(exc, path)
        return
    for v in (cam.fx, cam.fy, cam.cx, cam.cy):
        assert math.isfinite(v)
    assert cam.fx > 0 and cam.fy > 0
