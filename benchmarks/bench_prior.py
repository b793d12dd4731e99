"""The human pre-grasp prior on held-out object instances: quality, MMD, type coverage, speed.

Run (after ``tools/train_default_prior.sh WORK``, which writes the held-out sets)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_prior.py --heldout WORK/heldout \\
        --heldout2 WORK/heldout_seed1 [--checkpoint CKPT] [-n 240]

Per held-out object (instances never used in training): 240 single-hand prior samples
(seeded), before and after the skin projection; the fraction of hand rows with penetration
<= 5 mm and nearest skin within 3 cm (capsule-axis bound); keypoint MMD^2 (object frame,
median-heuristic Gaussian kernel of the reference) of the single-hand pre-grasps against the
synthesiser's (seed 0) references, for the prior, random placements and the synthesiser
itself with another seed (``--heldout2``); type coverage against the reference's types; and
60 bimanual pairs where the reference has bimanual grasps. Timing: best of 3 for 240
samples of one object (sampling, projection and measurements; the object already prepared).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from _common import best_of, emit
from synmandex.human.prior.dataset import default_checkpoint, load_grasp_dir
from synmandex.human.prior.evaluation import keypoint_mmd, random_pregrasps, type_coverage
from synmandex.human.prior.model import load_checkpoint
from synmandex.human.prior.pregrasp import ProjectConfig, pregrasp_quality, sample_pregrasps
from synmandex.human.synthesis import HumanGraspSet, load_grasp_set
from synmandex.objects import prepare


def _single_kp(g: HumanGraspSet) -> np.ndarray:
    rows = [i for i, p in enumerate(g.pattern) if p == "single" and g.side[i] == "right"]
    return g.keypoints_pre[rows]


def _mean(xs: list[float]) -> float:
    return round(float(np.mean(xs)), 4) if xs else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--heldout", type=Path, required=True)
    ap.add_argument("--heldout2", type=Path, default=None)
    ap.add_argument("--checkpoint", type=Path, default=None)
    ap.add_argument("-n", type=int, default=240)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--project-steps", type=int, default=40)
    ap.add_argument("--objects", type=int, default=0, help="Limit the number of held-out objects.")
    args = ap.parse_args()
    torch.set_num_threads(1)
    ckpt = args.checkpoint or default_checkpoint()
    model = load_checkpoint(ckpt)
    refs = load_grasp_dir(args.heldout)
    if args.objects:
        refs = refs[: args.objects]
    proj = ProjectConfig(steps=args.project_steps)
    keys = ("pen", "near", "both", "raw_pen", "raw_near", "raw_both", "rand_both", "syn_both")
    acc: dict[str, list[float]] = {k: [] for k in keys}
    mmd: dict[str, list[float]] = {"prior": [], "prior_raw": [], "random": [], "synthesiser_seed1": []}
    cov: dict[str, list[float]] = {"covered": [], "foreign": [], "tv": []}
    bi: dict[str, list[float]] = {"both": [], "raw_both": []}
    per_object = {}
    t_all = time.perf_counter()
    for k, ref in enumerate(refs):
        obj = prepare(ref.object_name)
        res = sample_pregrasps(
            model, obj, args.n, torch.Generator().manual_seed(k), num_steps=args.steps, project=proj
        )
        q, qr = pregrasp_quality(res.grasps, obj), pregrasp_quality(res.raw, obj)
        rnd = random_pregrasps(obj, args.n, torch.Generator().manual_seed(k))
        qs = pregrasp_quality(ref, obj)
        for key, v in zip(
            keys, (q[1], q[2], q[3], qr[1], qr[2], qr[3], pregrasp_quality(rnd, obj)[3], qs[3]), strict=True
        ):
            acc[key].append(v)
        ref_kp = _single_kp(ref)
        row: dict[str, object] = {"both": round(q.both_frac, 3), "raw_both": round(qr.both_frac, 3)}
        if len(ref_kp) >= 2:
            for name, g in (("prior", res.grasps), ("prior_raw", res.raw), ("random", rnd)):
                mmd[name].append(keypoint_mmd(_single_kp(g), ref_kp))
            if args.heldout2 is not None:
                other = load_grasp_set(args.heldout2 / Path(ref.object_name.replace("/", "_")))
                if len(_single_kp(other)) >= 2:
                    mmd["synthesiser_seed1"].append(keypoint_mmd(_single_kp(other), ref_kp))
            row["mmd_prior"] = round(mmd["prior"][-1], 4)
        ref_types = {t: c for t, c in ref.type_counts().items() if ":" not in t and "two_hand" not in t}
        ref_types = {t: c for t, c in ref_types.items() if t != "hold_and_stabilise"}
        if ref_types:
            c = type_coverage(res.grasps.type_counts(), ref_types)
            cov["covered"].append(c.covered_frac)
            cov["foreign"].append(c.foreign_frac)
            cov["tv"].append(c.tv_distance)
            row["types_covered"] = round(c.covered_frac, 3)
        if any(p != "single" for p in ref.pattern) and any(":" in lab for lab in model.label_names):
            rb = sample_pregrasps(
                model,
                obj,
                60,
                torch.Generator().manual_seed(k),
                bimanual=True,
                num_steps=args.steps,
                project=proj,
            )
            bi["both"].append(pregrasp_quality(rb.grasps, obj).both_frac)
            bi["raw_both"].append(pregrasp_quality(rb.raw, obj).both_frac)
        per_object[ref.object_name] = row
    eval_s = time.perf_counter() - t_all

    obj0 = prepare(refs[0].object_name)

    def run() -> None:
        r = sample_pregrasps(
            model, obj0, args.n, torch.Generator().manual_seed(0), num_steps=args.steps, project=proj
        )
        pregrasp_quality(r.grasps, obj0)
        pregrasp_quality(r.raw, obj0)

    seconds = best_of(run, repeats=3, warmup=1)
    load = os.getloadavg()
    emit(
        "prior",
        {
            "checkpoint": str(ckpt),
            "data_hash": model.data_hash,
            "heldout_objects": len(refs),
            "n_per_object": args.n,
            "ddim_steps": args.steps,
            "project_steps": args.project_steps,
            "pen_le_5mm_and_within_3cm_frac": {
                "prior_projected": _mean(acc["both"]),
                "prior_raw": _mean(acc["raw_both"]),
                "random": _mean(acc["rand_both"]),
                "synthesiser_references": _mean(acc["syn_both"]),
            },
            "pen_le_5mm_frac": {"prior_projected": _mean(acc["pen"]), "prior_raw": _mean(acc["raw_pen"])},
            "within_3cm_frac": {"prior_projected": _mean(acc["near"]), "prior_raw": _mean(acc["raw_near"])},
            "keypoint_mmd2_to_references_mean": {k: _mean(v) for k, v in mmd.items()},
            "type_coverage": {
                "covered_frac": _mean(cov["covered"]),
                "foreign_frac": _mean(cov["foreign"]),
                "tv_distance": _mean(cov["tv"]),
            },
            "bimanual_pen_le_5mm_and_within_3cm_frac": {
                "objects": len(bi["both"]),
                "prior_projected": _mean(bi["both"]),
                "prior_raw": _mean(bi["raw_both"]),
            },
            "seconds_240_samples_one_object": round(seconds, 3),
            "timing_object": refs[0].object_name,
            "eval_seconds": round(eval_s, 1),
            "loadavg": [round(x, 2) for x in load],
            "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
            "per_object": per_object,
        },
    )


if __name__ == "__main__":
    main()
