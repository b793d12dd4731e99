"""The two arms of GeoRT-IK together (:mod:`synmandex.arm.ik`, steps 4 and 6 of its
docstring): the capsules the arm-arm checks see, the smallest distance between the arms for
seed pairs, the choice of one seed pair per candidate and the arm-arm collision residual.

:func:`_arm_arm_capsules` poses the arm capsules beyond the shoulder and the palm's;
:func:`_pair_clearance` measures seed pairs (numba on float64 CPU, else torch);
:func:`_pick_pairs` is the exact argmin over pairs of the score plus the clearance penalty;
:func:`_arm_arm_terms` is the residual and Jacobian that the joint refinement of a clashing
pair (:func:`synmandex.arm.ik_solver._refine_pairs`) adds to both arms' objectives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from synmandex.arm import fused
from synmandex.arm.config import IKConfig
from synmandex.arm.ik_records import ArmTargets
from synmandex.arm.ik_residuals import _np, _point_jac
from synmandex.arm.robot import ArmHand
from synmandex.hands.collision import capsule_capsule_distance, segment_segment_closest


def _arm_arm_capsules(
    arm: ArmHand, tg: ArmTargets, x: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The capsules of the arm-arm checks (arm capsules beyond the shoulder and the palm's) at
    states ``x (B, S, n)``: endpoints (B, S, C, 3) x 2 and radii (C,)."""
    B, S, _ = x.shape
    fk = arm.forward_kinematics(x.reshape(B * S, -1)[:, :6])
    caps = arm.arm_capsules(fk.arm)
    sel = arm.table_capsules.to(x.device)
    T = fk.T_world_wrist.reshape(B, S, 4, 4)
    R, p = T[:, :, None, :3, :3], T[:, :, None, :3, 3]
    pa = (R @ tg.palm_a[:, None, :, :, None])[..., 0] + p  # (B, S, Cp, 3)
    pb = (R @ tg.palm_b[:, None, :, :, None])[..., 0] + p
    a = torch.cat([caps.a[:, sel].reshape(B, S, -1, 3), pa], 2)  # (B, S, C, 3)
    b = torch.cat([caps.b[:, sel].reshape(B, S, -1, 3), pb], 2)
    return a, b, torch.cat([caps.radius[sel], tg.palm_r])


_Caps = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def _pair_clearance(
    c0: _Caps, c1: _Caps, i0: torch.Tensor, i1: torch.Tensor, kernels: str = "auto"
) -> torch.Tensor:
    """(B, K) smallest distance between the arms for the seed pairs ``(i0, i1)`` (B, K) each,
    from :func:`_arm_arm_capsules` of each arm; ``kernels`` as ``IKConfig.kernels`` (float64
    CPU capsules go through :func:`synmandex.arm.fused.kernels`' ``pair_clearance``)."""
    (a0, b0, r0), (a1, b1, r1) = c0, c1
    if (
        kernels == "auto"
        and a0.device.type == "cpu"
        and a0.dtype == torch.float64
        and not a0.requires_grad
        and fused.available()
    ):
        out = np.empty(tuple(i0.shape))
        fused.kernels()[2](_np(a0), _np(b0), _np(r0), _np(a1), _np(b1), _np(r1), _np(i0), _np(i1), out)
        return torch.from_numpy(out)
    rows = torch.arange(i0.shape[0], device=i0.device)[:, None]
    A0, B0, A1, B1 = a0[rows, i0], b0[rows, i0], a1[rows, i1], b1[rows, i1]  # (B, K, C, 3)
    d = capsule_capsule_distance(
        A0[:, :, :, None], B0[:, :, :, None], r0[:, None], A1[:, :, None], B1[:, :, None], r1[None, :]
    )  # (B, K, C0, C1)
    return d.amin((-1, -2))


def _pick_pairs(
    score: torch.Tensor, c0: _Caps, c1: _Caps, S1: int, tol: float, kernels: str = "auto"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per candidate the seed pair of lowest ``score + 1e3 [clearance < -tol]`` (flat index into
    (S0, S1)) and its clearance, from ``score (B, S0 S1)`` without the clearance term.

    Exactly the argmin over every pair, without measuring every pair: pairs are visited in
    order of ``score`` (stable, so ties go to the lower index as in ``argmin``), in blocks of
    1, 4, 16, ... columns, and a candidate is closed once a block holds a clear pair (every
    later pair scores at least as much).
    """
    B, M = score.shape
    order = torch.argsort(score, dim=1, stable=True)
    best = torch.full((B,), math.inf, dtype=score.dtype, device=score.device)
    best_idx = torch.zeros(B, dtype=torch.long, device=score.device)
    best_d = torch.full((B,), math.nan, dtype=score.dtype, device=score.device)
    open_ = torch.ones(B, dtype=torch.bool, device=score.device)
    start, width = 0, 1
    while start < M and bool(open_.any()):
        rows = torch.nonzero(open_)[:, 0]
        cols = order[rows, start : start + width]  # (R, k)
        sub0 = (c0[0][rows], c0[1][rows], c0[2])
        sub1 = (c1[0][rows], c1[1][rows], c1[2])
        d = _pair_clearance(sub0, sub1, cols // S1, cols % S1, kernels)  # (R, k)
        final = score[rows[:, None], cols] + (d < -tol) * 1e3
        k = final.argmin(1)
        ar = torch.arange(rows.shape[0], device=score.device)
        f = final[ar, k]
        upd = f < best[rows]
        best[rows[upd]] = f[upd]
        best_idx[rows[upd]] = cols[ar, k][upd]
        best_d[rows[upd]] = d[ar, k][upd]
        open_[rows[(d >= -tol).any(1)]] = False
        start += width
        width *= 4
    return best_idx, best_d


def _arm_arm_terms(
    arms: Sequence[ArmHand], targets: Sequence[ArmTargets], xs: Sequence[torch.Tensor], cfg: IKConfig
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The arm-arm collision residual ``sqrt(lambda_coll) relu(arm_arm_margin - d)`` over every pair of
    the two arms' capsules (those of :func:`_arm_arm_capsules`) at states ``xs[h] (P, n_h)``,
    its Jacobian (P, K, n_0 + n_1) and the smallest distance (P,).

    ``d = |c_0 - c_1| - r_0 - r_1`` with ``c_h`` the capsules' closest points; its gradient is
    ``u^T dc_0/dq - u^T dc_1/dq`` with ``u`` the unit vector from ``c_1`` to ``c_0`` (the closest
    points' own motion along the segments does not change d to first order); points on arm
    body k move with joints 1..k, palm points with all six. Hand-joint columns are zero."""
    P = xs[0].shape[0]
    per = []
    for arm, tg, x in zip(arms, targets, xs, strict=True):
        fk = arm.forward_kinematics(x[:, :6])
        a, b, r = _arm_arm_capsules(arm, tg, x[:, None])
        sel = arm.table_capsules.to(x.device)
        body = torch.cat(
            [arm.capsule_body.to(x.device)[sel], torch.full_like(tg.palm_r, 6, dtype=torch.long)]
        )
        mask = (torch.arange(1, 7, device=x.device)[None] <= body[:, None]).to(x.dtype)  # (C, 6)
        z = fk.arm.T_world_body[:, 1:, :3, 2]  # (P, 6, 3)
        o = fk.arm.T_world_body[:, 1:, :3, 3]
        per.append((a[:, 0], b[:, 0], r, z, o, mask))
    (a0, b0, r0, z0, o0, m0), (a1, b1, r1, z1, o1, m1) = per
    C0, C1 = a0.shape[1], a1.shape[1]
    A0, B0 = a0[:, :, None], b0[:, :, None]  # (P, C0, 1, 3)
    A1, B1 = a1[:, None], b1[:, None]  # (P, 1, C1, 3)
    s, t = segment_segment_closest(A0, B0, A1, B1)  # (P, C0, C1)
    c0 = A0 + s[..., None] * (B0 - A0)  # (P, C0, C1, 3)
    c1 = A1 + t[..., None] * (B1 - A1)
    diff = (c0 - c1).reshape(P, C0 * C1, 3)
    dist = torch.sqrt((diff * diff).sum(-1) + 1e-18)  # (P, K)
    u = diff / dist[..., None]
    d = dist - (r0[:, None] + r1[None, :]).reshape(-1)  # (P, K)
    J0 = _point_jac(z0, o0, c0.reshape(P, -1, 3), m0.repeat_interleave(C1, 0))  # (P, K, 3, 6)
    J1 = _point_jac(z1, o1, c1.reshape(P, -1, 3), m1.repeat(C0, 1))
    dd0 = torch.einsum("pkc,pkcj->pkj", u, J0)  # (P, K, 6)
    dd1 = -torch.einsum("pkc,pkcj->pkj", u, J1)
    wc = math.sqrt(cfg.lambda_coll)
    m = cfg.arm_arm_margin
    act = (m - d > 0).to(d.dtype)[..., None]
    n0, n1 = xs[0].shape[1], xs[1].shape[1]
    K = d.shape[1]
    J = torch.cat([-wc * act * dd0, d.new_zeros(P, K, n0 - 6), -wc * act * dd1, d.new_zeros(P, K, n1 - 6)], 2)
    return wc * torch.relu(m - d), J, d.min(1).values
