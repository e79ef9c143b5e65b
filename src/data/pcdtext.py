"""The rows of an ASCII point cloud, formatted on whole arrays: ``x y z rgb index`` per point.

Python's per-value ``"%.4f"`` costs about 1.5 µs a row, half a second for one
300k-point Cornell cloud, which made point clouds half of the synthetic set's
generation time. Here every field of every row is one or two 8-byte words
looked up in small tables (a number's digits, right-aligned behind padding
bytes, with its sign, point and separator), the rows are laid out as words,
and the padding is dropped in one pass; so the bytes are those of
``"%.4f %.4f %.4f %.6e %d\\n"`` exactly (tested against Python's formatting),
with no float formatting at all (the 885-image synthetic set, with its 89
clouds: 44 s against 49 s with the byte-per-column layout before it, on a
2-core AMD EPYC Zen 3; docs/results.md, "Generating the synthetic set").

:func:`fits` says which rows the tables cover: four decimals, coordinates below
10**4 in magnitude (10 m in a millimetre cloud; a Cornell cloud's are within 2
m), packed RGB integers below 10**8 and pixel indices below 10**6 (640 x 480 is
307,200).
A caller formats anything else with Python's ``%`` (:func:`src.data.cornell.write_pcd`).
"""

from __future__ import annotations

import numpy as np

DECIMALS = 4           # the coordinates' decimals the tables are built for (Cornell's clouds: "%.4f" mm)
_WORD = 8              # bytes in a table entry: one uint64 word
_PAD = 0               # a byte no row contains, removed at the end
_U8 = np.uint64(8)


def _words(strings: list[str], right: int = 0) -> np.ndarray:
    """Each string as a little-endian uint64 word: its bytes from the first byte on (``right=0``), or
    ending at byte ``right`` of the word behind padding bytes (a right-aligned number)."""
    table = np.zeros((len(strings), _WORD), dtype=np.uint8)
    for i, s in enumerate(strings):
        b = np.frombuffer(s.encode(), dtype=np.uint8)
        start = right - len(b) if right else 0
        table[i, start:start + len(b)] = b
    return table.view("<u8").ravel()


_LIMIT = 10 ** DECIMALS
#: a coordinate's whole part with its sign, right-aligned in the word: entry ``sign * 10**4 + whole``
_WHOLE = _words([f"{w}" for w in range(_LIMIT)] + [f"-{w}" for w in range(_LIMIT)], right=_WORD)
#: its fraction, point and the space after it: ".dddd "
_FRACTION = _words([f".{f:0{DECIMALS}d} " for f in range(_LIMIT)])
_FOUR = _words([f"{f:04d}" for f in range(10 ** 4)])                 # four digits, zero-padded
_LEAD = _words([f"{f}" for f in range(10 ** 4)], right=4)            # up to four, no leading zeros
_TWO_LEAD = _words([""] + [f"{h}" for h in range(1, 100)], right=2)  # an index's digits above 10**4
_TWO = _words([f"{d:02d}" for d in range(100)])
_DIGIT_POINT = _words([f"{d}." for d in range(10)])
_EXPONENT = _words([f"e+{e:02d} " for e in range(100)])
_NEWLINE = np.uint64(ord("\n") << 48)


def fits(xyz_q: np.ndarray, decimals: int, rgb: np.ndarray, index: np.ndarray) -> bool:
    """Whether :func:`cloud_rows` can format these points (see the module's docstring)."""
    if decimals != DECIMALS:
        return False
    if len(index) == 0:
        return True
    return bool(np.abs(xyz_q).max() < _LIMIT * 10 ** DECIMALS and rgb.min() >= 0 and rgb.max() < 10 ** 8
                and index.min() >= 0 and index.max() < 10 ** 6)


def _fixed(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``"%.4f " % (q / 10**4)`` of integers ``q`` as two words: the signed whole part, the rest."""
    whole, fraction = np.divmod(np.abs(q), _LIMIT)
    return _WHOLE[whole + (q < 0) * _LIMIT], _FRACTION[fraction]


def _decimal_exponent(v: np.ndarray) -> np.ndarray:
    """The exponent of the leading decimal digit of each non-negative integer (0 for 0)."""
    e = np.zeros(len(v), dtype=np.int64)
    p = 10
    while True:
        more = v >= p
        if not more.any():
            return e
        e += more
        p *= 10


def scientific_digits(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The seven significant digits (an integer below 10**7) and the exponent of ``"%.6e" % v`` for
    non-negative integers ``v`` below 10**8, rounded half to even as Python does for exact integers."""
    v = np.asarray(v, dtype=np.int64)
    e = _decimal_exponent(v)
    shift = np.maximum(e - 6, 0)                      # digits to drop (one for 8-digit values)
    scale = 10 ** shift
    m, r = np.divmod(v, scale)
    half = scale // 2
    m = m + ((shift > 0) & ((r > half) | ((r == half) & (m % 2 == 1))))
    m = m * 10 ** np.maximum(6 - e, 0)                # fewer than seven digits: append zeros
    carry = m >= 10 ** 7                              # 9999999.5 -> 1.000000e+(e+1)
    return np.where(carry, m // 10, m), np.where(v == 0, 0, e + carry)


def cloud_rows(xyz_q: np.ndarray, decimals: int, rgb: np.ndarray, index: np.ndarray) -> np.ndarray:
    """The rows ``"%.4f %.4f %.4f %.6e %d\\n"`` of points whose coordinates are the integers
    ``xyz_q / 10**4``, packed RGB integers ``rgb`` and pixel indices ``index``, as a uint8 array of the
    file's bytes (write it as it is). Only for rows that :func:`fits`; a ValueError otherwise."""
    xyz_q, rgb, index = (np.asarray(a, dtype=np.int64) for a in (xyz_q, rgb, index))
    if not fits(xyz_q, decimals, rgb, index):
        raise ValueError("cloud_rows formats 4-decimal coordinates below 10**4, packed RGB below 10**8 and "
                         "pixel indices below 10**6; format other points with Python's '%' instead")
    rows = np.empty((len(index), 9), dtype=np.uint64)
    for k in range(3):
        rows[:, 2 * k], rows[:, 2 * k + 1] = _fixed(xyz_q[:, k])
    m, e = scientific_digits(rgb)
    first, rest = np.divmod(m, 10 ** 6)
    two, four = np.divmod(rest, 10 ** 4)
    rows[:, 6] = _DIGIT_POINT[first] | (_TWO[two] << (_U8 * 2)) | (_FOUR[four] << (_U8 * 4))
    rows[:, 7] = _EXPONENT[e]
    high, low = np.divmod(index, 10 ** 4)
    rows[:, 8] = (_TWO_LEAD[high] | (np.where(high > 0, _FOUR[low], _LEAD[low]) << (_U8 * 2))) | _NEWLINE
    flat = rows.view(np.uint8).ravel()
    return flat[flat != _PAD]
