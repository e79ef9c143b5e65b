"""The LightningDataModule: splits, in-memory images, the paper's sampling.

Training (Section III-E and IV-A of the paper): an epoch is
``batches_per_epoch x batch_size`` samples drawn with replacement; each
draws a random training image, a random variant of the augmentation set and
a random positive rectangle as the target (the paper's random label
selection). The draws are made by :class:`EpochDraws` in the main process
from ``(seed, epoch)``, so they are the same with or without workers, and the
same for the feature-cache path as for the online one.

Validation and test use the un-augmented view and score against all of an
image's positive rectangles; ``eval_augment=true`` reproduces the paper's
augmented validation (random variants, 100 batches of 10).

Images are decoded once per process and kept in memory as uint8 RGB and
float16 depth.
"""

from __future__ import annotations

import logging
import math
import os
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from ..grasp import corners_to_grasps, decode_grasps, encode_grasps, transform_points, view_matrix
from ..errors import ConfigError
from . import transforms as T
from .sources import GraspSource, build_source
from .splits import make_split

log = logging.getLogger(__name__)


class DataConfigError(ConfigError):
    """A data setting that cannot work; the message names the key."""


@dataclass
class ImageStore:
    """Decoded images of a set of samples: in memory, or decoded on access (``LazyImages``)."""

    names: list[str]
    rgb: Sequence[np.ndarray]            # uint8 H x W x 3
    depth: Sequence[np.ndarray]          # float16 H x W, metres
    positives: list[np.ndarray]          # (M_i, 4, 2) corners
    centers: Sequence[tuple[float, float]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.names)


class LazyImages:
    """Images decoded on access, the most recent ``keep`` kept: for sets larger than memory.

    ``planes(k)`` gives a read-only sequence view of plane ``k`` (0 RGB, 1 depth).
    """

    def __init__(self, decode, n: int, keep: int = 64):
        self.decode, self.n, self.keep = decode, n, keep
        self._cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()

    def get(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        if j in self._cache:
            self._cache.move_to_end(j)
            return self._cache[j]
        item = self.decode(j)
        self._cache[j] = item
        if len(self._cache) > self.keep:
            self._cache.popitem(last=False)
        return item

    def planes(self, k: int) -> "_Plane":
        return _Plane(self, k)


class _Plane(Sequence):
    def __init__(self, lazy: LazyImages, k: int):
        self.lazy, self.k = lazy, k

    def __len__(self):
        return self.lazy.n

    def __getitem__(self, j):
        return self.lazy.get(j)[self.k]


class _LazyCenters(Sequence):
    def __init__(self, lazy: LazyImages, positives, kind: str):
        self.lazy, self.positives, self.kind = lazy, positives, kind
        self._done: dict[int, tuple[float, float]] = {}

    def __len__(self):
        return self.lazy.n

    def __getitem__(self, j):
        if j not in self._done:
            rgb, d = self.lazy.get(j)
            self._done[j] = T.crop_center(self.kind, self.positives[j], rgb.shape, depth=d)
        return self._done[j]


IN_MEMORY = ("auto", "true", "false")


def _available_memory() -> int:
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def load_store(source: GraspSource, indices: Sequence[int], crop_center: str, workers: int = 2,
               in_memory: str = "auto") -> ImageStore:
    """Decode ``indices`` of ``source`` once (threads: OpenCV releases the GIL).

    ``in_memory=auto`` keeps every image in memory unless the set would take
    more than half of the available memory; then images are decoded on access
    (the feature cache reads each one once; online training reads from disk).
    """
    def one(i):
        rgb = source.load_rgb(i)
        depth = source.load_depth(i)
        if rgb.shape[:2] != depth.shape[:2]:
            raise DataConfigError(
                f"sample {source.names[i]}: RGB is {rgb.shape[1]}x{rgb.shape[0]} but depth is "
                f"{depth.shape[1]}x{depth.shape[0]}; both must have the same size")
        return rgb, depth.astype(np.float16)

    indices = list(indices)
    names = [source.names[i] for i in indices]
    pos = [source.positives(i) for i in indices]
    mode = str(in_memory).lower()
    if mode not in IN_MEMORY:
        raise DataConfigError(f"data.in_memory must be one of {', '.join(IN_MEMORY)}, got {in_memory!r}")
    if mode == "auto" and indices:
        rgb0, depth0 = one(indices[0])
        need = (rgb0.nbytes + depth0.nbytes) * len(indices)
        mode = "true" if need <= _available_memory() // 2 else "false"
        if mode == "false":
            log.warning("%d images need %.1f GiB decoded, more than half the free memory: decoding on "
                        "access instead (data.in_memory=false)", len(indices), need / 2**30)
    if mode == "false":
        lazy = LazyImages(lambda j: one(indices[j]), len(indices))
        return ImageStore(names, lazy.planes(0), lazy.planes(1), pos, _LazyCenters(lazy, pos, crop_center))
    with ThreadPoolExecutor(max(1, workers)) as pool:
        decoded = list(pool.map(one, indices))
    centers = [T.crop_center(crop_center, p, rgb.shape, depth=d) for p, (rgb, d) in zip(pos, decoded)]
    return ImageStore(names, [d[0] for d in decoded], [d[1] for d in decoded], pos, centers)


def select_label(grasps: np.ndarray, u: float, input_size: int) -> np.ndarray:
    """The paper's random label selection, made with the uniform draw ``u``.

    Picks among the positives whose centre lies inside the view (a zoom can
    push some out); when none does, among all of them.
    """
    inside = ((grasps[:, 0] >= 0) & (grasps[:, 0] < input_size) &
              (grasps[:, 1] >= 0) & (grasps[:, 1] < input_size))
    pool = grasps[inside] if inside.any() else grasps
    return pool[min(int(u * len(pool)), len(pool) - 1)]


def pad_grasps(grasps: np.ndarray, size: int) -> np.ndarray:
    out = np.full((size, 5), np.nan, dtype=np.float32)
    out[: len(grasps)] = grasps[:size]
    return out


class EpochDraws(Sampler):
    """Per epoch: ``n`` draws of (image, variant, label) from ``(seed, epoch)``.

    Yields tuples ``(image, variant_index, angle, zoom, u)``; ``u`` picks the
    label once the variant is known (:func:`select_label`).
    """

    def __init__(self, n_images: int, n: int, augmentation: T.Augmentation, seed: int):
        self.n_images, self.n, self.augmentation, self.seed = n_images, n, augmentation, seed
        self.epoch = 0
        self._explicit = False

    def set_epoch(self, epoch: int) -> None:
        self.epoch, self._explicit = int(epoch), True

    def draws(self, epoch: int) -> list[tuple[int, int, float, float, float]]:
        rng = np.random.default_rng([self.seed, epoch])
        images = rng.integers(self.n_images, size=self.n)
        out = []
        for i in images:
            k, angle, z = self.augmentation.sample(rng)
            out.append((int(i), k, angle, z, float(rng.random())))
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


class TrainViews(Dataset):
    """Online training samples: a view of the drawn image and its drawn label."""

    def __init__(self, store: ImageStore, crop_size: int, input_size: int, depth: str):
        self.store, self.crop_size, self.input_size, self.depth = store, crop_size, input_size, depth

    def __len__(self) -> int:
        return len(self.store)

    def __getitem__(self, draw):
        i, k, angle, z, u = draw
        s = self.store
        x, corners, _ = T.make_view(s.rgb[i], s.depth[i], s.positives[i], s.centers[i],
                                    self.crop_size, self.input_size, self.depth, angle, z)
        grasp = select_label(corners_to_grasps(corners), u, self.input_size)
        return {"x": torch.from_numpy(x), "grasp": torch.from_numpy(grasp.astype(np.float32))}


class EvalViews(Dataset):
    """Validation / test views with all of each image's positives (NaN-padded)."""

    def __init__(self, store: ImageStore, crop_size: int, input_size: int, depth: str,
                 items: list[tuple[int, float, float]], max_gts: int):
        self.store, self.crop_size, self.input_size, self.depth = store, crop_size, input_size, depth
        self.items, self.max_gts = items, max_gts

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, k):
        i, angle, z = self.items[k]
        s = self.store
        x, corners, _ = T.make_view(s.rgb[i], s.depth[i], s.positives[i], s.centers[i],
                                    self.crop_size, self.input_size, self.depth, angle, z)
        gts = pad_grasps(corners_to_grasps(corners), self.max_gts)
        return {"x": torch.from_numpy(x), "gts": torch.from_numpy(gts), "image": i}


class GraspDataModule(L.LightningDataModule):
    """Cornell-format grasp data (or any registered source) for training and evaluation."""

    def __init__(self, source: str = "cornell", root: str | os.PathLike = "", split: str = "sequential",
                 val_fraction: float = 0.1, test_fraction: float = 0.0, folds: int = 1, fold: int = 0,
                 batch_size: int = 128, batches_per_epoch: int = 100, val_batch_size: int = 64,
                 input_size: int = 224, crop_size: int = 300, crop_center: str = "gt",
                 num_workers: int = 0, augmentation: T.Augmentation | None = None, depth: str = "blue",
                 eval_augment: bool = False, eval_augment_batches: int = 100,
                 eval_augment_batch_size: int = 10, seed: int = 0, max_images: int | None = None,
                 source_options: dict | None = None, synthetic: dict | None = None,
                 decode_workers: int = 2, in_memory: str = "auto"):
        super().__init__()
        self.source_name, self.root = source, str(root)
        self.split, self.val_fraction, self.test_fraction = split, val_fraction, test_fraction
        self.folds, self.fold = int(folds), int(fold)
        self.batch_size, self.batches_per_epoch = int(batch_size), int(batches_per_epoch)
        self.val_batch_size = int(val_batch_size)
        self.input_size, self.crop_size, self.crop_center = int(input_size), int(crop_size), crop_center
        self.num_workers = int(num_workers)
        self.augmentation = augmentation or T.make_augmentation("none")
        self.depth = depth
        self.eval_augment = bool(eval_augment)
        self.eval_augment_batches, self.eval_augment_batch_size = eval_augment_batches, eval_augment_batch_size
        self.seed, self.max_images = int(seed), max_images
        self.source_options = dict(source_options or {})
        self.synthetic = dict(synthetic) if synthetic else None
        self.decode_workers = decode_workers
        self.in_memory = str(in_memory).lower()
        self.source: GraspSource | None = None
        self.stores: dict[str, ImageStore] = {}
        self.sample_indices: dict[str, np.ndarray] = {}
        self._cache_cfg: dict | None = None
        self.caches: dict = {}
        self._check()

    def _check(self) -> None:
        for key in ("batch_size", "batches_per_epoch", "val_batch_size", "input_size", "crop_size"):
            if getattr(self, key) < 1:
                raise DataConfigError(f"data.{key} must be a positive integer, got {getattr(self, key)}")
        if self.num_workers < 0:
            raise DataConfigError(f"data.num_workers must be >= 0, got {self.num_workers}")
        if self.crop_center == "point":
            raise DataConfigError("data.crop_center=point needs a point per image; use gt, image or depth "
                                  "(point is for python -m src.predict)")
        if self.crop_center not in T.CROP_CENTERS:
            raise DataConfigError(
                f"unknown data.crop_center {self.crop_center!r}; choose one of {', '.join(T.CROP_CENTERS)}")
        if self.depth not in T.DEPTH_MODES:
            raise DataConfigError(
                f"unknown depth placement {self.depth!r}; choose one of {', '.join(T.DEPTH_MODES)}")

    # ------------------------------------------------------------------ setup
    def prepare_data(self) -> None:
        if self.synthetic is not None:
            from .synthetic import ensure_synthetic
            ensure_synthetic(self.root, images=int(self.synthetic["images"]), seed=int(self.synthetic["seed"]),
                             format=str(self.synthetic.get("format", "cornell")))

    def build_source(self) -> GraspSource:
        if self.source is None:
            self.prepare_data()
            self.source = build_source(self.source_name, self.root, **self.source_options)
        return self.source

    def setup(self, stage: str | None = None) -> None:
        if self.stores:
            return
        src = self.build_source()
        n_all = len(src)
        usable = [i for i in range(n_all) if len(src.positives(i)) > 0]
        if len(usable) < n_all:
            log.warning("%d of %d samples have no positive rectangle and are excluded",
                        n_all - len(usable), n_all)
        if self.max_images:
            usable = usable[: int(self.max_images)]
        dropped = sum(getattr(src, "dropped_nan", lambda i: 0)(i) for i in usable)
        if dropped:
            log.info("%d rectangle(s) with NaN coordinates were dropped", dropped)
        objects = [src.object_id(i) for i in usable] if self.split == "object" else None
        try:
            split = make_split(len(usable), self.split, self.val_fraction, self.test_fraction,
                               self.folds, self.fold, objects, self.seed)
        except ValueError as exc:
            raise DataConfigError(f"{exc} (data.root={self.root})") from exc
        usable = np.asarray(usable)
        for part in ("train", "val", "test"):
            idx = usable[getattr(split, part)]
            self.sample_indices[part] = idx
            if len(idx):
                self.stores[part] = load_store(src, idx, self.crop_center, self.decode_workers,
                                               self.in_memory)
        log.info("data %s: %d train / %d val / %d test images (split=%s%s)", self.root,
                 len(split.train), len(split.val), len(split.test), self.split,
                 f", fold {self.fold}/{self.folds}" if self.folds > 1 else "")
        self.max_gts = max(len(p) for s in self.stores.values() for p in s.positives)
        if self._cache_cfg is not None:
            self._build_caches()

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
        from . import cache as C

        cc = self._cache_cfg
        self.caches, self.cache_grasps = {}, {}
        for part, store in self.stores.items():
            variants = list(self.augmentation.variants) if part == "train" else self.eval_variants()
            idx = self.sample_indices[part]
            files = [f for i in idx for f in self.source.files(int(i))]
            spec = {"backbone": cc["spec"], "part_files": C.file_fingerprint(files),
                    "names": store.names, "crop_size": self.crop_size, "crop_center": self.crop_center,
                    "input_size": self.input_size, "depth": self.depth,
                    "normalisation": "per-channel min-max to [-1, 1] (Eq. 4)",
                    "border": "replicate", "source": self.source_name,
                    "source_options": self.source_options}

            def build(out, store=store, variants=variants):
                C.build_features(cc["fn"], store, variants, self.crop_size, self.input_size, self.depth,
                                 out, cc["batch_size"], cc["num_workers"])

            self.caches[part] = C.get_or_build(cc["root"], spec, len(store), cc["dim"], variants,
                                               store.names, build, cc["dtype"], cc["verify"])
            self.cache_grasps[part] = C.view_grasps(store, variants, self.crop_size, self.input_size)

    # ---------------------------------------------------------- dataloaders
    def _loader(self, ds, batch_size, sampler=None):
        return DataLoader(ds, batch_size=batch_size, sampler=sampler, shuffle=False,
                          num_workers=self.num_workers, persistent_workers=self.num_workers > 0,
                          pin_memory=torch.cuda.is_available())

    def train_dataloader(self):
        draws = self.train_draws()
        if self.caches:
            from .cache import CachedTrainBatches
            ds = CachedTrainBatches(self.caches["train"], self.cache_grasps["train"], self.input_size)
            return DataLoader(ds, sampler=DrawBatches(draws, self.batch_size), batch_size=None)
        ds = TrainViews(self.stores["train"], self.crop_size, self.input_size, self.depth)
        return self._loader(ds, self.batch_size, draws)

    def _eval_dataloader(self, part):
        if part not in self.stores:
            raise DataConfigError(f"there is no {part} split: set data.{part}_fraction > 0")
        bs = self.eval_augment_batch_size if self.eval_augment else self.val_batch_size
        if self.caches:
            from .cache import CachedEvalViews
            ds = CachedEvalViews(self.caches[part], self.eval_items(part), self.cache_grasps[part],
                                 self.max_gts)
            return DataLoader(ds, batch_size=bs, shuffle=False)
        variants = self.eval_variants()
        items = [(i, *variants[k]) for i, k in self.eval_items(part)]
        ds = EvalViews(self.stores[part], self.crop_size, self.input_size, self.depth, items, self.max_gts)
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
        ds = EvalViews(store, self.crop_size, self.input_size, self.depth, items, self.max_gts)
        batch = [ds[k] for k in range(len(ds))]
        rgb = [T.view_rgb(store.rgb[i], store.centers[i], self.crop_size, self.input_size)
               for i, _, _ in items]
        return {"x": torch.stack([b["x"] for b in batch]), "gts": torch.stack([b["gts"] for b in batch]),
                "rgb": np.stack(rgb)}

    def plain_view_grasps(self, part: str) -> list[np.ndarray]:
        """Each image's positives as grasps in its un-augmented view (no image needed)."""
        store = self.stores[part]
        return [corners_to_grasps(transform_points(
                    store.positives[i], view_matrix(store.centers[i], self.crop_size, self.input_size)))
                for i in range(len(store))]

    def constant_baseline(self, output_norm: bool = True, angle: str = "sincos2") -> dict[str, Any]:
        """The rectangle metric of one fixed grasp for every validation image.

        The grasp is the mean training target (in the target encoding, so the
        angle is averaged on the circle), i.e. what a head that ignores its
        input converges to. A trained model is only learning from the image
        where it beats this; with ``crop_center=gt`` the view is centred on
        the labels, which makes the baseline strong.
        """
        from ..metrics import rectangle_success

        train = np.concatenate(self.plain_view_grasps("train"))
        mean = encode_grasps(train, self.input_size, output_norm, angle).mean(0)
        grasp = decode_grasps(mean, self.input_size, output_norm, angle)
        gts = self.plain_view_grasps("val")
        ok = rectangle_success(np.repeat(grasp[None], len(gts), 0), gts)
        return {"acc": float(ok.mean()) if len(ok) else float("nan"),
                "grasp": [round(float(v), 4) for v in grasp], "angle_encoding": angle}

    def describe(self) -> dict[str, Any]:
        """The data set facts a report needs: name, root, image counts."""
        return {"source": self.source_name, "root": str(Path(self.root)),
                "images": {k: int(len(v)) for k, v in self.sample_indices.items()},
                "split": self.split, "crop_center": self.crop_center}
