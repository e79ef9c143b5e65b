"""What a training or evaluation step sees: epoch draws, label selection, padding and views.

Training (Section III-E and IV-A of the paper): an epoch is
``batches_per_epoch x batch_size`` samples drawn with replacement; each
draws a random training image, a random variant of the augmentation set and
a uniform number ``u`` that picks the label once the view is known. The
draws are made by :class:`EpochDraws` in the main process from
``(seed, epoch)``, so they are the same with or without workers, and the same
for the feature-cache path as for the online one.

A training sample carries

* ``x``: the view (or ``features`` on the feature-cache path);
* ``grasp``: the paper's random label, drawn with ``u`` among the view's
  positives (:func:`select_label`);
* ``gts``: all of the view's positives, NaN-padded to the data set's largest
  count, for assignments other than the paper's (nearest, winner-takes-all)
  and for dense targets.

"The view's positives" are those whose centre lies inside the view (a zoom
or a shifted crop can push some out); when none does, all of them
(:func:`view_positives`). Validation and test views carry all of an image's
positives (``gts``), which the rectangle metric scores against.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from ..grasp import corners_to_grasps, transform_points
from .store import ImageStore
from .transforms import Augmentation
from .view import View


def view_positives(grasps: np.ndarray, input_size: int) -> np.ndarray:
    """The positives whose centre lies inside the ``input_size`` view; all of them when none does."""
    inside = ((grasps[:, 0] >= 0) & (grasps[:, 0] < input_size) &
              (grasps[:, 1] >= 0) & (grasps[:, 1] < input_size))
    return grasps[inside] if inside.any() else grasps


def _pick(pool: np.ndarray, u: float) -> np.ndarray:
    return pool[min(int(u * len(pool)), len(pool) - 1)]


def select_label(grasps: np.ndarray, u: float, input_size: int) -> np.ndarray:
    """The paper's random label selection among the view's positives, made with the uniform draw ``u``."""
    return _pick(view_positives(grasps, input_size), u)


def pad_grasps(grasps: np.ndarray, size: int) -> np.ndarray:
    """``(size, 5)`` float32: the grasps, then NaN rows."""
    out = np.full((size, 5), np.nan, dtype=np.float32)
    out[: len(grasps)] = grasps[:size]
    return out


def train_targets(grasps: np.ndarray, u: float, input_size: int, max_gts: int) -> dict[str, torch.Tensor]:
    """The label (``grasp``) and the padded view positives (``gts``) of one training sample."""
    pool = view_positives(grasps, input_size)
    return {"grasp": torch.from_numpy(_pick(pool, u).astype(np.float32)),
            "gts": torch.from_numpy(pad_grasps(pool, max_gts))}


class EpochDraws(Sampler):
    """Per epoch: ``n`` draws of (image, variant, label) from ``(seed, epoch)``.

    Yields tuples ``(image, variant_index, angle, zoom, u, mirror, dx, dy)``; ``u``
    picks the label once the variant is known (:func:`select_label`); the last
    three are the augmentation's jitter (``False, 0, 0`` without one).
    """

    def __init__(self, n_images: int, n: int, augmentation: Augmentation, seed: int):
        self.n_images, self.n, self.augmentation, self.seed = n_images, n, augmentation, seed
        self.epoch = 0
        self._explicit = False

    def set_epoch(self, epoch: int) -> None:
        self.epoch, self._explicit = int(epoch), True

    def draws(self, epoch: int) -> list[tuple[int, int, float, float, float, bool, float, float]]:
        rng = np.random.default_rng([self.seed, epoch])
        images = rng.integers(self.n_images, size=self.n)
        aug = self.augmentation
        out = []
        for i in images:
            k, angle, z = aug.sample(rng)
            u = float(rng.random())
            out.append((int(i), k, angle, z, u, *aug.sample_jitter(rng)))
        return out

    def __iter__(self):
        epoch = self.epoch
        if not self._explicit:
            self.epoch += 1
        self._explicit = False
        return iter(self.draws(epoch))

    def __len__(self) -> int:
        return self.n


class DrawBatches:
    """The draws of :class:`EpochDraws` in batches (for datasets that fetch whole batches)."""

    def __init__(self, draws: EpochDraws, batch_size: int):
        self.draws, self.batch_size = draws, batch_size

    def set_epoch(self, epoch: int) -> None:
        self.draws.set_epoch(epoch)

    def __iter__(self):
        it = list(iter(self.draws))
        return (it[j:j + self.batch_size] for j in range(0, len(it), self.batch_size))

    def __len__(self) -> int:
        return -(-len(self.draws) // self.batch_size)


class TrainBatches(Dataset):
    """Online training batches: ``ds[list_of_draws] -> batch``, every view of the batch made in one
    :meth:`~src.data.view.View.make_batch`, each with its drawn label
    and its padded positives."""

    def __init__(self, store: ImageStore, view: View, max_gts: int):
        self.store, self.view, self.max_gts = store, view, max_gts

    def __len__(self) -> int:
        return len(self.store)

    def __getitem__(self, draws):
        s = self.store
        idx = [int(d[0]) for d in draws]
        x, corners, _ = self.view.make_batch([s.rgb[i] for i in idx], [s.depth[i] for i in idx],
                                             [s.positives[i] for i in idx], [s.centers[i] for i in idx],
                                             [(d[2], d[3], d[5], (d[6], d[7])) for d in draws])
        targets = [train_targets(corners_to_grasps(c), d[4], self.view.input_size, self.max_gts)
                   for c, d in zip(corners, draws)]
        return {"x": x, "image": torch.tensor(idx, dtype=torch.int64),    # training images (named if a run diverges)
                "grasp": torch.stack([t["grasp"] for t in targets]), "gts": torch.stack([t["gts"] for t in targets])}


class TrainViews(TrainBatches):
    """One online training sample at a time (``ds[draw]``): a batch of one of :class:`TrainBatches`."""

    def __getitem__(self, draw):
        return {k: v[0] for k, v in super().__getitem__([draw]).items()}


class EvalViews(Dataset):
    """Validation / test views with all of each image's positives (NaN-padded).

    ``items`` are ``(image, angle, zoom)``.
    """

    def __init__(self, store: ImageStore, view: View, items: Sequence[tuple[int, float, float]], max_gts: int):
        self.store, self.view, self.items, self.max_gts = store, view, list(items), max_gts

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, k):
        i, angle, z = self.items[k]
        s = self.store
        x, corners, _ = self.view.make(s.rgb[i], s.depth[i], s.positives[i], s.centers[i], angle, z)
        gts = pad_grasps(corners_to_grasps(corners), self.max_gts)
        return {"x": torch.from_numpy(x), "gts": torch.from_numpy(gts), "image": i}


def view_grasps(store: ImageStore, view: View, variants: Sequence[tuple[float, float]]) -> list[list[np.ndarray]]:
    """Each image's positives as grasps in each variant's view (what :meth:`View.make` gives),
    computed without touching an image."""
    return [[corners_to_grasps(transform_points(store.positives[i], view.matrix(store.centers[i], angle, z)))
             for angle, z in variants] for i in range(len(store))]


def plain_view_grasps(store: ImageStore, view: View) -> list[np.ndarray]:
    """Each image's positives as grasps in its un-augmented view."""
    return [row[0] for row in view_grasps(store, view, [(0.0, 1.0)])]
