"""Train / validation / test splits.

* ``sequential`` (the paper's): samples in id order, the first part trains
  and the rest validates (and tests, when ``test_fraction`` > 0).
* ``image``: the same, after a seeded shuffle of the images.
* ``object``: whole objects (``z.txt`` object ids) go to one side only, so no
  object is seen in training and validation; a seeded shuffle of objects.

With ``folds = k > 1`` the validation part is fold ``fold`` of a k-fold
partition of the same units (contiguous blocks for ``sequential``, images
for ``image``, objects for ``object``); every sample is validated in exactly
one fold. A test part, when asked for, is carved off first and is the same
for every fold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Sequence

import numpy as np

from ..errors import ConfigError

SPLITS = ("sequential", "image", "object")


class SplitError(ConfigError):
    pass


@dataclass(frozen=True)
class Split:
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


def _units(n: int, kind: str, object_ids: Sequence[Hashable] | None, seed: int) -> list[np.ndarray]:
    """Groups of sample indices that must stay together, in assignment order."""
    if kind == "sequential":
        return [np.array([i]) for i in range(n)]
    rng = np.random.default_rng(seed)
    if kind == "image":
        return [np.array([i]) for i in rng.permutation(n)]
    if kind == "object":
        if object_ids is None or any(o is None for o in object_ids):
            raise SplitError(
                "data.split=object needs an object id for every image (Cornell: the z.txt file), "
                "and some images have none. Put z.txt under data.root or use data.split=image")
        groups: dict[Hashable, list[int]] = {}
        for i, o in enumerate(object_ids):
            groups.setdefault(o, []).append(i)
        keys = list(groups)
        return [np.array(groups[keys[k]]) for k in rng.permutation(len(keys))]
    raise SplitError(f"unknown data.split {kind!r}; choose one of {', '.join(SPLITS)}")


def _take_tail(units: list[np.ndarray], n_target: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Move units from the end into a part until it holds at least ``n_target`` samples."""
    head, tail, count = list(units), [], 0
    while head and count < n_target - 1e-9:
        u = head.pop()
        tail.insert(0, u)
        count += len(u)
    return head, tail


def _fold_bounds(sizes: Sequence[int], folds: int) -> list[int]:
    """Where ``folds`` contiguous, near-equal blocks (by sample count) of units of these sizes start, after the first.

    Each block ends with the unit whose running count first reaches its share, and every block keeps at least one
    unit: a unit larger than a fold's share (one object with many images) would otherwise swallow the next
    blocks' shares and leave them empty. Where no block is empty the clamp changes nothing, so such splits stay as
    they were drawn before it."""
    cum = np.cumsum(sizes)
    first = np.searchsorted(cum, np.linspace(0, cum[-1], folds + 1)[1:-1], side="left") + 1
    bounds, low = [], 1
    for k, b in enumerate(first.tolist(), start=1):
        b = min(max(b, low), len(sizes) - (folds - k))
        bounds.append(b)
        low = b + 1
    return bounds


def _cat(units: list[np.ndarray]) -> np.ndarray:
    return np.sort(np.concatenate(units)) if units else np.zeros(0, dtype=np.int64)


def make_split(n: int, kind: str = "sequential", val_fraction: float = 0.1, test_fraction: float = 0.0,
               folds: int = 1, fold: int = 0, object_ids: Sequence[Hashable] | None = None,
               seed: int = 0) -> Split:
    if n <= 0:
        raise SplitError("cannot split an empty data set")
    if not 0 <= test_fraction < 1 or not 0 <= val_fraction < 1 or val_fraction + test_fraction >= 1:
        raise SplitError(
            f"data.val_fraction ({val_fraction}) and data.test_fraction ({test_fraction}) must be in [0, 1) "
            f"and leave something to train on")
    folds = int(folds)
    if folds < 1 or not 0 <= int(fold) < folds:
        raise SplitError(f"data.fold must be in 0..{folds - 1} for data.folds={folds}, got {fold}")
    units = _units(n, kind, object_ids, seed)
    units, test = _take_tail(units, test_fraction * n)
    if folds == 1:
        train, val = _take_tail(units, val_fraction * n)
    else:
        if len(units) < folds:
            raise SplitError(f"{len(units)} {kind} units cannot fill {folds} folds")
        blocks = np.split(np.arange(len(units)), _fold_bounds([len(u) for u in units], folds))
        val = [units[i] for i in blocks[int(fold)]]
        train = [units[i] for b, blk in enumerate(blocks) if b != int(fold) for i in blk]
    if not train:
        raise SplitError(f"the {kind} split leaves no training samples")
    return Split(_cat(train), _cat(val), _cat(test))
