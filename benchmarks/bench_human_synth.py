"""Human grasp synthesis: seconds, yield, penetration, contacts, opposition, posture, table.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_human_synth.py [names...]``
(default: the six demo objects, 100 requested grasps each, seed 0), or
``... --load DIR [names...]`` to measure grasp sets already written by ``synmandex human
synthesize`` (e.g. by an older version of the synthesiser: the same measures then compare
the two). Over a whole manifest use ``synmandex human synthesize --json`` (summary.json).

Measures per object (hand rows of the grasps returned):

- ``pen_max_mm``: deepest skin penetration into the object (skin samples of
  ``HumanHand.penetration``, independent of the synthesiser's capsule-axis bound);
- ``below_table_mm_max`` / ``below_table_frac``: deepest skin point under the table of the
  object's most stable pose (``synthesis.table_frame``), grasp and pre-grasp;
- ``contact_frac``: per digit and palm, skin within 4 mm of the object (the stored contacts);
- ``wrap_all_fingers_frac``: wrap types (large/small diameter, power sphere) with all four
  fingers in contact; ``free_finger_straight_frac``: non-free fingers (per type) neither in
  flexed (MCP + PIP + DIP < 45 degrees) with its tip more than 15 mm from the surface: "a
  finger straight in the air";
- ``opposition_ok_frac`` per rule: ``thumb_opposition`` (thumb tip in contact; ``across``
  against the palm's approach normal, -z of the wrist) at least ``MIN_OPPOSITION``, the
  synthesiser's own rule re-measured from the stored records;
- ``posture_in95_frac`` / ``posture_pre_in95_frac``: grasp / pre-grasp poses inside the
  posture prior's 95 % region (the pre-grasp to 1e-4 relative: projected ones lie on its
  boundary).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import torch

from _common import emit
from synmandex.human.hand_model import HumanHand
from synmandex.human.posture import default_posture_prior
from synmandex.human.synthesis import (
    CONTACT_NAMES,
    THUMB_DISTAL,
    HumanGraspSet,
    SynthConfig,
    load_grasp_set,
    synthesize_grasps,
    table_frame,
    thumb_opposition,
)
from synmandex.human.taxonomy import GRASP_TYPES, MIN_OPPOSITION
from synmandex.objects import PreparedObject, demo_names, prepare

WRAPS = ("large_diameter", "small_diameter", "power_sphere")
FINGERS = ("index", "middle", "ring", "pinky")


def measure(g: HumanGraspSet, obj: PreparedObject) -> dict[str, object]:
    """The module docstring's measures for one grasp set."""
    n = len(g)
    if n == 0:
        return {"grasps": 0, "hand_rows": 0}
    k = g.contacts
    up, h0 = table_frame(obj)
    pen = np.zeros(n)
    below = np.zeros(n)
    tip = np.zeros(n, dtype=bool)  # the thumb's distal phalanx within 4 mm (capsule axis bound)
    for side in ("right", "left"):
        rows = [i for i, s in enumerate(g.side) if s == side]
        if not rows:
            continue
        hand = HumanHand(side)  # type: ignore[arg-type]
        for T, q, store in ((g.T_object_wrist, g.pose, True), (g.T_object_wrist_pre, g.pose_pre, False)):
            fk = hand.forward(
                torch.as_tensor(q[rows]), torch.as_tensor(g.shape[rows]), torch.as_tensor(T[rows])
            )
            if store:
                pen[rows] = hand.penetration(fk, lambda p: obj.sdf.query(p).sdf).numpy()
                caps = hand.capsules(fk)
                a, b, r = caps.a[:, THUMB_DISTAL], caps.b[:, THUMB_DISTAL], caps.radius[:, THUMB_DISTAL]
                c = a[:, None] + torch.linspace(0, 1, 9)[None, :, None] * (b - a)[:, None]  # (B, 9, 3)
                tip[rows] = (obj.sdf.query(c).sdf.amin(-1) - r <= 0.004).numpy()
            pts, _ = hand.skin_points(fk)
            h = (pts @ up + h0).amin(-1).numpy()  # (B,) lowest skin point above the table
            below[rows] = np.maximum(below[rows], np.maximum(0.0, -h))
    rules = [GRASP_TYPES[t].opposition for t in g.grasp_type]
    n_palm = -torch.as_tensor(g.T_object_wrist[:, :3, 2])  # the palm faces -n: n = -z of the wrist
    opp = thumb_opposition(
        obj, torch.as_tensor(g.keypoints), torch.as_tensor(g.contacts), rules, n_palm, torch.as_tensor(tip)
    ).numpy()
    opp_ok: dict[str, float] = {}
    for rule in ("pads", "across"):
        m = np.array([r == rule for r in rules])
        if m.any():
            opp_ok[rule] = round(float((opp[m] >= MIN_OPPOSITION[rule]).mean()), 3)
    flex = {f: [g.dof_names.index(f"{f}_{j}_flex") for j in ("mcp", "pip", "dip")] for f in FINGERS}
    tip_d = obj.sdf.query(torch.as_tensor(g.keypoints[:, [8, 12, 16, 20]])).sdf.numpy()  # (N, 4)
    straight, nonfree = 0, 0
    for i, t in enumerate(g.grasp_type):
        for j, f in enumerate(FINGERS):
            if f in GRASP_TYPES[t].free:
                continue
            nonfree += 1
            straight += int(tip_d[i, j] > 0.015 and np.degrees(g.pose[i, flex[f]].sum()) < 45.0)
    wraps = [i for i, t in enumerate(g.grasp_type) if t in WRAPS]
    prior = default_posture_prior()
    inside = prior.inside(torch.as_tensor(g.pose, dtype=torch.float64)).numpy()
    d2_pre = prior.mahalanobis2(torch.as_tensor(g.pose_pre, dtype=torch.float64)).numpy()
    return {
        "grasps": sum(g.type_counts().values()),
        "hand_rows": n,
        "pen_max_mm": round(float(pen.max() * 1e3), 3),
        "pen_le_2mm_frac": round(float((pen <= 0.002).mean()), 4),
        "below_table_mm_max": round(float(below.max() * 1e3), 2),
        "below_table_frac": round(float((below > 0.001).mean()), 3),
        "contact_frac": {c: round(float(k[:, j].mean()), 3) for j, c in enumerate(CONTACT_NAMES)},
        "wrap_all_fingers_frac": round(float(k[wraps, 1:5].all(1).mean()), 3) if wraps else None,
        "free_finger_straight_frac": round(straight / max(nonfree, 1), 3),
        "opposition_ok_frac": opp_ok,
        "posture_in95_frac": round(float(inside.mean()), 3),
        "posture_pre_in95_frac": round(float((d2_pre <= prior.threshold() * (1 + 1e-4)).mean()), 3),
        "types": g.type_counts(),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--load", type=Path, default=None, help="Measure the sets in this folder.")
    ap.add_argument("-n", type=int, default=100)
    args = ap.parse_args()
    torch.set_num_threads(1)
    names = args.names or demo_names()
    results: dict[str, object] = {"load_avg_1min": round(os.getloadavg()[0], 2)}
    results["posture_prior"] = default_posture_prior().source
    totals: dict[str, list[float]] = {}
    for name in names:
        obj = prepare(name)
        if args.load is not None:
            stem = next(iter(sorted(args.load.glob(f"{obj.name.replace('/', '_')}.json"))), None)
            if stem is None:
                raise SystemExit(f"no grasp set for {obj.name} in {args.load}")
            g, seconds = load_grasp_set(stem), float("nan")
        else:
            t0 = time.perf_counter()
            g = synthesize_grasps(obj, args.n, SynthConfig(seed=0))
            seconds = time.perf_counter() - t0
        row = measure(g, obj) | {"seconds": round(seconds, 2)}
        results[name] = row
        for key in (
            "grasps",
            "pen_max_mm",
            "below_table_frac",
            "free_finger_straight_frac",
            "posture_in95_frac",
            "posture_pre_in95_frac",
        ):
            v = row.get(key)
            if isinstance(v, (int, float)):
                totals.setdefault(key, []).append(float(v))
    results["mean_over_objects"] = {k: round(float(np.mean(v)), 3) for k, v in totals.items()}
    emit("human_synth", results)


if __name__ == "__main__":
    main()
