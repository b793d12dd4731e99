"""CPU seconds of this process and its worker processes, for a job's cost (``report.json`` ``cost``).

:func:`process_tree_cpu_seconds` adds this process's user + system time, that of its children
already waited for (``getrusage``) and, on Linux, that of its live descendants (``/proc``: a
process pool kept open for the next call, such as the simulation pool, is not waited for).
Take it before and after a job and subtract: a worker that ends in between moves from the
live sum into the waited-for one, so it is counted once.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

__all__ = ["process_tree_cpu_seconds"]


def _children(pid: int) -> list[int]:
    """Direct children of ``pid`` (Linux ``/proc/PID/task/TID/children``; empty elsewhere)."""
    out: list[int] = []
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except (OSError, ValueError):
            continue
    return out


def _proc_cpu_seconds(pid: int) -> float:
    """``pid``'s user + system time and that of its waited-for children, from ``/proc/PID/stat``
    (0 when it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rfind(")") + 2 :].split()  # after "pid (comm) ": state is field 3
    try:
        utime, stime, cutime, cstime = (int(fields[k]) for k in (11, 12, 13, 14))  # fields 14-17
    except (IndexError, ValueError):
        return 0.0
    return (utime + stime + cutime + cstime) / os.sysconf("SC_CLK_TCK")


def process_tree_cpu_seconds() -> float:
    """User + system CPU seconds of this process, its waited-for children and its live
    descendants (module docstring)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        r = resource.getrusage(who)
        total += r.ru_utime + r.ru_stime
    todo, seen = _children(os.getpid()), set()
    while todo:
        pid = todo.pop()
        if pid in seen:
            continue
        seen.add(pid)
        total += _proc_cpu_seconds(pid)
        todo += _children(pid)
    return total
