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

import torch

from synmandex.arm.config import IKConfig
from synmandex.arm.ik_pairs import _arm_arm_capsules, _arm_arm_terms, _pair_clearance, _pick_pairs
from synmandex.arm.ik_records import ArmIKResult as ArmIKResult
from synmandex.arm.ik_records import ArmTargets as ArmTargets
from synmandex.arm.ik_records import IKProblem as IKProblem
from synmandex.arm.ik_records import IKResult as IKResult
from synmandex.arm.ik_records import SceneGeometry as SceneGeometry
from synmandex.arm.ik_records import _expand, _rows
from synmandex.arm.ik_residuals import _Eval, _evaluate, _rot, _rows_eval
from synmandex.arm.ik_residuals import tg_object_pose as tg_object_pose
from synmandex.arm.robot import ArmHand
from synmandex.errors import ConfigError, ShapeError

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
