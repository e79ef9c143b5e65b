"""Cornell depth: point clouds to depth images (PCD v0.7 ASCII, pixel index, holes), depth tiffs, load_depth
and RGB (src/data/cornell.py, src/data/io.py), against values worked out by hand."""

from __future__ import annotations

import math
import re

import cv2
import numpy as np
import pytest

from helpers import PCD_HEADER, pcd_text, write_text
from src.data.io import DataFormatError
from src.data.cornell import (IMAGE_SHAPE, CornellFormatError, CornellSample, depth_holes, inpaint_depth,
                              MAX_DEPTH_M, load_depth, load_rgb, pcd_raw_depth, points_depth, read_depth_tiff,
                              read_pcd_depth, write_depth_tiff, write_pcd)

H, W = IMAGE_SHAPE


# --------------------------------------------------------------------------
# Point cloud -> depth
# --------------------------------------------------------------------------

# (x, y, z) in mm chosen so |(x, y, z)| is a whole number: 2-3-6-7, 1-4-8-9, 2-6-9-11
POINTS = [  # x, y, z, index, row, col, metres
    (200, 300, 600, 0, 0, 0, 0.7),
    (-100, 400, 800, 645, 1, 5, 0.9),             # 645 = 1 * 640 + 5
    (200, -600, 900, 1283, 2, 3, 1.1),            # 1283 = 2 * 640 + 3
    (0, 0, 800, 640 * 240 + 320, 240, 320, 0.8),
    (-200, -300, -600, 307199, 479, 639, 0.7),    # last pixel
]


def test_pcd_pixel_mapping_and_values(tmp_path):
    path = write_text(tmp_path / "pcd0100.txt", pcd_text([(x, y, z, i) for x, y, z, i, *_ in POINTS]))
    depth = read_pcd_depth(path)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    for x, y, z, index, row, col, metres in POINTS:
        assert index // 640 == row and index % 640 == col
        assert math.isclose(math.sqrt(x * x + y * y + z * z) / 1000, metres, rel_tol=1e-12)
        assert depth[row, col] == np.float32(metres), (row, col)
    # every other pixel is a hole, filled from these points
    assert np.isfinite(depth).all()
    assert depth.min() >= np.float32(0.7) and depth.max() <= np.float32(1.1)


def test_pcd_hole_in_constant_region_is_filled_with_the_constant(tmp_path):
    # every pixel but a 4x4 hole at rows 200..203, cols 300..303; 0.8 m around it, 1.2 m far away
    idx = np.arange(H * W)
    rows, cols = idx // W, idx % W
    hole = (rows >= 200) & (rows < 204) & (cols >= 300) & (cols < 304)
    near = (rows >= 150) & (rows < 250) & (cols >= 250) & (cols < 350)
    z = np.where(near, 800, 1200)[~hole]
    body = "\n".join(f"0 0 {zi} 4.2108e+06 {i}" for zi, i in zip(z, idx[~hole])) + "\n"
    path = write_text(tmp_path / "pcd0100.txt", PCD_HEADER.format(n=len(z)) + body)
    depth = read_pcd_depth(path)
    assert np.isfinite(depth).all() and (depth > 0).all()
    np.testing.assert_allclose(depth[200:204, 300:304], 0.8, atol=1e-5)
    known = ~hole.reshape(H, W)
    expected = np.where(near, 0.8, 1.2).reshape(H, W).astype(np.float32)
    np.testing.assert_array_equal(depth[known], expected[known])


def _gradient_with_holes():
    # depth grows linearly along the columns, from 0.5 m to 1.3 m; a vertical strip and a
    # small square are holes
    depth = np.tile(np.linspace(0.5, 1.3, W, dtype=np.float32), (H, 1))
    holes = np.zeros((H, W), bool)
    holes[:, 300:304] = True
    holes[10:13, 50:53] = True
    return depth, holes


def test_inpaint_fills_between_neighbours():
    depth, holes = _gradient_with_holes()
    filled = inpaint_depth(np.where(holes, np.nan, depth), holes)
    assert filled.dtype == np.float32 and np.isfinite(filled).all()
    strip = filled[:, 300:304]
    assert (strip >= depth[0, 299] - 1e-6).all() and (strip <= depth[0, 304] + 1e-6).all()
    assert (filled[10:13, 50:53] >= depth[0, 49] - 1e-6).all()
    assert (filled[10:13, 50:53] <= depth[0, 53] + 1e-6).all()
    np.testing.assert_allclose(filled[~holes], depth[~holes], rtol=1e-6)


def test_inpaint_keeps_known_pixels_exactly():
    # only holes are filled: a measured depth comes back bit for bit (the [0, 1] rescaling
    # used for inpainting must not round-trip the known pixels)
    depth, holes = _gradient_with_holes()
    filled = inpaint_depth(np.where(holes, np.nan, depth), holes)
    np.testing.assert_array_equal(filled[~holes], depth[~holes])


def test_inpaint_no_valid_pixel_raises():
    with pytest.raises(ValueError):
        inpaint_depth(np.zeros((4, 4), np.float32), np.ones((4, 4), bool))


def test_write_pcd_round_trip(tmp_path):
    xyz = np.array([[200.0, 300.0, 600.0], [0.0, 0.0, 800.0]])
    path = tmp_path / "pcd0100.txt"
    write_pcd(path, xyz, np.array([4.2108e6, 1.0]), np.array([641, 100000]))
    lines = path.read_text().splitlines()
    assert lines[0] == "# .PCD v.7 - Point Cloud Data file format"
    assert "FIELDS x y z rgb index" in lines and "POINTS 2" in lines and "DATA ascii" in lines
    depth = read_pcd_depth(path)
    assert depth[1, 1] == np.float32(0.7)
    assert depth[100000 // 640, 100000 % 640] == np.float32(0.8)
    assert not [p for p in tmp_path.iterdir() if p.name != "pcd0100.txt"]  # no temp file left


def test_write_pcd_returns_the_points_a_reader_parses(tmp_path):
    # 4 decimals of mm, each in its shortest round-trip form: parsing the rows gives the returned values exactly,
    # so points_depth of them is the reader's depth to the bit
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-400, 1200, (500, 3))
    index = rng.choice(640 * 480, 500, replace=False)
    path = tmp_path / "pcd0101.txt"
    written = write_pcd(path, xyz, rng.uniform(0, 1.6e7, 500), index)
    assert np.abs(written - xyz).max() <= 0.5e-4 + 1e-9
    rows = np.array([ln.split() for ln in path.read_text().splitlines()[11:]], dtype=np.float64)
    np.testing.assert_array_equal(rows[:, :3], written)
    np.testing.assert_array_equal(rows[:, 4], index)
    # the rows are Python's "%.4f %.4f %.4f %.6e %d" of the written values (the array formatter, by another method)
    packed = rng.integers(0, 2 ** 24, 500).astype(np.float64)
    written = write_pcd(path, xyz, packed, index)
    expect = "".join(f"{x:.4f} {y:.4f} {z:.4f} {c:.6e} {i}\n" for (x, y, z), c, i in zip(written, packed, index))
    assert path.read_text().split("DATA ascii\n")[1] == expect
    np.testing.assert_array_equal(points_depth(written, index), pcd_raw_depth(path))
    # by hand: a point at (300, 400, 0) mm is 0.5 m away
    assert points_depth(np.array([[300.0, 400.0, 0.0]]), np.array([5]))[0, 5] == np.float32(0.5)


def test_pcd_binary_data_rejected_naming_file_and_line(tmp_path):
    path = write_text(tmp_path / "pcd0100.txt", PCD_HEADER.format(n=1).replace("DATA ascii", "DATA binary"))
    with pytest.raises(CornellFormatError) as err:
        read_pcd_depth(path)
    assert f"{path}:11" in str(err.value)


def test_pcd_without_data_line(tmp_path):
    path = write_text(tmp_path / "pcd0100.txt", "VERSION .7\nFIELDS x y z rgb index\n")
    with pytest.raises(CornellFormatError, match="DATA"):
        read_pcd_depth(path)


def test_pcd_index_outside_image(tmp_path):
    path = write_text(tmp_path / "pcd0100.txt", pcd_text([(0, 0, 800, 0), (0, 0, 800, 307200)]))
    with pytest.raises(CornellFormatError, match="outside"):
        read_pcd_depth(path)


def test_pcd_without_points(tmp_path):
    path = write_text(tmp_path / "pcd0100.txt", PCD_HEADER.format(n=0))
    with pytest.raises(CornellFormatError, match="no valid point"):
        read_pcd_depth(path)


def test_pcd_ragged_or_non_numeric_rows(tmp_path):
    text = pcd_text([(0, 0, 800, 0), (0, 0, 800, 1)])
    for bad in (text + "0 0 800 4.2108e+06\n", text + "0 0 abc 4.2108e+06 2\n"):
        path = write_text(tmp_path / "pcd0100.txt", bad)
        with pytest.raises(CornellFormatError, match="pcd0100.txt"):
            read_pcd_depth(path)


def test_pcd_rows_missing_the_index_field(tmp_path):
    # FIELDS declares five values per row; rows of four ('x y z rgb', no index) are malformed,
    # and must not be read with the rgb value taken for the pixel index
    path = write_text(tmp_path / "pcd0100.txt", PCD_HEADER.format(n=2) + "0 0 800 5\n0 0 800 7\n")
    with pytest.raises(CornellFormatError, match="pcd0100.txt"):
        read_pcd_depth(path)


def test_pcd_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="pcd0100.txt"):
        read_pcd_depth(tmp_path / "pcd0100.txt")


# --------------------------------------------------------------------------
# load_depth, tiffs, RGB
# --------------------------------------------------------------------------

def test_depth_tiff_round_trip(tmp_path):
    depth = np.random.default_rng(0).uniform(0.5, 1.5, (H, W)).astype(np.float32)
    write_depth_tiff(tmp_path / "pcd0100d.tiff", depth)
    back = read_depth_tiff(tmp_path / "pcd0100d.tiff")
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, depth)
    assert [p.name for p in tmp_path.iterdir()] == ["pcd0100d.tiff"]


def test_load_depth_prefers_tiff(tmp_path):
    sample = CornellSample(100, tmp_path)
    write_text(sample.cloud, pcd_text([(0, 0, 800, 0), (0, 0, 800, 307199)]))
    np.testing.assert_array_equal(load_depth(sample), np.full((H, W), 0.8, np.float32))
    write_depth_tiff(sample.depth_tiff, np.full((H, W), 0.5, np.float32))
    np.testing.assert_array_equal(load_depth(sample), np.full((H, W), 0.5, np.float32))


def test_load_depth_without_tiff_or_cloud(tmp_path):
    with pytest.raises(FileNotFoundError, match="pcd0100.txt"):
        load_depth(CornellSample(100, tmp_path))


def test_load_depth_inpaints_tiff_holes(tmp_path):
    sample = CornellSample(100, tmp_path)
    depth = np.full((H, W), 0.6, np.float32)
    depth[100:105, 200:205] = np.nan
    depth[300, 400] = 0.0
    depth[301, 401] = -1.0
    depth[0, 0] = np.inf
    write_depth_tiff(sample.depth_tiff, depth)
    got = load_depth(sample)
    assert np.isfinite(got).all() and (got > 0).all()
    np.testing.assert_allclose(got, 0.6, atol=1e-6)


def test_one_huge_depth_pixel_is_a_hole_not_an_inf_in_the_stored_float16(tmp_path):
    """Issue #21: a 7e4 pixel (or 65535, a uint16 tiff's "no reading" taken as metres) is past float16's
    65504; stored as it was, it became inf and made the loss NaN. It is a hole now, inpainted from its
    neighbours like a NaN."""
    sample = CornellSample(100, tmp_path)
    depth = np.full((H, W), 0.6, np.float32)
    depth[240, 320] = 7e4
    depth[10, 10] = 65535.0
    depth[20, 20] = MAX_DEPTH_M + 1.0
    write_depth_tiff(sample.depth_tiff, depth)
    got = load_depth(sample)
    np.testing.assert_allclose(got, 0.6, atol=1e-6)
    assert np.isfinite(got.astype(np.float16)).all()
    # the limit itself is a depth, past it a hole
    assert not depth_holes(np.array([MAX_DEPTH_M]))[0] and depth_holes(np.array([MAX_DEPTH_M * 1.01]))[0]


def test_load_depth_all_holes_tiff(tmp_path):
    sample = CornellSample(100, tmp_path)
    write_depth_tiff(sample.depth_tiff, np.full((H, W), np.nan, np.float32))
    with pytest.raises(CornellFormatError, match="pcd0100d.tiff"):
        load_depth(sample)


def test_unreadable_tiff_names_file(tmp_path):
    path = write_text(tmp_path / "pcd0100d.tiff", "not a tiff")
    with pytest.raises(DataFormatError, match="pcd0100d.tiff"):
        read_depth_tiff(path)


def test_load_rgb_is_rgb_order(tmp_path):
    bgr = np.zeros((H, W, 3), np.uint8)
    bgr[0, 0] = (255, 0, 0)       # blue in OpenCV's BGR
    bgr[1, 2] = (0, 0, 200)       # red
    cv2.imwrite(str(tmp_path / "pcd0100r.png"), bgr)
    rgb = load_rgb(tmp_path / "pcd0100r.png")
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[0, 0]) == (0, 0, 255) and tuple(rgb[1, 2]) == (200, 0, 0)


def test_load_rgb_missing_names_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="pcd0100r.png"):
        load_rgb(tmp_path / "pcd0100r.png")


def test_load_rgb_corrupt_names_file(tmp_path):
    path = tmp_path / "pcd0100r.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 10)
    with pytest.raises(DataFormatError, match="pcd0100r.png"):
        load_rgb(path)


@pytest.mark.parametrize("kind, words", [
    ("uint8", "holds uint8 integers, not float metres"),
    ("uint16", "holds uint16 integers, not float metres"),
    ("millimetres", "median depth 700, beyond 20 m, so it is not in metres"),
    ("png", "is a PNG (its first bytes are"),
])
def test_depth_tiffs_in_other_units_or_formats_are_refused_by_name(kind, words, tmp_path):
    """Issue #21: a depth that would be read as metres and be wrong is one clear error naming the file."""
    import cv2

    from src.data import cornell

    path = tmp_path / "pcd0100d.tiff"
    metres = np.full((48, 64), 0.7, np.float32)
    if kind == "uint8":
        cv2.imwrite(str(path), (metres * 100).astype(np.uint8))
    elif kind == "uint16":
        cv2.imwrite(str(path), (metres * 1000).astype(np.uint16))
    elif kind == "millimetres":
        cornell.write_depth_tiff(path, metres * 1000)
    else:
        ok, buf = cv2.imencode(".png", (metres * 1000).astype(np.uint16))
        path.write_bytes(buf.tobytes())
    with pytest.raises(cornell.DataFormatError) as info:
        cornell.read_depth_tiff(path)
    assert str(info.value).startswith(f"depth image {path}") and words in str(info.value)
    cornell.write_depth_tiff(path, metres)
    assert cornell.read_depth_tiff(path) == pytest.approx(metres)          # float metres: read as they are


@pytest.mark.parametrize("change, words", [
    (("POINTS 3", "POINTS 6"), "the header says POINTS 6 but the file has 3 point rows (truncated)"),
    (("POINTS 3", "POINTS 2"), "the header says POINTS 2 but the file has 3 point rows (extra rows)"),
    (("WIDTH 3", "WIDTH 4"), "the header says WIDTH 4 x HEIGHT 1 but POINTS 3"),
    (("POINTS 3", "POINTS three"), "POINTS must be one whole number"),
])
def test_pcd_header_counts_that_disagree_with_the_rows_are_refused(change, words, tmp_path):
    """Issue #21: a cloud cut short is not read as a frame with half its pixels filled."""
    from src.data import cornell

    text = pcd_text([(x, y, z, i) for x, y, z, i, *_ in POINTS[:3]])
    assert change[0] in text
    path = write_text(tmp_path / "pcd0100.txt", text.replace(change[0], change[1]))
    with pytest.raises(cornell.CornellFormatError, match=re.escape(words)):
        cornell.read_pcd_depth(path)
    write_text(path, text)
    assert cornell.read_pcd_depth(path).shape == IMAGE_SHAPE             # the consistent cloud reads
