"""On-disk cache of prepared objects, keyed by content hash and settings.

Layout: ``<cache root>/objects/<key[:2]>/<key>.npz``, one file per prepared object, where
``key`` is the SHA-256 of the mesh arrays, the preparation config, the resolved density and
:data:`CACHE_VERSION`. The root is the ``cache_dir`` argument, else ``$SYNMANDEX_CACHE``,
else ``~/.cache/synmandex``. Files are written to a temporary name in the same folder and
renamed, so a crash never leaves a half-written entry.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from synmandex._io import atomic_write_bytes

#: Bump when the layout or the meaning of a cached field changes.
CACHE_VERSION = "objects-1"
CACHE_ENV = "SYNMANDEX_CACHE"


def cache_root(cache_dir: str | Path | None = None) -> Path:
    """The objects cache folder: ``cache_dir``, else ``$SYNMANDEX_CACHE/objects``, else ``~/.cache``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get(CACHE_ENV)
    base = Path(env) if env else Path.home() / ".cache" / "synmandex"
    return base / "objects"


def content_key(vertices: np.ndarray, faces: np.ndarray, settings: str) -> str:
    """SHA-256 hex digest of the mesh arrays and a settings string."""
    h = hashlib.sha256()
    h.update(CACHE_VERSION.encode())
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(settings.encode())
    return h.hexdigest()


def entry_path(root: Path, key: str) -> Path:
    """Where the entry ``key`` lives under ``root``."""
    return root / key[:2] / f"{key}.npz"


def write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` as an .npz at ``path`` via a temporary file and an atomic rename."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(path, buf.getvalue())


def read_entry(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of a cache entry, or ``None`` if it is missing or unreadable."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError):
        return None
