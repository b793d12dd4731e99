"""What the keypoint human-likeness score (docs/metrics.md) reads on known grasps, printed as JSON.

Per object (the first instance of the first ``--classes`` classes, as bench_generate.py), the
default reference set (base seed 1, cached) and, for comparison, right-hand grasps of another
draw of the synthesiser (base seed ``--seed``, same settings, no mirror):

- ``synthesiser``: those human grasps themselves, scored in keypoint space (the same N
  keypoints the XHand matches, both scaled to the XHand's length): how far one human grasp
  is from the nearest others of the same synthesiser, the floor a human-like grasp can reach;
- ``retargeted``: the same grasps retargeted to the right XHand (``retarget_keypoints``, the
  fitted joints, before the opening relaxation) and scored as robot grasps: what a robot
  grasp that copies a human one scores;
- ``random_placement``: random human-hand placements near the object
  (``human.prior.evaluation.random_pregrasps``), scored in keypoint space: a hand near the
  object in no particular grasp.

    OMP_NUM_THREADS=1 python benchmarks/bench_humanlike.py --classes 6
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

import numpy as np
import torch

from _common import emit, first_instances


def _human_scores(
    kp: np.ndarray, refs_kp: np.ndarray, length_m: float, index: torch.Tensor, k: int
) -> np.ndarray:
    """(B,) mm: human keypoints (B, 21, 3) against references (G, 21, 3), both scaled to ``length_m``."""
    from synmandex.metrics.humanlike import keypoint_distances, nearest_mean
    from synmandex.retarget.solve import scale_keypoints

    x, _ = scale_keypoints(torch.as_tensor(kp, dtype=torch.float64), length_m)
    y, _ = scale_keypoints(torch.as_tensor(refs_kp, dtype=torch.float64), length_m)
    d = keypoint_distances(x[:, index], y[:, index]) * 1000.0  # (B, G)
    return np.asarray(nearest_mean(d, k).numpy())


def _stats(x: list[float]) -> dict[str, float | int | None]:
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    if not a.size:
        return {"n": 0, "mean_mm": None, "median_mm": None}
    return {
        "n": int(a.size),
        "mean_mm": round(float(a.mean()), 2),
        "median_mm": round(float(np.median(a)), 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--classes", type=int, default=6)
    ap.add_argument("--seed", type=int, default=2, help="base seed of the comparison draw")
    ap.add_argument("--random", type=int, default=40, help="random placements per object")
    args = ap.parse_args()
    torch.set_num_threads(1)

    from synmandex.hands import get_hand
    from synmandex.human.prior.evaluation import random_pregrasps
    from synmandex.human.synthesis import synthesize_grasps
    from synmandex.metrics.humanlike import (
        HumanlikeConfig,
        reference_object_seed,
        reference_set,
        score_grasps,
    )
    from synmandex.objects import prepare
    from synmandex.retarget.correspondence import correspondence, robot_hand_length
    from synmandex.retarget.geort import load_shipped_geort
    from synmandex.retarget.solve import retarget_keypoints

    cfg = HumanlikeConfig()
    hand = get_hand("xhand_right")
    corr = correspondence(hand)
    length = robot_hand_length(hand, corr)
    gmap = load_shipped_geort(hand)
    acc: dict[str, list[float]] = {"synthesiser": [], "retargeted": [], "random_placement": []}
    per_object: dict[str, Any] = {}
    t0 = time.perf_counter()
    for name in first_instances(args.classes):
        refs = reference_set(name, cfg.references)
        ref_right = refs.of_side("right")
        obj = prepare(name)
        synth = dataclasses.replace(cfg.references.synth, seed=reference_object_seed(args.seed, name))
        g = synthesize_grasps(obj, cfg.references.grasps_per_object, synth)
        rows = [i for i, s in enumerate(g.side) if s == "right"]
        row: dict[str, Any] = {"reference_rows_right": len(ref_right), "comparison_rows": len(rows)}
        if rows and len(ref_right):
            kp = g.keypoints[rows].astype(np.float64)  # (B, 21, 3)
            own = _human_scores(kp, ref_right, length, corr.human_index, cfg.k)
            res = retarget_keypoints(hand, gmap, torch.as_tensor(kp, dtype=torch.float32))
            T = res.T_input_wrist.double().numpy()[:, None]  # (B, 1, 4, 4)
            q = res.q.double().numpy()[:, None]  # (B, 1, J)
            ret = score_grasps([hand], T, q, refs, cfg).grasp_mm
            acc["synthesiser"] += own.tolist()
            acc["retargeted"] += ret.tolist()
            row |= {
                "synthesiser_mm": round(float(own.mean()), 2),
                "retargeted_mm": round(float(ret.mean()), 2),
            }
        if len(ref_right):
            rnd = random_pregrasps(obj, args.random, torch.Generator().manual_seed(0))
            rr = [i for i, s in enumerate(rnd.side) if s == "right"]
            r = _human_scores(
                rnd.keypoints_pre[rr].astype(np.float64), ref_right, length, corr.human_index, cfg.k
            )
            acc["random_placement"] += r.tolist()
            row["random_placement_mm"] = round(float(r.mean()), 2)
        per_object[name] = row
    emit(
        "humanlike",
        {
            "reference_config_hash": cfg.references.config_hash(),
            "k": cfg.k,
            "comparison_seed": args.seed,
            **{key: _stats(v) for key, v in acc.items()},
            "per_object": per_object,
            "seconds": round(time.perf_counter() - t0, 1),
        },
    )


if __name__ == "__main__":
    main()
