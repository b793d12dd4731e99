"""The cost of eq. ``retarget`` and its Gauss-Newton system (:mod:`synmandex.retarget.solve`,
step 3 of its docstring).

:func:`_evaluate` poses the links at ``(theta, R, t)`` and sums the cost: the weighted keypoint
residuals (cm), the prior ``lambda_psi |theta - theta_0|^2``, the pinch hinge
(:func:`_pinch_residual`) and, with the self-collision term on, the hinge on each frame's
closest capsule pairs (:func:`_self_closest`, :func:`_self_residual`); the
:class:`~synmandex.retarget.solve_records._State` it returns keeps those pairs for the next
step. :func:`_normal_equations` writes ``H = A^T A + lambda_psi I`` and ``g = A^T r`` from one
batched product, with the analytic Jacobians of :mod:`synmandex.retarget.jacobian` and
:func:`_self_jacobian` (the self-collision rows). :func:`_self_distances` measures the solver's
capsule pairs; the self-collision passes and the opening fallbacks use it too.
"""

from __future__ import annotations

import torch

from synmandex.kernels.capsules import segment_segment_closest_points
from synmandex.retarget.jacobian import (
    capsule_axes,
    joint_axes,
    link_poses,
    pair_distance,
    point_jacobian,
    points_on_links,
)
from synmandex.retarget.solve_records import _Problem, _State


def _pinch_residual(pb: _Problem, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pinch residuals ``sqrt(lambda_pinch) max(0, |r_i - r_j| - tau_R)`` (cm) on the human
    pinch pairs (S, B), the unit directions ``r_i - r_j`` (S, 3, B) and the active mask (S, B)."""
    gap = (x.index_select(0, pb.pinch_i) - x.index_select(0, pb.pinch_j)) * 100.0  # (S, 3, B) cm
    dist = gap.square().sum(1).sqrt().clamp_min(1e-9)  # (S, B)
    tau = pb.cfg.pinch_robot_m * 100.0
    active = pb.pinch_mask * (dist > tau).to(dist.dtype)  # (S, B)
    return pb.cfg.lambda_pinch**0.5 * active * (dist - tau), gap / dist[:, None], active


def _self_distances(pb: _Problem, T: torch.Tensor) -> torch.Tensor:
    """Signed distances (P, B) of the solver's capsule pairs at the link poses ``T``."""
    a, d = capsule_axes(T, pb.buf)  # (C, 3, B) each
    return pair_distance(a, d, pb.pairs, pb.buf.capsule_radius)


def _self_closest(pb: _Problem, T: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each frame's ``self_pairs`` closest capsule pairs at the link poses ``T``: their signed
    distances (K, B) and rows in ``pb.pairs`` (K, B) long."""
    dist = _self_distances(pb, T)  # (P, B)
    return torch.topk(dist, min(pb.cfg.self_pairs, dist.shape[0]), dim=0, largest=False)


def _self_residual(pb: _Problem, d_k: torch.Tensor) -> torch.Tensor:
    """Self-collision residuals ``sqrt(lambda_self) max(0, margin - d)`` (cm), (K, B), of the
    closest-pair distances ``d_k`` (:func:`_self_closest`)."""
    cfg = pb.cfg
    res: torch.Tensor = (cfg.self_margin_m - d_k).clamp_min(0.0) * (cfg.lambda_self**0.5 * 100.0)
    return res


def _self_jacobian(
    pb: _Problem, T: torch.Tensor, d_k: torch.Tensor, k: torch.Tensor, axes: tuple[torch.Tensor, torch.Tensor]
) -> torch.Tensor:
    """Joint Jacobian (B, J, K) of :func:`_self_residual` at the link poses ``T`` for the pairs
    ``k`` (K, B) with distances ``d_k``, given the joint ``axes`` (a, o), each (B, J, 3).

    ``d = |c_i - c_j| - r_i - r_j`` from the segments' closest points ``c``; with the closest
    points held on their links (envelope theorem) ``dd/dq = n^T (dc_i/dq - dc_j/dq)``, ``n``
    the unit vector from ``c_j`` to ``c_i``; the wrist pose does not move ``d``. Only the
    pairs' own capsules are posed, and both closest points go through one
    :func:`point_jacobian`.
    """
    buf, pr, cfg = pb.buf, pb.pairs, pb.cfg
    K, B = k.shape
    caps = torch.cat([pr.i[k], pr.j[k]])  # (2K, B) capsule indices, i rows then j rows
    links = buf.capsule_link[caps]  # (2K, B)
    Tl = T.gather(0, links[:, None, None].expand(-1, 3, 4, B))  # (2K, 3, 4, B)
    ca, cd = buf.capsule_a[caps].permute(0, 2, 1), buf.capsule_d[caps].permute(0, 2, 1)  # (2K, 3, B)
    R = Tl[:, :, :3]  # (2K, 3, 3, B)
    a = (R * ca[:, None]).sum(2) + Tl[:, :, 3]  # (2K, 3, B)
    d = (R * cd[:, None]).sum(2)
    c_i, c_j = segment_segment_closest_points(a[:K], a[:K] + d[:K], a[K:], a[K:] + d[K:], dim=-2)  # (K, 3, B)
    gap = c_i - c_j  # (K, 3, B)
    n = gap / gap.square().sum(1, keepdim=True).sqrt().clamp_min(1e-9)  # (K, 3, B)
    below = buf.below.to(d_k.dtype)  # (J, L)
    mask = below[:, links.T].permute(1, 0, 2)  # (B, J, 2K)
    sgn_n = torch.cat([n, -n]).permute(2, 1, 0)  # (B, 3, 2K)
    Jc = point_jacobian(torch.cat([c_i, c_j]).permute(2, 1, 0), mask[:, :, None], *axes, buf.revolute)
    dd = (sgn_n[:, None] * Jc).sum(2)  # (B, J, 2K)
    active = (d_k < cfg.self_margin_m).to(d_k.dtype).T  # (B, K)
    jac: torch.Tensor = (dd[..., :K] + dd[..., K:]) * active[:, None] * (-(cfg.lambda_self**0.5) * 100.0)
    return jac


def _evaluate(pb: _Problem, theta: torch.Tensor, R: torch.Tensor, t: torch.Tensor, use_self: bool) -> _State:
    """The cost of eq. ``retarget`` (keypoints, prior, pinch and, with ``use_self``,
    self-collision) at ``theta (B, J)``, ``R (B, 3, 3)``, ``t (B, 3)``."""
    T = link_poses(pb.buf, theta, R, t)  # (L, 3, 4, B)
    x = points_on_links(T, pb.kp_link, pb.kp_offset)  # (M, 3, B)
    r = x * 100.0 - pb.target_cm  # (M, 3, B) cm
    cost = (r.square().sum(1) * pb.sw.square()[:, None]).sum(0)  # (B,)
    cost = cost + pb.cfg.lambda_psi * (theta - pb.theta0).square().sum(-1)
    if pb.cfg.lambda_pinch > 0:
        cost = cost + _pinch_residual(pb, x)[0].square().sum(0)
    if not use_self:
        return _State(T, x, cost)
    d_k, k = _self_closest(pb, T)
    return _State(T, x, cost + _self_residual(pb, d_k).square().sum(0), d_k, k)


def _normal_equations(
    pb: _Problem, theta: torch.Tensor, t: torch.Tensor, st: _State, use_self: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """Gauss-Newton ``H = A^T A + lambda_psi I_theta`` (B, D, D) and gradient ``g`` (B, D) at
    ``st``; D = J + 6 (joints, left rotation increment ``omega``, translation).

    ``[A^T | r]^T`` is written batch first into one (B, D + 1, R) buffer: the weighted
    keypoint residuals (``100 sqrt(w_m)`` times :func:`point_jacobian` for the joints,
    ``e_k x (x - t)`` for ``omega``, ``e_k`` for ``t``), the pinch residuals (joints only: a
    rigid motion keeps fingertip gaps) and, with ``use_self``, the self-collision residuals
    (joints only); the residuals in the last row. One batched product of the buffer with its
    transpose gives ``H`` and ``g`` together.
    """
    B, J = theta.shape
    D = J + 6
    x = st.x.permute(2, 1, 0)  # (B, 3, M)
    M = x.shape[2]
    a, o = (v.permute(2, 0, 1) for v in joint_axes(st.T, pb.buf))  # (B, J, 3) each
    r_parts: list[torch.Tensor] = []
    j_parts: list[torch.Tensor] = []
    if pb.cfg.lambda_pinch > 0:
        r_p, n_p, act_p = _pinch_residual(pb, st.x)  # (S, B), (S, 3, B), (S, B)
        r_parts.append(r_p.T)
    if use_self:
        if st.self_d is None or st.self_k is None:
            raise ValueError("the state was evaluated without the self-collision term")
        r_parts.append(_self_residual(pb, st.self_d).T)  # (B, K)
        j_parts.append(_self_jacobian(pb, st.T, st.self_d, st.self_k, (a, o)))  # (B, J, K)
    R = 3 * M + sum(p.shape[1] for p in r_parts)
    buf = x.new_zeros(B, D + 1, R)  # [A^T; r^T]
    kp = buf[:, :, : 3 * M].view(B, D + 1, 3, M)
    J_q = point_jacobian(x, pb.kp_weight, a, o, pb.buf.revolute, out=kp[:, :J])  # (B, J, 3, M)
    scale = 100.0 * pb.sw  # (M,)
    vs = (x - t[..., None]) * scale  # (B, 3, M) scaled keypoints relative to the wrist
    vx, vy, vz = vs.unbind(1)  # (B, M)
    w_ = kp[:, J : J + 3]  # (B, 3, 3, M): [k, i] = (e_k x v)_i
    w_[:, 0, 1], w_[:, 0, 2] = -vz, vy
    w_[:, 1, 0], w_[:, 1, 2] = vz, -vx
    w_[:, 2, 0], w_[:, 2, 1] = -vy, vx
    for k in range(3):
        kp[:, J + 3 + k, k] = scale
    kp[:, D] = ((st.x * 100.0 - pb.target_cm) * pb.sw[:, None, None]).permute(2, 1, 0)  # (B, 3, M) cm
    col = 3 * M
    if pb.cfg.lambda_pinch > 0:
        # d|x_i - x_j| / dq = n^T (J_i - J_j) on the frames with an active pinch residual (few:
        # the others' rows stay 0); J_q rows carry 100 sqrt(w): undo that weight
        S = pb.pinch_i.shape[0]
        rows = torch.nonzero(act_p.any(0)).flatten()  # (Bp,)
        if rows.numel() > 0:
            J_p = J_q.index_select(0, rows)  # (Bp, J, 3, M)
            sw_i = (100.0 * pb.sw[pb.pinch_i])[None, None, None]  # (1, 1, 1, S)
            sw_j = (100.0 * pb.sw[pb.pinch_j])[None, None, None]
            dJ = (
                J_p.index_select(3, pb.pinch_i) / sw_i - J_p.index_select(3, pb.pinch_j) / sw_j
            )  # (Bp, J, 3, S)
            dJ = (n_p.index_select(2, rows).permute(2, 1, 0)[:, None] * dJ).sum(2)  # (Bp, J, S)
            w_p = pb.cfg.lambda_pinch**0.5 * 100.0 * act_p.index_select(1, rows).T[:, None]  # (Bp, 1, S)
            buf[:, :J, col : col + S].index_copy_(0, rows, w_p * dJ)
        buf[:, D, col : col + S] = r_parts[0]
        col += S
    if use_self:
        K = j_parts[0].shape[2]
        buf[:, :J, col : col + K] = j_parts[0]
        buf[:, D, col : col + K] = r_parts[-1]
    HG = torch.bmm(buf, buf.transpose(1, 2))  # (B, D + 1, D + 1)
    H, g = HG[:, :D, :D], HG[:, :D, D]
    H.diagonal(dim1=1, dim2=2)[:, :J] += pb.cfg.lambda_psi
    g[:, :J] += pb.cfg.lambda_psi * (theta - pb.theta0)
    return H, g
