"""The rows of an ASCII point cloud, formatted on whole arrays: ``x y z rgb index`` per point.

Python's per-value ``"%.4f"`` costs about 1.5 µs a row, half a second for one
300k-point Cornell cloud, which made point clouds half of the synthetic set's
generation time. Here every column becomes a matrix of ASCII digits at once
(integer arithmetic, no float formatting) and the padding is dropped in one
pass, so the bytes are those of ``"%.4f %.4f %.4f %.6e %d\\n"`` exactly (tested
against Python's formatting) at a small share of the cost.
"""

from __future__ import annotations

import numpy as np

_PAD = 0          # a byte no row contains, removed at the end
_ZERO = ord("0")


#: the four ASCII digits of every number below 10**4: a column of digits is a table lookup per four
_FOUR = np.frombuffer("".join(f"{i:04d}" for i in range(10 ** 4)).encode(), dtype=np.uint8).reshape(-1, 4)


def _digits(a: np.ndarray, width: int) -> np.ndarray:
    """``(n, width)`` ASCII digits of the non-negative integers ``a``, most significant first, zero-padded."""
    chunks = -(-width // 4)
    out = np.empty((len(a), 4 * chunks), dtype=np.uint8)
    rest = a
    for k in range(chunks - 1, -1, -1):
        rest, d = np.divmod(rest, 10 ** 4)
        out[:, 4 * k:4 * k + 4] = _FOUR[d]
    return out[:, 4 * chunks - width:]


def _ndigits(a: np.ndarray) -> np.ndarray:
    """Decimal digits of each non-negative integer (0 has one)."""
    n = np.ones(len(a), dtype=np.int64)
    p = 10
    while True:
        more = a >= p
        if not more.any():
            return n
        n += more
        p *= 10


def _strip_leading(digits: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Replace all but the last ``keep`` digits of each row by padding."""
    width = digits.shape[1]
    lead = np.arange(width)[None, :] < (width - keep)[:, None]
    digits[lead] = _PAD
    return digits


def fixed(q: np.ndarray, decimals: int) -> np.ndarray:
    """``"%.{decimals}f" % (q / 10**decimals)`` for integers ``q``, as a padded byte matrix."""
    q = np.asarray(q, dtype=np.int64)
    a = np.abs(q)
    whole, frac = np.divmod(a, 10 ** decimals)
    width = int(_ndigits(whole).max()) if len(q) else 1
    sign = np.where(q < 0, ord("-"), _PAD).astype(np.uint8)[:, None]
    int_part = _strip_leading(_digits(whole, width), _ndigits(whole))
    dot = np.full((len(q), 1), ord("."), dtype=np.uint8)
    return np.concatenate([sign, int_part, dot, _digits(frac, decimals)], axis=1)


def integer(v: np.ndarray) -> np.ndarray:
    """``"%d" % v`` for non-negative integers, as a padded byte matrix."""
    v = np.asarray(v, dtype=np.int64)
    width = int(_ndigits(v).max()) if len(v) else 1
    return _strip_leading(_digits(v, width), _ndigits(v))


def scientific6(v: np.ndarray) -> np.ndarray:
    """``"%.6e" % v`` for non-negative integers ``v`` below 10**8 (a packed RGB value), as a byte matrix:
    seven significant digits, rounded half to even as Python's formatting does for exact integers."""
    v = np.asarray(v, dtype=np.int64)
    e = _ndigits(v) - 1
    shift = np.maximum(e - 6, 0)                      # digits to drop (one for 8-digit values)
    scale = 10 ** shift
    m, r = np.divmod(v, scale)
    half = scale // 2
    up = (shift > 0) & ((r > half) | ((r == half) & (m % 2 == 1)))
    m = m + up
    m = m * 10 ** np.maximum(6 - e, 0)                # fewer than seven digits: append zeros
    carry = m >= 10 ** 7                              # 9999999.5 -> 1.000000e+(e+1)
    m = np.where(carry, m // 10, m)
    e = np.where(v == 0, 0, e + carry)
    mant = _digits(m, 7)
    n = len(v)
    dot = np.full((n, 1), ord("."), dtype=np.uint8)
    exp = np.concatenate([np.full((n, 1), ord("e"), np.uint8), np.full((n, 1), ord("+"), np.uint8),
                          _digits(e, 2)], axis=1)
    return np.concatenate([mant[:, :1], dot, mant[:, 1:], exp], axis=1)


def cloud_rows(xyz_q: np.ndarray, decimals: int, rgb: np.ndarray, index: np.ndarray) -> bytes:
    """The rows ``"%.{d}f %.{d}f %.{d}f %.6e %d\\n"`` of points whose coordinates are the integers
    ``xyz_q / 10**decimals``, packed RGB integers ``rgb`` and pixel indices ``index``."""
    n = len(index)
    space = np.full((n, 1), ord(" "), dtype=np.uint8)
    newline = np.full((n, 1), ord("\n"), dtype=np.uint8)
    cols = [fixed(xyz_q[:, 0], decimals), space, fixed(xyz_q[:, 1], decimals), space,
            fixed(xyz_q[:, 2], decimals), space, scientific6(rgb), space, integer(index), newline]
    table = np.concatenate(cols, axis=1).ravel()
    return table[table != _PAD].tobytes()
