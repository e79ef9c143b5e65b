"""The Cornell reader on small hand-made files whose expected numbers are worked out by hand."""

from __future__ import annotations

import logging
import math

import cv2
import re

import numpy as np
import pytest

from src.data.io import DataFormatError
from src.data.cornell import (IMAGE_SHAPE, CornellFormatError, CornellSample, depth_holes, discover, inpaint_depth,
                              MAX_DEPTH_M, load_depth, load_rgb, pcd_raw_depth, points_depth, read_depth_tiff,
                              read_object_ids, read_pcd_depth, read_rectangles, write_depth_tiff, write_pcd)

H, W = IMAGE_SHAPE

PCD_HEADER = """\
# .PCD v.7 - Point Cloud Data file format
VERSION .7
FIELDS x y z rgb index
SIZE 4 4 4 4 4
TYPE F F F F U
COUNT 1 1 1 1 1
WIDTH {n}
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS {n}
DATA ascii
"""


def write_text(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def touch_sample(folder, sample_id):
    """A positive-label file is all discovery looks for."""
    return write_text(folder / f"pcd{sample_id:04d}cpos.txt", "")


def pcd_text(rows):
    """A Cornell-style ASCII cloud from ``(x, y, z, index)`` rows (rgb made up, as in the real files)."""
    body = "".join(f"{x} {y} {z} 4.2108e+06 {i}\n" for x, y, z, i in rows)
    return PCD_HEADER.format(n=len(rows)) + body


# --------------------------------------------------------------------------
# Rectangles
# --------------------------------------------------------------------------

def test_rectangles_tolerate_whitespace_and_blank_lines(tmp_path):
    path = write_text(tmp_path / "pcd0100cpos.txt",
                      "253 319.7 \n"
                      "309\t315  \n"
                      "\n"
                      "  307 339\t\n"
                      "254 341\n"
                      "\n\n"
                      "10.5 20.25\n30 21\r\n30 32\n10.5 31\n   \n")
    rects = read_rectangles(path)
    assert rects.dropped_nan == 0
    assert rects.corners.dtype == np.float64
    np.testing.assert_array_equal(rects.corners, [
        [[253, 319.7], [309, 315], [307, 339], [254, 341]],
        [[10.5, 20.25], [30, 21], [30, 32], [10.5, 31]],
    ])


def test_nan_rectangles_dropped_counted_and_logged_once(tmp_path, caplog):
    # (the kept rectangles are real ones: a 10 x 5 box and a tilted square; degenerate ones are dropped
    # on their own count, see test_degenerate_rectangles_are_dropped_and_counted)
    path = write_text(tmp_path / "pcd0101cpos.txt",
                      "1 2\n11 2\n11 7\n1 7\n"
                      "NaN NaN\nNaN NaN\n9 9\n9 9\n"       # NaN rectangle (Cornell writes 'NaN')
                      "10 11\n14 14\n11 18\n7 15\n"
                      "1 1\n2 2\n3 nan\n4 4\n")             # one NaN coordinate is enough
    with caplog.at_level(logging.INFO, logger="src.data.cornell"):
        rects = read_rectangles(path)
    assert rects.dropped_nan == 2 and rects.dropped_degenerate == 0
    np.testing.assert_array_equal(rects.corners, [
        [[1, 2], [11, 2], [11, 7], [1, 7]],
        [[10, 11], [14, 14], [11, 18], [7, 15]],
    ])
    records = [r for r in caplog.records if str(path) in r.getMessage()]
    assert len(records) == 1
    assert "2" in records[0].getMessage()


def test_no_nan_no_log(tmp_path, caplog):
    path = write_text(tmp_path / "pcd0101cpos.txt", "1 2\n11 2\n11 7\n1 7\n")
    with caplog.at_level(logging.INFO, logger="src.data.cornell"):
        assert read_rectangles(path).dropped_nan == 0
    assert not caplog.records


def test_degenerate_rectangles_are_dropped_and_counted(tmp_path, caplog):
    """Issue #21: zero-area and self-crossing rectangles were accepted; they are dropped, counted, warned."""
    path = write_text(tmp_path / "pcd0101cpos.txt",
                      "\ufeff1 2\n11 2\n11 7\n1 7\n"        # a UTF-8 byte-order mark, then a 10 x 5 box
                      "1 2\n3 4\n5 6\n7 8\n"                # collinear: no area
                      "0 0\n10 10\n10 0\n0 10\n"            # a bow-tie: its edges cross
                      "5 5\n5 5\n5 5\n5 5\n")               # one point
    with caplog.at_level(logging.WARNING, logger="src.data.cornell"):
        rects = read_rectangles(path)
    assert rects.dropped_degenerate == 3 and rects.dropped_nan == 0
    np.testing.assert_array_equal(rects.corners, [[[1, 2], [11, 2], [11, 7], [1, 7]]])
    assert any("3 degenerate" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("token", ["3_0_0", "inf", "-Infinity", "\u0663", "1e30e2", "0x10"])
def test_numbers_that_no_label_file_means_are_refused_naming_the_line(tmp_path, token):
    path = write_text(tmp_path / "pcd0101cpos.txt", f"1 2\n11 2\n11 {token}\n1 7\n")
    with pytest.raises(CornellFormatError, match=f"{path}:3: not a number"):
        read_rectangles(path)


def test_incomplete_rectangle_names_file_and_line(tmp_path):
    # four point lines, a blank line, then a fifth point on line 6
    path = write_text(tmp_path / "pcd0102cpos.txt", "1 2\n3 4\n5 6\n7 8\n\n9 10\n")
    with pytest.raises(CornellFormatError) as err:
        read_rectangles(path)
    assert f"{path}:6" in str(err.value)
    assert "multiple of 4" in str(err.value)


def test_non_number_names_file_and_line(tmp_path):
    path = write_text(tmp_path / "pcd0103cneg.txt", "1 2\n3 4\n5 abc\n7 8\n")
    with pytest.raises(CornellFormatError) as err:
        read_rectangles(path)
    assert f"{path}:3" in str(err.value)
    assert "abc" in str(err.value)


def test_wrong_field_count_names_file_and_line(tmp_path):
    path = write_text(tmp_path / "pcd0103cneg.txt", "1 2\n3 4 5\n5 6\n7 8\n")
    with pytest.raises(CornellFormatError) as err:
        read_rectangles(path)
    assert f"{path}:2" in str(err.value)


@pytest.mark.parametrize("text", ["", "\n\n", "  \t \n"])
def test_empty_positive_file_gives_no_rectangles(tmp_path, text):
    rects = read_rectangles(write_text(tmp_path / "pcd0104cpos.txt", text))
    assert rects.corners.shape == (0, 4, 2)
    assert rects.dropped_nan == 0


def test_missing_rectangle_file_names_itself(tmp_path):
    path = tmp_path / "pcd0105cpos.txt"
    with pytest.raises(CornellFormatError, match="pcd0105cpos.txt"):
        read_rectangles(path)


# --------------------------------------------------------------------------
# Discovery
# --------------------------------------------------------------------------

def test_discover_official_folders_sorted(tmp_path):
    for folder, sid in [("02", 200), ("01", 101), ("01", 100), ("10", 1034)]:
        touch_sample(tmp_path / folder, sid)
    # look-alikes that are not samples
    write_text(tmp_path / "01" / "pcd0100cneg.txt", "")
    write_text(tmp_path / "01" / "pcd100cpos.txt", "")
    write_text(tmp_path / "01" / ".pcd0107cpos.txt.abc.tmp", "")
    samples = discover(tmp_path)
    assert [s.id for s in samples] == [100, 101, 200, 1034]
    assert [s.folder for s in samples] == [tmp_path / "01", tmp_path / "01", tmp_path / "02", tmp_path / "10"]
    s = samples[0]
    assert s.name == "pcd0100"
    assert s.pos == tmp_path / "01" / "pcd0100cpos.txt"
    assert s.neg == tmp_path / "01" / "pcd0100cneg.txt"
    assert s.rgb == tmp_path / "01" / "pcd0100r.png"
    assert s.depth_tiff == tmp_path / "01" / "pcd0100d.tiff"
    assert s.cloud == tmp_path / "01" / "pcd0100.txt"


def test_discover_flat_folder(tmp_path):
    for sid in (5, 3, 4):
        touch_sample(tmp_path, sid)
    assert discover(tmp_path) == [CornellSample(i, tmp_path) for i in (3, 4, 5)]


def test_discover_kaggle_nesting(tmp_path):
    touch_sample(tmp_path / "archive" / "02", 200)
    touch_sample(tmp_path / "archive" / "01", 100)
    assert discover(tmp_path) == [CornellSample(100, tmp_path / "archive" / "01"),
                                  CornellSample(200, tmp_path / "archive" / "02")]
    assert discover(str(tmp_path)) == discover(tmp_path)


def test_discover_missing_root(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope"):
        discover(tmp_path / "nope")


def test_discover_root_is_a_file(tmp_path):
    f = write_text(tmp_path / "pcd0100cpos.txt", "")
    with pytest.raises(FileNotFoundError, match="not a folder"):
        discover(f)


def test_discover_empty_root(tmp_path):
    write_text(tmp_path / "01" / "README.txt", "nothing here")
    with pytest.raises(FileNotFoundError, match="no pcdNNNNcpos.txt"):
        discover(tmp_path)


def test_discover_same_id_twice(tmp_path):
    touch_sample(tmp_path / "01", 100)
    touch_sample(tmp_path / "copy" / "01", 100)
    with pytest.raises(CornellFormatError) as err:
        discover(tmp_path)
    msg = str(err.value)
    assert "pcd0100" in msg and str(tmp_path / "01") in msg and str(tmp_path / "copy" / "01") in msg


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


# --------------------------------------------------------------------------
# z.txt
# --------------------------------------------------------------------------

def test_object_ids_from_z_files(tmp_path, caplog):
    write_text(tmp_path / "01" / "z.txt",
               "100 1 black_sunglasses white\n"
               "100 1 black_sunglasses white\n"
               "\n"
               "101  1\tblack_sunglasses   white  \n"
               "0102 2 red_mug wood\n")
    write_text(tmp_path / "02" / "z.txt",
               "200 7 stapler white\n"
               "201 8 pen white\n201 8 pen white\n201 9 pen white\n")
    with caplog.at_level(logging.WARNING, logger="src.data.cornell"):
        ids = read_object_ids(tmp_path)
    assert ids == {100: 1, 101: 1, 102: 2, 200: 7, 201: 8}
    assert len(caplog.records) == 1 and "201" in caplog.records[0].getMessage()


def test_object_ids_without_z_file(tmp_path):
    touch_sample(tmp_path / "01", 100)
    assert read_object_ids(tmp_path) == {}


@pytest.mark.parametrize("bad", ["0102 mug red_mug wood", "0102"])
def test_object_ids_malformed_line_names_file_and_line(tmp_path, bad):
    path = write_text(tmp_path / "01" / "z.txt", f"100 1 a b\n\n{bad}\n101 1 a b\n")
    with pytest.raises(CornellFormatError) as err:
        read_object_ids(tmp_path)
    assert f"{path}:3" in str(err.value)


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
