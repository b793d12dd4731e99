"""process_tree_cpu_seconds counts this process, live workers (a pool kept open) and workers
that have ended, each once."""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

from synmandex.cputime import process_tree_cpu_seconds


def _burn(seconds: float) -> float:
    t0 = time.process_time()
    x = 0
    while time.process_time() - t0 < seconds:
        x += 1
    return time.process_time() - t0


def test_counts_this_process() -> None:
    a = process_tree_cpu_seconds()
    _burn(0.2)
    assert process_tree_cpu_seconds() - a >= 0.19


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="live workers are read from /proc")
def test_counts_live_and_ended_workers_once() -> None:
    pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
    try:
        pool.submit(_burn, 0.01).result()  # the worker is up
        a = process_tree_cpu_seconds()
        burnt = pool.submit(_burn, 0.3).result()
        live = process_tree_cpu_seconds() - a  # the worker is still alive
        assert live >= burnt - 0.02
    finally:
        pool.shutdown(wait=True)
    ended = process_tree_cpu_seconds() - a  # now waited for: moved to RUSAGE_CHILDREN
    assert ended >= live - 0.02
    assert ended < live + burnt / 2  # not counted twice
