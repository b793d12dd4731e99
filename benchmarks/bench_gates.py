"""Calibration of the grasp gates against the simulator (issue [admission] item 3), as JSON.

Runs ``synmandex generate`` (resumable, under ``--out``) on the first manifest instance of
``--classes`` classes, then simulates **every optimised candidate** (those with a finite
``g1``, whatever the gates said) with the six-direction check under each ``--presets``
(configurations derived from the candidate's own contacts, as ``generate`` does). Per class
and overall it prints, for each gate and for variants of the force-closure metric
(friction ``mu`` in ``--mus``, all contacts or fingertip contacts only):

- ``pass``: candidates the gate passes, and ``sim_pass_given_pass`` /
  ``sim_pass_given_fail``: the share of them (and of the rest) that pass six-dir;
- ``grounded``: all three gates (penetration, contact, FC at the configured mu);
  ``grounded_qfc>t``: the same with the force-closure margin bar ``Q_FC > t`` (``--q-fc``).

A gate predicts the simulator when ``sim_pass_given_pass`` is high and
``sim_pass_given_fail`` low.

    OMP_NUM_THREADS=1 python benchmarks/bench_gates.py --classes 10 --seeds 24 --mode right
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import first_instances, machine


def _share(ok: np.ndarray, sel: np.ndarray) -> float | None:
    return round(float(ok[sel].mean()), 3) if sel.any() else None


def _gate_rows(sim_ok: np.ndarray, gates: dict[str, np.ndarray]) -> dict[str, Any]:
    return {
        name: {
            "pass": int(g.sum()),
            "n": int(g.size),
            "sim_pass_given_pass": _share(sim_ok, g),
            "sim_pass_given_fail": _share(sim_ok, ~g),
        }
        for name, g in gates.items()
    }


def calibrate(
    run: Path, cfg: Any, presets: list[str], mus: list[float], q_fc_bars: list[float], workers: int
) -> dict[str, Any]:
    import torch

    from synmandex.dataset import open_dataset
    from synmandex.grasp.problem import build_grasp_problem
    from synmandex.grasp.wrench import q_fc
    from synmandex.hands import get_hand
    from synmandex.objects import prepare
    from synmandex.pipeline.funnel import derived_hand_grasps
    from synmandex.sim.config import SimConfig
    from synmandex.sim.evaluate import validate_records
    from synmandex.sim.record import GraspRecord, SimObject

    ds = open_dataset(run)
    hands = [get_hand(n) for n in cfg.hand_names]
    per: dict[str, Any] = {}
    pooled: dict[str, list[np.ndarray]] = {}
    for name in ds.objects:
        e = ds.entry(name)
        obj = prepare(e.source)
        problem = build_grasp_problem(list(hands), obj, cfg.grasp)
        m = e.metrics
        rows = np.flatnonzero(np.isfinite(m["g1"]))
        if rows.size == 0:
            continue
        contacts = {k: getattr(e, k) for k in ("contact_links", "contact_points", "contact_normals")}
        hg = derived_hand_grasps(
            problem, e.T_world_object, e.T_object_wrist_grasp, e.q_grasp, contacts, rows, cfg
        )
        records = [
            GraspRecord(e.source, e.T_world_object, g, source=f"{e.source}#{i}")
            for i, g in zip(rows, hg, strict=True)
        ]
        gc = cfg.grasp.gates
        gates = {
            "penetration": m["pen_mm"][rows] <= gc.max_penetration_mm,
            "contact": m["n_contact_links"][rows] >= gc.min_contact_links,
            f"fc_mu{gc.mu:g}": m["g1"][rows] > 0,
        }
        # FC variants from the stored contacts (object frame): every contact, or fingertips only
        links = torch.as_tensor(e.contact_links[rows])  # (n, H, R)
        pts = torch.as_tensor(e.contact_points[rows]) - problem.com.cpu().double()
        nin = -torch.as_tensor(e.contact_normals[rows])
        tips = torch.zeros_like(links)
        for h in range(len(hands)):
            r = problem.regions[h]
            is_tip = r.is_finger.cpu() | (r.is_thumb.cpu() & torch.tensor(["distal" in n for n in r.names]))
            tips[:, h, : is_tip.shape[0]] = is_tip
        for mu in mus:
            for which, mask in (("all", links), ("tips", links & tips)):
                g1 = q_fc(
                    pts.flatten(1, 2), nin.flatten(1, 2), problem.radius, mask=mask.flatten(1), mu=mu,
                    num_edges=gc.num_edges,
                )  # fmt: skip
                gates[f"fc_{which}_mu{mu:g}"] = g1.numpy() > 0
        gates["grounded"] = gates["penetration"] & gates["contact"] & gates[f"fc_mu{gc.mu:g}"]
        for t in q_fc_bars:  # the grounding gates with a force-closure margin bar
            gates[f"grounded_qfc>{t:g}"] = gates["penetration"] & gates["contact"] & (m["g1"][rows] > t)
        out: dict[str, Any] = {"optimised": int(rows.size)}
        for preset in presets:
            sc = dataclasses.replace(SimConfig.preset(preset), derive=cfg.sim.derive)
            v = validate_records(
                records, "six-dir", sc, workers=workers, objects={e.source: SimObject.from_prepared(obj)}
            )
            ok = np.array([x.passed for x in v])
            out[preset] = {"sim_pass": round(float(ok.mean()), 3)} | _gate_rows(ok, gates)
            pooled.setdefault(f"sim:{preset}", []).append(ok)
        for k, g in gates.items():
            pooled.setdefault(k, []).append(g)
        per[name] = out
        print(json.dumps({name: out}), flush=True)
    total: dict[str, Any] = {}
    if pooled:
        gates_all = {k: np.concatenate(v) for k, v in pooled.items() if not k.startswith("sim:")}
        for preset in presets:
            ok = np.concatenate(pooled[f"sim:{preset}"])
            total[preset] = {"sim_pass": round(float(ok.mean()), 3)} | _gate_rows(ok, gates_all)
    return {"per_object": per, "total": total}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--classes", type=int, default=10)
    ap.add_argument("--mode", default="right")
    ap.add_argument("--prior", default="human")
    ap.add_argument("--presets", default="synmandex,dexgraspbench")
    ap.add_argument("--mus", default="0.3,0.5")
    ap.add_argument("--q-fc", default="0.01,0.02,0.03,0.05", help="force-closure margin bars to test")
    ap.add_argument("--gate-mu", type=float, default=None, help="friction of the FC gate and objective")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("bench_out/gates"))
    args = ap.parse_args()

    from synmandex.pipeline.config import GenerateConfig
    from synmandex.pipeline.run import generate

    objects = first_instances(args.classes)
    cfg = GenerateConfig(mode=args.mode, prior=args.prior, seeds=args.seeds)  # type: ignore[arg-type]
    tag = ""
    if args.gate_mu is not None:
        g = cfg.grasp
        gates = dataclasses.replace(g.gates, mu=args.gate_mu)
        cfg = dataclasses.replace(cfg, grasp=dataclasses.replace(g, gates=gates))
        tag = f"-mu{args.gate_mu:g}"
    run = args.out / f"{args.prior}-{args.mode}{tag}"
    t0 = time.perf_counter()
    generate(objects, cfg, run, resume=True, workers=args.workers, html=False)
    t1 = time.perf_counter()
    floats = [[float(x) for x in a.split(",")] for a in (args.mus, args.q_fc)]
    res = calibrate(run, cfg, args.presets.split(","), floats[0], floats[1], args.workers)
    out = {
        "machine": machine(),
        "objects": objects,
        "seeds": args.seeds,
        "mode": args.mode,
        "prior": args.prior,
        "generate_seconds": round(t1 - t0, 1),
        "calibrate_seconds": round(time.perf_counter() - t1, 1),
        **res,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
