"""Arm stage figures: GeoRT-IK on reachable targets, the wrist-only vs GeoRT-IK ablation,
and bimanual grasp-and-lift rollouts of a box.

Usage: ``OMP_NUM_THREADS=1 python benchmarks/bench_arm.py [--grasps RUN_DIR] [--n 240] [--rollouts 20]
[--workers 2] [--only-throughput]``.
``--grasps`` adds the ablation on optimised grasps (``synmandex grasp optimize --bimanual`` output).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
from collections.abc import Callable

import numpy as np
import torch

from _common import best_of, emit
from synmandex.arm import (
    ArmConfig,
    IKConfig,
    SceneGeometry,
    build_arms,
    build_ik_problem,
    default_layout,
    solve_ik,
)
from synmandex.arm.handmade import box_side_grasps, table_pose
from synmandex.arm.rollout import execute_rollout, plan_rollouts
from synmandex.arm.scene import ArmScene, arm_scene_xml


def ik_random(n: int, mode: str) -> dict[str, object]:
    arm = build_arms(default_layout("right"))[0]
    g = torch.Generator().manual_seed(0)
    q = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    T = arm.wrist_pose(q)
    qh = arm.hand.sample_q(n, g)
    cfg = IKConfig(mode=mode)  # type: ignore[arg-type]
    box: dict[str, object] = {}

    def run() -> None:
        res = solve_ik(
            build_ik_problem([arm], [T], [qh], SceneGeometry(-10.0), cfg), torch.Generator().manual_seed(1)
        )
        a = res.arms[0]
        ok = (a.wrist_pos_err_m <= 0.005) & (a.wrist_rot_err_deg <= 2.0)
        ana = arm.analytic_ik(T)
        from synmandex.arm.ur5e import wrap_to_pi

        d = wrap_to_pi(ana.q - a.q_arm[:, None]).abs().amax(-1)
        d = torch.where(ana.valid, d, torch.inf).min(1).values
        box.update(
            solved_rate=float(res.valid.float().mean()),
            within_5mm_2deg=float(ok.float().mean()),
            wrist_err_mm_max=float(a.wrist_pos_err_m.max()) * 1e3,
            wrist_err_deg_max=float(a.wrist_rot_err_deg.max()),
            keypoint_err_mm_mean=float(a.keypoint_err_m.mean()) * 1e3,
            closed_form_branch_within_1mrad=float((d < 1e-3).float().mean()),
        )

    box["seconds_best_of_2"] = best_of(run, repeats=2, warmup=0)
    return box


Tasks = tuple[ArmConfig, list, list, list, np.ndarray, object]  # type: ignore[type-arg]


def _box_tasks(
    n: int,
    seed: int,
    shift_m: float,
    turn_deg: float,
    draw: Callable[[np.random.Generator], dict[str, float]],
) -> Tasks:
    """n bimanual side squeezes placed for the box at its nominal pose (turned 90 deg at
    ``object_xy``), the box itself shifted by up to ``shift_m`` and turned by up to ``turn_deg``;
    ``draw(rng)`` gives extra :func:`box_side_grasps` arguments per task."""
    from synmandex.objects import prepare

    cfg = ArmConfig()
    lay = cfg.layout
    arms = build_arms(lay)
    box = prepare("box")
    rng = np.random.default_rng(seed)
    Ts: list[list[np.ndarray]] = [[], []]
    qs: list[list[np.ndarray]] = [[], []]
    Two = []
    T_nominal = table_pose(box.stable_poses[0].T_table_object, lay.table_height, lay.object_xy, math.pi / 2)
    half = np.abs(T_nominal[:3, :3]) @ (box.frame.dims_m / 2)
    for _ in range(n):
        yaw = math.pi / 2 + math.radians(rng.uniform(-turn_deg, turn_deg))
        xy = (
            lay.object_xy[0] + rng.uniform(-shift_m, shift_m),
            lay.object_xy[1] + rng.uniform(-shift_m, shift_m),
        )
        T, q = box_side_grasps(arms, half, T_nominal, table_height=lay.table_height, **draw(rng))
        for h in range(2):
            Ts[h].append(T[h])
            qs[h].append(q[h])
        Two.append(table_pose(box.stable_poses[0].T_table_object, lay.table_height, xy, yaw))
    return cfg, arms, [np.stack(t) for t in Ts], [np.stack(q) for q in qs], np.stack(Two), box


def handmade_tasks(n: int, seed: int = 0) -> Tasks:
    """n bimanual box grasps: the hand-made side squeeze with the box shifted (+-2 cm) and turned
    (+-10 deg) on the table, the wrists placed for the unshifted box (realistic targeting error)."""
    return _box_tasks(n, seed, 0.02, 10.0, lambda _rng: {})


def varied_tasks(n: int, seed: int = 1) -> Tasks:
    """n harder bimanual box grasps, a mix of lifts and slips: the box shifted (+-3.5 cm) and
    turned (+-25 deg), the side squeeze placed for the unshifted box with random palm depth
    (-20..8 mm), finger flexion (0..0.6), palm height (+-95 % of the half height) and forward
    offset (-10..5 cm). Used to see whether a speed change moves any label."""
    return _box_tasks(
        n, seed, 0.035, 25.0,
        lambda rng: {"depth_m": rng.uniform(-0.02, 0.008), "flex": rng.uniform(0.0, 0.6),
                     "height_frac": rng.uniform(-0.95, 0.95), "forward_m": rng.uniform(-0.1, 0.05)},
    )  # fmt: skip


CODES = {"success": "S", "wrist_unreachable": "W", "approach_collision": "A", "arm_collision": "C",
         "slip_or_object_loss": "L"}  # fmt: skip


def throughput(n: int, tasks: str, workers: int) -> dict[str, object]:
    """Plan + execute n rollouts with :func:`execute_rollouts` (``workers`` processes, pool and
    scene warmed up first); wall seconds, and the CPU seconds per rollout measured in one process."""
    from synmandex.arm import execute_rollouts

    cfg, arms, Ts, qs, Two, box = (handmade_tasks if tasks == "handmade" else varied_tasks)(n)
    execute_rollouts(  # warm-up: pool start, scene compiled in each worker
        plan_rollouts(arms, [T[:2] for T in Ts], [q[:2] for q in qs], Two[:2], box.sdf, cfg,  # type: ignore[attr-defined]
                      torch.Generator().manual_seed(0)), arms, cfg.layout, box, cfg, workers,  # type: ignore[arg-type]
    )  # fmt: skip
    t0, c0 = time.perf_counter(), time.process_time()
    plan = plan_rollouts(arms, Ts, qs, Two, box.sdf, cfg, torch.Generator().manual_seed(0))  # type: ignore[attr-defined]
    t1, c1 = time.perf_counter(), time.process_time()
    res = execute_rollouts(plan, arms, cfg.layout, box, cfg, workers)  # type: ignore[arg-type]
    t2 = time.perf_counter()
    c3 = time.process_time()
    execute_rollouts(plan, arms, cfg.layout, box, cfg, 1)  # type: ignore[arg-type]
    c4 = time.process_time()
    # pipelined: plan chunks of `chunk` and submit each before planning the next
    from synmandex.arm import submit_rollouts

    chunk = 10
    t5 = time.perf_counter()
    gen = torch.Generator().manual_seed(0)
    pending = []
    for k in range(0, n, chunk):
        sl = slice(k, k + chunk)
        p = plan_rollouts(arms, [T[sl] for T in Ts], [q[sl] for q in qs], Two[sl], box.sdf, cfg, gen)  # type: ignore[attr-defined]
        pending.append(submit_rollouts(p, arms, cfg.layout, box, cfg, workers))  # type: ignore[arg-type]
    piped = [r for pr in pending for r in pr.result()]
    t6 = time.perf_counter()
    labels: dict[str, int] = {}
    for r in res:
        labels[r.label] = labels.get(r.label, 0) + 1
    piped_labels: dict[str, int] = {}
    for r in piped:
        piped_labels[r.label] = piped_labels.get(r.label, 0) + 1
    simulated = sum(lab is None for lab in plan.label)
    return {
        "n": n,
        "tasks": tasks,
        "workers": workers,
        "simulated": simulated,
        "labels": labels,
        "label_list": "".join(CODES[r.label] for r in res),
        "plan_seconds": t1 - t0,
        "execute_seconds": t2 - t1,
        "rollouts_per_second": n / (t2 - t0),
        "pipelined_chunk": chunk,
        "pipelined_seconds": t6 - t5,
        "pipelined_rollouts_per_second": n / (t6 - t5),
        "pipelined_labels": piped_labels,
        "plan_cpu_ms_per_rollout": (c1 - c0) / n * 1e3,
        "sim_cpu_ms_per_simulated_rollout": (c4 - c3) / max(simulated, 1) * 1e3,
        "load_avg": os.getloadavg(),
    }


def rollouts(n: int, mode: str) -> dict[str, object]:
    cfg, arms, Ts, qs, Two, box = handmade_tasks(n)
    cfg = dataclasses.replace(cfg, ik=dataclasses.replace(cfg.ik, mode=mode))  # type: ignore[arg-type]
    t0 = time.perf_counter()
    plan = plan_rollouts(arms, Ts, qs, Two, box.sdf, cfg, torch.Generator().manual_seed(0))  # type: ignore[attr-defined]
    t_plan = time.perf_counter() - t0
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)  # type: ignore[attr-defined]
    t1 = time.perf_counter()
    res = [execute_rollout(scene, plan, b, cfg) for b in range(n)]  # one process, rollout by rollout
    t_exec = time.perf_counter() - t1
    labels: dict[str, int] = {}
    for r in res:
        labels[r.label] = labels.get(r.label, 0) + 1
    a0, a1 = plan.ik_grasp.arms
    return {
        "n": n,
        "mode": mode,
        "ik_valid_rate": float(plan.ik_grasp.valid.float().mean()),
        "wrist_err_mm_mean": float(torch.cat([a0.wrist_pos_err_m, a1.wrist_pos_err_m]).mean()) * 1e3,
        "wrist_err_deg_mean": float(torch.cat([a0.wrist_rot_err_deg, a1.wrist_rot_err_deg]).mean()),
        "keypoint_err_mm_mean": float(torch.cat([a0.keypoint_err_m, a1.keypoint_err_m]).mean()) * 1e3,
        "lift_rate": labels.get("success", 0) / n,
        "labels": labels,
        "plan_seconds": t_plan,
        "execute_seconds": t_exec,
        "rollouts_per_second": n / (t_plan + t_exec),
        "executed_rollouts_per_second": n / t_exec,
    }


def ablation_on_runs(path: str) -> dict[str, object]:
    from synmandex.arm.run import merge_summaries, rollout_runs

    out = {}
    for mode in ("wrist", "geort"):
        cfg = ArmConfig()
        cfg = dataclasses.replace(cfg, ik=dataclasses.replace(cfg.ik, mode=mode))  # type: ignore[arg-type]
        runs, secs = rollout_runs(path, cfg)
        s = merge_summaries(runs, secs)
        arms = [a for r in runs for a in r.plan.ik_grasp.arms]
        s["per_arm_reachable_rate"] = float(torch.cat([a.reachable for a in arms]).float().mean())
        s["keypoint_err_mm_median"] = float(torch.cat([a.keypoint_err_m for a in arms]).median()) * 1e3
        s["wrist_err_mm_median"] = float(torch.cat([a.wrist_pos_err_m for a in arms]).median()) * 1e3
        out[mode] = s
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=240)
    ap.add_argument("--rollouts", type=int, default=20)
    ap.add_argument("--grasps", default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only-throughput", action="store_true", help="Skip the IK and ablation figures.")
    args = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    results: dict[str, object] = {"load_avg_start": os.getloadavg()}
    results["throughput_handmade"] = throughput(max(args.rollouts, 40), "handmade", args.workers)
    results["throughput_varied"] = throughput(max(args.rollouts, 40), "varied", args.workers)
    if args.only_throughput:
        results["load_avg_end"] = os.getloadavg()
        emit("arm", results)
        return
    results["ik_random_geort"] = ik_random(args.n, "geort")
    results["ik_random_wrist"] = ik_random(args.n, "wrist")
    results["rollouts_geort"] = rollouts(args.rollouts, "geort")
    results["rollouts_wrist"] = rollouts(args.rollouts, "wrist")
    if args.grasps:
        results["ablation_optimised_grasps"] = ablation_on_runs(args.grasps)
    results["load_avg_end"] = os.getloadavg()
    emit("arm", results)


if __name__ == "__main__":
    main()
