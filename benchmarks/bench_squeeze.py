"""Squeeze rules against the simulator (issue [admission] item 3), as JSON.

Reads a finished ``synmandex generate`` run (``RUN``, e.g. one of ``bench_generate.py``'s) and
simulates **every grounded candidate** (those that passed the penetration, contact and
force-closure gates, whatever happened after) with the six-direction check under each
``--presets`` protocol, once per squeeze rule of ``--rules``:

- ``depth``: every contact pressed ``contact_squeeze_m`` into the object (the contact rule);
- ``balanced:PEAK``: servo targets that press balanced contact forces, the most loaded joint
  ``PEAK`` rad past the grasp (``DeriveConfig.squeeze_rule = "balanced"``).

The pre-grasps, contacts and grasps are the run's own, derived exactly as ``generate`` does
(:func:`synmandex.pipeline.funnel.derived_hand_grasps`). Per rule and preset it prints the
share that passes, the first failing phase, and per object.

    OMP_NUM_THREADS=1 python benchmarks/bench_squeeze.py bench_out/generate/right/human \\
        --rules depth,balanced:0.25,balanced:0.6 --presets synmandex,dexgraspbench
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import machine

#: first-failure labels of candidates that had passed every grasp gate
AFTER_GROUNDING = (
    "stable",
    "wrist_unreachable",
    "approach_collision",
    "arm_collision",
    "slip_or_object_loss",
    "",
)


def rule_config(rule: str, base: Any) -> Any:
    """The ``DeriveConfig`` of a rule name (``depth`` or ``balanced:PEAK``)."""
    if rule == "depth":
        return dataclasses.replace(base, method="contact", squeeze_rule="depth")
    name, _, peak = rule.partition(":")
    if name != "balanced" or not peak:
        raise SystemExit(f"unknown rule {rule!r}: use depth or balanced:PEAK")
    return dataclasses.replace(base, method="contact", squeeze_rule="balanced", balanced_peak_rad=float(peak))


def run(
    run_dir: Path, rules: list[str], presets: list[str], workers: int, limit: int | None
) -> dict[str, Any]:
    from synmandex.dataset import open_dataset
    from synmandex.grasp.problem import build_grasp_problem
    from synmandex.hands import get_hand
    from synmandex.objects import prepare
    from synmandex.pipeline.config import GenerateConfig
    from synmandex.pipeline.funnel import derived_hand_grasps
    from synmandex.sim.config import SimConfig
    from synmandex.sim.evaluate import validate_records
    from synmandex.sim.record import GraspRecord, SimObject

    ds = open_dataset(run_dir)
    gen_cfg = GenerateConfig()
    names = list(ds.objects)[:limit]
    tally: dict[tuple[str, str], collections.Counter[str]] = collections.defaultdict(collections.Counter)
    per_object: dict[str, dict[str, list[int]]] = collections.defaultdict(dict)
    t0 = time.perf_counter()
    for name in names:
        e = ds.entry(name)
        rows = np.array(
            [i for i, f in enumerate(e.first_failed) if str(f) in AFTER_GROUNDING], dtype=np.int64
        )
        if rows.size == 0:
            continue
        obj = prepare(e.source)
        problem = build_grasp_problem([get_hand(h) for h in e.hands], obj, gen_cfg.grasp)
        contacts = {
            "contact_links": e.contact_links,
            "contact_points": e.contact_points,
            "contact_normals": e.contact_normals,
        }
        for preset in presets:
            sim = SimConfig.preset(preset)
            for rule in rules:
                cfg = dataclasses.replace(
                    gen_cfg, sim=dataclasses.replace(sim, derive=rule_config(rule, gen_cfg.sim.derive))
                )
                grasps = derived_hand_grasps(
                    problem, e.T_world_object, e.T_object_wrist_grasp, e.q_grasp, contacts, rows, cfg
                )
                records = [
                    GraspRecord(e.source, e.T_world_object, hg, source=f"{e.source}#{i}")
                    for i, hg in zip(rows, grasps, strict=True)
                ]
                verdicts = validate_records(
                    records,
                    "six-dir",
                    cfg.sim,
                    workers=workers,
                    objects={e.source: SimObject.from_prepared(obj)},
                )
                t = tally[(preset, rule)]
                ok = sum(v.passed for v in verdicts)
                t["n"] += len(verdicts)
                t["passed"] += ok
                for v in verdicts:
                    if not v.passed:
                        t[f"failed_at:{v.failed_phase}"] += 1
                per_object[f"{preset}/{rule}"][name] = [ok, len(verdicts)]
    rows_out = []
    for (preset, rule), t in tally.items():
        rows_out.append(
            {
                "preset": preset,
                "rule": rule,
                "grounded": t["n"],
                "passed": t["passed"],
                "passed_pct": round(100.0 * t["passed"] / max(t["n"], 1), 1),
                "failed_at": {
                    k.split(":", 1)[1]: v for k, v in sorted(t.items()) if k.startswith("failed_at:")
                },
            }
        )
    return {
        "run": str(run_dir),
        "objects": len(names),
        "rows": rows_out,
        "per_object": per_object,
        "seconds": round(time.perf_counter() - t0, 1),
        "machine": machine(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a finished generate run folder")
    ap.add_argument("--rules", default="depth,balanced:0.6")
    ap.add_argument("--presets", default="synmandex,dexgraspbench")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="only the first N objects")
    a = ap.parse_args()
    out = run(a.run, a.rules.split(","), a.presets.split(","), a.workers, a.limit)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
