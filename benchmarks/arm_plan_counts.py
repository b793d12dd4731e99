"""Work counts of the rollout planner, which a loaded machine does not change.

Plans the 40 hand-made and the 40 varied box tasks of ``bench_arm.py`` (after a warm-up plan
of 2) and prints per set the number of IK evaluations (``_evaluate`` calls of the solver,
``synmandex.arm.ik_solver``, or ``synmandex.arm.ik`` in a tree from before its split: one per
Levenberg-Marquardt iteration of each solve, plus the final exact checks), the rows they
evaluated (candidates x seeds still iterating, summed over calls) and the plan's CPU seconds in
``repeats`` runs, to compare two trees::

    OMP_NUM_THREADS=1 PYTHONPATH=<tree>/src python benchmarks/arm_plan_counts.py [repeats]

The counts are exact (the same in every run); the CPU seconds are as noisy as the machine.
"""

from __future__ import annotations

import importlib
import sys
import time
from typing import Any

import torch

from bench_arm import handmade_tasks, varied_tasks
from synmandex.arm.rollout import plan_rollouts

try:
    ik_solver = importlib.import_module("synmandex.arm.ik_solver")
except ModuleNotFoundError:  # a tree from before arm/ik.py was split
    ik_solver = importlib.import_module("synmandex.arm.ik")


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    torch.set_num_threads(1)
    inner = ik_solver._evaluate
    rows: list[int] = []

    def counted(*args: Any) -> Any:
        rows.append(int(args[-1].shape[0]))  # x (P, n) is the last argument
        return inner(*args)

    ik_solver._evaluate = counted
    for name, make in (("handmade", handmade_tasks), ("varied", varied_tasks)):
        cfg, arms, Ts, qs, Two, box = make(40)
        sdf = box.sdf  # type: ignore[attr-defined]
        plan_rollouts(
            arms,
            [T[:2] for T in Ts],
            [q[:2] for q in qs],
            Two[:2],
            sdf,
            cfg,
            torch.Generator().manual_seed(0),
        )
        rows.clear()
        cpu = []
        for _ in range(repeats):
            c0 = time.process_time()
            plan_rollouts(arms, Ts, qs, Two, sdf, cfg, torch.Generator().manual_seed(0))
            cpu.append(time.process_time() - c0)
        print(
            f"{name}: IK evaluations {len(rows) // repeats}, rows evaluated {sum(rows) // repeats}, "
            f"plan CPU s {' '.join(f'{c:.2f}' for c in cpu)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
