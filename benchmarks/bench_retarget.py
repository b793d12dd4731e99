"""Retargeting on the 621 real human frames: ours (GeoRT seed + batched eq. retarget) against
dex-retargeting's position retargeting on the vendor XHand URDF.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_retarget.py`` (needs the development
assets; dex-retargeting is the ``bench`` extra: ``pip install 'synmandex[bench]'``).

Both methods get the same targets: the human keypoints scaled to the XHand by the hand-length
ratio (docs/retarget.md). dex-retargeting runs as its own offline position configs do
(``add_dummy_free_joint: true``, so it also solves the wrist pose; fingertips 4, 8, 12, 16, 20;
no low-pass filter), frame after frame with its warm start; its fingertip error is measured with
its own (pinocchio) forward kinematics. The vendor ``retarget_config.yaml`` is not used as it
is: it names ``xhand_*_6dof.urdf`` files that are not in the assets and human indices
[16..20], which are fingertips in MANO order, not in the MediaPipe order of these frames.
Frames per second: best of ``REPEATS`` runs for each method, alternating (ours: one batch of
all frames; dex-retargeting: one sequential pass over them with a fresh retargeter, so its warm
start from the previous frame is the same in every run), with the process CPU time of the
fastest run beside its wall time. Ours is timed without its diagnostics (fingertip errors, the
hand's own self-collision check; ``frames_per_second_with_diagnostics`` includes them), as
dex-retargeting is timed without its error evaluation. The torch thread count is
``--threads`` (default 1; run with ``OMP_NUM_THREADS`` set to the same number).

The 621 frames are a sequence (consecutive frames 1.3 mm apart in the median, random pairs
20 mm): dex-retargeting's warm start uses that; ours treats every frame on its own.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from _common import emit
from synmandex.environment import find_assets_dir
from synmandex.hands import get_hand
from synmandex.human.keypoints import load_keypoints
from synmandex.retarget.correspondence import correspondence, robot_hand_length
from synmandex.retarget.evaluate import bench_frames
from synmandex.retarget.geort import load_shipped_geort
from synmandex.retarget.solve import scale_keypoints

REPEATS = 5
TIPS = [
    "right_hand_thumb_rota_tip",
    "right_hand_index_rota_tip",
    "right_hand_mid_tip",
    "right_hand_ring_tip",
    "right_hand_pinky_tip",
]


def ours(frames: torch.Tensor) -> dict[str, Any]:
    hand = get_hand("xhand_right")
    gmap = load_shipped_geort(hand)
    return dataclasses.asdict(bench_frames(hand, gmap, frames, repeats=1))


def dex_retargeting(frames: torch.Tensor, urdf: Path) -> dict[str, Any]:
    try:
        from dex_retargeting.retargeting_config import RetargetingConfig
    except ImportError as exc:  # the bench extra
        return {"error": f"dex-retargeting not installed ({exc}); pip install 'synmandex[bench]'"}
    hand = get_hand("xhand_right")
    corr = correspondence(hand)
    target, _ = scale_keypoints(frames.to(torch.float32), robot_hand_length(hand, corr))
    tips_h = target[:, [4, 8, 12, 16, 20]].double().numpy()  # (N, 5, 3)
    cfg = RetargetingConfig.from_dict(
        {
            "type": "position",
            "urdf_path": str(urdf),
            "target_link_names": TIPS,
            "target_link_human_indices": np.array([4, 8, 12, 16, 20]),
            "add_dummy_free_joint": True,
            "low_pass_alpha": 1,
        }
    )
    retargeting = cfg.build()
    t0, c0 = time.perf_counter(), time.process_time()
    qpos = [retargeting.retarget(tips_h[i]) for i in range(tips_h.shape[0])]
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    robot = retargeting.optimizer.robot
    link_ids = [robot.get_link_index(n) for n in TIPS]
    errs = []
    for i, q in enumerate(qpos):
        robot.compute_forward_kinematics(q)
        p = np.stack([robot.get_link_pose(k)[:3, 3] for k in link_ids])
        errs.append(np.linalg.norm(p - tips_h[i], axis=1).mean())
    err = np.array(errs) * 1000.0
    import dex_retargeting

    return {
        "version": getattr(dex_retargeting, "__version__", "?"),
        "n": int(tips_h.shape[0]),
        "fingertip_err_mm": round(float(err.mean()), 3),
        "fingertip_err_p95_mm": round(float(np.quantile(err, 0.95)), 3),
        "frames_per_second": round(tips_h.shape[0] / seconds, 1),
        "seconds": round(seconds, 4),
        "cpu_seconds": round(cpu, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (set OMP_NUM_THREADS alike)")
    parser.add_argument("--repeats", type=int, default=REPEATS, help="alternating runs of each method")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    root = find_assets_dir()
    if root is None:
        emit("retarget", {"skipped": "development assets not found ($SYNMANDEX_ASSETS or ../shared/assets)"})
        return
    frames = load_keypoints(root / "human" / "human_joint_right.npy")
    urdf = root / "xhand" / "xhand_right.urdf"
    results: dict[str, Any] = {"load_average": os.getloadavg(), "threads": args.threads}
    runs_ours, runs_dex = [], []
    for _ in range(args.repeats):  # alternate, so that load swings hit both methods alike
        runs_ours.append(ours(frames))
        runs_dex.append(dex_retargeting(frames, urdf))
    results["ours"] = min(runs_ours, key=lambda r: r["seconds"])
    results["ours"]["frames_per_second_all"] = [r["frames_per_second"] for r in runs_ours]
    if "error" in runs_dex[0]:
        results["dex_retargeting"] = runs_dex[0]
    else:
        results["dex_retargeting"] = min(runs_dex, key=lambda r: r["seconds"])
        results["dex_retargeting"]["frames_per_second_all"] = [r["frames_per_second"] for r in runs_dex]
        o, d = results["ours"], results["dex_retargeting"]
        results["speedup"] = round(o["frames_per_second"] / d["frames_per_second"], 2)
        results["speedup_cpu"] = round(d["cpu_seconds"] / o["cpu_seconds"], 2)
        results["speedup_with_diagnostics"] = round(
            o["frames_per_second_with_diagnostics"] / d["frames_per_second"], 2
        )
    results["load_average_end"] = os.getloadavg()
    emit("retarget", results)


if __name__ == "__main__":
    main()
