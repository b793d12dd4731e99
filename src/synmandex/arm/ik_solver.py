"""The Levenberg-Marquardt loops of GeoRT-IK and the exact check of their solutions
(:mod:`synmandex.arm.ik`, steps 1, 3, 5 and 6 of its docstring).

:func:`_seeds` draws one arm's seeds, :func:`_solve_arm` runs damped Gauss-Newton on every
(candidate, seed) of one arm over the residuals of :mod:`synmandex.arm.ik_residuals`
(joints projected onto their limits by :func:`_project`, seeds stopped by convergence,
stalling or pruning), :func:`_seed_ok` is the check a seed must pass to be kept;
:func:`_refine_pairs` solves a clashing pair of two arms again on both objectives plus the
arm-arm term of :mod:`synmandex.arm.ik_pairs`. :func:`_exact` and :func:`_judge` evaluate
the kept solutions with the full hand kinematics into
:class:`~synmandex.arm.ik_records.ArmIKResult` and the validity; :func:`_where` merges two
results row by row.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import torch

from synmandex.arm.config import IKConfig
from synmandex.arm.ik_pairs import _arm_arm_terms
from synmandex.arm.ik_records import ArmIKResult, ArmTargets, IKProblem, SceneGeometry, _expand, _rows
from synmandex.arm.ik_residuals import _Eval, _evaluate, _rows_eval
from synmandex.arm.robot import ArmHand
from synmandex.errors import ConfigError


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
