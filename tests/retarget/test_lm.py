"""The batched Levenberg-Marquardt solve of eq. ``retarget``: its gradient against autograd, its
optimum against scipy's bounded least squares, determinism and batch independence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.optimize import least_squares

from synmandex.geometry import make_transform, random_rotation_matrix, so3_exp
from synmandex.hands.model import HandModel
from synmandex.retarget.correspondence import correspondence
from synmandex.retarget.geort import GeoRTMap
from synmandex.retarget.solve import (
    RetargetConfig,
    _build_problem,
    keypoint_weights,
    retarget_keypoints,
)
from synmandex.retarget.solve_lm import _lm
from synmandex.retarget.solve_residuals import _evaluate, _normal_equations


def _targets(hand: HandModel, B: int, gen: torch.Generator, noise_m: float) -> tuple[torch.Tensor, ...]:
    """Matched keypoint targets (B, M, 3) made by the robot's FK plus noise, the pose that made
    them (q, R, t) and a perturbed start (q0, R0, t0)."""
    corr = correspondence(hand)
    span = (hand.upper - hand.lower) * hand.closing_direction.clamp(0, 1)
    q = hand.q_open + 0.5 * torch.rand(B, hand.num_joints, generator=gen, dtype=torch.float64) * span
    q = torch.maximum(torch.minimum(q, hand.upper), hand.lower)
    R = random_rotation_matrix(B, generator=gen, dtype=torch.float64)
    t = 0.1 * torch.randn(B, 3, generator=gen, dtype=torch.float64)
    x = hand.forward_kinematics(q, make_transform(R, t)).keypoints[:, corr.robot_index]  # (B, M, 3)
    x = x + noise_m * torch.randn(x.shape, generator=gen, dtype=torch.float64)
    q0 = torch.maximum(
        torch.minimum(q + 0.2 * torch.randn(q.shape, generator=gen, dtype=torch.float64), hand.upper),
        hand.lower,
    )
    R0 = so3_exp(0.1 * torch.randn(B, 3, generator=gen, dtype=torch.float64)) @ R
    t0 = t + 0.01 * torch.randn(B, 3, generator=gen, dtype=torch.float64)
    return x, q, q0, R0, t0


def test_gradient_matches_autograd(xhand: HandModel, gen: torch.Generator) -> None:
    """``g = A^T r`` of the normal equations is half the cost gradient (keypoints, prior, pinch
    and self-collision rows), the wrist as a left increment ``exp(omega) R``; H is symmetric PSD."""
    B = 4
    x, _, q0, R0, t0 = _targets(xhand, B, gen, 0.01)
    # thumb pressed into the palm on every frame: active self-collision residuals
    names = xhand.joint_names
    q = q0.clone()
    q[:, names.index("right_hand_thumb_bend_joint")] = 1.8
    q[:, names.index("right_hand_thumb_rota_joint1")] = 1.7
    q[:, names.index("right_hand_thumb_rota_joint2")] = 1.5
    cfg = RetargetConfig(self_margin_m=0.004)
    S = correspondence(xhand).pinch_pairs.shape[0]
    pb = _build_problem(xhand, x, q0, torch.ones(B, S, dtype=torch.float64), cfg)
    st = _evaluate(pb, q, R0, t0, use_self=True)
    H, g = _normal_equations(pb, q, t0, st, use_self=True)

    v = torch.zeros(B, xhand.num_joints + 6, dtype=torch.float64, requires_grad=True)
    J = xhand.num_joints
    cost = _evaluate(pb, q + v[:, :J], so3_exp(v[:, J : J + 3]) @ R0, t0 + v[:, J + 3 :], use_self=True).cost
    (grad,) = torch.autograd.grad(cost.sum(), v)
    assert float(_self_min_active(pb, st)) > 0  # self residuals took part
    torch.testing.assert_close(g, 0.5 * grad, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(H, H.transpose(1, 2))
    assert float(torch.linalg.eigvalsh(H).min()) > -1e-8


def _self_min_active(pb, st) -> torch.Tensor:  # type: ignore[no-untyped-def]
    from synmandex.retarget.solve_residuals import _self_residual

    res = _self_residual(pb, st.self_d)
    return (res > 0).sum()


def _reference_residuals(
    hand: HandModel, x: np.ndarray, q0: np.ndarray, R0: np.ndarray, pinch: np.ndarray, cfg: RetargetConfig
):  # type: ignore[no-untyped-def]
    """Residuals of eq. ``retarget`` (cm; no self-collision) for scipy, written from the docs
    with the hand's own FK: ``z = (theta, omega, t)``, wrist ``exp(omega) R0``; rows of ``Z``
    (n, D) at once. Returns ``(fun, jac)``, ``jac`` by central differences."""
    corr = correspondence(hand)
    w = keypoint_weights(corr, cfg, torch.float64).sqrt().numpy()  # (M,)
    tip = corr.tip_in_matched.numpy()
    pairs = corr.pinch_pairs.numpy()
    J = hand.num_joints

    def batch(Z: np.ndarray) -> np.ndarray:
        zt = torch.tensor(Z)  # (n, D)
        R = so3_exp(zt[:, J : J + 3]) @ torch.tensor(R0)
        T = make_transform(R, zt[:, J + 3 :])
        kp = hand.forward_kinematics(zt[:, :J], T, limits="ignore").keypoints[:, corr.robot_index].numpy()
        r_kp = (w[None, :, None] * (kp - x[None]) * 100.0).reshape(len(Z), -1)
        r_prior = np.sqrt(cfg.lambda_psi) * (Z[:, :J] - q0)
        gaps = np.linalg.norm(kp[:, tip[pairs[:, 0]]] - kp[:, tip[pairs[:, 1]]], axis=-1) * 100.0
        r_pinch = np.sqrt(cfg.lambda_pinch) * pinch * np.maximum(0.0, gaps - cfg.pinch_robot_m * 100.0)
        return np.concatenate([r_kp, r_prior, r_pinch], axis=1)  # (n, R)

    def fun(z: np.ndarray) -> np.ndarray:
        return batch(z[None])[0]

    def jac(z: np.ndarray) -> np.ndarray:
        h = 1e-6
        E = np.eye(z.size) * h
        r = batch(np.concatenate([z + E, z - E]))  # (2D, R)
        return ((r[: z.size] - r[z.size :]) / (2 * h)).T  # (R, D)

    return fun, jac


def test_lm_reaches_the_scipy_optimum(xhand: HandModel, gen: torch.Generator) -> None:
    """From the same start, the batched LM ends at the cost of scipy's bounded trust-region
    least squares (float64, central-difference Jacobian of an independent residual function)
    on each frame. Smooth frames (no pinch hinge: at its kink both solvers crawl)."""
    B = 3
    x, _, q0, R0, t0 = _targets(xhand, B, gen, 0.008)
    S = correspondence(xhand).pinch_pairs.shape[0]
    pinch = torch.zeros(B, S, dtype=torch.float64)
    cfg = RetargetConfig(tolerance=0.0)
    pb = _build_problem(xhand, x, q0, pinch, cfg)
    theta, R, t, st = _lm(pb, q0.clone(), R0, t0, False, 60)
    J = xhand.num_joints
    lo = np.concatenate([xhand.lower.numpy(), np.full(6, -np.inf)])
    hi = np.concatenate([xhand.upper.numpy(), np.full(6, np.inf)])
    for b in range(B):
        fun, jac = _reference_residuals(
            xhand, x[b].numpy(), q0[b].numpy(), R0[b].numpy(), pinch[b].numpy(), cfg
        )
        z0 = np.concatenate([q0[b].numpy(), np.zeros(3), t0[b].numpy()])
        ref = least_squares(
            fun, z0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10
        )
        ours = np.concatenate([theta[b].numpy(), _log(R[b] @ R0[b].T), t[b].numpy()])
        c_ours, c_ref = float((fun(ours) ** 2).sum()), 2.0 * float(ref.cost)
        assert c_ours == pytest.approx(float(st.cost[b]), rel=1e-9)  # same cost as ours computes
        assert c_ours <= c_ref * (1 + 1e-7)
        np.testing.assert_allclose(ours[:J], ref.x[:J], atol=1e-3)


def _log(R: torch.Tensor) -> np.ndarray:
    from synmandex.geometry import so3_log

    return so3_log(R[None])[0].numpy()


def _human_like(hand: HandModel, B: int, gen: torch.Generator) -> torch.Tensor:
    """A (B, 21, 3) MediaPipe set from noisy robot keypoints, DIPs halfway PIP -> tip."""
    corr = correspondence(hand)
    x, *_ = _targets(hand, B, gen, 0.005)
    kp = torch.zeros(B, 21, 3, dtype=torch.float64)
    kp[:, corr.human_index] = x
    for dip in (7, 11, 15, 19):
        kp[:, dip] = 0.5 * (kp[:, dip - 1] + kp[:, dip + 1])
    return kp


def test_retarget_is_deterministic_and_batch_independent(xhand: HandModel, tiny_map: GeoRTMap, gen) -> None:  # type: ignore[no-untyped-def]
    kp = _human_like(xhand, 6, gen)
    cfg = RetargetConfig(scale=1.0, tolerance=0.0)
    a = retarget_keypoints(xhand, tiny_map, kp, cfg)
    b = retarget_keypoints(xhand, tiny_map, kp, cfg)
    for f in dataclasses.fields(a):
        if f.name.endswith("seconds") or f.name.startswith("seconds"):
            continue
        assert torch.equal(getattr(a, f.name), getattr(b, f.name)), f.name
    # fixed iterations: every frame's solve is its own, whatever else is in the batch
    part = retarget_keypoints(xhand, tiny_map, kp[2:4], cfg)
    torch.testing.assert_close(part.q, a.q[2:4], atol=1e-4, rtol=0)
    torch.testing.assert_close(part.T_input_wrist, a.T_input_wrist[2:4], atol=1e-4, rtol=0)


def test_early_stop_keeps_the_optimum(xhand: HandModel, tiny_map: GeoRTMap, gen) -> None:  # type: ignore[no-untyped-def]
    """Stopping on the relative-gain tolerance costs (almost) nothing against running all
    the iterations."""
    kp = _human_like(xhand, 8, gen)
    full = retarget_keypoints(xhand, tiny_map, kp, RetargetConfig(scale=1.0, iterations=30, tolerance=0.0))
    early = retarget_keypoints(xhand, tiny_map, kp, RetargetConfig(scale=1.0, iterations=30, tolerance=1e-4))
    assert float(early.fingertip_err_m.mean()) <= float(full.fingertip_err_m.mean()) + 2e-4


def test_new_config_fields_are_checked() -> None:
    from synmandex.errors import ConfigError

    with pytest.raises(ConfigError, match="self_damping"):
        RetargetConfig(self_damping=0.0)
    with pytest.raises(ConfigError, match="tolerance"):
        RetargetConfig(tolerance=-1.0)
