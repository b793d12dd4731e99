"""numba's on-disk cache of the fused kernels hits in a second process (no recompilation)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

# one hand FK + self-collision query and one IK evaluation, each through the numba kernels
SCRIPT = """
import torch
from synmandex.arm import ArmHand, ArmPlacement, IKConfig, SceneGeometry, build_ik_problem
from synmandex.arm.ik_records import _expand
from synmandex.arm.ik_residuals import _evaluate
arm = ArmHand(ArmPlacement(), 0.714)
q = torch.zeros(4, 6, dtype=torch.float64)
T = arm.wrist_pose(q)
qh = arm.hand.q_open[None].expand(4, -1).clone()
tg = build_ik_problem([arm], [T], [qh], SceneGeometry(0.0), IKConfig()).targets[0]
x = torch.cat([q, torch.zeros(4, 12, dtype=q.dtype)], 1)
_evaluate(arm, _expand(tg, 1), SceneGeometry(0.0), IKConfig(), x)
arm.hand.self_collision_distance(arm.hand.forward_kinematics(qh.float()))
"""


@pytest.mark.slow
def test_kernels_load_from_the_cache_in_a_new_process(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), NUMBA_DEBUG_CACHE="1", OMP_NUM_THREADS="1")
    runs = [
        subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
        for _ in range(2)
    ]
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
    first, second = runs[0].stdout + runs[0].stderr, runs[1].stdout + runs[1].stderr
    assert "data saved" in first  # compiled into the fresh cache
    assert "data loaded" in second
    saved = [line for line in second.splitlines() if "data saved" in line]
    assert not saved, f"kernels recompiled in a second process: {saved[:3]}"
