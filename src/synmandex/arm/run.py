"""Roll out the grasps of optimiser runs on the arms: load, place, plan, execute, summarise.

:func:`rollout_runs` reads run folders (``synmandex grasp optimize`` output), places each
object on the layout's table in its most stable pose at ``object_xy``, assigns each grasp's
hands to the layout's arms by hand name, plans the grasps of a run in one batch
(:func:`~synmandex.arm.rollout.plan_rollouts`) and executes them in a process pool
(:func:`~synmandex.arm.rollout.submit_rollouts`) while the next run is planned.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from synmandex.arm.config import ArmConfig
from synmandex.arm.handmade import table_pose
from synmandex.arm.robot import build_arms
from synmandex.arm.rollout import (
    PendingRollouts,
    RolloutPlan,
    RolloutResult,
    concat_plans,
    plan_rollouts,
    submit_rollouts,
)
from synmandex.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class RunRollouts:
    """The rollouts of one run folder."""

    path: Path
    object: str
    plan: RolloutPlan
    results: tuple[RolloutResult, ...]


def rollout_runs(
    grasp_dir: str | Path,
    config: ArmConfig | None = None,
    valid_only: bool = False,
    limit: int | None = None,
    seed: int = 0,
    workers: int | None = 2,
    chunk: int | None = None,
) -> tuple[list[RunRollouts], float]:
    """Roll out every grasp under ``grasp_dir``; returns the per-run rollouts and the seconds.

    The grasps of a run are planned in one batch (or ``chunk`` at a time; one generator per
    run, seeded with ``seed``), and each batch is submitted to the ``workers`` simulation
    processes (:func:`~synmandex.arm.rollout.submit_rollouts`) before the next run (or chunk)
    is planned, so planning and simulation overlap. Results depend on ``chunk`` (the IK's
    random seeds are drawn per chunk), not on ``workers``. Small chunks cost more planning
    (fixed per-call work) than the overlap saves on this 2-core machine (BENCHMARKS.md).

    Raises:
        ConfigError: a run's hands are not the layout's (e.g. a bimanual run on ``right``).
    """
    from synmandex.objects import prepare
    from synmandex.sim.loader import find_runs, load_run

    cfg = config or ArmConfig()
    lay = cfg.layout
    arms = build_arms(lay)
    t0 = time.perf_counter()
    pending: list[tuple[Path, str, list[tuple[RolloutPlan, PendingRollouts]]]] = []
    for run_dir in find_runs(grasp_dir):
        run = load_run(run_dir, valid_only=False)
        obj = prepare(run.object)
        T_wo = table_pose(obj.stable_poses[0].T_table_object, lay.table_height, lay.object_xy)
        run = load_run(run_dir, valid_only=valid_only, T_world_object=T_wo)
        if sorted(run.hands) != sorted(lay.hand_names):
            raise ConfigError(
                f"{run_dir}: the run's hands {list(run.hands)} are not the layout's {list(lay.hand_names)}; "
                "pick the layout that matches (bimanual, right, left)"
            )
        records = run.records[:limit] if limit is not None else run.records
        if not records:
            continue
        order = [list(run.hands).index(a.hand.name) for a in arms]
        gen = torch.Generator().manual_seed(seed)
        parts = []
        step = chunk or len(records)
        for k in range(0, len(records), step):
            rs = records[k : k + step]
            T_w = [np.stack([r.hands[i].T_world_wrist_grasp for r in rs]) for i in order]
            q_h = [np.stack([r.hands[i].q_grasp for r in rs]) for i in order]
            plan = plan_rollouts(arms, T_w, q_h, np.stack([r.T_world_object for r in rs]), obj.sdf, cfg, gen)
            parts.append((plan, submit_rollouts(plan, arms, lay, obj, cfg, workers)))  # runs while we plan on
        pending.append((run_dir, run.object, parts))
    out = []
    for run_dir, name, parts in pending:
        results = tuple(r for _, p in parts for r in p.result())
        out.append(RunRollouts(run_dir, name, concat_plans([plan for plan, _ in parts]), results))
    return out, time.perf_counter() - t0


def merge_summaries(runs: Sequence[RunRollouts], seconds: float) -> dict[str, object]:
    """One summary over several runs (keys of :func:`~synmandex.arm.rollout.summarize`)."""
    from synmandex.arm.rollout import LABELS

    n = sum(len(r.results) for r in runs)
    counts = {k: 0 for k in LABELS if k != "success"}
    ok = 0
    ik = 0.0
    for r in runs:
        ik += float(r.plan.ik_grasp.valid.float().sum())
        for res in r.results:
            if res.success:
                ok += 1
            else:
                counts[res.label] += 1
    return {
        "n": n,
        "ik_rate": ik / n if n else 0.0,
        "lift_rate": ok / n if n else 0.0,
        "failures": counts,
        "seconds": seconds,
        "rollouts_per_second": n / seconds if seconds > 0 else 0.0,
    }
