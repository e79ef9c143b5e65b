"""The Cornell reader on small hand-made files whose expected numbers are worked out by hand."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from helpers import write_text
from src.data.cornell import IMAGE_SHAPE, CornellFormatError, CornellSample, discover, read_object_ids, read_rectangles

H, W = IMAGE_SHAPE


def touch_sample(folder, sample_id):
    """A positive-label file is all discovery looks for."""
    return write_text(folder / f"pcd{sample_id:04d}cpos.txt", "")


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


@pytest.mark.parametrize("image_size", [None, (640, 480)])
def test_a_coordinate_too_large_for_a_float_is_dropped_as_outside_not_as_nan(tmp_path, caplog, image_size):
    # 1e400 matches Cornell's number format but reads as inf: a typo like 1e30, counted with the rectangles
    # centred outside the image, not with the NaN ones (which mean a missing rectangle)
    path = write_text(tmp_path / "pcd0101cpos.txt",
                      "1 2\n11 2\n11 7\n1 7\n"
                      "1e400 10\n20 10\n20 20\n10 20\n")
    with caplog.at_level(logging.INFO, logger="src.data.cornell"):
        rects = read_rectangles(path, image_size=image_size)
    assert (rects.dropped_nan, rects.dropped_degenerate, rects.dropped_outside) == (0, 0, 1)
    np.testing.assert_array_equal(rects.corners, [[[1, 2], [11, 2], [11, 7], [1, 7]]])
    assert not any("NaN" in r.getMessage() for r in caplog.records)
    assert any("1 rectangle(s) centred outside" in r.getMessage() for r in caplog.records)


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
