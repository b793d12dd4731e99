"""The one on-disk cache: where it lives, how an entry is keyed, written and read back.

Layout: ``<root>/<namespace>/<key[:2]>/<key><suffix>``. The root is ``$SYNMANDEX_CACHE``,
else ``~/.cache/synmandex`` (:func:`cache_root`, read at every call); each stage caches under
its own namespace (``objects``, ``hands``, ``arm``) with a version string of its own that it
bumps when the meaning of a cached value changes.

A key (:func:`cache_key`) is the SHA-256 of :data:`KEY_FORMAT`, the caller's version and a
canonical encoding of its inputs, each tagged with its type: ``None``, booleans, integers,
floats (exact, ``float.hex``), strings, bytes, paths, NumPy arrays and scalars and torch
tensors (dtype, shape, bytes), lists and tuples (alike), dicts (keys sorted) and dataclasses
(class name and fields). Anything else is refused (:class:`~synmandex.errors.ShapeError`),
never hashed by ``repr`` or by address, so a key is the same in every process and on every
run (an earlier pair cache hashed ``np.asarray(None)``, an object address, and never hit
across processes).

Entries are written atomically (:mod:`synmandex._io`: a temporary file in the same folder,
then ``os.replace``), so a reader never sees a half-written file. :func:`read_npz` and
:func:`read_json` give ``None`` for a missing entry and raise
:class:`~synmandex.errors.CacheEntryError` for one that cannot be read;
:func:`load_or_compute` (and :func:`load_or_compute_array` for one array) treats that as a
miss and writes the entry again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import sys
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path, PurePath
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from synmandex._io import atomic_write_bytes
from synmandex.errors import CacheEntryError, ShapeError

__all__ = [
    "CACHE_ENV",
    "DEFAULT_CACHE_ROOT",
    "KEY_FORMAT",
    "Cached",
    "cache_key",
    "cache_root",
    "entry_path",
    "load_or_compute",
    "load_or_compute_array",
    "read_json",
    "read_npz",
    "write_json",
    "write_npz",
]

#: The environment variable that moves the cache root.
CACHE_ENV = "SYNMANDEX_CACHE"
#: The cache root when :data:`CACHE_ENV` is unset or empty.
DEFAULT_CACHE_ROOT = Path("~/.cache/synmandex")
#: Salt of every key: bump when the encoding of :func:`cache_key` changes (every entry misses).
KEY_FORMAT = "synmandex-cache-1"

T = TypeVar("T")


def cache_root() -> Path:
    """The cache root: ``$SYNMANDEX_CACHE``, else ``~/.cache/synmandex`` (user expanded)."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else DEFAULT_CACHE_ROOT.expanduser()


def _chunk(tag: bytes, data: bytes) -> list[bytes]:
    return [tag, len(data).to_bytes(8, "little"), data]


def _float_bytes(x: float) -> bytes:
    return (x.hex() if math.isfinite(x) else repr(x)).encode()


# (type, tag, bytes of a value): the leaves after None and bool (bool is an int), in this order
_LEAVES: tuple[tuple[type, bytes, Callable[[Any], bytes]], ...] = (
    (int, b"i", lambda x: str(x).encode()),
    (float, b"f", _float_bytes),
    (str, b"s", str.encode),
    (bytes, b"y", bytes),
    (PurePath, b"p", lambda x: x.as_posix().encode()),
)


def _encode(obj: object, out: list[bytes]) -> None:
    """Append the canonical, type-tagged bytes of ``obj`` to ``out`` (module docstring)."""
    torch = sys.modules.get("torch")  # a tensor can only exist once torch is imported
    if torch is not None and isinstance(obj, torch.Tensor):
        obj = obj.detach().cpu().numpy()
    if isinstance(obj, np.ndarray | np.generic):  # NumPy scalars too: an array of their dtype
        x = np.ascontiguousarray(obj)
        if x.dtype.hasobject:
            raise ShapeError(f"cache_key: expected an array of numbers, got dtype {x.dtype} (addresses)")
        out += _chunk(b"a", f"{x.dtype.str}{x.shape}".encode()) + _chunk(b"", x.tobytes())
        return
    if obj is None or isinstance(obj, bool):
        out.append({None: b"N", True: b"T", False: b"F"}[obj])
        return
    for cls, tag, to_bytes in _LEAVES:
        if isinstance(obj, cls):
            out += _chunk(tag, to_bytes(obj))
            return
    if isinstance(obj, list | tuple):  # a NamedTuple too, by position
        out += _chunk(b"l", str(len(obj)).encode())
        for item in obj:
            _encode(item, out)
    elif isinstance(obj, Mapping):
        items = []
        for k, v in obj.items():
            key_bytes: list[bytes] = []
            _encode(k, key_bytes)
            items.append((b"".join(key_bytes), v))
        out += _chunk(b"d", str(len(items)).encode())
        for key_joined, v in sorted(items, key=lambda kv: kv[0]):
            out.append(key_joined)
            _encode(v, out)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        cls = type(obj)
        out += _chunk(b"c", f"{cls.__module__}.{cls.__qualname__}".encode())
        _encode({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}, out)
    else:
        raise ShapeError(
            f"cache_key: cannot key a {type(obj).__module__}.{type(obj).__qualname__}; expected None, "
            "bool, int, float, str, bytes, a path, an array or tensor, a list, tuple, dict or dataclass"
        )


def cache_key(*parts: object, version: str) -> str:
    """The SHA-256 hex digest (64 characters) of :data:`KEY_FORMAT`, ``version`` and ``parts``.

    Equal inputs give equal keys in every process and run; another dtype, shape, value, type,
    order or version gives another key (the encoding is in the module docstring).

    Raises:
        ShapeError: a part (or an item inside one) of a type that has no stable encoding.
    """
    chunks: list[bytes] = []
    _encode((KEY_FORMAT, version, parts), chunks)
    h = hashlib.sha256()
    for chunk in chunks:
        h.update(chunk)
    return h.hexdigest()


def entry_path(folder: str | Path, key: str, suffix: str = ".npz") -> Path:
    """Where the entry ``key`` lives under a namespace ``folder``: ``folder/key[:2]/key+suffix``."""
    return Path(folder) / key[:2] / f"{key}{suffix}"


def write_npz(path: str | Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` (uncompressed ``.npz``) to ``path`` atomically, creating its folder.

    Raises:
        ShapeError: an object array (it would be pickled, and :func:`read_npz` reads no pickles).
    """
    for name, a in arrays.items():
        if np.asarray(a).dtype.hasobject:
            raise ShapeError(f"write_npz: {name!r} has dtype object; a cache entry holds arrays of numbers")
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(path, buf.getvalue())


def read_npz(path: str | Path) -> dict[str, np.ndarray] | None:
    """The arrays of the ``.npz`` entry at ``path``; ``None`` when there is no such file.

    Raises:
        CacheEntryError: the file cannot be read as an ``.npz`` of plain arrays (truncated,
        another format, object arrays, unreadable), naming the path.
    """
    p = Path(path)
    if not p.is_file():
        return None
    try:
        data = np.load(p, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise CacheEntryError(f"{p}: not a readable .npz cache entry: {type(exc).__name__}: {exc}") from exc
    raise CacheEntryError(f"{p}: a cache entry is an .npz of named arrays, got one {type(data).__name__}")


def write_json(path: str | Path, payload: Mapping[str, Any]) -> None:
    """Write ``payload`` (a JSON object, keys sorted) to ``path`` atomically, creating its folder."""
    atomic_write_bytes(path, json.dumps(payload, sort_keys=True, allow_nan=True).encode())


def read_json(path: str | Path) -> dict[str, Any] | None:
    """The JSON object stored at ``path``; ``None`` when there is no such file.

    Raises:
        CacheEntryError: the file is not UTF-8 JSON holding an object, or cannot be read.
    """
    p = Path(path)
    if not p.is_file():
        return None
    try:
        payload = json.loads(p.read_bytes().decode())
    except (OSError, ValueError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise CacheEntryError(f"{p}: not a readable .json cache entry: {type(exc).__name__}: {exc}") from exc
    if not isinstance(payload, dict):
        raise CacheEntryError(f"{p}: a .json cache entry holds an object, got {type(payload).__name__}")
    return payload


@dataclasses.dataclass(frozen=True)
class Cached(Generic[T]):
    """A value from :func:`load_or_compute`; ``hit`` whether it was read from the cache."""

    value: T
    hit: bool


def load_or_compute(
    path: str | Path,
    compute: Callable[[], T],
    encode: Callable[[T], Mapping[str, np.ndarray]],
    decode: Callable[[dict[str, np.ndarray]], T],
    write_errors: Literal["raise", "ignore"] = "raise",
) -> Cached[T]:
    """``decode`` of the ``.npz`` entry at ``path``, else ``compute()`` written there by ``encode``.

    A corrupt entry (``read_npz`` or ``decode`` raising :class:`CacheEntryError`; ``decode``
    raises it for arrays of another layout) is a miss: the value is computed and the entry
    written again. ``decode(encode(v))`` must equal ``v``, so a hit returns what a miss would.

    Args:
        write_errors: ``"ignore"``: an entry that cannot be written (``OSError``: a read-only
            root, a full disk) only costs the computation next time; ``"raise"``: it propagates.
    """
    try:
        arrays = read_npz(path)
        if arrays is not None:
            return Cached(decode(arrays), True)
    except CacheEntryError:
        pass  # written again below
    value = compute()
    try:
        write_npz(path, encode(value))
    except OSError:
        if write_errors == "raise":
            raise
    return Cached(value, False)


def load_or_compute_array(
    path: str | Path,
    compute: Callable[[], np.ndarray],
    shape: tuple[int, ...],
    dtype: type | np.dtype[Any],
    write_errors: Literal["raise", "ignore"] = "raise",
) -> Cached[np.ndarray]:
    """:func:`load_or_compute` of one array, stored as ``"value"``: an entry whose array has
    another shape or dtype than ``shape`` and ``dtype`` is a miss."""

    def decode(arrays: dict[str, np.ndarray]) -> np.ndarray:
        value = arrays.get("value")
        if value is None or value.shape != shape or value.dtype != np.dtype(dtype):
            got = None if value is None else f"{value.dtype}{value.shape}"
            raise CacheEntryError(f"{path}: expected one array 'value' {np.dtype(dtype)}{shape}, got {got}")
        return value

    return load_or_compute(path, compute, lambda value: {"value": value}, decode, write_errors)
