"""The frozen-backbone feature cache.

With a frozen backbone (``bn=eval``) and a discrete augmentation set, every
(image, variant) pair has exactly one feature vector. The paper's protocol
pushes 25 x 100 x 128 = 320,000 views through the backbone; the cache
computes each of the ``images x variants`` features once and trains the head
from them. Training from the cache draws the same (image, variant, label)
triples as the online pipeline (:class:`~src.data.datamodule.EpochDraws`) and
keeps dropout, so with the same seed it reaches the same metrics.

On disk: ``<cache root>/<key>/features.npy`` (an ``images x variants x F``
array, float16 by default, memory-mapped) and ``index.json`` (shape, dtype,
sample names, variants, a BLAKE2 checksum of the array, and everything the
key was made from). The key hashes everything that changes a feature; any
change gives a new key, never a stale hit. A build goes to a temporary
folder that is renamed into place when complete, under a file lock, so
concurrent jobs neither corrupt nor duplicate it; a truncated or corrupt
cache fails its size or checksum test and is rebuilt.

A build killed outright (``kill -9``, the machine lost) leaves its temporary
``.<key>.<random>.building`` folder behind. Each one records its builder
(``owner.json``: pid, host, the process's start time), and the next build of
the same key, under the lock, removes those whose builder is gone and logs
the space freed; a folder whose builder still runs, or runs on another
host, is kept.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ..errors import ConfigError
from .sampling import pad_grasps, train_targets
from .transforms import Augmentation
from ..utils import LiveBar, atomic_write_json, file_lock, process_alive
from .view import NORMALISATION, View

log = logging.getLogger(__name__)

CACHE_FORMAT_VERSION = 1
CACHE_MODES = ("auto", "on", "off")
STORE_DTYPES = {"float16": np.float16, "float32": np.float32}


class CacheError(ConfigError):
    """``cache=on`` where the cache cannot apply, or a bad cache setting."""


def cache_applies(frozen: tuple[bool, str], augmentation: Augmentation) -> tuple[bool, str]:
    """Whether features are a function of (image, variant) alone, and why not if not. ``frozen`` is the
    model's answer to the one question the cache asks of it, :meth:`src.models.family.GraspModel.encoder_frozen`:
    is its encoder frozen, and if not, why not."""
    ok, why = frozen
    if not ok:
        return False, why
    if not augmentation.discrete:
        return False, f"augmentation={augmentation.name} draws continuous variants"
    if augmentation.jittered:
        return False, "augmentation.flip / augmentation.shift jitter every sample"
    return True, ""


def resolve_cache(mode: str, frozen: tuple[bool, str], augmentation: Augmentation) -> bool:
    """Whether this run trains from cached features (``cache=auto|on|off``); ``frozen`` as for
    :func:`cache_applies`."""
    if mode not in CACHE_MODES:
        raise CacheError(f"cache must be one of {', '.join(CACHE_MODES)}, got {mode!r}")
    ok, why = cache_applies(frozen, augmentation)
    if mode == "on" and not ok:
        raise CacheError(f"cache=on, but the feature cache cannot apply: {why}. "
                         f"Use cache=auto (online where it cannot apply) or cache=off")
    if mode == "auto":
        log.info("feature cache: %s", "on (frozen backbone, discrete augmentation)" if ok
                 else f"off, because {why}")
    return ok and mode != "off"


def weights_digest(module: torch.nn.Module) -> str:
    """BLAKE2 of every parameter and buffer: the identity of the weights themselves."""
    h = hashlib.blake2b(digest_size=16)
    for name, t in module.state_dict().items():
        h.update(name.encode())
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def file_fingerprint(paths: Sequence[Path]) -> list[list]:
    out = []
    for p in paths:
        st = os.stat(p)
        out.append([str(p), st.st_size, st.st_mtime_ns])
    return out


def make_key(spec: dict[str, Any]) -> str:
    blob = json.dumps(spec, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def _checksum(path: Path) -> str:
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class FeatureCache:
    path: Path
    features: np.ndarray            # memmap, (images, variants, F)
    index: dict[str, Any]

    @property
    def variants(self) -> list[tuple[float, float]]:
        return [tuple(v) for v in self.index["variants"]]


def _load(path: Path, verify: bool = True) -> FeatureCache | None:
    """A complete, intact cache at ``path``, or None (missing, partial, truncated or corrupt)."""
    index_file, feat_file = path / "index.json", path / "features.npy"
    try:
        index = json.loads(index_file.read_text())
        if index.get("version") != CACHE_FORMAT_VERSION or not index.get("complete"):
            return None
        feats = np.load(feat_file, mmap_mode="r")
        if list(feats.shape) != index["shape"] or str(feats.dtype) != index["dtype"]:
            return None
        if feat_file.stat().st_size != index["bytes"]:
            return None
        if verify and _checksum(feat_file) != index["checksum"]:
            log.warning("feature cache %s fails its checksum; rebuilding it", path)
            return None
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None
    return FeatureCache(path, feats, index)


class _VariantViews(Dataset):
    """Every (image, variant) view of a store, image-major, for the build."""

    def __init__(self, store, variants, view: View):
        self.store, self.variants, self.view = store, list(variants), view

    def __len__(self):
        return len(self.store) * len(self.variants)

    def __getitem__(self, j):
        i, k = divmod(j, len(self.variants))
        angle, z = self.variants[k]
        s = self.store
        x, _, _ = self.view.make(s.rgb[i], s.depth[i], None, s.centers[i], angle, z)
        return torch.from_numpy(x)


def build_features(features_fn, store, variants, view: View, out: np.ndarray, batch_size: int = 64,
                   num_workers: int = 1, progress: bool = True) -> None:
    """Fill ``out`` (images x variants x F) with ``features_fn`` of every view."""
    ds = _VariantViews(store, variants, view)
    # own generator: the build must not consume the global torch RNG, so that
    # training afterwards draws the same dropout masks as the online pipeline
    loader = DataLoader(ds, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        generator=torch.Generator().manual_seed(0),
                        persistent_workers=False, prefetch_factor=4 if num_workers else None)
    flat = out.reshape(-1, out.shape[-1])
    pos = 0
    with torch.inference_mode(), LiveBar(len(ds), "feature cache", "img", progress, leave=False) as bar:
        for x in loader:
            f = features_fn(x).float().cpu().numpy()
            flat[pos:pos + len(f)] = f
            pos += len(f)
            bar.update(len(f))


# --------------------------------------------------------------------------
# Builds left behind by a killed builder
# --------------------------------------------------------------------------

OWNER_FILE = "owner.json"


def _start_time(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks since boot, from ``/proc``), to tell a reused pid from its
    first owner; None where ``/proc`` does not say."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[19])          # field 22 of proc(5); the split starts at field 3
    except (OSError, IndexError, ValueError):
        return None


def building_owner() -> dict[str, Any]:
    """This process, as a ``.building`` folder's ``owner.json`` records it."""
    return {"pid": os.getpid(), "host": socket.gethostname(), "started": _start_time(os.getpid())}


def owner_alive(owner: dict[str, Any]) -> bool:
    """Whether the builder ``owner`` describes may still be running: a live process of that pid on this host
    that started when it did, or any builder on another host (which cannot be checked from here)."""
    if owner.get("host") != socket.gethostname():
        return True
    try:
        pid = int(owner.get("pid") or 0)
    except (TypeError, ValueError):     # a garbled record: nobody can be running under it
        return False
    if not process_alive(pid):
        return False
    started = owner.get("started")
    return started is None or _start_time(pid) in (None, started)


def _disk_bytes(path: Path) -> int:
    """The disk space the files under ``path`` take (allocated blocks: a half-written memmap is sparse)."""
    total = 0
    for f in path.rglob("*"):
        try:
            st = f.lstat()
        except OSError:
            continue
        total += st.st_blocks * 512 if hasattr(st, "st_blocks") else st.st_size
    return total


def remove_stale_builds(cache_root: Path, key: str) -> int:
    """Remove the ``.<key>.*.building`` folders whose builder is gone; the bytes freed.

    Call it holding the key's lock. A folder without an ``owner.json`` was left by a builder that died
    before writing it (or by an older version), since a builder holds the lock from creating its folder to
    renaming it: it is stale too.
    """
    freed = 0
    for d in sorted(cache_root.glob(f".{key}.*.building")):
        try:
            owner = json.loads((d / OWNER_FILE).read_text())
        except (OSError, ValueError):
            owner = None
        if isinstance(owner, dict) and owner_alive(owner):
            log.info("feature cache: keeping %s, its builder (pid %s on %s) is still running",
                     d, owner.get("pid"), owner.get("host"))
            continue
        size = _disk_bytes(d)
        shutil.rmtree(d, ignore_errors=True)
        freed += size
        who = (f"pid {owner.get('pid')} on {owner.get('host')}, no longer running" if isinstance(owner, dict)
               else "no owner record")
        log.warning("feature cache: removed the stale build %s (its builder: %s), freeing %s", d, who,
                    f"{size / 1e9:.2f} GB" if size >= 1e9 else f"{size / 1e6:.1f} MB")
    return freed


def view_spec(view: View) -> dict[str, Any]:
    """The part of a cache key that a view contributes."""
    return {"crop_size": view.crop_size, "crop_center": view.crop_center, "input_size": view.input_size,
            "depth": view.depth, "normalisation": NORMALISATION, "border": view.border}


def get_or_build(cache_root: Path, spec: dict[str, Any], n_images: int, feature_dim: int,
                 variants: Sequence[tuple[float, float]], names: Sequence[str], build_fn,
                 dtype: str = "float16", verify: bool = True) -> FeatureCache:
    """The cache for ``spec``: loaded when complete and intact, else built (once, under a lock)."""
    if dtype not in STORE_DTYPES:
        raise CacheError(f"cache.dtype must be one of {', '.join(STORE_DTYPES)}, got {dtype!r}")
    spec = {**spec, "version": CACHE_FORMAT_VERSION, "dtype": dtype,
            "variants": [list(map(float, v)) for v in variants]}
    key = make_key(spec)
    final = cache_root / key
    hit = _load(final, verify)
    if hit is not None:
        log.info("feature cache hit: %s", final)
        return hit
    with file_lock(cache_root / f".{key}.lock"):
        hit = _load(final, verify)      # another job may have built it while we waited
        if hit is not None:
            log.info("feature cache hit (built by another job): %s", final)
            return hit
        if final.exists():
            log.warning("feature cache %s is incomplete or corrupt; rebuilding it", final)
            shutil.rmtree(final)
        remove_stale_builds(cache_root, key)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", suffix=".building", dir=cache_root))
        try:
            atomic_write_json(tmp / OWNER_FILE, building_owner())
            shape = (n_images, len(variants), feature_dim)
            feat_file = tmp / "features.npy"
            arr = np.lib.format.open_memmap(feat_file, mode="w+", dtype=STORE_DTYPES[dtype], shape=shape)
            t0 = time.time()
            build_fn(arr)
            arr.flush()
            del arr
            with open(feat_file, "rb+") as fh:
                os.fsync(fh.fileno())
            seconds = time.time() - t0
            index = {"version": CACHE_FORMAT_VERSION, "complete": True, "key": key, "shape": list(shape),
                     "dtype": str(np.dtype(STORE_DTYPES[dtype])), "bytes": feat_file.stat().st_size,
                     "checksum": _checksum(feat_file), "names": list(names),
                     "variants": spec["variants"], "build_seconds": round(seconds, 3),
                     "images_per_second": round(shape[0] * shape[1] / max(seconds, 1e-9), 2),
                     "spec": spec}
            atomic_write_json(tmp / "index.json", index)
            (tmp / OWNER_FILE).unlink()
            os.replace(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        log.info("feature cache built: %s (%d views in %.1f s, %.1f views/s)", final,
                 shape[0] * shape[1], seconds, shape[0] * shape[1] / max(seconds, 1e-9))
    return _load(final, verify=False)


# --------------------------------------------------------------------------
# Datasets over cached features
# --------------------------------------------------------------------------

class CachedTrainBatches(Dataset):
    """Whole training batches from the cache: ``ds[list_of_draws] -> batch``.

    Each sample carries its label and the view's padded positives, exactly as
    :class:`~src.data.sampling.TrainViews` makes them online.
    """

    def __init__(self, cache: FeatureCache, grasps: list[list[np.ndarray]], input_size: int, max_gts: int):
        self.cache, self.grasps, self.input_size, self.max_gts = cache, grasps, input_size, max_gts

    def __len__(self):
        return len(self.grasps)

    def __getitem__(self, draws):
        i = np.fromiter((d[0] for d in draws), dtype=np.int64, count=len(draws))
        k = np.fromiter((d[1] for d in draws), dtype=np.int64, count=len(draws))
        feats = torch.from_numpy(np.array(self.cache.features[i, k], dtype=np.float32))
        targets = [train_targets(self.grasps[a][b], d[4], self.input_size, self.max_gts)
                   for a, b, d in zip(i, k, draws)]
        return {"features": feats, "grasp": torch.stack([t["grasp"] for t in targets]),
                "gts": torch.stack([t["gts"] for t in targets]), "image": torch.from_numpy(i)}


class CachedEvalViews(Dataset):
    """Validation / test items from the cache: features and all ground truths."""

    def __init__(self, cache: FeatureCache, items: list[tuple[int, int]], grasps, max_gts: int):
        self.cache, self.items, self.grasps, self.max_gts = cache, items, grasps, max_gts

    def __len__(self):
        return len(self.items)

    def __getitem__(self, j):
        i, k = self.items[j]
        feats = torch.from_numpy(np.array(self.cache.features[i, k], dtype=np.float32))
        return {"features": feats, "gts": torch.from_numpy(pad_grasps(self.grasps[i][k], self.max_gts)),
                "image": i}
