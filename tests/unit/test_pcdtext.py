"""The array formatter of point-cloud rows against Python's own formatting of the same values."""

from __future__ import annotations

import numpy as np
import pytest

from src.data import pcdtext


def _text(matrix: np.ndarray) -> list[str]:
    return [bytes(r[r != 0]).decode() for r in matrix]


def test_fixed_point_equals_percent_f_including_signs_and_zero():
    q = np.array([0, 1, -1, 9999, -9999, 10000, -10000, 12345678, -5, 3050000, 123])
    assert _text(pcdtext.fixed(q, 4)) == [f"{v / 1e4:.4f}" for v in q]
    assert _text(pcdtext.fixed(np.array([7, -70]), 1)) == ["0.7", "-7.0"]


def test_integers_and_scientific_by_hand():
    assert _text(pcdtext.integer(np.array([0, 7, 10, 307199]))) == ["0", "7", "10", "307199"]
    # seven significant digits; 8-digit values round half to even, as "%.6e" does for exact integers
    v = np.array([0, 1, 42, 4210800, 16777215, 12345675, 12345665, 12345666, 99999995])
    assert _text(pcdtext.scientific6(v)) == ["0.000000e+00", "1.000000e+00", "4.200000e+01", "4.210800e+06",
                                             "1.677722e+07", "1.234568e+07", "1.234566e+07", "1.234567e+07",
                                             "1.000000e+08"]


@pytest.mark.parametrize("seed", [0, 1])
def test_cloud_rows_equal_python_formatting(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    q = rng.integers(-15_000_000, 15_000_000, (n, 3))
    q[:5] = [[0, 0, 0], [-1, 1, -9999], [10000, -10000, 5], [-3, 0, 12], [99999, -100000, 1]]
    rgb = rng.integers(0, 2 ** 24, n)
    index = rng.integers(0, 640 * 480, n)
    got = pcdtext.cloud_rows(q, 4, rgb, index).decode()
    want = "".join(f"{a / 1e4:.4f} {b / 1e4:.4f} {c / 1e4:.4f} {float(r):.6e} {i}\n"
                   for (a, b, c), r, i in zip(q.tolist(), rgb.tolist(), index.tolist()))
    assert got == want
