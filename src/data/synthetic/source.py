"""The synthetic set as registered data sources: generated at ``root`` on first use, then read from there.

``build_source("synthetic", root, images=885, seed=0)`` (``data.source:
synthetic``) makes sure a complete set of these parameters is at ``root``
(:func:`~.dataset.ensure_synthetic`: generated atomically, under a lock, only
when it is missing or another set is there), writes the depth tiffs of its
point-cloud-only samples once (:func:`write_missing_depth`, the step
``python -m src.data.prepare`` is for the Cornell download) and reads it as the
Cornell data set; ``synthetic_jacquard`` does the same in the Jacquard layout.
"""

from __future__ import annotations

import logging
from pathlib import Path

from .. import cornell
from ..sources import CornellSource, JacquardSource, register_source
from ...utils import file_lock
from .dataset import DEFAULT_IMAGES, DEFAULT_SEED, ensure_synthetic

log = logging.getLogger(__name__)


def write_missing_depth(root) -> int:
    """Write ``pcdNNNNd.tiff`` for the samples that have only their point cloud (every tenth here), as
    ``python -m src.data.prepare`` does for the Cornell download, so that training reads a tiff instead
    of parsing 300k text rows per image at every start. Returns how many were written."""
    root = Path(root)
    with file_lock(root.parent / f".{root.name}.depth.lock"):
        missing = [s for s in cornell.discover(root) if not s.depth_tiff.is_file()]
        for sample in missing:
            cornell.write_depth_tiff(sample.depth_tiff, cornell.read_pcd_depth(sample.cloud))
    if missing:
        log.info("wrote %d depth tiffs from the point clouds of %s", len(missing), root)
    return len(missing)


@register_source("synthetic")
class SyntheticSource(CornellSource):
    """The synthetic set in the Cornell layout. ``images``, ``seed``: the set's parameters;
    ``workers``: processes that generate it (the files do not depend on it)."""

    def __init__(self, root, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED, workers: int | None = None,
                 progress: bool = True):
        ensure_synthetic(root, images, seed, progress=progress, workers=workers, format="cornell", depth_tiffs=True)
        write_missing_depth(root)    # a set generated without them (python -m src.data.synthetic)
        super().__init__(root)


@register_source("synthetic_jacquard")
class SyntheticJacquardSource(JacquardSource):
    """The synthetic set in the Jacquard layout; ``depth_kind`` as for the Jacquard source."""

    def __init__(self, root, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED, depth_kind: str = "perfect",
                 workers: int | None = None, progress: bool = True):
        ensure_synthetic(root, images, seed, progress=progress, workers=workers, format="jacquard")
        super().__init__(root, depth_kind=depth_kind)
