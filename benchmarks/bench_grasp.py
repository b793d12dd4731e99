"""Grasp optimisation quality and speed (random init, the "optimization-only" baseline).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_grasp.py [--seeds 240] [--objects a,b]
[--bimanual] [--iterations N]``. Prints one JSON object with per-object rates and timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np
import torch

from _common import emit
from synmandex.grasp.config import GraspConfig
from synmandex.grasp.evaluate import evaluate_grasps
from synmandex.grasp.optimize import optimize
from synmandex.grasp.problem import build_grasp_problem
from synmandex.grasp.state import random_init
from synmandex.hands import get_hand
from synmandex.objects import prepare

DEFAULT_OBJECTS = "mug,bottle,box,apple,hammer,phone,camera,teapot,bowl,flashlight"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=240)
    ap.add_argument("--objects", default=DEFAULT_OBJECTS)
    ap.add_argument("--bimanual", action="store_true")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    args = ap.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    cfg = GraspConfig()
    if args.iterations is not None:
        cfg = dataclasses.replace(
            cfg, optimizer=dataclasses.replace(cfg.optimizer, iterations=args.iterations)
        )
    hands = [get_hand("xhand_right")] + ([get_hand("xhand_left")] if args.bimanual else [])
    per_object = {}
    for name in args.objects.split(","):
        obj = prepare(name)
        t0, c0 = time.perf_counter(), time.process_time()
        problem = build_grasp_problem(hands, obj, cfg)
        result = optimize(problem, random_init(problem, args.seeds, torch.Generator().manual_seed(0)))
        ev = evaluate_grasps(problem, result.state)
        seconds = time.perf_counter() - t0
        cpu = time.process_time() - c0
        s = ev.summary()
        s["seconds"] = round(seconds, 2)
        s["cpu_seconds"] = round(cpu, 2)  # process CPU time: the better guide on a loaded machine
        s["valid_per_second"] = round(float(ev.valid.sum()) / seconds, 3)
        per_object[name] = {k: round(v, 4) if isinstance(v, float) else v for k, v in s.items()}
        print(f"bench_grasp: {name}: {per_object[name]}", file=sys.stderr, flush=True)
    keys = [
        "valid_rate",
        "fc_rate",
        "contact_rate",
        "pen_rate",
        "g1_mean",
        "pen_median_mm",
        "seconds",
        "cpu_seconds",
    ]
    mean = {k: round(float(np.mean([o[k] for o in per_object.values()])), 4) for k in keys}
    emit(
        "grasp",
        {
            "hands": [h.name for h in hands],
            "seeds": args.seeds,
            "iterations": cfg.optimizer.iterations,
            "threads": torch.get_num_threads(),
            "mean_over_objects": mean,
            "per_object": per_object,
        },
    )


if __name__ == "__main__":
    main()
