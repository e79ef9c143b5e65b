"""The synthetic set as registered data sources: generated at ``root`` on first use, then read from there.

``build_source("synthetic", root, images=885, seed=0)`` (``data.source:
synthetic``) makes sure a complete set of these parameters is at ``root``
(:func:`~.dataset.ensure_synthetic`: generated atomically, under a lock, only
when it is missing or another set is there) and reads it as the Cornell data
set; ``synthetic_jacquard`` does the same in the Jacquard layout.
"""

from __future__ import annotations

from ..sources import CornellSource, JacquardSource, register_source
from .dataset import DEFAULT_IMAGES, DEFAULT_SEED, ensure_synthetic


@register_source("synthetic")
class SyntheticSource(CornellSource):
    """The synthetic set in the Cornell layout. ``images``, ``seed``: the set's parameters;
    ``workers``: processes that generate it (the files do not depend on it)."""

    def __init__(self, root, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED, workers: int | None = None,
                 progress: bool = True):
        ensure_synthetic(root, images, seed, progress=progress, workers=workers, format="cornell")
        super().__init__(root)


@register_source("synthetic_jacquard")
class SyntheticJacquardSource(JacquardSource):
    """The synthetic set in the Jacquard layout; ``depth_kind`` as for the Jacquard source."""

    def __init__(self, root, images: int = DEFAULT_IMAGES, seed: int = DEFAULT_SEED, depth_kind: str = "perfect",
                 workers: int | None = None, progress: bool = True):
        ensure_synthetic(root, images, seed, progress=progress, workers=workers, format="jacquard")
        super().__init__(root, depth_kind=depth_kind)
