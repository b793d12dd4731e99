"""Per-sample retargeting (eq. ``retarget``) and the relaxation toward the open hand.

For each frame of human keypoints ``X_H`` (N, 21, 3), in any frame ``input``:

1. **Scale** the human keypoints to the robot about their centroid ``c``:
   ``x_bar = c + s (x - c)``, ``s = L_robot / L_human`` with ``L`` the wrist -> middle MCP ->
   PIP (-> DIP) -> tip path length (pose-invariant for both hands; ``RetargetConfig.scale``
   overrides it with a fixed number).
2. **Seed** ``theta_0 = g_psi(X_H)`` (the GeoRT map) and the wrist pose ``T_0`` from the palm
   frames: ``R_0 = R_input_palmH R_wrist_palmR^T`` and ``t_0`` aligning the centroids of
   the matched keypoints.
3. **Solve** eq. ``retarget`` over ``T = (R, t)`` and ``theta``, batched over frames:
   ``sum_i w_i |x_bar_i - T x_R_i(theta)|^2 + lambda_psi |theta - theta_0|^2 + lambda_self L_self``
   with lengths in cm, ``w_i`` = ``w_tip`` for fingertips, ``w_wrist`` for the wrist, 1
   otherwise, and ``L_self = sum max(0, margin - d)^2`` over each frame's ``self_pairs``
   closest capsule pairs. Levenberg-Marquardt (:func:`_lm`, analytic Jacobians from
   :mod:`synmandex.retarget.jacobian`, joints clamped into their limits after each step):
   first ``iterations`` steps without ``L_self`` on every frame, then up to ``self_passes``
   rounds of ``self_iterations`` steps with it on the frames whose smallest capsule-pair
   distance is below 0 (most frames never need it, and it is the costly term). An extra
   pinch term (not in the paper's eq. ``retarget``; GeoRT's pinch criterion) adds
   ``lambda_pinch max(0, |r_i - r_j| - pinch_robot_m)^2`` for every thumb-finger pair whose
   human fingertips are closer than ``pinch_human_m``.
4. **Relax** (:func:`relax_open`): ``theta_open = theta + relax (q_open - theta)`` on every
   joint that closes the hand (non-zero ``closing_direction``); other joints and the wrist
   pose are kept. This is the open pre-grasp handed to the grasp optimiser.
"""

from __future__ import annotations

import dataclasses
import time
from typing import NamedTuple

import torch

from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError
from synmandex.geometry import hat, make_transform, so3_exp
from synmandex.hands.model import HandFK, HandModel
from synmandex.human.keypoints import check_keypoints
from synmandex.retarget.correspondence import (
    PALM_FRAME_POINTS,
    Correspondence,
    Side,
    correspondence,
    human_hand_length,
    palm_frame,
    robot_hand_length,
)
from synmandex.retarget.geort import GeoRTMap, robot_palm_rotation
from synmandex.retarget.jacobian import (
    CapsulePairs,
    JointBuffers,
    capsule_pairs,
    joint_buffers,
    keypoint_jacobian,
    segment_closest_points,
)


@dataclasses.dataclass(frozen=True)
class RetargetConfig(Config):
    """Settings of :func:`retarget_keypoints` (defaults documented in docs/retarget.md)."""

    iterations: int = 12
    self_iterations: int = 10
    damping: float = 1e-3
    lambda_psi: float = 0.5
    lambda_self: float = 10000.0
    self_margin_m: float = 0.002
    self_pairs: int = 8
    self_passes: int = 3
    lambda_pinch: float = 1000.0
    pinch_human_m: float = 0.02
    pinch_robot_m: float = 0.015
    w_tip: float = 5.0
    w_wrist: float = 0.2
    scale: float | None = None
    relax: float = 0.3

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 0):
            raise ConfigError(f"iterations must be an integer >= 0, got iterations={self.iterations!r}")
        if not (isinstance(self.self_iterations, int) and self.self_iterations >= 0):
            raise ConfigError(
                f"self_iterations must be an integer >= 0, got self_iterations={self.self_iterations!r}"
            )
        if not (isinstance(self.self_passes, int) and self.self_passes >= 0):
            raise ConfigError(f"self_passes must be an integer >= 0, got self_passes={self.self_passes!r}")
        if not (isinstance(self.self_pairs, int) and self.self_pairs >= 1):
            raise ConfigError(f"self_pairs must be an integer >= 1, got self_pairs={self.self_pairs!r}")
        require_positive("damping", self.damping)
        for name in ("lambda_psi", "lambda_self", "self_margin_m", "w_tip", "w_wrist", "lambda_pinch"):
            require_non_negative(name, getattr(self, name))
        if self.scale is not None:
            require_positive("scale", self.scale)
        require_in_range("relax", self.relax, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class RetargetResult:
    """Retargeted robot hands for N frames, in the frame of the input keypoints.

    Attributes:
        T_input_wrist: (N, 4, 4) robot wrist poses.
        q: (N, J) retargeted joints (eq. ``retarget``), inside the limits.
        q_open: (N, J) the same relaxed toward the open hand (:func:`relax_open`).
        q_geort: (N, J) the GeoRT seeds ``g_psi(X_H)``.
        scale: (N,) human-to-robot scale used.
        keypoints_target: (N, M, 3) the scaled human keypoints matched to robot keypoints.
        keypoints_robot: (N, M, 3) the robot's matched keypoints at ``(T, q)``.
        fingertip_err_m: (N,) mean fingertip distance between the two, metres.
        self_distance_m: (N,) smallest capsule-pair distance of ``q`` (negative: collision).
        self_distance_open_m: (N,) the same for ``q_open``.
        seconds: wall time of the solve (seeding included).
    """

    T_input_wrist: torch.Tensor
    q: torch.Tensor
    q_open: torch.Tensor
    q_geort: torch.Tensor
    scale: torch.Tensor
    keypoints_target: torch.Tensor
    keypoints_robot: torch.Tensor
    fingertip_err_m: torch.Tensor
    self_distance_m: torch.Tensor
    self_distance_open_m: torch.Tensor
    seconds: float


def scale_keypoints(
    keypoints: torch.Tensor, robot_length_m: float, scale: float | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Scale human keypoints (N, 21, 3) to the robot about their centroid.

    Returns:
        ``(scaled (N, 21, 3), s (N,))`` with ``s = robot_length_m / L_human`` unless ``scale``.
    """
    if scale is None:
        s = robot_length_m / human_hand_length(keypoints).clamp_min(1e-6)  # (N,)
    else:
        s = keypoints.new_full((keypoints.shape[0],), float(scale))
    c = keypoints.mean(dim=1, keepdim=True)  # (N, 1, 3)
    return c + s[:, None, None] * (keypoints - c), s


def relax_open(hand: HandModel, q: torch.Tensor, amount: float) -> torch.Tensor:
    """``q + amount (q_open - q)`` on the closing joints; (N, J) in, (N, J) out, in limits."""
    closing = (hand.closing_direction != 0).to(q.dtype).to(q.device)  # (J,)
    q_open = hand.q_open.to(q.dtype).to(q.device)
    return q + amount * closing * (q_open - q)


def _relax_collision_free(
    hand: HandModel, pairs: CapsulePairs, q: torch.Tensor, amount: float
) -> torch.Tensor:
    """:func:`relax_open` by ``amount``, else ``amount / 2``, else 0, whichever first keeps the
    frame free of self-collision over ``pairs`` (distance >= 0)."""
    out = q.clone()
    todo = torch.ones(q.shape[0], dtype=torch.bool, device=q.device)
    for a in (amount, amount / 2, 0.0):
        rows = torch.nonzero(todo).flatten()
        if rows.numel() == 0:
            break
        q_a = relax_open(hand, q[rows], a)
        free = _self_min(hand, pairs, hand.forward_kinematics(q_a)) >= 0
        take = free | (a == 0.0)
        out[rows[take]] = q_a[take]
        todo[rows[take]] = False
    return out


def keypoint_weights(corr: Correspondence, config: RetargetConfig, dtype: torch.dtype) -> torch.Tensor:
    """(M,) weights of the matched keypoints: ``w_tip`` fingertips, ``w_wrist`` wrist, else 1."""
    w = torch.ones(corr.human_index.shape[0], dtype=dtype)
    w[corr.tip_in_matched] = config.w_tip
    w[corr.human_index == 0] = config.w_wrist
    return w


def initial_wrist_pose(
    target: torch.Tensor,
    robot_kp: torch.Tensor,
    palm_target: torch.Tensor,
    R_wrist_palm: torch.Tensor,
    side: Side,
) -> torch.Tensor:
    """``T_input_wrist`` (N, 4, 4) seeding the solve.

    Args:
        target: (N, M, 3) scaled human keypoints (matched rows).
        robot_kp: (N, M, 3) robot keypoints at the seed joints, wrist frame.
        palm_target: (N, 4, 3) scaled human wrist, index, middle, little MCP.
        R_wrist_palm: (3, 3) the robot's palm frame in its wrist frame.
        side: hand side.
    """
    R_in_palm = palm_frame(palm_target, side)[:, :3, :3]  # (N, 3, 3)
    R0 = R_in_palm @ R_wrist_palm.T.to(target.dtype)  # (N, 3, 3) R_input_wrist
    t0 = target.mean(1) - (R0 @ robot_kp.mean(1).unsqueeze(-1)).squeeze(-1)  # (N, 3)
    return make_transform(R0, t0)


class _Problem(NamedTuple):
    """Constants of one batched solve (lengths in cm inside the costs)."""

    hand: HandModel
    ridx: torch.Tensor  # (M,) matched robot keypoint rows
    point_link: torch.Tensor  # (M,) their links
    jbuf: JointBuffers
    target_cm: torch.Tensor  # (N, M, 3)
    w: torch.Tensor  # (M,)
    theta0: torch.Tensor  # (N, J)
    lower: torch.Tensor  # (J,)
    upper: torch.Tensor  # (J,)
    pairs: CapsulePairs
    tip: torch.Tensor  # (F,) fingertip rows among the M matched keypoints
    pinch_pairs: torch.Tensor  # (S, 2) long, pairs of positions in ``tip``
    pinch_mask: torch.Tensor  # (N, S) float, 1 where the human fingertips pinch
    cfg: RetargetConfig


def _pinch_residual(pb: _Problem, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pinch residuals ``sqrt(lambda_pinch) max(0, |r_i - r_j| - tau_R)`` (cm) on the human
    pinch pairs, (N, S), their unit directions (N, S, 3) and active mask (N, S)."""
    i = pb.tip[pb.pinch_pairs[:, 0]]
    j = pb.tip[pb.pinch_pairs[:, 1]]
    gap = (x[:, i] - x[:, j]) * 100.0  # (N, S, 3) cm
    dist = gap.norm(dim=-1).clamp_min(1e-9)  # (N, S)
    active = pb.pinch_mask * (dist > pb.cfg.pinch_robot_m * 100.0).to(dist.dtype)
    res = pb.cfg.lambda_pinch**0.5 * active * (dist - pb.cfg.pinch_robot_m * 100.0)
    return res, gap / dist[..., None], active


def _self_residual(pb: _Problem, fk: HandFK, with_jacobian: bool) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Self-collision residuals ``sqrt(lambda_self) max(0, margin - d)`` (cm) of each frame's
    ``self_pairs`` closest capsule pairs: (N, K), and their joint Jacobian (N, K, J) or None.

    ``d = |c_i - c_j| - r_i - r_j`` from the segments' closest points; with the closest points
    held on their links (envelope theorem) ``dd/dq = n^T (dc_i/dq - dc_j/dq)``, ``n`` the unit
    vector from ``c_j`` to ``c_i``.
    """
    caps = pb.hand.capsules(fk)
    pr = pb.pairs
    dev = fk.keypoints.device
    i, j = pr.i.to(dev), pr.j.to(dev)
    ci, cj = segment_closest_points(caps.a[:, i], caps.b[:, i], caps.a[:, j], caps.b[:, j])  # (N, S, 3)
    gap = ci - cj
    dist = gap.norm(dim=-1).clamp_min(1e-9)  # (N, S)
    d = dist - caps.radius[i] - caps.radius[j]  # (N, S) signed distance, m
    K = min(pb.cfg.self_pairs, d.shape[1])
    d_k, k = torch.topk(d, K, dim=1, largest=False)  # (N, K)
    sl = pb.cfg.lambda_self**0.5 * 100.0
    active = (d_k < pb.cfg.self_margin_m).to(d.dtype)  # (N, K)
    res = sl * active * (pb.cfg.self_margin_m - d_k)  # (N, K) cm
    if not with_jacobian:
        return res, None
    n = torch.gather(gap / dist[..., None], 1, k[..., None].expand(-1, -1, 3))  # (N, K, 3)
    pi = torch.gather(ci, 1, k[..., None].expand(-1, -1, 3))  # (N, K, 3)
    pj = torch.gather(cj, 1, k[..., None].expand(-1, -1, 3))  # (N, K, 3)
    link_i, link_j = pr.link_i.to(dev)[k], pr.link_j.to(dev)[k]  # (N, K)
    # Jacobians of points whose link varies per frame: evaluate every joint column for both
    J_i = _point_jacobian(fk, pi, link_i, pb.jbuf)  # (N, K, 3, J)
    J_j = _point_jacobian(fk, pj, link_j, pb.jbuf)
    dd = (n[..., None] * (J_i - J_j)).sum(-2)  # (N, K, J)
    return res, -sl * active[..., None] * dd


def _point_jacobian(fk: HandFK, points: torch.Tensor, link: torch.Tensor, buf: JointBuffers) -> torch.Tensor:
    """``d points / d q`` (N, K, 3, J) for points (N, K, 3) on per-frame links ``link`` (N, K)."""
    N, K, _ = points.shape
    flat = keypoint_jacobian(
        fk.T_world_link.repeat_interleave(K, dim=0),
        points.reshape(N * K, 1, 3),
        link.reshape(-1),
        buf,
        per_row=True,
    )  # (N K, 1, 3, J)
    return flat.reshape(N, K, 3, -1)


def _pinch_mask(keypoints: torch.Tensor, corr: Correspondence, tau_m: float) -> torch.Tensor:
    """(N, S) 1 where the human fingertips of a pinch pair are closer than ``tau_m``."""
    tips = keypoints[:, corr.tip_human.to(keypoints.device)]  # (N, F, 3)
    i, j = corr.pinch_pairs[:, 0], corr.pinch_pairs[:, 1]
    mask: torch.Tensor = ((tips[:, i] - tips[:, j]).norm(dim=-1) < tau_m).to(keypoints.dtype)
    return mask


def _self_min(hand: HandModel, pairs: CapsulePairs, fk: HandFK) -> torch.Tensor:
    """(N,) smallest distance over ``pairs`` (the solver's own, cheaper self-collision check)."""
    caps = hand.capsules(fk)
    i, j = pairs.i.to(fk.keypoints.device), pairs.j.to(fk.keypoints.device)
    ci, cj = segment_closest_points(caps.a[:, i], caps.b[:, i], caps.a[:, j], caps.b[:, j])  # (N, S, 3)
    d: torch.Tensor = ((ci - cj).norm(dim=-1) - caps.radius[i] - caps.radius[j]).min(dim=-1).values
    return d


def _evaluate(
    pb: _Problem, theta: torch.Tensor, R: torch.Tensor, t: torch.Tensor, use_self: bool
) -> tuple[torch.Tensor, HandFK]:
    """(N,) the cost of eq. ``retarget`` (keypoints, prior and, with ``use_self``,
    self-collision) and the FK it was computed from."""
    fk = pb.hand.forward_kinematics(theta, make_transform(R, t), limits="ignore")
    r = fk.keypoints[:, pb.ridx] * 100.0 - pb.target_cm  # (N, M, 3)
    cost = (r.square().sum(-1) * pb.w).sum(-1) + pb.cfg.lambda_psi * (theta - pb.theta0).square().sum(-1)
    if pb.cfg.lambda_pinch > 0:
        cost = cost + _pinch_residual(pb, fk.keypoints[:, pb.ridx])[0].square().sum(-1)
    if use_self:
        r_self, _ = _self_residual(pb, fk, with_jacobian=False)  # (N, K)
        cost = cost + r_self.square().sum(-1)
    return cost, fk


def _lm(
    pb: _Problem, theta: torch.Tensor, R: torch.Tensor, t: torch.Tensor, use_self: bool
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Levenberg-Marquardt on the keypoint and prior terms; per-frame damping.

    Variables: joints, a left rotation increment ``omega`` (``R <- exp(omega) R``) and the
    translation. Jacobians: :func:`keypoint_jacobian` for the joints, ``-[R x]_x`` for
    ``omega``, the identity for ``t`` (all times 100: residuals in cm). Each step solves
    ``(H + mu diag(H)) delta = -g`` with ``H = J^T W J + lambda_psi I_theta``; it is kept
    where it lowers the cost (then ``mu /= 3``), else dropped (``mu *= 4``). Joints are
    clamped into their limits after each step. With ``use_self`` the self-collision residuals
    of :func:`_self_residual` join the least-squares system.
    """
    N, J = theta.shape
    dt, dev = theta.dtype, theta.device
    mu = torch.full((N,), pb.cfg.damping, dtype=dt, device=dev)
    sw = pb.w.sqrt()[None, :, None, None]  # (1, M, 1, 1)
    eye3 = torch.eye(3, dtype=dt, device=dev)
    prior = torch.zeros(J + 6, J + 6, dtype=dt, device=dev)
    prior[:J, :J] = pb.cfg.lambda_psi * torch.eye(J, dtype=dt, device=dev)
    cost, fk = _evaluate(pb, theta, R, t, use_self)
    for _ in range(pb.cfg.self_iterations if use_self else pb.cfg.iterations):
        x = fk.keypoints[:, pb.ridx]  # (N, M, 3) m
        r = x * 100.0 - pb.target_cm  # (N, M, 3) cm
        J_q = keypoint_jacobian(fk.T_world_link, x, pb.point_link, pb.jbuf)  # (N, M, 3, J)
        J_w = -hat(x - t[:, None])  # (N, M, 3, 3)
        J_t = eye3.expand(N, x.shape[1], 3, 3)  # (N, M, 3, 3)
        Jac = torch.cat([J_q, J_w, J_t], dim=-1) * 100.0 * sw  # (N, M, 3, J + 6)
        Jac = Jac.reshape(N, -1, J + 6)  # (N, 3M, J + 6)
        rw = (r[..., None] * sw).reshape(N, -1)  # (N, 3M)
        if pb.cfg.lambda_pinch > 0:
            r_p, n_p, act_p = _pinch_residual(pb, x)  # (N, S), (N, S, 3), (N, S)
            i = pb.tip[pb.pinch_pairs[:, 0]]
            j = pb.tip[pb.pinch_pairs[:, 1]]
            dJ = (n_p[..., None] * (J_q[:, i] - J_q[:, j])).sum(-2)  # (N, S, J) cm per rad / 100
            J_p = pb.cfg.lambda_pinch**0.5 * 100.0 * act_p[..., None] * dJ  # (N, S, J)
            Jac = torch.cat([Jac, torch.cat([J_p, J_p.new_zeros(N, J_p.shape[1], 6)], -1)], 1)
            rw = torch.cat([rw, r_p], 1)
        if use_self:
            r_self, J_self = _self_residual(pb, fk, with_jacobian=True)  # (N, K), (N, K, J)
            assert J_self is not None
            Jac = torch.cat([Jac, torch.cat([J_self, J_self.new_zeros(N, J_self.shape[1], 6)], -1)], 1)
            rw = torch.cat([rw, r_self], 1)  # (N, 3M + K)
        H = Jac.transpose(1, 2) @ Jac + prior  # (N, J + 6, J + 6)
        g = (Jac.transpose(1, 2) @ rw[..., None]).squeeze(-1)  # (N, J + 6)
        g[:, :J] += pb.cfg.lambda_psi * (theta - pb.theta0)
        diag = torch.diagonal(H, dim1=1, dim2=2)  # (N, J + 6)
        A = H + torch.diag_embed(mu[:, None] * diag + 1e-9)
        delta = -torch.linalg.solve(A, g)  # (N, J + 6)
        theta_new = torch.maximum(torch.minimum(theta + delta[:, :J], pb.upper), pb.lower)
        R_new = so3_exp(delta[:, J : J + 3]) @ R
        t_new = t + delta[:, J + 3 :]
        cost_new, fk_new = _evaluate(pb, theta_new, R_new, t_new, use_self)
        ok = cost_new < cost  # (N,)
        fk = HandFK(
            torch.where(ok[:, None, None, None], fk_new.T_world_link, fk.T_world_link),
            torch.where(ok[:, None, None], fk_new.keypoints, fk.keypoints),
        )
        theta = torch.where(ok[:, None], theta_new, theta)
        R = torch.where(ok[:, None, None], R_new, R)
        t = torch.where(ok[:, None], t_new, t)
        cost = torch.where(ok, cost_new, cost)
        mu = torch.where(ok, mu / 3.0, mu * 4.0).clamp(1e-7, 1e4)
    return theta, R, t


def retarget_keypoints(
    hand: HandModel,
    gmap: GeoRTMap,
    keypoints: torch.Tensor,
    config: RetargetConfig | None = None,
) -> RetargetResult:
    """Retarget human keypoints (N, 21, 3) of ``hand``'s side to ``hand`` (module docstring).

    Batched over N, float32, on the keypoints' device; the GeoRT map runs on the CPU.

    Raises:
        ShapeError, NonFiniteError: keypoints not a finite (N, 21, 3) float tensor.
        ConfigError: ``gmap`` was trained for another hand's joints.
    """
    cfg = config or RetargetConfig()
    check_keypoints(keypoints)
    gmap.check_hand(hand)
    t_start = time.perf_counter()
    dt = torch.float32
    dev = keypoints.device
    side: Side = "left" if hand.side == "left" else "right"
    corr = correspondence(hand)
    kp = keypoints.to(dt)
    target_all, s = scale_keypoints(kp, robot_hand_length(hand, corr), cfg.scale)
    target = target_all[:, corr.human_index.to(dev)]  # (N, M, 3)
    theta0 = gmap(kp.cpu()).to(dev)  # (N, J)
    ridx = corr.robot_index.to(dev)
    jbuf = joint_buffers(hand)
    pb = _Problem(
        hand=hand,
        ridx=ridx,
        point_link=jbuf.keypoint_link[corr.robot_index].to(dev),
        jbuf=jbuf,
        target_cm=target * 100.0,
        w=keypoint_weights(corr, cfg, dt).to(dev),
        theta0=theta0,
        lower=hand.lower.to(dev, dt),
        upper=hand.upper.to(dev, dt),
        pairs=capsule_pairs(hand),
        tip=corr.tip_in_matched.to(dev),
        pinch_pairs=corr.pinch_pairs.to(dev),
        pinch_mask=_pinch_mask(kp, corr, cfg.pinch_human_m),
        cfg=cfg,
    )
    with torch.no_grad():
        R_wrist_palm = robot_palm_rotation(hand, corr).to(dev)
        kp0 = hand.forward_kinematics(theta0, limits="clamp").keypoints[:, ridx]  # (N, M, 3)
        T0 = initial_wrist_pose(target, kp0, target_all[:, list(PALM_FRAME_POINTS)], R_wrist_palm, side)
        theta, R, t = _lm(pb, theta0.clone(), T0[:, :3, :3], T0[:, :3, 3], use_self=False)
        # second pass with the self-collision residuals, on the frames that need it
        self_d = _self_min(hand, pb.pairs, hand.forward_kinematics(theta))
        for _ in range(cfg.self_passes if cfg.lambda_self > 0 else 0):
            rows = torch.nonzero(self_d < 0).flatten()
            if rows.numel() == 0:
                break
            sub = pb._replace(
                target_cm=pb.target_cm[rows], theta0=pb.theta0[rows], pinch_mask=pb.pinch_mask[rows]
            )
            th_r, R_r, t_r = _lm(sub, theta[rows], R[rows], t[rows], use_self=True)
            theta[rows], R[rows], t[rows] = th_r, R_r, t_r
            self_d[rows] = _self_min(hand, pb.pairs, hand.forward_kinematics(th_r))
    with torch.no_grad():
        T = make_transform(R, t)
        fk = hand.forward_kinematics(theta, T)
        x_robot = fk.keypoints[:, ridx]  # (N, M, 3)
        tip = corr.tip_in_matched.to(dev)
        tip_err = (x_robot[:, tip] - target[:, tip]).norm(dim=-1).mean(-1)  # (N,)
        self_d = hand.self_collision_distance(fk).min(dim=-1).values
        q_open = _relax_collision_free(hand, pb.pairs, theta, cfg.relax)
        self_d_open = hand.self_collision_distance(hand.forward_kinematics(q_open)).min(dim=-1).values
    return RetargetResult(
        T_input_wrist=T,
        q=theta,
        q_open=q_open,
        q_geort=theta0,
        scale=s,
        keypoints_target=target,
        keypoints_robot=x_robot,
        fingertip_err_m=tip_err,
        self_distance_m=self_d,
        self_distance_open_m=self_d_open,
        seconds=time.perf_counter() - t_start,
    )
