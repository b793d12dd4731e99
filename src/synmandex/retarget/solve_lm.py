"""The batched Levenberg-Marquardt loop of eq. ``retarget`` (:mod:`synmandex.retarget.solve`,
step 3 of its docstring).

:func:`_lm` runs the damped Gauss-Newton steps on every frame at once (per-frame damping, one
batched Cholesky solve per step, joints clamped into their limits with an active set, early
stop) over the cost and normal equations of :mod:`synmandex.retarget.solve_residuals`;
:func:`_rotation_step` is the ``exp(omega)`` of its wrist rotation increments (Rodrigues from
the so(3) generators ``_HAT``). :func:`~synmandex.retarget.solve.retarget_keypoints` runs it
once without the self-collision term on every frame, then in the self-collision passes.
"""

from __future__ import annotations

import torch

from synmandex.retarget.solve_records import _Problem, _State
from synmandex.retarget.solve_residuals import _evaluate, _normal_equations

#: ``hat(w) = (w @ _HAT).view(3, 3)``: the so(3) generators, one row per component of ``w``.
_HAT = torch.tensor(
    [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]],
    dtype=torch.float64,
)


def _rotation_step(omega: torch.Tensor) -> torch.Tensor:
    """``exp(omega)`` (B, 3, 3) for the LM's wrist increments ``omega (B, 3)``: Rodrigues
    ``I + sin t / t K + (1 - cos t) / t^2 K^2`` with ``1 - cos t = 2 sin^2(t / 2)`` (no
    cancellation in float32) and ``sin t / t -> 1`` at ``t = 0``; ``K = hat(omega)`` from one
    small matmul. The values of :func:`synmandex.geometry.so3_exp` in fewer tensor operations."""
    B = omega.shape[0]
    t = omega.square().sum(-1, keepdim=True).sqrt()  # (B, 1)
    safe = t.clamp_min(1e-12)
    small = t <= 1e-6
    a = torch.where(small, 1.0, torch.sin(safe) / safe)[..., None]  # (B, 1, 1)
    b = torch.where(small, 0.5, 2.0 * (torch.sin(0.5 * safe) / safe).square())[..., None]
    K = (omega @ _HAT.to(omega.dtype)).view(B, 3, 3)
    out = torch.baddbmm(K * a, K, K * b)  # a K + b K^2
    out.diagonal(dim1=1, dim2=2).add_(1.0)
    return out


def _lm(
    pb: _Problem, theta: torch.Tensor, R: torch.Tensor, t: torch.Tensor, use_self: bool, iterations: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, _State]:
    """Batched Levenberg-Marquardt on eq. ``retarget``; per-frame damping.

    Each step solves ``(H + mu diag(H)) delta = -g``
    (:func:`~synmandex.retarget.solve_residuals._normal_equations`, one batched Cholesky
    factorisation) and updates ``theta <- clamp(theta + delta_theta)`` (into the
    limits), ``R <- exp(omega) R``, ``t <- t + delta_t``. A step is kept where it lowers the
    cost (then ``mu /= 3``), else dropped (``mu *= 4``). The loop ends after ``iterations``
    steps, or earlier once every frame has converged: its last kept step lowered the cost
    by less than ``cfg.tolerance`` (relative) or its damping has grown past 1e3.

    Returns:
        ``theta (B, J)``, ``R (B, 3, 3)``, ``t (B, 3)`` and the final
        :class:`~synmandex.retarget.solve_records._State`.
    """
    B = theta.shape[0]
    J = theta.shape[1]
    mu0 = pb.cfg.self_damping if use_self else pb.cfg.damping
    mu = torch.full((B,), mu0, dtype=theta.dtype, device=theta.device)
    gain_kept = torch.full((B,), float("inf"), dtype=theta.dtype, device=theta.device)
    st = _evaluate(pb, theta, R, t, use_self)
    for _ in range(iterations):
        H, g = _normal_equations(pb, theta, t, st, use_self)
        # joints on a limit that the descent direction pushes further out stay fixed this step
        fixed = ((theta <= pb.lower) & (g[:, :J] > 0)) | ((theta >= pb.upper) & (g[:, :J] < 0))  # (B, J)
        free = torch.cat([~fixed, fixed.new_ones(B, 6)], 1).to(H.dtype)  # (B, D)
        H = H * free[:, :, None] * free[:, None, :]
        g = g * free
        diag = torch.diagonal(H, dim1=1, dim2=2)  # (B, D)
        A = H + torch.diag_embed(mu[:, None] * diag + 1e-9 + (1.0 - free))
        L, info = torch.linalg.cholesky_ex(A)  # (B, D, D)
        delta = -torch.cholesky_solve(g[..., None], L).squeeze(-1)  # (B, D)
        delta = torch.where((info == 0)[:, None], delta, torch.zeros_like(delta))
        theta_new = torch.maximum(torch.minimum(theta + delta[:, :J], pb.upper), pb.lower)
        R_new = _rotation_step(delta[:, J : J + 3]) @ R
        t_new = t + delta[:, J + 3 :]
        new = _evaluate(pb, theta_new, R_new, t_new, use_self)
        ok = (new.cost < st.cost) & (info == 0)  # (B,)
        gain = (st.cost - new.cost) / st.cost.clamp_min(1e-12)  # (B,)
        st = new.where(ok, st)
        theta = torch.where(ok[:, None], theta_new, theta)
        R = torch.where(ok[:, None, None], R_new, R)
        t = torch.where(ok[:, None], t_new, t)
        mu = torch.where(ok, mu / 3.0, mu * 4.0).clamp(1e-7, 1e4)
        gain_kept = torch.where(ok, gain, gain_kept)
        if bool(((gain_kept < pb.cfg.tolerance) | (mu > 1e3)).all()):
            break
    return theta, R, t, st
