"""Instruction counts of the arm rollouts' simulation, which a loaded machine does not change.

Two steps: ``prepare`` plans the hand-made and varied box tasks of ``bench_arm.py`` and stores
their keyframes and the scene's MJCF; ``run N`` simulates the first N of them in one process
(torch-free, so valgrind's start-up stays small). Per rollout = (count of ``run 6`` - count
of ``run 1``) / 5, which cancels imports and the scene compile::

    OMP_NUM_THREADS=1 python benchmarks/arm_sim_instructions.py prepare /tmp/arm_tasks.pkl
    valgrind --tool=callgrind --callgrind-out-file=cg.1.out \\
        python benchmarks/arm_sim_instructions.py run /tmp/arm_tasks.pkl 1
    valgrind --tool=callgrind --callgrind-out-file=cg.6.out \\
        python benchmarks/arm_sim_instructions.py run /tmp/arm_tasks.pkl 6
    callgrind_annotate --inclusive=yes cg.6.out | grep -E 'mj_step|mj_collision|mj_fwdConstraint'

``run`` also prints the labels (one letter per task, as ``bench_arm.py``) and can save the
trajectories (``--save out.npz``) to compare two trees array by array.
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np

CODES = {"success": "S", "wrist_unreachable": "W", "approach_collision": "A", "arm_collision": "C",
         "slip_or_object_loss": "L"}  # fmt: skip


def prepare(path: str) -> None:
    import torch

    from bench_arm import handmade_tasks, varied_tasks
    from synmandex.arm.rollout import keyframes, plan_rollouts
    from synmandex.arm.scene import arm_scene_xml
    from synmandex.arm.simulate import ArmNames

    torch.set_num_threads(1)
    out: dict[str, object] = {}
    for name, make in (("handmade", handmade_tasks), ("varied", varied_tasks)):
        cfg, arms, Ts, qs, Two, box = make(40)
        plan = plan_rollouts(arms, Ts, qs, Two, box.sdf, cfg, torch.Generator().manual_seed(0))  # type: ignore[attr-defined]
        out[name] = {
            "labels": plan.label,
            "kfs": [keyframes(plan, b) if plan.label[b] is None else None for b in range(plan.n)],
        }
    out["xml"] = arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout)  # type: ignore[attr-defined]
    out["names"] = [ArmNames.of(a) for a in arms]
    out["rollout"] = cfg.rollout
    with Path(path).open("wb") as fh:
        pickle.dump(out, fh)


def run(path: str, n: int, save: str | None) -> None:
    from synmandex.arm.simulate import ArmScene, execute_keyframes

    with Path(path).open("rb") as fh:
        tasks = pickle.load(fh)
    scene = ArmScene(tasks["xml"], tasks["names"])
    done, arrays = 0, {}
    for name in ("handmade", "varied"):
        letters = ""
        for b, kf in enumerate(tasks[name]["kfs"]):
            if kf is None:
                letters += CODES[tasks[name]["labels"][b]]
                continue
            if done >= n:
                break
            r = execute_keyframes(scene, kf, tasks["rollout"])
            letters += CODES[r.label]
            arrays[f"{name}{b}"] = np.concatenate(
                [r.q_arm.reshape(len(r.t), -1), r.q_hand.reshape(len(r.t), -1), r.object_pose7], 1
            )
            done += 1
        print(name, letters)
    if save:
        np.savez(save, **arrays)  # type: ignore[arg-type]


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prepare")
    p.add_argument("path")
    r = sub.add_parser("run")
    r.add_argument("path")
    r.add_argument("n", type=int)
    r.add_argument("--save", default=None)
    args = ap.parse_args()
    if args.cmd == "prepare":
        sys.path.insert(0, __file__.rsplit("/", 1)[0])
        prepare(args.path)
    else:
        run(args.path, args.n, args.save)


if __name__ == "__main__":
    main()
