"""Shared helpers for benchmark scripts: machine description and timing."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def machine() -> dict[str, Any]:
    """Describe the machine a figure was measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with Path("/proc/cpuinfo").open() as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import torch  # here, not at the top: spawn workers re-import a benchmark's main script

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def best_of(
    fn: Callable[[], object],
    repeats: int = 5,
    warmup: int = 1,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Best time in seconds of ``fn`` over ``repeats`` runs after ``warmup`` runs.

    ``clock`` is the wall clock by default; ``time.process_time`` gives the process CPU time.
    """
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def emit(name: str, results: dict[str, Any]) -> None:
    """Print one JSON object: benchmark name, machine and results."""
    print(json.dumps({"benchmark": name, "machine": machine(), "results": results}, indent=2))


def first_instances(classes: int) -> list[str]:
    """The first instance of each class of the paper's 312-object manifest, sorted by class,
    the first ``classes`` of them (``alarm_clock/...``, ``apple/...``, ...)."""
    from synmandex.objects.manifest import build_manifest

    first: dict[str, str] = {}
    for e in build_manifest().entries:
        first.setdefault(e.class_name, e.name)
    return [first[c] for c in sorted(first)][:classes]
