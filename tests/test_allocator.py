"""The allocator settings: page faults of repeated large allocations, the switch, bad values."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from synmandex import allocator
from synmandex.errors import ConfigError

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc malloc only"
)

# 20 rounds of allocating, writing and freeing two 40 MB arrays (above the 32 MiB that
# glibc's own threshold can rise to, so by default they are always fresh mappings); prints
# the minor page faults per round.
_PROBE = """
import json, resource, sys
import numpy as np
from synmandex.allocator import configure_allocator
s = configure_allocator() if sys.argv[1] == "on" else None
def round_():
    a = np.empty((1024, 1024, 10), np.float32); a.fill(1.0)
    b = np.empty((1024, 1024, 10), np.float32); b.fill(2.0)
    return float(a[0, 0, 0] + b[-1, -1, -1])
round_()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    round_()
f1 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
print(json.dumps({"faults": (f1 - f0) / 20, "applied": bool(s and s.applied)}))
"""


def _probe(mode: str, env: dict[str, str] | None = None) -> dict[str, float]:
    full = {**os.environ, **(env or {})}
    full.pop("MALLOC_MMAP_THRESHOLD_", None)
    full.pop("MALLOC_TRIM_THRESHOLD_", None)
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True, env=full
    )
    return json.loads(out.stdout)  # type: ignore[no-any-return]


@glibc
def test_configured_allocator_reuses_pages() -> None:
    """Without the settings each round faults in its 80 MB again (glibc unmaps blocks above
    its threshold on free); with them the freed blocks are reused: almost no faults."""
    off, on = _probe("off"), _probe("on")
    assert on["applied"]
    assert not off["applied"]
    huge_pages = 2 * 1024 * 1024 * 10 * 4 / 2**21  # fresh memory faults at least once per 2 MiB
    assert off["faults"] >= huge_pages
    assert on["faults"] < 5


@glibc
def test_environment_switch_turns_it_off() -> None:
    """SYNMANDEX_MALLOC=off: nothing is applied, and the reason says so."""
    res = _probe("on", {allocator.ENV: "off"})
    assert not res["applied"]
    out = subprocess.run(
        [sys.executable, "-c", "from synmandex.allocator import configure_allocator as c; print(c().reason)"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, allocator.ENV: "off"},
    )
    assert "SYNMANDEX_MALLOC=off" in out.stdout


@glibc
def test_configure_is_idempotent_and_reported() -> None:
    first = allocator.configure_allocator()
    assert first.applied, first.reason
    assert allocator.configure_allocator() is first
    assert allocator.allocator_settings() is first


@pytest.mark.parametrize(
    "kwargs", [{"mmap_threshold_bytes": 0}, {"trim_threshold_bytes": 2**31}, {"mmap_threshold_bytes": 1.5e8}]
)
def test_bad_thresholds_are_config_errors(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="bytes in"):
        allocator.configure_allocator(**kwargs)  # type: ignore[arg-type]
