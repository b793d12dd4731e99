"""Balanced squeezes of grounded candidates (``DeriveConfig.squeeze_rule = "balanced"``)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from synmandex.grasp.config import GraspConfig
from synmandex.grasp.problem import build_grasp_problem
from synmandex.grasp.wrench import balanced_contact_forces
from synmandex.hands import HandModel, get_hand
from synmandex.objects import prepare
from synmandex.pipeline.config import GenerateConfig
from synmandex.pipeline.funnel import arm_pregrasps, balanced_squeezes, derived_hand_grasps
from synmandex.sim.config import DeriveConfig


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [a for a in range(3) if a != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _two_hand_case(B: int, seed: int = 3) -> tuple[Any, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Two hands near the box's centre (random joints and wrists, object frame) touching it
    with their palm, thumb, index and middle fingertips (normals outward from the centre of
    mass): the problem, wrists (B, 2, 4, 4), joints (B, 2, J) and the contact arrays."""
    obj = prepare("box")
    hands = (get_hand("xhand_right"), get_hand("xhand_left"))
    problem = build_grasp_problem(hands, obj, GraspConfig())
    com = problem.com.double().numpy()
    H = 2
    J = hands[0].num_joints
    rng = np.random.default_rng(seed)
    q = np.stack(
        [
            np.stack(
                [(0.5 * (h.lower + h.upper)).double().numpy() + 0.05 * rng.normal(size=J) for h in hands]
            )
            for _ in range(B)
        ]
    )  # (B, H, J)
    T = np.tile(np.eye(4), (B, H, 1, 1))
    for b in range(B):
        for h in range(H):
            T[b, h, :3, :3] = _rot(2, 0.7 * b + 2.0 * h) @ _rot(0, 0.3 * h)
            T[b, h, :3, 3] = com + rng.normal(scale=0.05, size=3)
    Rmax = max(int(r.link_index.shape[0]) for r in problem.regions)
    on = np.zeros((B, H, Rmax), bool)
    pts = np.zeros((B, H, Rmax, 3))
    nrm = np.zeros((B, H, Rmax, 3))
    for h, (hand, reg) in enumerate(zip(hands, problem.regions, strict=True)):
        links = reg.link_index.numpy()
        names = reg.names
        use = [
            i for i, n in enumerate(names) if n in ("palm", "thumb_distal", "index_distal", "middle_distal")
        ]
        T_link = hand.forward_kinematics(torch.as_tensor(q[:, h]), None, limits="ignore").T_world_link.numpy()
        for b in range(B):
            for i in use:
                p_w = T_link[b, links[i], :3, 3]
                p_o = T[b, h, :3, :3] @ p_w + T[b, h, :3, 3]
                on[b, h, i], pts[b, h, i] = True, p_o
                nrm[b, h, i] = (p_o - com) / np.linalg.norm(p_o - com)  # outward from the COM
    return problem, T, q, {"contact_links": on, "contact_points": pts, "contact_normals": nrm}


def test_two_hands_press_one_balanced_force_set() -> None:
    """Two hands' fingertip and palm contacts around the box: each hand's squeeze offsets are
    its joint torques sum_k J_k^T f_k (Jacobians by autograd through the hand's kinematics,
    forces moved from the object to the wrist frame), for one set of forces that balances
    across both hands, with one scale: the largest offset over both hands is the peak."""
    B, H = 2, 2
    problem, T, q, contacts = _two_hand_case(B)
    hands, com, J = problem.hands, problem.com.double().numpy(), problem.hands[0].num_joints
    on, pts, nrm = contacts["contact_links"], contacts["contact_points"], contacts["contact_normals"]
    rows = np.arange(B)
    dc = DeriveConfig(method="contact", squeeze_rule="balanced", balanced_peak_rad=0.05)
    q_sq, ok = balanced_squeezes(problem, T, q, contacts, rows, dc)
    assert ok.all()
    # Independent: the same forces (the kernel, tested on its own), autograd Jacobians.
    R = [int(r.link_index.shape[0]) for r in problem.regions]
    cat = lambda a: np.concatenate([a[:, h, : R[h]] for h in range(H)], axis=1)  # noqa: E731
    moving = np.concatenate([np.array([n != "palm" for n in r.names], int) for r in problem.regions])
    act = np.where(cat(on), moving[None], -1)
    f = balanced_contact_forces(cat(pts) - com, -cat(nrm), act, problem.radius).forces  # (B, K, 3)
    taus = []
    for h, hand in enumerate(hands):
        off = sum(R[:h])
        tau = np.zeros((B, J))
        for b in range(B):
            for i in np.flatnonzero(on[b, h, : R[h]]):
                lk = int(problem.regions[h].link_index[i])
                Tl = hand.forward_kinematics(
                    torch.as_tensor(q[b, h])[None], None, limits="ignore"
                ).T_world_link[0, lk]
                p_link = (
                    Tl[:3, :3].T
                    @ (torch.as_tensor(T[b, h, :3, :3].T @ (pts[b, h, i] - T[b, h, :3, 3])) - Tl[:3, 3])
                ).numpy()

                def point(
                    qq: torch.Tensor, lk: int = lk, p_link: np.ndarray = p_link, hand: HandModel = hand
                ) -> torch.Tensor:
                    Tq = hand.forward_kinematics(qq[None], None, limits="ignore").T_world_link[0, lk]
                    return Tq[:3, :3] @ torch.as_tensor(p_link) + Tq[:3, 3]

                Jk = torch.autograd.functional.jacobian(point, torch.as_tensor(q[b, h])).numpy()  # (3, J)
                tau[b] += Jk.T @ (T[b, h, :3, :3].T @ f[b, off + i])
        taus.append(tau)
    peak = np.maximum(np.abs(taus[0]).max(1), np.abs(taus[1]).max(1))  # (B,)
    for h in range(H):
        expect = q[:, h] + (0.05 / peak)[:, None] * taus[h]
        assert np.allclose(q_sq[h], expect, atol=1e-6), h
    top = np.maximum(np.abs(q_sq[0] - q[:, 0]).max(1), np.abs(q_sq[1] - q[:, 1]).max(1))
    assert np.allclose(top, 0.05)


def test_arm_approach_joints_start_clear_of_both_hands() -> None:
    """The arms' approach joints (``arm_pregrasps``, from the floating check's contact-rule
    pre-grasps): where those swing links of one hand into each other or into the other hand
    beyond their overlap at the grasp, they are pulled back until they do not (the capsule
    distances of both hands, checked here); the others, and all of them with
    ``pregrasp_overlap_tol_m = None``, are the contact rule's."""
    B = 8
    problem, T, q, contacts = _two_hand_case(B, seed=5)
    rows = np.arange(B)
    cfg = GenerateConfig()
    dc = cfg.sim.derive
    grasps = derived_hand_grasps(problem, np.eye(4), T, q, contacts, rows, cfg)
    q_raw = np.stack([np.stack([g.q_pregrasp for g in hg]) for hg in grasps])  # (B, 2, J)
    q_arm = arm_pregrasps(problem.hands, T, q, q_raw, None, dc)
    off = dataclasses.replace(dc, pregrasp_overlap_tol_m=None)
    np.testing.assert_array_equal(arm_pregrasps(problem.hands, T, q, q_raw, None, off), q_raw)
    hands = problem.hands

    def pairs(qq: np.ndarray) -> np.ndarray:  # (B, P) every self and hand-hand pair distance
        f = [
            hand.forward_kinematics(torch.as_tensor(qq[:, h]), torch.as_tensor(T[:, h]), limits="ignore")
            for h, hand in enumerate(hands)
        ]
        d = [hand.self_collision_distance(fk) for hand, fk in zip(hands, f, strict=True)]
        d.append(hands[0].hand_hand_distance(f[0], hands[1], f[1]).flatten(1))
        return torch.cat(d, dim=1).numpy()

    at_grasp, d_arm, d_raw = pairs(q), pairs(q_arm), pairs(q_raw)
    tol = 0.001
    assert dc.pregrasp_overlap_tol_m == tol
    assert (d_arm >= np.minimum(at_grasp, 0.0) - tol - 1e-9).all()
    worse = (d_raw < np.minimum(at_grasp, 0.0) - tol).any(axis=1)  # (B,) rows to pull back
    assert worse.any()
    np.testing.assert_allclose(q_arm[~worse], q_raw[~worse])
