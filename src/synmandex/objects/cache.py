"""The prepared objects' part of the disk cache (:mod:`synmandex.cache`).

Layout: ``<objects root>/<key[:2]>/<key>.npz``, one file per prepared object. The objects
root is the ``cache_dir`` argument, else ``<cache root>/objects`` (the root
``$SYNMANDEX_CACHE``, else ``~/.cache/synmandex``). ``key`` is :func:`synmandex.cache.cache_key`
of the mesh arrays (float64 vertices, int64 faces), the preparation config, the resolved
density and :data:`CACHE_VERSION`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synmandex import cache
from synmandex.cache import CACHE_ENV
from synmandex.objects.config import ObjectPrepConfig

__all__ = ["CACHE_ENV", "CACHE_VERSION", "cache_root", "content_key"]

#: Bump when the layout or the meaning of a cached field changes.
CACHE_VERSION = "objects-1"


def cache_root(cache_dir: str | Path | None = None) -> Path:
    """The objects cache folder: ``cache_dir``, else ``$SYNMANDEX_CACHE/objects``, else
    ``~/.cache/synmandex/objects``."""
    if cache_dir is not None:
        return Path(cache_dir)
    return cache.cache_root() / "objects"


def content_key(vertices: np.ndarray, faces: np.ndarray, config: ObjectPrepConfig, density: float) -> str:
    """The cache key of preparing the mesh ``(vertices, faces)`` with ``config`` at ``density``."""
    return cache.cache_key(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int64),
        config,
        float(density),
        version=CACHE_VERSION,
    )
