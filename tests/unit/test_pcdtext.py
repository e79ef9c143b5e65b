"""The array formatter of point-cloud rows against Python's own formatting of the same values."""

from __future__ import annotations

import numpy as np
import pytest

from src.data import pcdtext
from src.data.cornell import write_pcd


def _python(q, rgb, index) -> str:
    return "".join(f"{a / 1e4:.4f} {b / 1e4:.4f} {c / 1e4:.4f} {float(r):.6e} {i}\n"
                   for (a, b, c), r, i in zip(np.asarray(q).tolist(), np.asarray(rgb).tolist(), np.asarray(index).tolist()))


def _rows(q, rgb, index) -> str:
    return pcdtext.cloud_rows(np.asarray(q), 4, np.asarray(rgb), np.asarray(index)).tobytes().decode()


def test_rows_by_hand_signs_zero_and_the_edges_of_each_table():
    q = [[0, -1, 1], [-99_999_999, 99_999_999, 10_000], [-10_000, 5, -9999], [12_345_678, -3_050_000, 123]]
    rgb = [0, 1, 42, 4210800]
    index = [0, 9999, 10_000, 999_999]
    assert _rows(q, rgb, index) == (
        "0.0000 -0.0001 0.0001 0.000000e+00 0\n"
        "-9999.9999 9999.9999 1.0000 1.000000e+00 9999\n"
        "-1.0000 0.0005 -0.9999 4.200000e+01 10000\n"
        "1234.5678 -305.0000 0.0123 4.210800e+06 999999\n")


def test_scientific_rounds_half_to_even_as_python_does():
    # seven significant digits; 8-digit values round half to even, as "%.6e" does for exact integers
    v = np.array([0, 1, 42, 4210800, 16777215, 12345675, 12345665, 12345666, 99999995])
    want = ["0.000000e+00", "1.000000e+00", "4.200000e+01", "4.210800e+06", "1.677722e+07", "1.234568e+07",
            "1.234566e+07", "1.234567e+07", "1.000000e+08"]
    got = _rows(np.zeros((len(v), 3), np.int64), v, np.zeros(len(v), np.int64)).splitlines()
    assert [row.split()[3] for row in got] == want
    m, e = pcdtext.scientific_digits(v)
    assert m.tolist()[4:6] == [1677722, 1234568] and e.tolist()[:5] == [0, 0, 1, 6, 7]


@pytest.mark.parametrize("seed", [0, 1])
def test_cloud_rows_equal_python_formatting(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    q = rng.integers(-99_999_999, 99_999_999, (n, 3))
    q[:5] = [[0, 0, 0], [-1, 1, -9999], [10000, -10000, 5], [-3, 0, 12], [99999, -100000, 1]]
    rgb = rng.integers(0, 10 ** 8, n)
    index = rng.integers(0, 10 ** 6, n)
    assert _rows(q, rgb, index) == _python(q, rgb, index)
    assert pcdtext.cloud_rows(np.zeros((0, 3)), 4, np.zeros(0), np.zeros(0)).size == 0


@pytest.mark.parametrize("field, value", [("q", 10 ** 8), ("q", -10 ** 8), ("rgb", 10 ** 8), ("rgb", -1),
                                          ("index", 10 ** 6), ("index", -1)])
def test_values_beyond_the_tables_are_refused_and_write_pcd_falls_back_to_python(tmp_path, field, value):
    q, rgb, index = np.array([[1, 2, 3], [4, 5, 6]]), np.array([7, 8]), np.array([9, 10])
    {"q": q[1], "rgb": rgb[1:], "index": index[1:]}[field][:1] = value
    assert not pcdtext.fits(q, 4, rgb, index)
    with pytest.raises(ValueError, match="Python's '%'"):
        pcdtext.cloud_rows(q, 4, rgb, index)
    assert not pcdtext.fits(np.array([[1, 2, 3]]), 3, np.array([7]), np.array([9]))  # other decimals
    if field == "q":       # write_pcd formats what the tables cannot with Python's '%': the same bytes
        path = tmp_path / "pcd0100.txt"
        write_pcd(path, q / 1e4, rgb, index)
        assert path.read_text().split("DATA ascii\n")[1] == _python(q, rgb, index)
