"""Mount capsules: the arm links that move with the wrist, kept clear by the grasp energy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synmandex.arm.config import default_layout
from synmandex.arm.robot import build_arms
from synmandex.errors import ConfigError
from synmandex.geometry import make_transform
from synmandex.grasp.config import GraspConfig, OptimizerConfig
from synmandex.grasp.objective import evaluate_energy
from synmandex.grasp.problem import MountCapsules, TablePlane, build_grasp_problem
from synmandex.grasp.state import GraspState, HandState, state_from_poses
from synmandex.hands.collision import capsules_signed_distance_np, sample_capsule_surface

from .fd import assert_translation_gradient

CFG = GraspConfig(dtype="float64", optimizer=OptimizerConfig(iterations=10))


def test_mount_capsules_contain_the_wrist_links_over_random_arm_joints() -> None:
    """The UR5e's last two links (FK, random joints) lie inside the mount capsules posed at
    the wrist: the envelope over joint 6 really contains the swept wrist-2 link."""
    arm = build_arms(default_layout("right"))[0]
    mount = arm.mount_capsules()
    q = torch.rand(64, 6, generator=torch.Generator().manual_seed(0), dtype=torch.float64) * 2 * np.pi - np.pi
    fk = arm.forward_kinematics(q)
    caps = arm.arm_capsules(fk.arm)
    T_wrist_world = torch.linalg.inv(fk.T_world_wrist)  # (B, 4, 4)
    ma, mb, mr = (np.asarray(v, dtype=np.float64) for v in (mount.a, mount.b, mount.radius))
    body = arm.capsule_body.numpy()
    worst = -np.inf
    for c in np.flatnonzero(body >= 5):
        for k in range(q.shape[0]):
            a = (T_wrist_world[k, :3, :3] @ caps.a[k, c] + T_wrist_world[k, :3, 3]).numpy()
            b = (T_wrist_world[k, :3, :3] @ caps.b[k, c] + T_wrist_world[k, :3, 3]).numpy()
            pts, _ = sample_capsule_surface(a, b, float(caps.radius[c]), 200, np.random.default_rng(k))
            worst = max(worst, float(capsules_signed_distance_np(pts, ma, mb, mr).min(1).max()))
    assert worst < 1e-9  # every surface point inside the union of the mount capsules
    # tight where it can be: the wrist-3 capsule is reproduced exactly
    assert float(caps.radius[np.flatnonzero(body == 6)[0]]) == pytest.approx(min(mount.radius))


def test_mount_capsules_validate() -> None:
    with pytest.raises(ConfigError, match="radii"):
        MountCapsules(((0.0, 0.0, 0.0),), ((0.0, 0.0, 0.1),), (-0.01,))
    with pytest.raises(ConfigError, match="M >= 1"):
        MountCapsules((), (), ())
    with pytest.raises(ConfigError, match="finite"):
        MountCapsules(((0.0, 0.0, float("nan")),), ((0.0, 0.0, 0.1),), (0.01,))


def _pair_state(p, xhand, xhand_left, gap: float) -> GraspState:  # type: ignore[no-untyped-def]
    """Two open hands, fingers down, wrists ``gap`` apart along x, 30 cm above the object."""
    R = torch.eye(3, dtype=torch.float64)  # wrist +z (the forearm) up
    T0 = make_transform(R, torch.tensor([0.0, 0.0, 0.3], dtype=torch.float64))
    T1 = make_transform(R, torch.tensor([gap, 0.0, 0.3], dtype=torch.float64))
    return state_from_poses(
        p, [T0[None], T1[None]], [xhand.q_open[None].clone(), xhand_left.q_open[None].clone()]
    )


def test_mounts_add_hand_hand_energy_only_where_the_wrist_links_meet(apple, xhand, xhand_left) -> None:  # type: ignore[no-untyped-def]
    arms = {a.hand.name: a for a in build_arms(default_layout("bimanual"))}
    mounts = [arms[h.name].mount_capsules() for h in (xhand, xhand_left)]
    plain = build_grasp_problem([xhand, xhand_left], apple, CFG)
    mounted = build_grasp_problem([xhand, xhand_left], apple, CFG, mounts=mounts)
    # hands 12 cm apart: the hands do not touch, but their 8 cm wrist links overlap
    s = _pair_state(plain, xhand, xhand_left, 0.12)
    e_plain, e_mount = evaluate_energy(plain, s, s), evaluate_energy(mounted, s, s)
    assert e_mount.total.item() > e_plain.total.item()
    # far apart: the same energy to rounding
    s = _pair_state(plain, xhand, xhand_left, 0.6)
    torch.testing.assert_close(evaluate_energy(mounted, s, s).total, evaluate_energy(plain, s, s).total)


def test_mount_below_the_table_costs_energy_and_has_the_right_gradient(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    arm = build_arms(default_layout("right"))[0]
    table = TablePlane((0.0, 0.0, 1.0), -0.05)
    mounted = build_grasp_problem([xhand], apple, CFG, table=table, mounts=[arm.mount_capsules()])
    plain = build_grasp_problem([xhand], apple, CFG, table=table)
    # palm sideways, forearm pointing down through the table top: wrist links under the table
    R = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]], dtype=torch.float64)
    T = make_transform(R, torch.tensor([0.25, 0.0, 0.05], dtype=torch.float64))
    s = state_from_poses(plain, [T[None]], [xhand.q_open[None].clone()])
    assert evaluate_energy(mounted, s, s).table.item() > evaluate_energy(plain, s, s).table.item()
    hs = s.hands[0]
    t = hs.t_object_wrist.clone().requires_grad_(True)

    def total(tt: torch.Tensor, term: str = "total") -> torch.Tensor:
        st = GraspState((HandState(tt, hs.rot6d_object_wrist, hs.q, hs.active_regions),))
        return getattr(evaluate_energy(mounted, st, s), term).sum()

    assert_translation_gradient(total, t)
    (g_table,) = torch.autograd.grad(total(t, "table"), t)
    assert g_table[0, 2].item() < 0  # raising the wrist lowers the table term


def test_mounts_need_one_entry_per_hand(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    arm = build_arms(default_layout("right"))[0]
    with pytest.raises(ConfigError, match="one entry per hand"):
        build_grasp_problem([xhand], apple, CFG, mounts=[arm.mount_capsules()] * 2)
