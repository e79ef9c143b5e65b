"""The LightningDataModule: a source, its split, decoded images, and loaders of views.

It joins the pieces of :mod:`src.data`: a :mod:`~src.data.sources` data set,
a :mod:`~src.data.splits` split, the decoded images of each part
(:mod:`~src.data.store`), the view every input is made with
(:class:`~src.data.view.View`), the paper's sampling
(:mod:`~src.data.sampling`) and, for a frozen backbone, the feature cache
(:mod:`~src.data.cache`). Validation and test use the un-augmented view and
score against all of an image's positive rectangles; ``eval_augment=true``
reproduces the paper's augmented validation (random variants, 100 batches of
10).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from ..cpu import resolve_prefetch
from ..errors import ConfigError
from . import cache as C
from .sampling import DrawBatches, EpochDraws, EvalViews, TrainBatches, plain_view_grasps, view_grasps
from .prefetch import PrefetchLoader
from .registry import build_source
from .sources import GraspSource
from .splits import make_split
from .store import ImageStore, load_store
from .transforms import Augmentation, make_augmentation
from .view import View

log = logging.getLogger(__name__)

#: samples named in a data summary before the rest are only counted
LISTED_SAMPLES = 10


class DataConfigError(ConfigError):
    """A data setting that cannot work; the message names the key."""


def listing(names: list[str], limit: int = LISTED_SAMPLES) -> str:
    """``a, b, c`` -- the first ``limit`` names, then how many more."""
    head = ", ".join(map(str, names[:limit]))
    return head + (f" and {len(names) - limit} more" if len(names) > limit else "")


class GraspDataModule(L.LightningDataModule):
    """Cornell-format grasp data (or any registered source) for training and evaluation."""

    def __init__(self, source: str = "cornell", root: str | os.PathLike = "", split: str = "sequential",
                 val_fraction: float = 0.1, test_fraction: float = 0.0, folds: int = 1, fold: int = 0,
                 batch_size: int = 128, batches_per_epoch: int = 100, val_batch_size: int = 64,
                 view: View | dict | None = None, num_workers: int = 0,
                 augmentation: Augmentation | None = None,
                 eval_augment: bool = False, eval_augment_batches: int = 100,
                 eval_augment_batch_size: int = 10, seed: int = 0, split_seed: int | None = None,
                 max_images: int | None = None,
                 source_options: dict | None = None,
                 decode_workers: int = 2, in_memory: str = "auto", prefetch: int | str = "auto"):
        super().__init__()
        self.source_name, self.root = source, str(Path(str(root)).absolute()) if str(root) else ""
        self.split, self.val_fraction, self.test_fraction = split, val_fraction, test_fraction
        self.folds, self.fold = int(folds), int(fold)
        self.batch_size, self.batches_per_epoch = int(batch_size), int(batches_per_epoch)
        self.val_batch_size = int(val_batch_size)
        self.num_workers = int(num_workers)
        self.augmentation = augmentation or make_augmentation("none")
        self.eval_augment = bool(eval_augment)
        self.eval_augment_batches, self.eval_augment_batch_size = eval_augment_batches, eval_augment_batch_size
        self.seed, self.max_images = int(seed), max_images
        # the random split's own seed: None follows ``seed``; fixed, runs of several seeds share their folds
        self.split_seed = self.seed if split_seed is None else int(split_seed)
        self.source_options = dict(source_options or {})
        self.decode_workers = decode_workers
        self.in_memory = str(in_memory).lower()
        try:
            self.prefetch = resolve_prefetch(prefetch)       # auto: by what the CPU reports (src.cpu)
        except ValueError as exc:
            raise DataConfigError(str(exc)) from exc
        for key in ("batch_size", "batches_per_epoch", "val_batch_size"):
            if getattr(self, key) < 1:
                raise DataConfigError(f"data.{key} must be a positive integer, got {getattr(self, key)}")
        if self.num_workers < 0:
            raise DataConfigError(f"data.num_workers must be >= 0, got {self.num_workers}")
        self.view = view if isinstance(view, View) else View.from_dict(view) if view is not None else View()
        if self.view.crop_center == "point":
            raise DataConfigError("view.crop_center=point needs a point per image; use gt, image or depth "
                                  "(point is for python -m src.predict)")
        self.source: GraspSource | None = None
        self.stores: dict[str, ImageStore] = {}
        self.sample_indices: dict[str, np.ndarray] = {}
        self.max_gts = 1
        self._cache_cfg: dict | None = None
        self.caches: dict = {}

    # the view's settings under the names the data config gives them
    @property
    def input_size(self) -> int:
        return self.view.input_size

    @property
    def crop_size(self) -> int:
        return self.view.crop_size

    @property
    def crop_center(self) -> str:
        return self.view.crop_center

    @property
    def depth(self) -> str:
        return self.view.depth

    # ------------------------------------------------------------------ setup
    def prepare_data(self) -> None:
        """Build the source once (a source that generates its data, like ``synthetic``, does it here)."""
        self.build_source()

    def build_source(self) -> GraspSource:
        if self.source is None:
            self.source = build_source(self.source_name, self.root, **self.source_options)
        return self.source

    def setup(self, stage: str | None = None) -> None:
        if self.stores:
            return
        src = self.build_source()
        n_all = len(src)
        counts = [len(src.positives(i)) for i in range(n_all)]
        empty = [src.names[i] for i in range(n_all) if counts[i] == 0]
        if empty:
            log.warning("%d of %d samples have no positive rectangle and are excluded: %s",
                        len(empty), n_all, listing(empty))
        for reason, dropped in self._dropped_by_reason(src, n_all).items():
            log.info("%d rectangle(s) %s were dropped, in %d sample(s): %s", sum(n for _, n in dropped), reason,
                     len(dropped), listing([f"{a} ({n})" for a, n in dropped]))
        usable = [i for i in range(n_all) if counts[i] > 0]
        if self.max_images:
            usable = usable[: int(self.max_images)]
        objects = [src.object_id(i) for i in usable] if self.split == "object" else None
        try:
            split = make_split(len(usable), self.split, self.val_fraction, self.test_fraction,
                               self.folds, self.fold, objects, self.split_seed)
        except ValueError as exc:
            raise DataConfigError(f"{exc} (data.root={self.root})") from exc
        usable = np.asarray(usable)
        for part in ("train", "val", "test"):
            idx = usable[getattr(split, part)]
            self.sample_indices[part] = idx
            if len(idx):
                self.stores[part] = load_store(src, idx, self.view, self.decode_workers, self.in_memory)
        holes = getattr(src, "hole_pixels", {})
        with_holes = [(src.names[i], h, n) for i, (h, n) in sorted(holes.items()) if h]
        if with_holes:
            # non-finite, non-positive or beyond 20 m depth pixels (and pixels no cloud point reaches) are holes,
            # filled (viewops.fill_holes): never a value in a batch
            log.info("depth: %d hole pixel(s) filled (%.2f %% of those images' pixels) in %d of %d decoded "
                     "image(s): %s", sum(h for _, h, _ in with_holes),
                     100 * sum(h for _, h, _ in with_holes) / sum(n for _, _, n in with_holes), len(with_holes),
                     len(holes), listing([f"{a} ({h})" for a, h, _ in with_holes]))
        log.info("data %s: %d train / %d val / %d test images (split=%s%s)", self.root,
                 len(split.train), len(split.val), len(split.test), self.split,
                 f", fold {self.fold}/{self.folds}" if self.folds > 1 else "")
        self.max_gts = max(len(p) for s in self.stores.values() for p in s.positives)
        if self._cache_cfg is not None:
            self._build_caches()

    @staticmethod
    def _dropped_by_reason(src: GraspSource, n: int) -> dict[str, list[tuple[str, int]]]:
        """reason -> [(sample, rectangles dropped)], for the sources that count them (``dropped_counts``, or
        only ``dropped_nan``)."""
        counts = getattr(src, "dropped_counts", None)
        nan = getattr(src, "dropped_nan", None)
        out: dict[str, list[tuple[str, int]]] = {}
        for i in range(n):
            by = counts(i) if counts is not None else {"with NaN coordinates": nan(i) if nan is not None else 0}
            for reason, k in by.items():
                if k:
                    out.setdefault(reason, []).append((src.names[i], int(k)))
        return out

    # ------------------------------------------------------------- samplers
    def train_draws(self) -> EpochDraws:
        return EpochDraws(len(self.stores["train"]), self.batches_per_epoch * self.batch_size,
                          self.augmentation, self.seed)

    def eval_variants(self) -> list[tuple[float, float]]:
        """Variants an evaluation part is seen in: the plain view, or the augmentation set."""
        if self.eval_augment:
            if not self.augmentation.discrete:
                raise DataConfigError("eval.augment=true needs a discrete augmentation set, not random")
            return list(self.augmentation.variants)
        return [(0.0, 1.0)]

    def eval_items(self, part: str) -> list[tuple[int, int]]:
        """(image, variant index into :meth:`eval_variants`) of every evaluation view of ``part``."""
        n = len(self.stores[part])
        if not self.eval_augment:
            return [(i, 0) for i in range(n)]
        rng = np.random.default_rng([self.seed, 7919])
        n_var = len(self.eval_variants())
        count = self.eval_augment_batches * self.eval_augment_batch_size
        return [(int(i), int(k)) for i, k in zip(rng.integers(n, size=count), rng.integers(n_var, size=count))]

    # ---------------------------------------------------------- feature cache
    def use_feature_cache(self, features_fn, feature_dim: int, backbone_spec: dict, cache_root,
                          dtype: str = "float16", batch_size: int = 64, num_workers: int = 1,
                          verify: bool = True) -> None:
        """Train and evaluate the head on cached backbone features (see :mod:`src.data.cache`)."""
        self._cache_cfg = dict(fn=features_fn, dim=int(feature_dim), spec=backbone_spec,
                               root=Path(cache_root), dtype=dtype, batch_size=int(batch_size),
                               num_workers=int(num_workers), verify=verify)

    def _build_caches(self) -> None:
        cc = self._cache_cfg
        self.caches, self.cache_grasps = {}, {}
        for part, store in self.stores.items():
            variants = list(self.augmentation.variants) if part == "train" else self.eval_variants()
            idx = self.sample_indices[part]
            files = [f for i in idx for f in self.source.files(int(i))]
            spec = {"backbone": cc["spec"], "part_files": C.file_fingerprint(files),
                    "names": store.names, **C.view_spec(self.view), "source": self.source_name,
                    "source_options": self.source_options}

            def build(out, store=store, variants=variants):
                C.build_features(cc["fn"], store, variants, self.view, out, cc["batch_size"], cc["num_workers"])

            self.caches[part] = C.get_or_build(cc["root"], spec, len(store), cc["dim"], variants,
                                               store.names, build, cc["dtype"], cc["verify"])
            self.cache_grasps[part] = view_grasps(store, self.view, variants)

    # ---------------------------------------------------------- dataloaders
    def _loader(self, ds, batch_size, sampler=None, prefetch: int = 0):
        return PrefetchLoader(ds, batch_size=batch_size, sampler=sampler, shuffle=False,
                              num_workers=self.num_workers, persistent_workers=self.num_workers > 0,
                              pin_memory=torch.cuda.is_available(), prefetch=prefetch)

    def train_dataloader(self, prefetch: int | None = None):
        """The training batches; ``prefetch`` overrides ``data.prefetch`` (``src.bench step`` times making a
        batch with 0)."""
        draws = self.train_draws()
        # without worker processes, the batches are made ahead in a thread (src.data.prefetch); workers do it
        ahead = (self.prefetch if prefetch is None else int(prefetch)) if self.num_workers == 0 else 0
        if self.caches:
            ds = C.CachedTrainBatches(self.caches["train"], self.cache_grasps["train"], self.input_size,
                                      self.max_gts)
            return PrefetchLoader(ds, sampler=DrawBatches(draws, self.batch_size), batch_size=None, prefetch=ahead)
        # whole batches (View.make_batch): one dataset call per batch, no per-sample collation
        return self._loader(TrainBatches(self.stores["train"], self.view, self.max_gts), None,
                            DrawBatches(draws, self.batch_size), prefetch=ahead)

    def eval_dataset(self, part: str, view: View | None = None):
        """The evaluation views of ``part``: as training evaluates them, or made online with ``view``
        (crop centres recomputed when its centre kind differs)."""
        if part not in self.stores:
            raise DataConfigError(f"there is no {part} split: set data.{part}_fraction > 0")
        if self.caches and view is None:
            return C.CachedEvalViews(self.caches[part], self.eval_items(part), self.cache_grasps[part],
                                     self.max_gts)
        variants = self.eval_variants()
        items = [(i, *variants[k]) for i, k in self.eval_items(part)]
        view = view or self.view
        return EvalViews(self.recentred(part, view), view, items, self.max_gts)

    def _eval_dataloader(self, part):
        bs = self.eval_augment_batch_size if self.eval_augment else self.val_batch_size
        ds = self.eval_dataset(part)
        if self.caches:
            return DataLoader(ds, batch_size=bs, shuffle=False)
        return self._loader(ds, bs)

    def val_dataloader(self):
        return self._eval_dataloader("val")

    def test_dataloader(self):
        return self._eval_dataloader("test")

    # -------------------------------------------------------------- display
    def display_batch(self, part: str = "val", n: int = 8) -> dict[str, Any]:
        """A fixed batch for image logging: inputs, RGB views and ground truths."""
        store = self.stores[part]
        items = [(i, 0.0, 1.0) for i in range(min(n, len(store)))]
        ds = EvalViews(store, self.view, items, self.max_gts)
        batch = [ds[k] for k in range(len(ds))]
        rgb = [self.view.rgb(store.rgb[i], store.centers[i]) for i, _, _ in items]
        return {"x": torch.stack([b["x"] for b in batch]), "gts": torch.stack([b["gts"] for b in batch]),
                "rgb": np.stack(rgb)}

    def plain_view_grasps(self, part: str, view: View | None = None) -> list[np.ndarray]:
        """Each image's positives as grasps in its un-augmented view (no image needed)."""
        view = view or self.view
        return plain_view_grasps(self.recentred(part, view), view)

    def recentred(self, part: str, view: View) -> ImageStore:
        """The store of ``part`` with its crop centres recomputed for ``view``'s centre kind."""
        s = self.stores[part]
        if view.crop_center == self.view.crop_center:
            return s
        centers = [view.center(s.rgb[i].shape, s.positives[i], s.depth[i]).xy for i in range(len(s))]
        return ImageStore(s.names, s.rgb, s.depth, s.positives, centers)

    def release(self) -> None:
        """Drop the decoded images and feature caches (a sweep runs its jobs in one process)."""
        self.stores.clear()
        self.caches.clear()
        self.cache_grasps = {}

    def describe(self) -> dict[str, Any]:
        """The data set facts a report needs: name, root, image counts."""
        return {"source": self.source_name, "root": str(Path(self.root)),
                "images": {k: int(len(v)) for k, v in self.sample_indices.items()},
                "split": self.split, "crop_center": self.crop_center}
