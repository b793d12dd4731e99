"""Pre-grasps and squeezes derived from a grasp's contacts (``DeriveConfig.method = "contact"``).

The palm rule (:func:`~synmandex.sim.record.derive_hand_grasp`) opens every joint towards
``q_open`` and backs the wrist off along the palm normal. A closing motion from there sweeps
the fingers along arcs that meet the object early, one finger at a time, and shoves a free
object before the others arrive (docs/sim.md, "Derived configurations"). The contact rule
moves every *contact* instead:

1. Each contact ``k`` (a point on link ``l_k``, the object's outward normal ``n_k``) is fixed
   in its link frame at the grasp joints ``q``; ``J_k = d p_k / d q`` (3, J) by central
   finite differences of the hand's forward kinematics (wrist frame).
2. Pre-grasp joints: ``q_pre = q + dq`` with ``dq`` the damped least-squares solution of
   ``J_k dq = clearance * n_k`` for all contacts at once (``(A^T A + lambda I) dq = A^T b``,
   A (3K, J)), i.e. every contact backs away from the surface along its normal; closing from
   ``q_pre`` to ``q`` moves each contact into place along its normal and all of them arrive
   together.
3. Squeeze joints: the same solve for ``-squeeze * n_k``: the position servos then press
   each contact into the object along its normal.
4. The wrist backs off ``contact_backoff_m`` along the palm normal (palm contacts have no
   joints to move them).

Contacts on the root link have zero rows in ``A``; a hand without any contact on a moving
link falls back to the palm rule for its joints. Joint targets are clamped to the limits.

Step 3 presses every contact by the same depth, so the servo torques it asks for push the
object with forces that need not balance: a free object turns or slides until they do.
``DeriveConfig.squeeze_rule = "balanced"`` replaces it (the caller supplies the forces, e.g.
:func:`synmandex.grasp.wrench.balanced_contact_forces`, which knows the object's centre of
mass): the joint torques ``tau = sum_k J_k^T f_k`` hold contact forces ``f_k`` against the
object (``J_k`` from :func:`contact_jacobians`), and :func:`torque_squeeze` turns them into
squeeze targets ``q + s tau`` whose position servos (one gain for every joint) press exactly
those forces, scaled so that the most loaded joint's target lies ``balanced_peak_rad`` past
the grasp.
Torch is used for the kinematics, so this module is imported by callers, never by a
validation worker.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.sim.config import DeriveConfig
from synmandex.sim.record import palm_rule_joints

if TYPE_CHECKING:
    from synmandex.hands import HandModel


class ContactDerivation(NamedTuple):
    """Derived configurations of B grasps of one hand (world frame)."""

    T_world_wrist_pregrasp: np.ndarray  # (B, 4, 4)
    q_pregrasp: np.ndarray  # (B, J)
    q_squeeze: np.ndarray  # (B, J)


def contact_jacobians(
    hand: HandModel, q: torch.Tensor, link: torch.Tensor, p_wrist: torch.Tensor, eps: float = 1e-6
) -> torch.Tensor:
    """Jacobians ``d p_k / d q`` (B, K, 3, J) of contact points fixed to their links.

    Args:
        hand: the hand.
        q: (B, J) joints (float64).
        link: (B, K) long link index of each contact (any valid index for padded rows).
        p_wrist: (B, K, 3) the contact points at ``q``, wrist frame.
        eps: finite-difference step (radians or metres).
    """
    B, J = q.shape
    K = link.shape[1]
    T = hand.forward_kinematics(q, None, limits="ignore").T_world_link  # (B, L, 4, 4) wrist frame
    rows = torch.arange(B)[:, None].expand(B, K)
    T_k = T[rows, link]  # (B, K, 4, 4)
    R_k, t_k = T_k[..., :3, :3], T_k[..., :3, 3]
    p_link = torch.einsum("bkji,bkj->bki", R_k, p_wrist - t_k)  # (B, K, 3) = R^T (p - t)
    steps = torch.eye(J, dtype=q.dtype) * eps  # (J, J)
    qq = torch.cat([q[:, None] + steps, q[:, None] - steps], dim=1).reshape(B * 2 * J, J)  # (2BJ, J)
    T2 = hand.forward_kinematics(qq, None, limits="ignore").T_world_link.reshape(B, 2 * J, -1, 4, 4)
    rows2 = torch.arange(B)[:, None, None].expand(B, 2 * J, K)
    cols2 = torch.arange(2 * J)[None, :, None].expand(B, 2 * J, K)
    T2_k = T2[rows2, cols2, link[:, None].expand(B, 2 * J, K)]  # (B, 2J, K, 4, 4)
    p2 = torch.einsum("bckij,bkj->bcki", T2_k[..., :3, :3], p_link) + T2_k[..., :3, 3]  # (B, 2J, K, 3)
    d = (p2[:, :J] - p2[:, J:]) / (2 * eps)  # (B, J, K, 3)
    return d.permute(0, 2, 3, 1).contiguous()  # (B, K, 3, J)


def derive_contact_grasps(
    hand: HandModel,
    T_world_wrist: np.ndarray,
    q_grasp: np.ndarray,
    contact_link: np.ndarray,
    p_world: np.ndarray,
    n_world: np.ndarray,
    config: DeriveConfig | None = None,
) -> ContactDerivation:
    """Pre-grasp wrist and joints and squeeze joints of B grasps of one hand (module docstring).

    Args:
        hand: the hand.
        T_world_wrist: (B, 4, 4) grasp wrist poses.
        q_grasp: (B, J) grasp joints.
        contact_link: (B, K) link index of each contact, -1 for padding (no contact).
        p_world: (B, K, 3) contact points on the object's surface, world frame.
        n_world: (B, K, 3) the object's outward unit normals there, world frame.
        config: ``contact_clearance_m``, ``contact_squeeze_m``, ``contact_backoff_m``,
            ``contact_damping`` (and ``pregrasp_open_fraction``, ``squeeze_rad`` for the
            palm-rule fallback).

    Raises:
        ShapeError: the arrays do not agree in B, K or J.
    """
    cfg = config or DeriveConfig(method="contact")
    T = np.asarray(T_world_wrist, dtype=np.float64)
    q = np.asarray(q_grasp, dtype=np.float64)
    link = np.asarray(contact_link, dtype=np.int64)
    p = np.asarray(p_world, dtype=np.float64)
    n = np.asarray(n_world, dtype=np.float64)
    B, J = q.shape[0], hand.num_joints
    if T.shape != (B, 4, 4) or q.shape != (B, J):
        raise ShapeError(f"need T_world_wrist (B, 4, 4) and q_grasp (B, {J}), got {T.shape} and {q.shape}")
    K = link.shape[1] if link.ndim == 2 else -1
    if link.shape != (B, K) or p.shape != (B, K, 3) or n.shape != (B, K, 3):
        raise ShapeError(
            f"need contact_link (B, K), p_world and n_world (B, K, 3) with B = {B}, "
            f"got {link.shape}, {p.shape}, {n.shape}"
        )
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    palm = hand.palm_normal_wrist  # (3,) wrist frame
    T_pre = T.copy()
    T_pre[:, :3, 3] -= cfg.contact_backoff_m * (T[:, :3, :3] @ palm)  # (B, 3)
    q_pre, q_sq = palm_rule_joints(hand, q, cfg)  # for hands without a contact on a moving link
    if B == 0 or K == 0:
        return ContactDerivation(T_pre, q_pre, q_sq)
    R_T = np.swapaxes(T[:, :3, :3], 1, 2)  # (B, 3, 3) world -> wrist rotation
    p_w = np.einsum("bij,bkj->bki", R_T, p - T[:, None, :3, 3])  # (B, K, 3) wrist frame
    n_w = np.einsum("bij,bkj->bki", R_T, n)
    valid = link >= 0
    jac = contact_jacobians(
        hand, torch.as_tensor(q), torch.as_tensor(np.where(valid, link, 0)), torch.as_tensor(p_w)
    ).numpy()  # (B, K, 3, J)
    jac = jac * valid[..., None, None]
    A = jac.reshape(B, 3 * K, J)  # (B, 3K, J)
    AtA = np.einsum("bri,brj->bij", A, A) + cfg.contact_damping * np.eye(J)  # (B, J, J)
    moving = np.abs(A).sum(axis=(1, 2)) > 0  # (B,) some contact moves with the joints

    def solve(b: np.ndarray) -> np.ndarray:  # b (B, K, 3) contact displacements -> (B, J)
        rhs = np.einsum("bri,br->bi", A, (b * valid[..., None]).reshape(B, 3 * K))
        return np.linalg.solve(AtA, rhs[..., None])[..., 0]

    q_sq_c = np.clip(q + solve(-cfg.contact_squeeze_m * n_w), lo, hi)
    if cfg.pregrasp_wrist_damping is not None:
        dq, d_w = _clearance_solve(jac, valid, n_w, q, lo, hi, np.asarray(palm, dtype=np.float64), cfg)
        q_pre_c = q + dq
        T_pre = T.copy()
        T_pre[:, :3, 3] += np.einsum("bij,bj->bi", T[:, :3, :3], d_w)
    else:
        q_pre_c = np.clip(q + solve(cfg.contact_clearance_m * n_w), lo, hi)
    q_pre = np.where(moving[:, None], q_pre_c, q_pre)
    q_sq = np.where(moving[:, None], q_sq_c, q_sq)
    return ContactDerivation(T_pre, q_pre, q_sq)


def _clearance_solve(
    jac: np.ndarray,
    valid: np.ndarray,
    n_w: np.ndarray,
    q: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    palm: np.ndarray,
    cfg: DeriveConfig,
    iterations: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint steps (B, J) and wrist translation (B, 3, wrist frame) that back every contact
    ``contact_clearance_m`` away from the object along its normal, within the joint limits.

    Damped least squares over ``x = (dq, d)``: contact ``k`` moves by ``J_k dq + d``;
    ``contact_damping`` weighs ``|dq|^2`` and ``pregrasp_wrist_damping`` weighs
    ``|d - d_0|^2`` with ``d_0`` the palm rule's ``contact_backoff_m`` against the palm
    normal (where the joints cannot clear a contact, the wrist does). A joint the solve
    pushes past a limit is fixed at the limit and the rest solved again (``iterations``
    rounds), so a finger already at its open stop hands its share to the others and the wrist.
    """
    B, K, _, J = jac.shape
    lam_t = float(cfg.pregrasp_wrist_damping or 0.0)
    palm_d0 = -cfg.contact_backoff_m * palm  # (3,) wrist frame
    A = np.concatenate([jac, np.broadcast_to(np.eye(3), (B, K, 3, 3)) * valid[..., None, None]], axis=3)
    A = A.reshape(B, 3 * K, J + 3)  # (B, 3K, J + 3)
    b = (cfg.contact_clearance_m * n_w * valid[..., None]).reshape(B, 3 * K)  # (B, 3K)
    reg = np.concatenate([np.full(J, cfg.contact_damping), np.full(3, lam_t)])  # (J + 3,)
    prior = np.concatenate([np.zeros((B, J)), np.broadcast_to(palm_d0, (B, 3))], axis=1)  # (B, J + 3)
    fixed = np.zeros((B, J + 3), dtype=bool)
    x = prior.copy()
    for _ in range(iterations):
        free = ~fixed  # (B, J + 3)
        Af = A * free[:, None, :]
        rhs = b - np.einsum("bri,bi->br", A, np.where(fixed, x, 0.0))
        # fixed variables get identity rows (their columns of Af are zero, so sol is 0 there)
        M = np.einsum("bri,brj->bij", Af, Af) + np.eye(J + 3) * (reg + fixed[:, None, :])
        v = np.einsum("bri,br->bi", Af, rhs) + reg * prior * free
        sol = np.linalg.solve(M, v[..., None])[..., 0]
        x = np.where(fixed, x, sol)
        qn = q + x[:, :J]
        over = (qn < lo - 1e-12) | (qn > hi + 1e-12)  # (B, J)
        if not over.any():
            break
        x[:, :J] = np.clip(qn, lo, hi) - q
        fixed[:, :J] |= over
    x[:, :J] = np.clip(q + x[:, :J], lo, hi) - q
    return x[:, :J], x[:, J:]


def torque_squeeze(
    hands: tuple[HandModel, ...], q: tuple[np.ndarray, ...], tau: tuple[np.ndarray, ...], peak_rad: float
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Squeeze targets ``q_h + s tau_h`` of B grasps held by one or more hands together.

    ``s`` (per grasp, shared by its hands, so that their forces stay in proportion) puts the
    largest ``|s tau|`` over every joint of every hand at ``peak_rad``; targets are clamped to
    the joint limits. Returns the targets per hand (each (B, J_h)) and a (B,) bool: False
    where every torque is (nearly) zero, so the grasp keeps ``q`` and needs another rule.

    Args:
        hands: the H hands.
        q: per hand (B, J_h) grasp joints.
        tau: per hand (B, J_h) torques ``sum_k J_k^T f_k``.
        peak_rad: the largest joint offset (radians).
    """
    if len(hands) != len(q) or len(q) != len(tau):
        raise ShapeError(f"need one q and one tau per hand, got {len(hands)}, {len(q)}, {len(tau)}")
    peak = np.max(np.stack([np.abs(t).max(axis=1) for t in tau]), axis=0)  # (B,)
    ok = peak > 1e-12
    s = np.where(ok, peak_rad / np.where(ok, peak, 1.0), 0.0)  # (B,)
    out = tuple(
        np.clip(qh + s[:, None] * th, hand.lower.double().numpy(), hand.upper.double().numpy())
        for hand, qh, th in zip(hands, q, tau, strict=True)
    )
    return out, ok


def clear_pregrasps(
    hands: tuple[HandModel, ...],
    T_world_wrist: tuple[np.ndarray, ...],
    q_grasp: tuple[np.ndarray, ...],
    q_pregrasp: tuple[np.ndarray, ...],
    tol_m: float,
    steps: int = 4,
    table: tuple[tuple[float, float, float], float] | None = None,
    table_clearance_m: float = 0.002,
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Pre-grasp joints pulled back towards the grasp until no link pair overlaps more than
    at the grasp: within each hand (its self-collision pairs) and, with two hands, between
    them (every capsule pair, both hands at the wrist poses ``T_world_wrist``); with a
    ``table`` plane, until no capsule comes closer to it than ``table_clearance_m`` or its
    distance at the grasp, whichever is smaller (the approach ends with the pre-grasp joints
    at the grasp's wrist pose, and a finger that swings into the table there touches it).

    Opening the contacts along their normals (:func:`derive_contact_grasps`) can swing a
    finger into its neighbour or into the other hand; the simulator then starts with links
    interpenetrating and its contact forces shove joints far past their limits. Each grasp
    keeps the largest fraction ``a`` in ``1, 1 - 1/steps, ..., 0`` of its step such that
    ``q_grasp + a (q_pregrasp - q_grasp)`` has every pair distance at least
    ``min(d_grasp, 0) - tol_m`` (``a = 0``, the grasp joints, always qualifies); the same
    ``a`` for every hand of a grasp.

    Args:
        hands: the H (1 or 2) hands; per hand ``T_world_wrist`` (B, 4, 4) wrist poses,
            ``q_grasp`` and ``q_pregrasp`` (B, J_h) joints.
        tol_m: overlap allowed beyond the grasp's, metres.
        steps: fractions tried between 1 and 0.
        table: optional ``(normal, offset)`` plane ``normal . x = offset`` in the frame of
            ``T_world_wrist`` (free side along ``normal``, a unit vector).
        table_clearance_m: the distance to the table a capsule keeps (or its grasp's).

    Returns:
        per hand (B, J_h) pre-grasp joints and the (B,) fraction kept.
    """
    H = len(hands)
    if not (len(T_world_wrist) == len(q_grasp) == len(q_pregrasp) == H) or H not in (1, 2):
        raise ShapeError(
            f"need one or two hands and one wrist pose, grasp and pre-grasp per hand, got {H} hands, "
            f"{len(T_world_wrist)}, {len(q_grasp)}, {len(q_pregrasp)}"
        )
    if steps < 1:
        raise ShapeError(f"steps must be >= 1, got {steps}")
    B = int(np.asarray(q_grasp[0]).shape[0])
    alphas = np.linspace(1.0, 0.0, steps + 1)  # (A,) the last is 0: the grasp joints
    A = alphas.shape[0]
    if B == 0:
        return tuple(np.asarray(q, dtype=np.float64).copy() for q in q_pregrasp), np.zeros(0)
    ok = np.ones((A, B), dtype=bool)
    fks = []
    for hand, T, qg, qp in zip(hands, T_world_wrist, q_grasp, q_pregrasp, strict=True):
        qg_t = torch.as_tensor(np.asarray(qg, dtype=np.float64))
        qp_t = torch.as_tensor(np.asarray(qp, dtype=np.float64))
        if qg_t.shape != (B, hand.num_joints) or qp_t.shape != qg_t.shape:
            raise ShapeError(
                f"need q_grasp and q_pregrasp ({B}, {hand.num_joints}) for {hand.name}, "
                f"got {tuple(qg_t.shape)} and {tuple(qp_t.shape)}"
            )
        a = torch.as_tensor(alphas)[:, None, None]
        q_all = (qg_t[None] + a * (qp_t - qg_t)[None]).reshape(A * B, -1)  # (A * B, J)
        T_t = torch.as_tensor(np.asarray(T, dtype=np.float64))
        T_all = T_t[None].expand(A, -1, -1, -1).reshape(A * B, 4, 4)
        fk = hand.forward_kinematics(q_all, T_all, limits="ignore")
        fks.append(fk)
        sc = hand.self_collision_distance(fk).reshape(A, B, -1).numpy()  # (A, B, pairs)
        if sc.shape[2]:
            need = np.minimum(sc[-1], 0.0) - tol_m  # (B, pairs) at the grasp joints
            ok &= (sc >= need[None]).all(axis=2)
        if table is not None:
            n_t = torch.as_tensor(np.asarray(table[0], dtype=np.float64))
            dt = hand.plane_distance(fk, n_t, float(table[1])).reshape(A, B, -1).numpy()  # (A, B, C)
            ok &= (dt >= np.minimum(dt[-1], table_clearance_m)[None] - 1e-9).all(axis=2)
    if H == 2:
        hh = hands[0].hand_hand_distance(fks[0], hands[1], fks[1]).reshape(A, B, -1).numpy()
        need = np.minimum(hh[-1], 0.0) - tol_m
        ok &= (hh >= need[None]).all(axis=2)
    ok[-1] = True
    pick = np.argmax(ok, axis=0)  # (B,) the first (largest) fraction that qualifies
    keep = alphas[pick]
    out = tuple(
        np.asarray(qg, dtype=np.float64) + keep[:, None] * (np.asarray(qp, dtype=np.float64) - np.asarray(qg))
        for qg, qp in zip(q_grasp, q_pregrasp, strict=True)
    )
    return out, keep


__all__ = [
    "ContactDerivation",
    "clear_pregrasps",
    "contact_jacobians",
    "derive_contact_grasps",
    "torque_squeeze",
]
