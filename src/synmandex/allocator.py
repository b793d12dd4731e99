"""Process memory allocator settings for large batched tensors (glibc malloc).

glibc serves allocations above its mmap threshold (128 KiB at start, raised on the fly to at
most 32 MiB) with a fresh ``mmap`` and unmaps them on free; it also returns the top of the
heap to the system once more than the trim threshold is free. Batched kernels allocate and
drop outputs of megabytes on every call (FK + 1024 surface points of 1024 hands is 12.5 MB a
tensor), so each call then pays a page fault per 4 KiB page it writes: on the 2-core
development machine that made writing 25 MB of fresh tensors take 18-28 ms instead of 4.2 ms
(5963 minor faults per call instead of none; BENCHMARKS.md, "Robot hands"), and it moved the grasp
optimiser's time by 10-25 % with the allocator's history.

:func:`configure_allocator` sets fixed thresholds with ``mallopt``: allocations up to
``mmap_threshold_bytes`` (default 256 MiB) come from the heap and freed memory stays there
(up to ``trim_threshold_bytes``, default 1 GiB, of free top-of-heap memory), so the next call
reuses pages that are already mapped. The cost is that a process keeps up to that much freed
memory instead of giving it back. The ``synmandex`` command line calls it once at start; a
program using the library calls it itself (or sets the ``MALLOC_MMAP_THRESHOLD_`` and
``MALLOC_TRIM_THRESHOLD_`` environment variables that glibc reads). ``SYNMANDEX_MALLOC=off``
turns it off. Other C libraries (musl, macOS, Windows) are left alone.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import os
import platform

from synmandex.errors import ConfigError

#: Environment variable: ``off`` / ``0`` / ``false`` / ``no`` leaves the allocator as it is.
ENV = "SYNMANDEX_MALLOC"
M_TRIM_THRESHOLD = -1  # glibc's mallopt parameter numbers (malloc.h)
M_MMAP_THRESHOLD = -3
_INT_MAX = 2**31 - 1  # mallopt takes an int


@dataclasses.dataclass(frozen=True)
class AllocatorSettings:
    """What :func:`configure_allocator` did: ``applied``, the thresholds set, or why not."""

    applied: bool
    mmap_threshold_bytes: int
    trim_threshold_bytes: int
    reason: str


_STATE: list[AllocatorSettings] = []


def configure_allocator(
    mmap_threshold_bytes: int = 256 * 2**20, trim_threshold_bytes: int = 2**30
) -> AllocatorSettings:
    """Keep large freed blocks in the process (module docstring); returns what was done.

    Calling it again with the same values does nothing more; other values set them anew.

    Raises:
        ConfigError: a threshold that is not an integer in [1 MiB, 2 GiB).
    """
    for name, v in (
        ("mmap_threshold_bytes", mmap_threshold_bytes),
        ("trim_threshold_bytes", trim_threshold_bytes),
    ):
        if not isinstance(v, int) or isinstance(v, bool) or not 2**20 <= v <= _INT_MAX:
            raise ConfigError(f"{name} must be an integer number of bytes in [1 MiB, 2 GiB), got {v!r}")
    if (
        _STATE
        and _STATE[-1].applied
        and (
            _STATE[-1].mmap_threshold_bytes,
            _STATE[-1].trim_threshold_bytes,
        )
        == (mmap_threshold_bytes, trim_threshold_bytes)
    ):
        return _STATE[-1]
    result = _apply(mmap_threshold_bytes, trim_threshold_bytes)
    _STATE.append(result)
    return result


def _apply(mmap_threshold: int, trim_threshold: int) -> AllocatorSettings:
    def skipped(reason: str) -> AllocatorSettings:
        return AllocatorSettings(False, mmap_threshold, trim_threshold, reason)

    if os.environ.get(ENV, "").strip().lower() in ("off", "0", "false", "no"):
        return skipped(f"{ENV}={os.environ[ENV]} turns it off")
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return skipped(f"not glibc ({platform.system()} {platform.libc_ver()[0] or 'unknown libc'})")
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError) as exc:
        return skipped(f"cannot load glibc's mallopt: {exc}")
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    if mallopt(M_MMAP_THRESHOLD, mmap_threshold) != 1:
        return skipped(f"mallopt(M_MMAP_THRESHOLD, {mmap_threshold}) was refused")
    if mallopt(M_TRIM_THRESHOLD, trim_threshold) != 1:
        return skipped(f"mallopt(M_TRIM_THRESHOLD, {trim_threshold}) was refused")
    return AllocatorSettings(True, mmap_threshold, trim_threshold, "applied")


def allocator_settings() -> AllocatorSettings | None:
    """The last :func:`configure_allocator` result in this process, or None."""
    return _STATE[-1] if _STATE else None
