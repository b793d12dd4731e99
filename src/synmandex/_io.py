"""File I/O foundations: atomic writes and the one reader of pickled ``.npy`` files.

Atomic writes: a temporary file in the target's folder, then a rename. A reader never sees
a half-written file, and a crash leaves at most a hidden temporary (``.NAME.*``) that is
removed when the write fails in-process.

Pickled ``.npy`` files (DexGraspBench's grasp dicts) are read by :func:`load_pickled_npy`
only, whose unpickler admits NumPy's own globals for arrays, dtypes and scalars and a few
plain builtins; anything else (``os.system``, ``builtins.eval``, ...) is refused before it
is called. ``tests/test_no_unsafe_loads.py`` checks that nothing else in ``src/`` unpickles.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from synmandex.errors import DatasetError

__all__ = ["PICKLE_GLOBALS", "atomic_write", "atomic_write_bytes", "load_pickled_npy"]


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> None:
    """Create ``path`` atomically: ``write(tmp)`` fills a temporary file, which is then renamed.

    The temporary file has the target's suffix (``np.savez`` and friends append theirs
    otherwise) and lives in the target's folder, which is created when missing. The file gets
    the permissions a plain ``open`` would give it (0o666 less the umask), not the private
    0o600 of a temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, flushed to disk before the rename."""

    def _write(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    atomic_write(path, _write)


# (module, name) a NumPy pickle of arrays, dtypes, scalars and plain containers refers to.
# NumPy >= 2 writes ``numpy._core``, NumPy 1 wrote ``numpy.core``; both resolve to the
# running NumPy's objects. Protocol 5 pickles rebuild contiguous arrays with ``_frombuffer``.
_NUMPY_GLOBALS = {
    ("multiarray", "_reconstruct"),
    ("multiarray", "scalar"),
    ("numeric", "_frombuffer"),
}
_BUILTIN_GLOBALS = ("bytearray", "complex", "frozenset", "set", "slice")
PICKLE_GLOBALS: frozenset[str] = frozenset(
    [f"numpy.{core}.{mod}.{name}" for core in ("core", "_core") for mod, name in _NUMPY_GLOBALS]
    + ["numpy.ndarray", "numpy.dtype"]
    + [f"builtins.{name}" for name in _BUILTIN_GLOBALS]
)
"""The globals :func:`load_pickled_npy` admits, as ``module.name``."""


def _numpy_global(module: str, name: str) -> Any:
    import importlib

    core = "numpy._core" if hasattr(np, "_core") else "numpy.core"
    return getattr(importlib.import_module(f"{core}.{module.rsplit('.', 1)[1]}"), name)


class _NumpyUnpickler(pickle.Unpickler):
    """An unpickler that resolves only :data:`PICKLE_GLOBALS` and refuses every other global."""

    def __init__(self, fh: Any, source: Path) -> None:
        super().__init__(fh, encoding="ASCII")  # np.load's default for Python 2 pickles
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        qualname = f"{module}.{name}"
        if qualname not in PICKLE_GLOBALS:
            raise DatasetError(
                f"{self.source}: the pickle refers to {qualname!r}, which is not a NumPy array, "
                "dtype, scalar or plain container; refused (nothing from the file was run)"
            )
        if module == "numpy":
            return getattr(np, name)
        if module == "builtins":
            return super().find_class(module, name)
        return _numpy_global(module, name)


_PICKLE_ERRORS = (
    pickle.UnpicklingError, EOFError, ValueError, TypeError, KeyError, IndexError,
    AttributeError, OverflowError, UnicodeDecodeError,
)  # fmt: skip


def load_pickled_npy(path: str | Path) -> np.ndarray:
    """Read an ``.npy`` file that may hold Python objects, without running code from it.

    The header is parsed with ``numpy.lib.format`` (format 1.0 or 2.0). A dtype without
    objects is read as ``np.load(allow_pickle=False)`` would; an object dtype's pickled
    payload is unpickled by a restricted unpickler that admits only :data:`PICKLE_GLOBALS`.

    Returns:
        the array (a 0-d object array for a dict saved with ``np.save``; ``.item()`` gives it).

    Raises:
        OSError: ``path`` cannot be opened. DatasetError: not an ``.npy`` file, an
        unsupported format version, a truncated or malformed payload, a payload that is not
        the array the header declares, or a refused global (named).
    """
    from numpy.lib import format as npy_format

    p = Path(path)
    with p.open("rb") as fh:
        try:
            version = npy_format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = npy_format.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = npy_format.read_array_header_2_0(fh)
            else:
                raise DatasetError(
                    f"{p}: .npy format version {version} is not supported; expected 1.0 or 2.0"
                )
            if not dtype.hasobject:
                fh.seek(0)
                return np.asarray(npy_format.read_array(fh, allow_pickle=False))
            array = _NumpyUnpickler(fh, p).load()
        except DatasetError:
            raise
        except _PICKLE_ERRORS as exc:
            raise DatasetError(f"{p}: not a readable .npy file: {type(exc).__name__}: {exc}") from exc
    if not isinstance(array, np.ndarray) or array.shape != shape:
        got = f"shape {array.shape}" if isinstance(array, np.ndarray) else type(array).__name__
        raise DatasetError(f"{p}: the header declares an array of shape {shape}, the payload is {got}")
    return array
