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
   closest capsule pairs. Batched Levenberg-Marquardt
   (:func:`~synmandex.retarget.solve_lm._lm`: kinematics batch innermost, analytic Jacobians
   from :mod:`synmandex.retarget.jacobian`, the Gauss-Newton system from one batched product,
   batched Cholesky, joints clamped into their limits with an active set, early stop): first
   ``iterations`` steps without ``L_self`` on every frame,
   then up to ``self_passes`` rounds of ``self_iterations`` steps with it on the frames
   whose smallest capsule-pair distance is below 0 (most frames never need it, and it is the
   costly term), over the capsule pairs near those frames; a frame still overlapping after
   them is opened toward the open hand just enough to be free
   (:func:`~synmandex.retarget.solve_relax._open_until_free`, flagged in
   ``RetargetResult.opened``). An extra
   pinch term (not in the paper's eq. ``retarget``; GeoRT's pinch criterion) adds
   ``lambda_pinch max(0, |r_i - r_j| - pinch_robot_m)^2`` for every thumb-finger pair whose
   human fingertips are closer than ``pinch_human_m``.
4. **Relax** (:func:`relax_open`): ``theta_open = theta + relax (q_open - theta)`` on every
   joint that closes the hand (non-zero ``closing_direction``); other joints and the wrist
   pose are kept. This is the open pre-grasp handed to the grasp optimiser.

This module holds steps 1, 2 and the driver: :func:`scale_keypoints`,
:func:`keypoint_weights`, :func:`initial_wrist_pose`, the problem of one batched solve
(``_build_problem``, ``_pinch_mask``) and :func:`retarget_keypoints`, which runs the steps in
order. The rest lives in one module per concept, and this one re-exports every public name it
defined before the split: the settings (:class:`RetargetConfig`), the result
(:class:`RetargetResult`) and the solver's problem and state records (``_Problem``,
``_State``) in :mod:`synmandex.retarget.solve_records`; the cost, its residuals and Jacobians
and the Gauss-Newton system (``_evaluate``, ``_normal_equations``, the pinch and
self-collision terms, ``_self_distances``) in :mod:`synmandex.retarget.solve_residuals`; the
Levenberg-Marquardt loop (``_lm``, with its wrist rotation step ``_rotation_step``) in
:mod:`synmandex.retarget.solve_lm`; the way toward the open hand (:func:`relax_open`,
:data:`OPEN_LADDER`, ``_relax_collision_free``, ``_open_until_free``) in
:mod:`synmandex.retarget.solve_relax`.
"""

from __future__ import annotations

import time

import torch

from synmandex.geometry import make_transform
from synmandex.hands.model import HandModel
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
    capsule_pairs,
    joint_buffers,
    link_poses,
    points_on_links,
)
from synmandex.retarget.solve_lm import _lm
from synmandex.retarget.solve_records import RetargetConfig as RetargetConfig
from synmandex.retarget.solve_records import RetargetResult as RetargetResult
from synmandex.retarget.solve_records import _Problem
from synmandex.retarget.solve_relax import OPEN_LADDER as OPEN_LADDER
from synmandex.retarget.solve_relax import _open_until_free, _relax_collision_free
from synmandex.retarget.solve_relax import relax_open as relax_open
from synmandex.retarget.solve_residuals import _self_distances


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


def _build_problem(
    hand: HandModel, target: torch.Tensor, theta0: torch.Tensor, pinch: torch.Tensor, cfg: RetargetConfig
) -> _Problem:
    """The constants of one batched solve of eq. ``retarget``, in ``target``'s dtype and device.

    Args:
        hand: the robot hand.
        target: (B, M, 3) scaled human keypoints matched to ``correspondence(hand)``.
        theta0: (B, J) prior joints (the GeoRT seeds).
        pinch: (B, S) 1 where the human fingertips of pinch pair s are closer than
            ``cfg.pinch_human_m``, else 0.
        cfg: solver settings.
    """
    dt, dev = target.dtype, target.device
    corr = correspondence(hand)
    buf = joint_buffers(hand, dt, dev)
    kp_link = buf.keypoint_link[corr.robot_index.to(dev)]  # (M,)
    tip = corr.tip_in_matched.to(dev)
    sw = keypoint_weights(corr, cfg, dt).to(dev).sqrt()  # (M,)
    return _Problem(
        buf=buf,
        kp_link=kp_link,
        kp_offset=buf.keypoint_offset[corr.robot_index.to(dev)],
        kp_weight=(buf.below.to(dt)[:, kp_link] * 100.0 * sw)[:, None].expand(-1, 3, -1).contiguous(),
        sw=sw,
        target_cm=target.permute(1, 2, 0) * 100.0,  # (M, 3, B)
        theta0=theta0.to(dev, dt),
        lower=hand.lower.to(dev, dt),
        upper=hand.upper.to(dev, dt),
        pairs=CapsulePairs(*(v.to(dev) for v in capsule_pairs(hand))),
        pinch_i=tip[corr.pinch_pairs[:, 0].to(dev)],
        pinch_j=tip[corr.pinch_pairs[:, 1].to(dev)],
        pinch_mask=pinch.to(dev, dt).T.contiguous(),  # (S, B)
        cfg=cfg,
    )


def _pinch_mask(keypoints: torch.Tensor, corr: Correspondence, tau_m: float) -> torch.Tensor:
    """(N, S) 1 where the human fingertips of a pinch pair are closer than ``tau_m``."""
    tips = keypoints[:, corr.tip_human.to(keypoints.device)]  # (N, F, 3)
    i, j = corr.pinch_pairs[:, 0], corr.pinch_pairs[:, 1]
    mask: torch.Tensor = ((tips[:, i] - tips[:, j]).norm(dim=-1) < tau_m).to(keypoints.dtype)
    return mask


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
    t_start, c_start = time.perf_counter(), time.process_time()
    dt = torch.float32
    dev = keypoints.device
    side: Side = "left" if hand.side == "left" else "right"
    corr = correspondence(hand)
    kp = keypoints.to(dt)
    target_all, s = scale_keypoints(kp, robot_hand_length(hand, corr), cfg.scale)
    target = target_all[:, corr.human_index.to(dev)]  # (N, M, 3)
    theta0 = gmap(kp.cpu()).to(dev)  # (N, J)
    ridx = corr.robot_index.to(dev)
    pb = _build_problem(hand, target, theta0, _pinch_mask(kp, corr, cfg.pinch_human_m), cfg)
    buf = pb.buf
    tip = corr.tip_in_matched.to(dev)
    with torch.no_grad():
        R_wrist_palm = robot_palm_rotation(hand, corr).to(dev, dt)
        N = kp.shape[0]
        eye = torch.eye(3, dtype=dt, device=dev).expand(N, 3, 3)
        T_seed = link_poses(buf, theta0, eye, kp.new_zeros(N, 3))
        kp0 = points_on_links(T_seed, pb.kp_link, pb.kp_offset).permute(2, 0, 1)  # (N, M, 3) wrist frame
        T0 = initial_wrist_pose(target, kp0, target_all[:, list(PALM_FRAME_POINTS)], R_wrist_palm, side)
        theta, R, t, st = _lm(pb, theta0.clone(), T0[:, :3, :3], T0[:, :3, 3], False, cfg.iterations)
        # second pass with the self-collision residuals, on the frames that need it
        T_all = st.T  # (L, 3, 4, N)
        self_d = _self_distances(pb, T_all).amin(0)  # (N,)
        for _ in range(cfg.self_passes if cfg.lambda_self > 0 else 0):
            rows = torch.nonzero(self_d < 0).flatten()
            if rows.numel() == 0:
                break
            # the pass works on the capsule pairs that are near in one of its frames; every
            # pair is checked after it
            sub = pb.rows(rows)
            near = (_self_distances(sub, T_all[..., rows]) < cfg.self_near_m).any(1)  # (P,)
            sub = sub._replace(pairs=CapsulePairs(*(v[near] for v in pb.pairs)))
            th_r, R_r, t_r, st_r = _lm(sub, theta[rows], R[rows], t[rows], True, cfg.self_iterations)
            theta[rows], R[rows], t[rows] = th_r, R_r, t_r
            T_all = T_all.index_copy(3, rows, st_r.T)
            self_d[rows] = _self_distances(pb.rows(rows), st_r.T).amin(0)
        opened = torch.zeros(N, dtype=torch.bool, device=dev)
        rows = torch.nonzero(self_d < 0).flatten()
        if cfg.lambda_self > 0 and rows.numel() > 0:  # what the passes left: open those hands
            theta[rows], opened[rows] = _open_until_free(pb, hand, theta[rows])
        q_open = _relax_collision_free(pb, hand, theta, cfg.relax)
        T = make_transform(R, t)
    seconds, cpu_seconds = time.perf_counter() - t_start, time.process_time() - c_start
    with torch.no_grad():  # diagnostics, with the hand's own kinematics and self-collision pairs
        fk = hand.forward_kinematics(theta, T)
        x_robot = fk.keypoints[:, ridx]  # (N, M, 3)
        tip_err = (x_robot[:, tip] - target[:, tip]).norm(dim=-1).mean(-1)  # (N,)
        self_d = hand.self_collision_distance(fk).min(dim=-1).values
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
        opened=opened,
        seconds=seconds,
        cpu_seconds=cpu_seconds,
        seconds_diagnostics=time.perf_counter() - t_start - seconds,
    )
