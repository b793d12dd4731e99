"""Energy terms: values on known cases, gradients, and that optimising the force-closure
surrogate produces real force closure."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.optimize import minimize
from scipy.stats import spearmanr

from synmandex.errors import ShapeError
from synmandex.grasp.energy import (
    contact_distance_energy,
    joint_limit_energy,
    logsumexp_last,
    lowest_directions,
    margin_energy,
    net_wrench_energy,
    penetration_energy,
    separating_directions,
    soft_fc_margin,
    sphere_directions,
    worst_directions,
)
from synmandex.grasp.wrench import edge_wrenches, q_fc, q_fc_from_wrenches

D = torch.float64
DIRS = sphere_directions(2048, dtype=D)


def _sphere(u: torch.Tensor, r: float = 0.05) -> tuple[torch.Tensor, torch.Tensor]:
    u = u / u.norm(dim=-1, keepdim=True)
    return r * u, -u


def test_sphere_directions_unit_symmetric() -> None:
    d = sphere_directions(10, dtype=D)
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(10, dtype=D))
    torch.testing.assert_close(d[:5], -d[5:])
    assert torch.equal(d, sphere_directions(10, dtype=D))


def test_soft_margin_ranks_grasps_like_q_fc(gen: torch.Generator) -> None:
    u = torch.randn(60, 4, 3, generator=gen, dtype=D)
    p, n = _sphere(u)
    w = edge_wrenches(p, n, 0.05)
    soft = soft_fc_margin(w, DIRS)
    hard = q_fc(p, n, 0.05)
    assert (hard > 0).sum() >= 5
    assert spearmanr(soft.numpy(), hard.numpy()).statistic > 0.7
    # Force-closure grasps score higher on average than non-closure ones.
    assert soft[hard > 0].mean() > soft[hard == 0].mean()


def test_soft_margin_mask_and_shapes() -> None:
    p, n = _sphere(torch.tensor([[[1.0, 0, 0], [-1, 0, 0], [0, 1, 0]]], dtype=D))
    w = edge_wrenches(p, n, 0.05)  # (1, 24, 6)
    mask = torch.ones(1, 24, dtype=torch.bool)
    torch.testing.assert_close(soft_fc_margin(w, DIRS, mask), soft_fc_margin(w, DIRS))
    mask[:, 16:] = False
    torch.testing.assert_close(soft_fc_margin(w, DIRS, mask), soft_fc_margin(w[:, :16], DIRS))
    with pytest.raises(ShapeError):
        soft_fc_margin(w[0], DIRS)
    with pytest.raises(ShapeError):
        soft_fc_margin(w, DIRS[:, :5])
    with pytest.raises(ShapeError):
        soft_fc_margin(w, DIRS, mask[:, :5])


def test_soft_margin_gradient_matches_finite_differences(gen: torch.Generator) -> None:
    u = torch.randn(1, 4, 3, generator=gen, dtype=D).requires_grad_(True)

    def f(x: torch.Tensor) -> torch.Tensor:
        p, n = _sphere(x)
        return soft_fc_margin(edge_wrenches(p, n, 0.05), DIRS[:256], tau_w=0.05, tau_d=0.05)

    assert torch.autograd.gradcheck(f, (u,), eps=1e-6, atol=1e-5)


def test_ascending_soft_margin_reaches_force_closure() -> None:
    # Three contacts bunched on one side of a sphere: not force closure.
    u = torch.tensor([[[1.0, 0.1, 0.0], [1.0, -0.1, 0.05], [1.0, 0.0, -0.1]]], dtype=D)
    p, n = _sphere(u)
    assert q_fc(p, n, 0.05).item() == 0.0
    x = u.clone().requires_grad_(True)
    opt = torch.optim.Adam([x], lr=0.05)
    dirs = DIRS[::4]  # 512 directions are enough to find force closure
    for _ in range(60):
        p, n = _sphere(x)
        loss = -soft_fc_margin(edge_wrenches(p, n, 0.05), dirs).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    p, n = _sphere(x.detach())
    assert q_fc(p, n, 0.05).item() > 0.1


def test_net_wrench_energy_closed_form() -> None:
    p, n = _sphere(torch.tensor([[[1.0, 0, 0], [-1, 0, 0]]], dtype=D))
    assert net_wrench_energy(p, n, 0.05).item() == pytest.approx(0.0, abs=1e-20)
    p1, n1 = _sphere(torch.tensor([[[1.0, 0, 0]]], dtype=D))
    assert net_wrench_energy(p1, n1, 0.05).item() == pytest.approx(1.0)
    # Off-centre normal force: torque |p x n| / L.
    p2 = torch.tensor([[[0.0, 0.1, 0.0]]], dtype=D)
    n2 = torch.tensor([[[1.0, 0.0, 0.0]]], dtype=D)
    assert net_wrench_energy(p2, n2, 0.05).item() == pytest.approx(1.0 + (0.1 / 0.05) ** 2)
    with pytest.raises(ShapeError):
        net_wrench_energy(p2, n2[:, :, :2], 0.05)


def test_simple_terms() -> None:
    d = torch.tensor([[0.01, -0.002, -0.003, 0.5]], dtype=D)
    assert penetration_energy(d).item() == pytest.approx(0.005)
    assert penetration_energy(d, torch.tensor([[True, True, False, True]])).item() == pytest.approx(0.002)
    assert margin_energy(d, margin=0.005).item() == pytest.approx(0.0 + 0.007 + 0.008)
    assert contact_distance_energy(d).item() == pytest.approx(0.515)
    q = torch.tensor([[0.5, -0.2, 2.0]], dtype=D)
    lo = torch.tensor([0.0, 0.0, 0.0], dtype=D)
    hi = torch.tensor([1.0, 1.0, 1.5], dtype=D)
    assert joint_limit_energy(q, lo, hi).item() == pytest.approx(0.7)
    with pytest.raises(ShapeError):
        joint_limit_energy(q, lo[:2], hi[:2])
    assert math.isfinite(penetration_energy(d).item())


def _hull_distance(w: np.ndarray) -> float:
    """Distance from the origin to conv(w) (an independent QP, SLSQP over simplex weights)."""
    m = w.shape[0]
    res = minimize(
        lambda lam: float(np.sum((lam @ w) ** 2)),
        np.full(m, 1.0 / m),
        jac=lambda lam: 2 * w @ (lam @ w),
        bounds=[(0.0, 1.0)] * m,
        constraints=[{"type": "eq", "fun": lambda lam: lam.sum() - 1.0}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    return float(np.sqrt(max(res.fun, 0.0)))


def test_worst_and_separating_directions_against_the_hard_margin(gen: torch.Generator) -> None:
    # Force closure: the smallest support over the sphere is Q_FC (distance to the nearest facet).
    # Not force closure: it is minus the distance from the origin to the wrench hull (a QP).
    u = torch.randn(6, 4, 3, generator=gen, dtype=D)
    u[3:, :, 2] = u[3:, :, 2].abs() + 0.5  # three one-sided sets (upper hemisphere)
    p, n = _sphere(u)
    w = edge_wrenches(p, n, 0.05, 0.5, 8)  # (6, 32, 6)
    qfc = q_fc_from_wrenches(w)
    ref = torch.tensor(
        [float(qfc[b]) if qfc[b] > 0 else -_hull_distance(w[b].numpy()) for b in range(6)], dtype=D
    )  # the true minimum support over the unit sphere
    assert (ref < 0).sum() >= 2  # the case mix has failing sets

    def support(d: torch.Tensor) -> torch.Tensor:  # (B, K, 6) -> (B,) best hard support
        return (d @ w.transpose(1, 2)).max(dim=-1).values.min(dim=-1).values

    fixed = support(sphere_directions(512, dtype=D).expand(6, -1, -1))
    start = lowest_directions(w, sphere_directions(512, dtype=D), 4)
    torch.testing.assert_close(support(start), fixed)
    d = worst_directions(w, start, steps=400, tau=0.005)
    torch.testing.assert_close(d.norm(dim=-1), torch.ones(6, 4, dtype=D))
    found = support(d)
    assert (found >= ref - 1e-9).all()  # no direction beats the true minimum
    assert (found <= fixed + 1e-9).all()  # descent improves on the fixed set
    # Gilbert: the failing direction and the hull distance of the failing sets
    sep, dist = separating_directions(w, iterations=256)
    s_sep = (sep.unsqueeze(1) @ w.transpose(1, 2)).squeeze(1).max(dim=-1).values  # (B,)
    out = ref < 0
    assert (s_sep[out] >= ref[out] - 1e-9).all()
    assert (s_sep[out] < 0).all()
    torch.testing.assert_close(dist[out], -ref[out], atol=0.02, rtol=0.0)
    assert (dist[~out] < 0.01).all()  # origin inside: the nearest point tends to it
    # masked-out wrenches are ignored: masking all but one contact's edges leaves a failing set
    mask = torch.zeros(6, 32, dtype=torch.bool)
    mask[:, :8] = True
    _, d1 = separating_directions(w, mask)
    assert (d1 > 0.05).all()
    _, d0 = separating_directions(w, torch.zeros(6, 32, dtype=torch.bool))
    assert (d0 == 0).all()


def test_worst_directions_lower_the_soft_margin_and_check_shapes(gen: torch.Generator) -> None:
    u = torch.randn(4, 5, 3, generator=gen, dtype=D)
    p, n = _sphere(u)
    w = edge_wrenches(p, n, 0.05, 0.5, 4)
    dirs = sphere_directions(64, dtype=D)
    worst = worst_directions(w, lowest_directions(w, dirs, 8), steps=50)
    q0 = soft_fc_margin(w, dirs, tau_w=0.01, tau_d=0.01)
    q1 = soft_fc_margin(w, dirs, tau_w=0.01, tau_d=0.01, extra_directions=worst)
    assert (q1 < q0).all()  # the worst directions pull the soft minimum down towards the hard one
    with pytest.raises(ShapeError, match="extra_directions"):
        soft_fc_margin(w, dirs, extra_directions=worst[:2])
    with pytest.raises(ShapeError, match="start"):
        worst_directions(w, worst[:, :, :3])


def test_logsumexp_last_matches_torch_and_gradcheck(gen: torch.Generator) -> None:
    x = torch.randn(3, 5, 7, generator=gen, dtype=D) * 20
    x[..., ::3] -= 200  # terms far below the largest: clamped, still equal to torch's result
    torch.testing.assert_close(logsumexp_last(x), torch.logsumexp(x, dim=-1), rtol=1e-12, atol=1e-12)
    xs = x[:1, :2].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(logsumexp_last, (xs,))
    (g,) = torch.autograd.grad(logsumexp_last(xs).sum(), xs)
    torch.testing.assert_close(g, torch.softmax(xs.detach(), dim=-1))
