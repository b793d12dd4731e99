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
   palm's) are penalised (:func:`~synmandex.arm.ik_pairs._pick_pairs`: the exact argmin,
   visiting pairs in score order);
5. the kept solutions are evaluated exactly (full hand kinematics) for the reported residuals
   and the rejection thresholds of :class:`~synmandex.arm.config.IKConfig`;
6. arm-arm term (``arm_arm_objective``): a kept pair that is valid but for its arms
   overlapping is solved again jointly, both arms' objectives plus
   ``lambda_coll sum relu(arm_arm_margin - d_ij)^2`` over the two arms' capsule pairs
   (:func:`~synmandex.arm.ik_pairs._arm_arm_terms`, :func:`~synmandex.arm.ik_solver._refine_pairs`);
   the result replaces the pair where valid.

This module holds :func:`build_ik_problem` (with the hand's first-order model) and
:func:`solve_ik`, which runs the steps in order and keeps one seed (pair) per candidate.
The rest lives in one module per concept: the records (:class:`SceneGeometry`,
:class:`ArmTargets`, :class:`IKProblem`, :class:`ArmIKResult`, :class:`IKResult`) in
:mod:`synmandex.arm.ik_records`; the residuals and their normal equations, torch and fused
(step 2), in :mod:`synmandex.arm.ik_residuals`; the seeds, the Levenberg-Marquardt loops and
the exact check (steps 1, 3, 5 and the joint solve of 6) in :mod:`synmandex.arm.ik_solver`;
the two arms' capsules, their clearance, the pair choice and the arm-arm term (steps 4 and 6)
in :mod:`synmandex.arm.ik_pairs`. This module re-exports the records and
:func:`~synmandex.arm.ik_residuals.tg_object_pose`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from synmandex.arm.config import IKConfig
from synmandex.arm.ik_pairs import _arm_arm_capsules, _pair_clearance, _pick_pairs
from synmandex.arm.ik_records import ArmIKResult as ArmIKResult
from synmandex.arm.ik_records import ArmTargets as ArmTargets
from synmandex.arm.ik_records import IKProblem as IKProblem
from synmandex.arm.ik_records import IKResult as IKResult
from synmandex.arm.ik_records import SceneGeometry as SceneGeometry
from synmandex.arm.ik_residuals import _rot
from synmandex.arm.ik_residuals import tg_object_pose as tg_object_pose
from synmandex.arm.ik_solver import _judge, _refine_pairs, _seed_ok, _solve_arm, _where
from synmandex.arm.robot import ArmHand
from synmandex.errors import ShapeError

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
