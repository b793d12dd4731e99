"""The residuals of GeoRT-IK and their normal equations, per arm (:mod:`synmandex.arm.ik`,
step 2 of its docstring).

:func:`_evaluate` gives, at states ``x (P, 6 [+ J])`` of one arm, the residual vector, ``J^T J``
and ``J^T r`` of its Jacobian and the errors and clearances the solver judges seeds by
(:class:`_Eval`): wrist position and rotation, the grasp's keypoints (first-order hand model),
arm and hand capsules vs the table, arm capsules vs the object SDF, and the regularisers.
:func:`_evaluate_torch` is the reference (any device, dtype and autograd mode),
:func:`_evaluate_fused` the same in the numba kernels of :mod:`synmandex.arm.fused`;
:func:`_point_jac` is the arm-joint Jacobian of world points, which the arm-arm term uses
as well.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from synmandex.arm import fused
from synmandex.arm.config import IKConfig
from synmandex.arm.ik_records import ArmTargets, SceneGeometry
from synmandex.arm.robot import ArmHand
from synmandex.geometry import so3_log


@dataclasses.dataclass(frozen=True)
class _Eval:
    residual: torch.Tensor  # (P, m)
    JtJ: torch.Tensor  # (P, n, n) of the residual's Jacobian J (exact except the rotation rows,
    Jtr: torch.Tensor  # (P, n)     taken as -z_k, which is exact at zero rotation error)
    pos_err: torch.Tensor  # (P,)
    rot_err: torch.Tensor  # (P,) radians
    kpt_err: torch.Tensor  # (P,) mean, first-order hand model
    table: torch.Tensor  # (P,) min clearance
    obj: torch.Tensor  # (P,) min clearance


def _rows_eval(ev: _Eval, idx: torch.Tensor) -> _Eval:
    """The rows ``idx`` of an evaluation."""
    return _Eval(*(getattr(ev, f.name)[idx] for f in dataclasses.fields(ev)))


def _evaluate(arm: ArmHand, tg: ArmTargets, scene: SceneGeometry, cfg: IKConfig, x: torch.Tensor) -> _Eval:
    """Residuals and their Jacobian at states ``x (P, 6 [+ J])``; ``tg`` holds P rows.

    float64 CPU states without autograd go through the fused numba kernels
    (:mod:`synmandex.arm.fused`) unless ``cfg.kernels == "torch"``; the others through
    :func:`_evaluate_torch`, the reference."""
    if _use_fused(cfg, x):
        return _evaluate_fused(arm, tg, scene, cfg, x)
    return _evaluate_torch(arm, tg, scene, cfg, x)


def _use_fused(cfg: IKConfig, x: torch.Tensor) -> bool:
    return (
        cfg.kernels == "auto"
        and x.device.type == "cpu"
        and x.dtype == torch.float64
        and not (torch.is_grad_enabled() and x.requires_grad)
        and fused.available()
    )


def _rot(T: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Apply ``T (P, 4, 4)`` to points ``v (P, M, 3)``."""
    return torch.einsum("pij,pmj->pmi", T[:, :3, :3], v) + T[:, None, :3, 3]


def _segment_points(a: torch.Tensor, b: torch.Tensor, n: int) -> torch.Tensor:
    """(P, C, 3) x 2 -> (P, C, n, 3) points spread along each segment."""
    t = torch.linspace(0, 1, n, dtype=a.dtype, device=a.device)[:, None]  # (n, 1)
    return a[:, :, None] + t * (b - a)[:, :, None]  # (P, C, n, 3)


def _point_jac(
    z: torch.Tensor, o: torch.Tensor, pts: torch.Tensor, mask: torch.Tensor | None
) -> torch.Tensor:
    """Jacobian of world points in the arm joints: ``z_k x (p - o_k)`` where joint k moves p.

    Args:
        z, o: (P, 6, 3) joint axes and origins (world); pts: (P, M, 3); mask: (M, 6) 0/1, or
            None where every joint moves every point (the wrist, hand points).

    Returns:
        (P, M, 3, 6).
    """
    v = pts[:, :, None, :] - o[:, None]  # (P, M, 6, 3)
    zx, zy, zz = (z[:, None, :, i] for i in range(3))  # (P, 1, 6)
    vx, vy, vz = v.unbind(-1)  # (P, M, 6)
    J = torch.stack([zy * vz - zz * vy, zz * vx - zx * vz, zx * vy - zy * vx], dim=2)  # (P, M, 3, 6)
    return J if mask is None else J * mask[None, :, None, :]


def _point_jac_z(z: torch.Tensor, o: torch.Tensor, pts: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The z row of :func:`_point_jac`: (P, M, 6)."""
    v = pts[:, :, None, :] - o[:, None]  # (P, M, 6, 3)
    return (z[:, None, :, 0] * v[..., 1] - z[:, None, :, 1] * v[..., 0]) * mask[None]


def tg_object_pose(scene: SceneGeometry, P: int, like: torch.Tensor) -> torch.Tensor:
    """``T_world_object`` as (P, 4, 4) (one pose for all, or already one per row)."""
    assert scene.T_world_object is not None
    Two = scene.T_world_object.to(like)
    return Two if Two.ndim == 3 and Two.shape[0] == P else Two.expand(P, 4, 4)


def _np(t: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().numpy())


def _fused_arm_arrays(arm: ArmHand) -> tuple[np.ndarray, ...]:
    """``F, T_world_base, T_flange_wrist, cap_a, cap_b, cap_r, cap_body, q_home`` as float64 /
    int64 arrays, the capsules those of the table and object terms (``arm.table_capsules``)."""
    if arm._fused_arrays is None:
        F, T_wb, T_fw, a, b, r, *_ = arm._buf(arm.q_home)
        sel = arm.table_capsules
        arm._fused_arrays = tuple(
            _np(t)
            for t in (
                F,
                T_wb,
                T_fw,
                a[sel],
                b[sel],
                r[sel],
                arm.capsule_body[sel].to(torch.int64),
                arm.q_home,
            )
        )
    return arm._fused_arrays


def _evaluate_fused(
    arm: ArmHand, tg: ArmTargets, scene: SceneGeometry, cfg: IKConfig, x: torch.Tensor
) -> _Eval:
    """:func:`_evaluate_torch` in two numba passes (FK, then every residual block) around the
    object's SDF query (torch)."""
    fk_rows, evaluate_rows, _ = fused.kernels()
    F, T_wb, T_fw, cap_a, cap_b, cap_r, cap_body, q_home = _fused_arm_arrays(arm)
    xn = _np(x)
    P, n = xn.shape
    Ca = cap_a.shape[0]
    geort = cfg.mode == "geort"
    has_obj = scene.sdf is not None and scene.T_world_object is not None
    Two = _np(tg_object_pose(scene, P, x)) if has_obj else np.zeros((1, 4, 4))  # (P or 1, 4, 4)
    bodies = np.empty((P, 7, 4, 4))
    wrist = np.empty((P, 4, 4))
    p_world = np.empty((P, 3 * Ca, 3)) if has_obj else np.empty((0, 0, 3))
    p_obj = np.empty_like(p_world)
    fk_rows(xn[:, :6], T_wb, F, T_fw, cap_a, cap_b, cap_body, Two, has_obj, bodies, wrist, p_world, p_obj)
    if has_obj:
        assert scene.sdf is not None
        qr = scene.sdf.query(torch.from_numpy(p_obj))
        sdf, sdf_grad = _np(qr.sdf), _np(qr.grad)
    else:
        sdf, sdf_grad = np.empty((0, 0)), np.empty((0, 0, 3))
    N = tg.kp_wrist.shape[1]
    C = tg.cap_r.shape[1]
    m = 6 + (3 * N if geort else 0) + Ca + C + (3 * Ca if has_obj else 0) + 6 + (n - 6 if geort else 0)
    weights = np.array(
        [
            math.sqrt(cfg.lambda_rot),
            math.sqrt(cfg.lambda_kpt / N) if N else 0.0,
            math.sqrt(cfg.lambda_coll),
            cfg.collision_margin,
            scene.table_height,
            math.sqrt(cfg.lambda_reg),
            math.sqrt(cfg.lambda_hand),
            cfg.lambda_reg,
            cfg.lambda_hand,
            cfg.hand_table_margin,
        ]
    )
    res = np.empty((P, m))
    JtJ = np.empty((P, n, n))
    Jtr = np.empty((P, n))
    errs = np.empty((P, 5))
    evaluate_rows(
        xn,
        bodies,
        wrist,
        _np(tg.T_world_wrist),
        _np(tg.keypoints),
        _np(tg.kp_wrist),
        _np(tg.kp_jac),
        _np(tg.cap_a),
        _np(tg.cap_b),
        _np(tg.cap_r),
        cap_a,
        cap_b,
        cap_r,
        cap_body,
        q_home,
        p_world,
        sdf,
        sdf_grad,
        Two,
        has_obj,
        geort,
        weights,
        res,
        JtJ,
        Jtr,
        errs,
    )
    e = torch.from_numpy(errs)
    return _Eval(
        torch.from_numpy(res),
        torch.from_numpy(JtJ),
        torch.from_numpy(Jtr),
        e[:, 0].clone(),
        e[:, 1].clone(),
        e[:, 2].clone(),
        e[:, 3].clone(),
        e[:, 4].clone(),
    )


def _evaluate_torch(
    arm: ArmHand, tg: ArmTargets, scene: SceneGeometry, cfg: IKConfig, x: torch.Tensor
) -> _Eval:
    """The reference evaluation in torch (any device, dtype and autograd mode)."""
    P = x.shape[0]
    q_arm = x[:, :6]
    geort = cfg.mode == "geort"
    n = x.shape[1]
    fk = arm.forward_kinematics(q_arm)
    z = fk.arm.T_world_body[:, 1:, :3, 2]  # (P, 6, 3) joint axes
    o = fk.arm.T_world_body[:, 1:, :3, 3]  # (P, 6, 3)
    T = fk.T_world_wrist  # (P, 4, 4)
    Tt = tg.T_world_wrist  # (P, 4, 4)
    ones6 = x.new_ones(1, 6)
    rows: list[torch.Tensor] = []  # every residual block, in order
    arm_r: list[torch.Tensor] = []  # the blocks that only the arm joints move
    arm_J: list[torch.Tensor] = []
    full: list[tuple[torch.Tensor, torch.Tensor]] = []  # blocks moved by the hand joints too

    def add(r: torch.Tensor, Ja: torch.Tensor, Jh: torch.Tensor | None = None) -> None:
        """Residual block r (P, k) with Jacobian [Ja (P, k, 6), Jh (P, k, n - 6) or 0]."""
        rows.append(r)
        if Jh is None or n == 6:
            arm_r.append(r)
            arm_J.append(Ja)
        else:
            full.append((r, torch.cat([Ja, Jh], 2)))  # (P, k), (P, k, n)

    dp = T[:, :3, 3] - Tt[:, :3, 3]  # (P, 3)
    add(dp, _point_jac(z, o, T[:, None, :3, 3], None)[:, 0])
    dR = so3_log(Tt[:, :3, :3] @ T[:, :3, :3].transpose(1, 2))  # (P, 3)
    wr = math.sqrt(cfg.lambda_rot)
    add(wr * dR, -wr * z.transpose(1, 2))
    kp = tg.kp_wrist  # (P, N, 3)
    if geort:
        dq = x[:, 6:]
        kp = kp + torch.einsum("pncj,pj->pnc", tg.kp_jac, dq)  # (P, N, 3)
    kp_world = _rot(T, kp)  # (P, N, 3)
    dk = kp_world - tg.keypoints  # (P, N, 3)
    N = dk.shape[1]
    if geort:
        wk = math.sqrt(cfg.lambda_kpt / N)
        Ja = _point_jac(z, o, kp_world, None).reshape(P, 3 * N, 6)
        Jh = torch.einsum("pij,pnjk->pnik", T[:, :3, :3], tg.kp_jac).reshape(P, 3 * N, -1)
        add(wk * dk.reshape(P, -1), wk * Ja, wk * Jh)
    wc = math.sqrt(cfg.lambda_coll)
    m, m_hand = cfg.collision_margin, cfg.hand_table_margin
    h = scene.table_height
    # table: arm capsules beyond the shoulder and every hand capsule (lower endpoint)
    caps = arm.arm_capsules(fk.arm)
    sel = arm.table_capsules.to(x.device)
    body = arm.capsule_body.to(x.device)[sel]  # (Ca,)
    mask_arm = (torch.arange(1, 7, device=x.device)[None] <= body[:, None]).to(x.dtype)  # (Ca, 6)
    ends = torch.cat([caps.a[:, sel], caps.b[:, sel]], 1)  # (P, 2 Ca, 3)
    hand_ends = _rot(T, torch.cat([tg.cap_a, tg.cap_b], 1))  # (P, 2 C, 3)
    Ca, C = sel.shape[0], tg.cap_r.shape[1]
    all_ends = torch.cat([ends, hand_ends], 1)  # (P, 2 Ca + 2 C, 3)
    all_mask = torch.cat([mask_arm, mask_arm, ones6.expand(2 * C, 6)], 0)
    Jz = _point_jac_z(z, o, all_ends, all_mask)  # (P, M, 6) d z / d q
    radius = torch.cat([caps.radius[sel].expand(P, Ca), tg.cap_r], 1)  # (P, Ca + C)
    za = torch.cat([all_ends[:, :Ca, 2], all_ends[:, 2 * Ca : 2 * Ca + C, 2]], 1)  # (P, Ca + C)
    zb = torch.cat([all_ends[:, Ca : 2 * Ca, 2], all_ends[:, 2 * Ca + C :, 2]], 1)
    Ja_z = torch.cat([Jz[:, :Ca], Jz[:, 2 * Ca : 2 * Ca + C]], 1)  # (P, Ca + C, 6)
    Jb_z = torch.cat([Jz[:, Ca : 2 * Ca], Jz[:, 2 * Ca + C :]], 1)
    low_a = za <= zb
    d_table = torch.where(low_a, za, zb) - radius - h  # (P, Ca + C)
    J_table = torch.where(low_a[..., None], Ja_z, Jb_z)  # (P, Ca + C, 6)
    m_table = torch.cat(
        [
            torch.full((Ca,), m, dtype=x.dtype, device=x.device),
            torch.full((C,), m_hand, dtype=x.dtype, device=x.device),
        ]
    )  # (Ca + C,): the arm keeps collision_margin, the hand hand_table_margin
    active = (m_table - d_table > 0).to(x.dtype)
    add(wc * torch.relu(m_table - d_table), -wc * active[..., None] * J_table)
    table = d_table.min(1).values
    obj = torch.full_like(table, math.inf)
    if scene.sdf is not None and scene.T_world_object is not None:
        pts = _segment_points(caps.a[:, sel], caps.b[:, sel], 3).reshape(P, 3 * Ca, 3)  # (P, 3 Ca, 3)
        Two = tg_object_pose(scene, P, x)
        p_obj = torch.einsum("pji,pmj->pmi", Two[:, :3, :3], pts - Two[:, None, :3, 3])  # (P, 3 Ca, 3)
        qr = scene.sdf.query(p_obj)
        grad_world = torch.einsum("pij,pmj->pmi", Two[:, :3, :3], qr.grad)  # (P, 3 Ca, 3)
        Jp = _point_jac(z, o, pts, mask_arm.repeat_interleave(3, 0))  # (P, 3 Ca, 3, 6)
        Jd = torch.einsum("pmc,pmck->pmk", grad_world, Jp)  # (P, 3 Ca, 6)
        d_obj = qr.sdf - caps.radius[sel].repeat_interleave(3)  # (P, 3 Ca)
        act = (m - d_obj > 0).to(x.dtype)
        add(wc * torch.relu(m - d_obj), -wc * act[..., None] * Jd)
        obj = d_obj.min(1).values
    # normal equations: the arm-only blocks as one (P, m, 6) product into the arm corner, the
    # blocks with hand columns in full, the regularisers (Jacobian sqrt(lambda) I) on the diagonal
    Ra, JA = torch.cat(arm_r, 1), torch.cat(arm_J, 1)  # (P, m), (P, m, 6)
    JtJ = x.new_zeros(P, n, n)
    Jtr = x.new_zeros(P, n)
    for r, Jb in full:
        JtJ.add_(Jb.transpose(1, 2) @ Jb)  # (P, n, n)
        Jtr.add_((Jb.transpose(1, 2) @ r[..., None])[..., 0])  # (P, n)
    JtJ[:, :6, :6] += JA.transpose(1, 2) @ JA  # (P, 6, 6)
    Jtr[:, :6] += (JA.transpose(1, 2) @ Ra[..., None])[..., 0]
    wg = math.sqrt(cfg.lambda_reg)
    rows.append(wg * (q_arm - arm.q_home.to(x)))
    Jtr[:, :6] += wg * rows[-1]
    diag = torch.full((n,), cfg.lambda_reg, dtype=x.dtype, device=x.device)
    if geort:
        wh = math.sqrt(cfg.lambda_hand)
        rows.append(wh * x[:, 6:])
        Jtr[:, 6:] += wh * rows[-1]
        diag[6:] = cfg.lambda_hand
    JtJ.diagonal(dim1=1, dim2=2).add_(diag)
    return _Eval(
        torch.cat(rows, 1), JtJ, Jtr, dp.norm(dim=1), dR.norm(dim=1), dk.norm(dim=-1).mean(1), table, obj
    )
