"""GeoRT terms against hand-computed small cases, brute force and finite differences."""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial.distance import cdist

from synmandex.retarget import losses


def test_direction_loss_small_cases() -> None:
    d = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]])  # (1, 2, 3)
    # same directions: 0; opposite: 2 per keypoint; orthogonal: 1
    assert float(losses.direction_loss(d, 3 * d, eps=0.0)) == 0.0
    assert math.isclose(float(losses.direction_loss(-d, d, eps=0.0)), 4.0)
    orth = torch.tensor([[[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]])
    assert math.isclose(float(losses.direction_loss(orth, d, eps=0.0)), 2.0)
    # 60 degrees: 1 - cos = 0.5, averaged over a batch of two
    a = torch.tensor([[[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]])
    b = torch.tensor([[[0.5, math.sqrt(3) / 2, 0.0]], [[1.0, 0.0, 0.0]]])
    assert math.isclose(float(losses.direction_loss(a, b, eps=0.0)), 0.25, rel_tol=1e-6)


def test_pinch_loss_small_case() -> None:
    h = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.05, 0, 0]]])  # thumb, index (1 cm), middle (5 cm)
    r = torch.tensor([[[0.0, 0, 0], [0.03, 0, 0], [0.10, 0, 0]]])
    pairs = torch.tensor([[0, 1], [0, 2]])
    # only (0, 1) is a human pinch; robot gap 3 cm, tau_R 1 cm -> (0.02)^2
    got = float(losses.pinch_loss(h, r, pairs, tau_human=0.02, tau_robot=0.01))
    assert math.isclose(got, 0.02**2, rel_tol=1e-5)
    assert float(losses.pinch_loss(h, r, pairs, tau_human=0.005, tau_robot=0.01)) == 0.0


def test_flatness_of_a_linear_response_is_zero() -> None:
    x = torch.randn(4, 5, 3, dtype=torch.float64)
    d = torch.randn(4, 5, 3, dtype=torch.float64)
    assert float(losses.flatness_loss(x + d, x, x - d)) < 1e-24
    got = float(losses.flatness_loss(x + d, x, x))  # second difference = d
    assert math.isclose(got, float(d.square().sum((1, 2)).mean()), rel_tol=1e-12)


def test_chamfer_matches_brute_force_and_its_gradient(gen: torch.Generator) -> None:
    x = torch.randn(7, 2, 3, generator=gen, dtype=torch.float64)
    cloud = torch.randn(2, 11, 3, generator=gen, dtype=torch.float64)
    want = 0.0
    for f in range(2):
        d2 = cdist(x[:, f].numpy(), cloud[f].numpy()) ** 2
        want += d2.min(1).mean() + d2.min(0).mean()
    x.requires_grad_(True)
    got = losses.chamfer_loss(x, cloud)
    assert np.isclose(float(got.detach()), want, rtol=1e-12)
    (g,) = torch.autograd.grad(got, x)
    # finite differences (nearest neighbours do not change for small steps at random points)
    eps = 1e-6
    fd = torch.zeros_like(x)
    with torch.no_grad():
        for idx in np.ndindex(*x.shape):
            xp, xm = x.clone(), x.clone()
            xp[idx] += eps
            xm[idx] -= eps
            fd[idx] = (losses.chamfer_loss(xp, cloud) - losses.chamfer_loss(xm, cloud)) / (2 * eps)
    torch.testing.assert_close(g, fd, atol=1e-6, rtol=1e-5)


def test_self_collision_terms() -> None:
    d = torch.tensor([[0.01, -0.001], [0.0005, 0.02]])
    per = losses.self_collision_per_sample(d, margin=0.001)
    torch.testing.assert_close(per, torch.tensor([0.002**2, 0.0005**2]))
    assert math.isclose(float(losses.self_collision_loss(d, 0.001)), float(per.mean()))
