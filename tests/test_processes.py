"""Child processes die with their parent (issue 22, item 6): pool workers with the
``die_with_parent`` initialiser and a ``python -c`` child running ``CHILD_PRELUDE`` (as the
CoACD child does) end when their parent is killed with SIGKILL in the middle of their work."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from synmandex.objects import convex
from synmandex.processes import CHILD_PRELUDE

pytestmark = pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="reads process states from /proc")

POOL_PARENT = """
import multiprocessing as mp, sys, time
from concurrent.futures import ProcessPoolExecutor
from synmandex.processes import die_with_parent

def work(_):
    time.sleep(300)  # busy far longer than the test waits

if __name__ == "__main__":
    init = die_with_parent if sys.argv[1] == "on" else None
    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=init)
    futures = [pool.submit(work, i) for i in range(2)]
    while len(mp.active_children()) < 2:
        time.sleep(0.05)
    time.sleep(1.0)  # the workers run their initialiser and start the work
    print(" ".join(str(p.pid) for p in mp.active_children()), flush=True)
    time.sleep(300)
"""

CHILD_PARENT = """
import os, subprocess, sys, time
code = sys.argv[1] + "\\nimport time\\ntime.sleep(300)\\n"
env = {**os.environ, "SYNMANDEX_PARENT_PID": str(os.getpid())}
child = subprocess.Popen([sys.executable, "-c", code], env=env)
time.sleep(1.0)
print(child.pid, flush=True)
time.sleep(300)
"""


def _alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting to be reaped)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def _children_after_parent_killed(tmp_path: Path, script: str, *args: str, wait_s: float = 30.0) -> list[int]:
    """Run ``script`` (as a file: spawned workers import their function from it), read the
    children's pids it prints, SIGKILL it and return the children still running ``wait_s``
    later (killing those afterwards)."""
    path = tmp_path / "parent.py"
    path.write_text(script)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, str(path), *args], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert pids
        assert all(_alive(p) for p in pids)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    left = [p for p in pids if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    return left


def test_pool_workers_die_with_a_killed_parent(tmp_path: Path) -> None:
    assert _children_after_parent_killed(tmp_path, POOL_PARENT, "on") == []


def test_pool_workers_without_the_initialiser_outlive_it(tmp_path: Path) -> None:
    """The control: busy workers without ``die_with_parent`` keep running (the reported orphans)."""
    assert len(_children_after_parent_killed(tmp_path, POOL_PARENT, "off", wait_s=3.0)) == 2


def test_a_python_c_child_with_the_prelude_dies_with_a_killed_parent(tmp_path: Path) -> None:
    assert _children_after_parent_killed(tmp_path, CHILD_PARENT, CHILD_PRELUDE) == []
    assert len(_children_after_parent_killed(tmp_path, CHILD_PARENT, "", wait_s=3.0)) == 1


def test_the_coacd_child_runs_the_prelude() -> None:
    assert convex._CHILD.startswith(CHILD_PRELUDE)
    assert "SYNMANDEX_PARENT_PID" in CHILD_PRELUDE
