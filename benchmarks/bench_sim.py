"""Floating-hand validation: throughput, pass rates per object, settle early-exit agreement.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_sim.py`` (a few minutes on two
cores). Prints one JSON object; BENCHMARKS.md summarises it.

Grasps: for library objects, the XHand approaches along random directions (palm towards the
object's centre, random roll) until it touches, backs off 3 mm and closes in MuJoCo
(``close_until_contact``): a mix of holding and failing grasps. The pass rate of the grasp
optimiser's outputs (random init) is measured on ``GRASP_OBJECTS`` with
``$SYNMANDEX_BENCH_GRASP_SEEDS`` seeds each (default 8), or on the run folders under
``$SYNMANDEX_GRASP_RUNS``; ``SYNMANDEX_BENCH_GRASP_SEEDS=0`` skips it.

Only light modules are imported at the top: the validation pool's ``spawn`` workers
re-import this script, and should not import torch.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from _common import emit

# spawn workers re-import this script as ``__mp_main__``: keep them free of torch, which
# ``synmandex.sim``'s parent-side names (hands, objects) import
if __name__ != "__mp_main__":
    from synmandex.sim import (
        GraspRecord,
        HandGrasp,
        Scene,
        SimConfig,
        SimObject,
        close_until_contact,
        derive_hand_grasp,
        find_runs,
        load_run,
        scene_xml,
        shutdown_pool,
        table_placement,
        validate_records,
        validate_report,
    )

OBJECTS = ("cylinder", "bottle", "box", "mug", "apple", "banana")
GRASP_OBJECTS = ("cylinder", "mug", "box")


def approach_grasps(name: str, n: int, seed: int) -> tuple[SimObject, list[GraspRecord]]:
    from synmandex.hands import get_hand
    from synmandex.objects import prepare

    hand = get_hand("xhand_right")
    obj = SimObject.from_prepared(prepare(name))
    scene = Scene(scene_xml(obj, [hand], SimConfig(), table=False, gravity=False), [hand])
    rng = np.random.default_rng(seed)
    com = obj.mass.com_object
    q_open = hand.q_open.numpy()
    p_palm = np.array([0.0, 0.022, -0.08])  # palm surface point in the wrist frame
    out = []
    for _ in range(n):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)  # approach from +d towards the centre
        y = -d  # palm normal points at the object
        a = rng.normal(size=3)
        x = np.cross(y, a)
        x /= np.linalg.norm(x)
        R = np.stack([x, y, np.cross(x, y)], axis=1)

        def T_at(dist: float, R: np.ndarray = R, d: np.ndarray = d) -> np.ndarray:
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = com + dist * d - R @ p_palm
            return T

        def touching(dist: float) -> bool:
            T = T_at(dist)
            scene.reset(
                GraspRecord(name, np.eye(4), (HandGrasp(hand.name, T, T, T, q_open, q_open, q_open),))
            )
            return scene.hand_object_penetration() > 0.0

        lo, hi = 0.0, 0.3
        for _ in range(18):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if touching(mid) else (lo, mid)
        T = T_at(hi + 0.003)
        q = close_until_contact(scene, 0, np.eye(4), T)
        out.append(
            GraspRecord(name, np.eye(4), (derive_hand_grasp(hand, T, q),), source=f"{name}#{len(out)}")
        )
    return obj, out


def grasp_stage_pass_rates(workers: int) -> dict[str, object]:
    """Pass rates of the grasp optimiser's outputs (random init), per object."""
    env = os.environ.get("SYNMANDEX_GRASP_RUNS")
    seeds = int(os.environ.get("SYNMANDEX_BENCH_GRASP_SEEDS", "8"))
    tmp = None
    optimise_s: dict[str, float] = {}
    if env:
        root = Path(env)
    elif seeds <= 0:
        return {"available": False, "reason": "skipped (SYNMANDEX_BENCH_GRASP_SEEDS=0)"}
    else:
        try:
            import torch

            from synmandex.grasp.config import GraspConfig
            from synmandex.grasp.evaluate import evaluate_grasps
            from synmandex.grasp.optimize import optimize
            from synmandex.grasp.problem import build_grasp_problem
            from synmandex.grasp.records import save_grasps
            from synmandex.grasp.state import random_init
            from synmandex.hands import get_hand
            from synmandex.objects import prepare
        except ImportError as exc:
            return {"available": False, "reason": f"grasp optimiser not installed on this branch ({exc})"}
        tmp = tempfile.TemporaryDirectory()
        root = Path(tmp.name)
        torch.set_num_threads(1)
        for name in GRASP_OBJECTS:
            t0 = time.perf_counter()
            cfg = GraspConfig(seed=0)
            problem = build_grasp_problem([get_hand("xhand_right")], prepare(name), cfg, device="cpu")
            result = optimize(problem, random_init(problem, seeds, torch.Generator().manual_seed(0)))
            save_grasps(
                root / name.replace("/", "_"), problem, result, evaluate_grasps(problem, result.state)
            )
            optimise_s[name] = round(time.perf_counter() - t0, 1)
    out: dict[str, object] = {
        "available": True,
        "source": str(env or f"synmandex.grasp, default GraspConfig, {seeds} seeds, random init, 1 thread"),
        "optimise_s": optimise_s,
    }
    for valid_only in (False, True):
        records = [r for d in find_runs(root) for r in load_run(d, valid_only=valid_only).records]
        rep = validate_report(records, "six-dir", workers=workers)
        out["valid_only" if valid_only else "all"] = {
            "n": rep.n,
            "pass_rate": round(rep.pass_rate, 4),
            "per_object": {k: v["pass_rate"] for k, v in rep.per_object().items()},
        }
    if tmp is not None:
        tmp.cleanup()
    return out


def phase_step_costs(
    records: Sequence[GraspRecord], protocol: str, objects: dict[str, SimObject]
) -> dict[str, Any]:
    """MuJoCo steps and CPU time per protocol phase, in this process (one worker).

    ``Scene.step`` is wrapped to add its steps and CPU time to the phase in progress:
    ``grasp`` (pre-grasp -> grasp), ``squeeze``, then ``load`` (six-dir: the six
    disturbances; lift: the lift and hold). ``other_ms_per_grasp`` is the CPU time outside
    ``mj_step`` (resets, state restores, Python).
    """
    import synmandex.sim.protocol as protocol_mod
    from synmandex.sim.scene import Scene as SceneCls

    phase = ["setup"]
    acc: dict[str, list[float]] = {}
    step0, interp0 = SceneCls.step, protocol_mod.interpolate_phase
    segments = {"n": 0}

    def step(self: Scene, n: int = 1) -> None:
        t = time.process_time()
        step0(self, n)
        a = acc.setdefault(phase[0], [0.0, 0.0])
        a[0] += n
        a[1] += time.process_time() - t

    def interp(*args: Any, **kwargs: Any) -> bool:
        names = ("grasp", "squeeze")
        phase[0] = names[segments["n"] % 2]
        segments["n"] += 1
        ok = interp0(*args, **kwargs)
        phase[0] = "load"
        return ok

    SceneCls.step = step  # type: ignore[method-assign]
    protocol_mod.interpolate_phase = interp
    try:
        c0 = time.process_time()
        validate_records(records, protocol, workers=1, objects=objects)
        total = time.process_time() - c0
    finally:
        SceneCls.step = step0  # type: ignore[method-assign]
        protocol_mod.interpolate_phase = interp0
    n = max(1, len(records))
    out: dict[str, Any] = {
        k: {"steps_per_grasp": round(v[0] / n, 1), "us_per_step": round(1e6 * v[1] / max(v[0], 1), 1)}
        for k, v in acc.items()
    }
    out["cpu_ms_per_grasp"] = round(1e3 * total / n, 2)
    out["other_ms_per_grasp"] = round(1e3 * (total - sum(v[1] for v in acc.values())) / n, 2)
    return out


def main() -> None:
    results: dict[str, object] = {"load_average_1min_start": round(os.getloadavg()[0], 2)}
    t0 = time.perf_counter()
    objects, records = {}, []
    for i, name in enumerate(OBJECTS):
        obj, recs = approach_grasps(name, 40, seed=i)
        objects[name] = obj
        records += recs
    results["generate_s"] = round(time.perf_counter() - t0, 1)
    workers = 2
    for protocol in ("six-dir", "lift"):
        recs = records
        if protocol == "lift":  # on the table in the most stable pose; grasps from below fail
            recs = []
            for r in records:
                T = table_placement(r.object)
                h = r.hands[0]
                recs.append(
                    GraspRecord(r.object, T, (HandGrasp(h.hand, T @ h.T_world_wrist_pregrasp,
                                T @ h.T_world_wrist_grasp, T @ h.T_world_wrist_squeeze,
                                h.q_pregrasp, h.q_grasp, h.q_squeeze),), r.source)
                )  # fmt: skip
        validate_report(recs[:4], protocol, workers=1, objects=objects)  # warm caches
        shutdown_pool()
        rep = validate_report(recs, protocol, workers=workers, objects=objects)  # starts the pool
        warm = validate_report(recs, protocol, workers=workers, objects=objects)  # pool kept
        c0 = time.process_time()
        rep1 = validate_report(recs[::4], protocol, workers=1, objects=objects)
        cpu1 = time.process_time() - c0
        assert [v.passed for v in warm.verdicts] == [v.passed for v in rep.verdicts]
        results[protocol] = {
            "n": rep.n,
            "workers": workers,
            "seconds": round(rep.seconds, 2),
            "grasps_per_second": round(rep.n / rep.seconds, 1),
            "grasps_per_second_warm_pool": round(warm.n / warm.seconds, 1),
            "grasps_per_second_1_worker": round(rep1.n / rep1.seconds, 1),
            "grasps_per_cpu_second_1_worker": round(rep1.n / cpu1, 1),
            "pass_rate": round(rep.pass_rate, 4),
            "per_object": {k: v["pass_rate"] for k, v in rep.per_object().items()},
            "step_cost": phase_step_costs(recs[::4], protocol, objects),
        }
    cfg = SimConfig()
    full = dataclasses.replace(cfg, six_dir=dataclasses.replace(cfg.six_dir, settle_speed_m_s=0.0))
    sub = records[::3]
    a = validate_report(sub, "six-dir", cfg, workers=workers, objects=objects)
    b = validate_report(sub, "six-dir", full, workers=workers, objects=objects)
    agree = np.mean([x.passed == y.passed for x, y in zip(a.verdicts, b.verdicts, strict=True)])
    results["settle_early_exit"] = {
        "n": len(sub),
        "verdict_agreement": round(float(agree), 4),
        "grasps_per_second_early_exit": round(a.n / a.seconds, 1),
        "grasps_per_second_full_0p5s": round(b.n / b.seconds, 1),
    }
    nosc = dataclasses.replace(cfg, hand_self_collision=False)
    c = validate_report(sub, "six-dir", nosc, workers=workers, objects=objects)
    same = [x.passed == y.passed for x, y in zip(a.verdicts, c.verdicts, strict=True)]
    results["no_self_collision"] = {
        "verdict_agreement": round(float(np.mean(same)), 4),
        "grasps_per_second": round(c.n / c.seconds, 1),
    }
    results["grasp_stage"] = grasp_stage_pass_rates(workers)
    results["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    shutdown_pool()
    emit("sim", results)


if __name__ == "__main__":
    main()
