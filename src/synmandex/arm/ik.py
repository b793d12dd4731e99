"""GeoRT-IK: batched arm-hand inverse kinematics over candidates and seeds (paper eq. geort_ik).

Build apart from solve (STYLE.md point 9): :func:`build_ik_problem` fixes the targets (wrist
poses, grasp joints, the grasp's keypoints) and the scene (table height, object SDF), and
precomputes per candidate the hand's keypoints and capsules in the wrist frame at the grasp
joints together with the keypoints' Jacobian in the hand joints (forward differences), so
the hand enters the solver as a first-order model around the grasp: the hand-joint offsets
are small (``hand_delta_max``). :func:`solve_ik` then runs damped Gauss-Newton
(Levenberg-Marquardt with a per-problem damping) on every (candidate, seed) pair at once:

1. seeds: the eight closed-form branches of the wrist target (where they exist) and
   ``random_seeds`` uniform draws within the joint limits (``generator``);
2. residual ``r`` (per arm): wrist position, ``sqrt(lambda_rot)`` x wrist rotation log,
   ``sqrt(lambda_kpt / N)`` x keypoint offsets, ``sqrt(lambda_coll)`` x ``relu(margin - d)``
   for arm capsules (``collision_margin``) and hand capsules (``hand_table_margin``) vs the
   table and arm capsules vs the object SDF, and the
   regularisers; its Jacobian analytically (``z_k x (p - o_k)`` for points moved by joint k,
   ``-z_k`` for the rotation rows, exact at zero rotation error; SDF gradients), accumulated
   as ``J^T J`` and ``J^T r``;
3. step ``(J^T J + mu (I + diag J^T J)) dx = -J^T r``, accepted where the cost falls (``mu``
   shrinks) and refused elsewhere (``mu`` grows); joints are projected onto their limits;
   a problem stops once its projected step is below ``step_tol`` at small damping (converged)
   or its damping reaches 1e6 (stalled); with several seeds per candidate, the seeds that cost
   more than ``seed_prune_ratio`` times the candidate's converged valid seed stop too;
4. per candidate the valid seed of lowest cost is kept; with two arms every pair of seeds is
   scored and pairs whose arms come closer than ``-max_penetration_m`` (arm capsules plus the
   palm's) are penalised (:func:`_pick_pairs`: the exact argmin, visiting pairs in score order);
5. the kept solutions are evaluated exactly (full hand kinematics) for the reported residuals
   and the rejection thresholds of :class:`~synmandex.arm.config.IKConfig`;
6. arm-arm term (``arm_arm_objective``): a kept pair that is valid but for its arms
   overlapping is solved again jointly, both arms' objectives plus
   ``lambda_coll sum relu(arm_arm_margin - d_ij)^2`` over the two arms' capsule pairs
   (:func:`_arm_arm_terms`, :func:`_refine_pairs`); the result replaces the pair where valid.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import torch

from synmandex.arm import fused
from synmandex.arm.config import IKConfig
from synmandex.arm.ik_records import ArmIKResult as ArmIKResult
from synmandex.arm.ik_records import ArmTargets as ArmTargets
from synmandex.arm.ik_records import IKProblem as IKProblem
from synmandex.arm.ik_records import IKResult as IKResult
from synmandex.arm.ik_records import SceneGeometry as SceneGeometry
from synmandex.arm.ik_records import _expand, _rows
from synmandex.arm.ik_residuals import _Eval, _evaluate, _np, _point_jac, _rot, _rows_eval
from synmandex.arm.ik_residuals import tg_object_pose as tg_object_pose
from synmandex.arm.robot import ArmHand
from synmandex.errors import ConfigError, ShapeError
from synmandex.hands.collision import capsule_capsule_distance, segment_segment_closest

TABLE_HAND_CAPSULES = 8


def _hand_model_at(
    arm: ArmHand, q_hand: torch.Tensor, step: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Keypoints (B, N, 3), their Jacobian (B, N, 3, J) and capsules (B, C, 3) x 2 in the
    wrist frame at ``q_hand (B, J)``; forward differences over the J joints in one batch."""
    hand = arm.hand
    B, J = q_hand.shape
    eye = torch.eye(J, dtype=q_hand.dtype, device=q_hand.device) * step  # (J, J)
    q_all = torch.cat([q_hand, (q_hand[:, None, :] + eye[None]).reshape(B * J, J)])  # (B + B J, J)
    fk = hand.forward_kinematics(q_all, limits="ignore")
    kp = fk.keypoints  # (B + B J, N, 3)
    kp0 = kp[:B]  # (B, N, 3)
    jac = (kp[B:].reshape(B, J, -1, 3) - kp0[:, None]) / step  # (B, J, N, 3)
    caps = hand.capsules(type(fk)(fk.T_world_link[:B], kp0))
    return kp0, jac.permute(0, 2, 3, 1), caps.a, caps.b


def build_ik_problem(
    arms: Sequence[ArmHand],
    T_world_wrist: Sequence[torch.Tensor],
    q_hand: Sequence[torch.Tensor],
    scene: SceneGeometry,
    config: IKConfig | None = None,
) -> IKProblem:
    """Targets for one or two arms (in ``arms`` order) and the scene.

    Args:
        arms: the arms; ``T_world_wrist[h] (B, 4, 4)`` and ``q_hand[h] (B, J_h)`` their targets.
        scene: table height and optionally the object's SDF and ``T_world_object``.
        config: solver settings (default :class:`IKConfig`).
    """
    cfg = config or IKConfig()
    if not (len(arms) == len(T_world_wrist) == len(q_hand)) or not 1 <= len(arms) <= 2:
        raise ShapeError(
            f"need one target per arm (1 or 2 arms), got {len(arms)} arms, {len(T_world_wrist)} wrist "
            f"poses and {len(q_hand)} joint vectors"
        )
    B = int(T_world_wrist[0].shape[0])
    targets = []
    for arm, T, q in zip(arms, T_world_wrist, q_hand, strict=True):
        J = arm.hand.num_joints
        if T.shape != (B, 4, 4) or q.shape != (B, J):
            raise ShapeError(
                f"{arm.name}: wrist targets must be ({B}, 4, 4) and hand joints ({B}, {J}), "
                f"got {tuple(T.shape)} and {tuple(q.shape)}"
            )
        kp0, jac, ca, cb = _hand_model_at(arm, q, 1e-6)
        kp_world = (T[:, None, :3, :3] @ kp0[..., None])[..., 0] + T[:, None, :3, 3]  # (B, N, 3)
        r = arm.hand.capsule_geometry(q).radius  # (C,)
        palm_link = arm.hand.link_index(arm.hand.spec.palm_link)
        palm = torch.nonzero(arm.hand.capsule_link_index == palm_link)[:, 0]
        # the table term sees the hand capsules that are lowest at the wrist target
        z = torch.minimum(_rot(T, ca)[..., 2], _rot(T, cb)[..., 2]) - r  # (B, C)
        low = z.argsort(dim=1)[:, : min(TABLE_HAND_CAPSULES, r.shape[0])]  # (B, K)
        rows = torch.arange(B, device=T.device)[:, None]
        targets.append(
            ArmTargets(
                T,
                q,
                kp_world,
                kp0,
                jac,
                ca[rows, low],
                cb[rows, low],
                r[low],
                ca[:, palm],
                cb[:, palm],
                r[palm],
            )
        )
    return IKProblem(tuple(arms), tuple(targets), scene, cfg)


def _project(arm: ArmHand, tg: ArmTargets, cfg: IKConfig, x: torch.Tensor) -> torch.Tensor:
    lo, hi = arm.limits(x)
    out = [torch.maximum(torch.minimum(x[:, :6], hi), lo)]
    if cfg.mode == "geort":
        q0 = tg.q_hand
        hb = arm.hand.joint_limits(x)
        d = x[:, 6:].clamp(-cfg.hand_delta_max, cfg.hand_delta_max)
        out.append(torch.maximum(torch.minimum(q0 + d, hb.upper), hb.lower) - q0)
    return torch.cat(out, 1)


def _seeds(
    arm: ArmHand, tg: ArmTargets, cfg: IKConfig, generator: torch.Generator | None, init: torch.Tensor | None
) -> torch.Tensor:
    """(B, S, 6) arm seeds: ``init`` (B, S0, 6) if given, the closed-form branches (invalid
    ones replaced by random draws) and ``random_seeds`` uniform draws."""
    T = tg.T_world_wrist
    B = T.shape[0]
    lo, hi = arm.limits(T)
    out = [] if init is None else [init.to(T)]
    if cfg.analytic_seeds:
        ana = arm.analytic_ik(T)
        rnd = lo + torch.rand(B, 8, 6, generator=generator, dtype=T.dtype).to(T.device) * (hi - lo)
        out.append(torch.where(ana.valid[..., None], ana.q, rnd))
    if cfg.random_seeds:
        u = torch.rand(B, cfg.random_seeds, 6, generator=generator, dtype=T.dtype).to(T.device)
        out.append(lo + u * (hi - lo))
    if not out:
        raise ConfigError("IK needs seeds: initial configurations, analytic_seeds or random_seeds > 0")
    return torch.cat(out, 1)


def _solve_arm(
    arm: ArmHand,
    tg: ArmTargets,
    scene: SceneGeometry,
    cfg: IKConfig,
    generator: torch.Generator | None,
    init: torch.Tensor | None,
) -> tuple[torch.Tensor, _Eval]:
    """Levenberg-Marquardt on every (candidate, seed); returns x (B, S, n) and its evaluation."""
    seeds = _seeds(arm, tg, cfg, generator, init)  # (B, S, 6)
    B, S, _ = seeds.shape
    n_hand = arm.hand.num_joints if cfg.mode == "geort" else 0
    n = 6 + n_hand
    tgP = _expand(tg, S)
    if scene.T_world_object is not None and scene.T_world_object.ndim == 3:
        scene = dataclasses.replace(scene, T_world_object=scene.T_world_object.repeat_interleave(S, 0))
    x = torch.cat([seeds.reshape(B * S, 6), seeds.new_zeros(B * S, n_hand)], 1)  # (P, n)
    P = x.shape[0]
    x = _project(arm, tgP, cfg, x)
    ev = _evaluate(arm, tgP, scene, cfg, x)
    cost = (ev.residual**2).sum(1)  # (P,)
    mu = torch.full((P,), cfg.damping, dtype=x.dtype, device=x.device)
    eye = torch.eye(n, dtype=x.dtype, device=x.device)
    active = torch.arange(P, device=x.device)  # problems still moving
    per_row = scene.T_world_object is not None and scene.T_world_object.ndim == 3
    geort = cfg.mode == "geort"
    prune = S > 1 and math.isfinite(cfg.seed_prune_ratio)
    # per candidate the cost of its best seed that converged and passes the seed checks
    c_ref = torch.full((B,), math.inf, dtype=x.dtype, device=x.device)
    for _ in range(cfg.iterations):
        tgA = _rows(tgP, active)
        sceneA = dataclasses.replace(scene, T_world_object=scene.T_world_object[active]) if per_row else scene  # type: ignore[index]
        JtJ, g, muA = ev.JtJ[active], ev.Jtr[active], mu[active]  # (A, n, n), (A, n), (A,)
        Am = JtJ + muA[:, None, None] * (eye + torch.diag_embed(torch.diagonal(JtJ, dim1=1, dim2=2)))
        step = torch.linalg.solve(Am, -g[..., None])[..., 0]  # (A, n)
        x_new = _project(arm, tgA, cfg, x[active] + step)
        moved = (x_new - x[active]).abs().amax(1)  # the step after projection onto the limits
        ev_new = _evaluate(arm, tgA, sceneA, cfg, x_new)
        cost_new = (ev_new.residual**2).sum(1)
        better = cost_new < cost[active]
        keep = active[better]
        x[keep] = x_new[better]
        for f in dataclasses.fields(ev):  # in place (astuple would copy)
            getattr(ev, f.name)[keep] = getattr(ev_new, f.name)[better]
        cost[keep] = cost_new[better]
        mu_new = torch.where(better, muA * 0.3, muA * 10.0).clamp(1e-9, 1e6)
        mu[active] = mu_new
        # done: a tiny step at small damping (converged) or the damping at its cap (stalled)
        converged = (moved < cfg.step_tol) & (mu_new <= 1e-2)
        done = converged | (mu_new >= 1e6)
        if prune:
            # seeds of a candidate whose converged valid seed costs ``seed_prune_ratio`` times
            # less stop here (their state so far is kept): they are not going to be picked
            conv = active[converged]
            conv = conv[_seed_ok(_rows_eval(ev, conv), cfg, geort)]
            c_ref.scatter_reduce_(0, conv // S, cost[conv], "amin")
            done |= cost[active] > cfg.seed_prune_ratio * c_ref[active // S]
        active = active[~done]
        if active.numel() == 0:
            break
    return x.reshape(B, S, n), ev


def _seed_ok(ev: _Eval, cfg: IKConfig, geort: bool) -> torch.Tensor:
    ok = (ev.pos_err <= cfg.max_wrist_pos_m) & (ev.rot_err <= math.radians(cfg.max_wrist_rot_deg))
    if geort:
        ok &= ev.kpt_err <= cfg.max_keypoint_m
    return ok & (ev.table >= -cfg.max_penetration_m) & (ev.obj >= -cfg.max_penetration_m)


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


def _refine_pairs(problem: IKProblem, xs: Sequence[torch.Tensor], todo: torch.Tensor) -> list[torch.Tensor]:
    """Joint Levenberg-Marquardt of the two arms' kept solutions ``xs[h] (B, n_h)`` on both arms'
    objectives plus the arm-arm term of :func:`_arm_arm_terms`, for the candidates ``todo``
    (B,) bool; the others are returned unchanged."""
    cfg, (arm0, arm1) = problem.config, problem.arms
    tg0, tg1 = problem.targets
    idx = torch.nonzero(todo)[:, 0]
    out = [x.clone() for x in xs]
    if idx.numel() == 0:
        return out
    scene = problem.scene
    if scene.T_world_object is not None and scene.T_world_object.ndim == 3:
        scene = dataclasses.replace(scene, T_world_object=scene.T_world_object[idx])
    t0, t1 = _rows(tg0, idx), _rows(tg1, idx)
    n0 = xs[0].shape[1]
    x = torch.cat([xs[0][idx], xs[1][idx]], 1)  # (P, n)
    P, n = x.shape

    def evaluate(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        e0 = _evaluate(arm0, t0, scene, cfg, x[:, :n0])
        e1 = _evaluate(arm1, t1, scene, cfg, x[:, n0:])
        ra, Ja, _ = _arm_arm_terms(problem.arms, (t0, t1), (x[:, :n0], x[:, n0:]), cfg)
        JtJ = Ja.transpose(1, 2) @ Ja
        JtJ[:, :n0, :n0] += e0.JtJ
        JtJ[:, n0:, n0:] += e1.JtJ
        Jtr = (Ja.transpose(1, 2) @ ra[..., None])[..., 0] + torch.cat([e0.Jtr, e1.Jtr], 1)
        cost = (e0.residual**2).sum(1) + (e1.residual**2).sum(1) + (ra**2).sum(1)
        return JtJ, Jtr, cost

    JtJ, Jtr, cost = evaluate(x)
    mu = torch.full((P,), cfg.damping, dtype=x.dtype, device=x.device)
    eye = torch.eye(n, dtype=x.dtype, device=x.device)
    for _ in range(cfg.iterations):
        Am = JtJ + mu[:, None, None] * (eye + torch.diag_embed(torch.diagonal(JtJ, dim1=1, dim2=2)))
        step = torch.linalg.solve(Am, -Jtr[..., None])[..., 0]
        x_new = x + step
        x_new = torch.cat([_project(arm0, t0, cfg, x_new[:, :n0]), _project(arm1, t1, cfg, x_new[:, n0:])], 1)
        JtJ_n, Jtr_n, cost_n = evaluate(x_new)
        better = cost_n < cost
        x = torch.where(better[:, None], x_new, x)
        JtJ = torch.where(better[:, None, None], JtJ_n, JtJ)
        Jtr = torch.where(better[:, None], Jtr_n, Jtr)
        cost = torch.where(better, cost_n, cost)
        mu = torch.where(better, mu * 0.3, mu * 10.0).clamp(1e-9, 1e6)
        if bool(((step.abs().amax(1) < cfg.step_tol) | (mu >= 1e6)).all()):
            break
    out[0][idx] = x[:, :n0]
    out[1][idx] = x[:, n0:]
    return out


def _exact(arm: ArmHand, tg: ArmTargets, scene: SceneGeometry, cfg: IKConfig, x: torch.Tensor) -> ArmIKResult:
    """Residuals of the kept solutions ``x (B, n)`` with the full hand kinematics."""
    geort = cfg.mode == "geort"
    q_hand = tg.q_hand + (x[:, 6:] if geort else 0.0)
    fk = arm.forward_kinematics(x[:, :6], q_hand)
    assert fk.hand is not None
    ev = _evaluate(arm, tg, scene, cfg, x)
    kpt = (fk.hand.keypoints - tg.keypoints).norm(dim=-1).mean(1)  # (B,)
    hcaps = arm.hand.capsules(fk.hand)
    hand_table = (
        (torch.minimum(hcaps.a[..., 2], hcaps.b[..., 2]) - hcaps.radius - scene.table_height).min(1).values
    )
    caps = arm.arm_capsules(fk.arm)
    sel = arm.table_capsules.to(x.device)
    arm_table = torch.minimum(caps.a[:, sel, 2], caps.b[:, sel, 2]) - caps.radius[sel] - scene.table_height
    table = torch.minimum(hand_table, arm_table.min(1).values)
    lo, hi = arm.limits(x)
    hb = arm.hand.joint_limits(x)
    slack = torch.cat(
        [
            torch.relu(lo - x[:, :6]),
            torch.relu(x[:, :6] - hi),
            torch.relu(hb.lower - q_hand),
            torch.relu(q_hand - hb.upper),
        ],
        1,
    ).amax(1)
    rot_deg = torch.rad2deg(ev.rot_err)
    reachable = (
        (ev.pos_err <= cfg.max_wrist_pos_m)
        & (rot_deg <= cfg.max_wrist_rot_deg)
        & (slack <= cfg.max_limit_slack)
    )
    if geort:
        reachable &= kpt <= cfg.max_keypoint_m
    free = (table >= -cfg.max_penetration_m) & (ev.obj >= -cfg.max_penetration_m)
    return ArmIKResult(x[:, :6], q_hand, ev.pos_err, rot_deg, kpt, table, ev.obj, slack, reachable, free)


def solve_ik(
    problem: IKProblem,
    generator: torch.Generator | None = None,
    init: Sequence[torch.Tensor] | None = None,
) -> IKResult:
    """Solve :class:`IKProblem` (module docstring); randomness only from ``generator``.

    ``init`` optionally gives extra seeds per arm, (B, S0, 6) each (e.g. the grasp's solution
    when solving the pre-grasp and lift poses, so the arm keeps its branch)."""
    import time

    t0 = time.perf_counter()
    cfg = problem.config
    geort = cfg.mode == "geort"
    xs, oks, costs = [], [], []
    inits = list(init) if init is not None else [None] * len(problem.arms)
    for arm, tg, x0 in zip(problem.arms, problem.targets, inits, strict=True):
        x, ev = _solve_arm(arm, tg, problem.scene, cfg, generator, x0)
        B, S, _ = x.shape
        xs.append(x)
        oks.append(_seed_ok(ev, cfg, geort).reshape(B, S))
        costs.append((ev.residual**2).sum(1).reshape(B, S))
    B = xs[0].shape[0]
    rows = torch.arange(B, device=xs[0].device)
    if len(xs) == 1:
        score = costs[0] + (~oks[0]) * 1e6  # (B, S)
        pick = [score.argmin(1)]
        clearance = torch.full((B,), math.inf, dtype=xs[0].dtype, device=xs[0].device)
    else:
        bad = (~oks[0])[:, :, None] * 1e6 + (~oks[1])[:, None, :] * 1e6
        score = costs[0][:, :, None] + costs[1][:, None, :] + bad  # (B, S0, S1)
        caps = [
            _arm_arm_capsules(a, tg, x) for a, tg, x in zip(problem.arms, problem.targets, xs, strict=True)
        ]
        S1 = xs[1].shape[1]
        flat, clearance = _pick_pairs(
            score.reshape(B, -1), caps[0], caps[1], S1, cfg.max_penetration_m, cfg.kernels
        )
        pick = [flat // S1, flat % S1]
    kept = [x[rows, k] for x, k in zip(xs, pick, strict=True)]
    results, valid = _judge(problem, kept, clearance)
    if len(xs) == 2 and cfg.arm_arm_objective and cfg.lambda_coll > 0:
        # the arms of a pair that is otherwise valid clash: solve both on the joint objective
        alone = (
            results[0].reachable
            & results[0].collision_free
            & results[1].reachable
            & results[1].collision_free
        )
        todo = alone & ~valid
        refined = _refine_pairs(problem, kept, todo)
        c0, c1 = (
            _arm_arm_capsules(a, t, x[:, None])
            for a, t, x in zip(problem.arms, problem.targets, refined, strict=True)
        )
        zero = torch.zeros(B, 1, dtype=torch.long, device=rows.device)
        clearance_r = _pair_clearance(c0, c1, zero, zero, cfg.kernels)[:, 0]
        results_r, valid_r = _judge(problem, refined, clearance_r)
        use = todo & valid_r  # the refined pair replaces a clashing one where it is valid
        results = tuple(_where(use, r1, r0) for r0, r1 in zip(results, results_r, strict=True))
        clearance = torch.where(use, clearance_r, clearance)
        valid = torch.where(use, valid_r, valid)
    return IKResult(results, clearance, valid, time.perf_counter() - t0)


def _judge(
    problem: IKProblem, xs: Sequence[torch.Tensor], clearance: torch.Tensor
) -> tuple[tuple[ArmIKResult, ...], torch.Tensor]:
    """Exact residuals of the kept solutions ``xs[h] (B, n_h)`` and the validity (B,)."""
    cfg = problem.config
    results = tuple(
        _exact(arm, tg, problem.scene, cfg, x)
        for arm, tg, x in zip(problem.arms, problem.targets, xs, strict=True)
    )
    valid = clearance >= -cfg.max_penetration_m
    for r in results:
        valid &= r.reachable & r.collision_free
    return results, valid


def _where(use: torch.Tensor, a: ArmIKResult, b: ArmIKResult) -> ArmIKResult:
    """Field by field: ``a``'s rows where ``use`` (B,), ``b``'s elsewhere."""
    out = {}
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        m = use.reshape(-1, *([1] * (va.ndim - 1)))
        out[f.name] = torch.where(m, va, vb)
    return ArmIKResult(**out)
