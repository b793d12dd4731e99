"""Analytic keypoint Jacobians against autograd, closest points against brute force."""

from __future__ import annotations

import pytest
import torch

from synmandex.geometry import make_transform, random_rotation_matrix
from synmandex.hands.model import HandModel
from synmandex.retarget.jacobian import (
    capsule_pairs,
    joint_buffers,
    keypoint_jacobian,
    segment_closest_points,
)


@pytest.mark.parametrize("side", ["right", "left"])
def test_keypoint_jacobian_matches_autograd(side: str, xhand: HandModel, xhand_left: HandModel, gen) -> None:  # type: ignore[no-untyped-def]
    hand = xhand if side == "right" else xhand_left
    buf = joint_buffers(hand)
    B = 3
    q = hand.sample_q(B, gen)
    T = make_transform(
        random_rotation_matrix(B, generator=gen, dtype=torch.float64),
        torch.randn(B, 3, generator=gen, dtype=torch.float64),
    )
    fk = hand.forward_kinematics(q, T)
    J = keypoint_jacobian(fk.T_world_link, fk.keypoints, buf.keypoint_link, buf)  # (B, N, 3, J)
    for b in range(B):

        def f(qb: torch.Tensor, b: int = b) -> torch.Tensor:
            return hand.forward_kinematics(qb[None], T[b : b + 1], limits="ignore").keypoints[0]

        ref = torch.autograd.functional.jacobian(f, q[b])  # (N, 3, J)
        torch.testing.assert_close(J[b], ref, atol=1e-10, rtol=1e-8)


def test_segment_closest_points_brute_force(gen: torch.Generator) -> None:
    p0, p1, q0, q1 = (torch.randn(200, 3, generator=gen, dtype=torch.float64) for _ in range(4))
    q1[:10] = q0[:10]  # degenerate segments (points)
    p1[10:20] = p0[10:20] + 1e-3 * (q1[10:20] - q0[10:20])  # near-parallel short segments
    cp, cq = segment_closest_points(p0, p1, q0, q1)
    s = torch.linspace(0, 1, 401, dtype=torch.float64)
    P = p0[:, None] + s[None, :, None] * (p1 - p0)[:, None]  # (200, S, 3)
    Q = q0[:, None] + s[None, :, None] * (q1 - q0)[:, None]
    brute = torch.cdist(P, Q).flatten(1).min(dim=1).values
    got = (cp - cq).norm(dim=-1)
    assert bool((got <= brute + 1e-12).all())
    assert float((brute - got).max()) < 5e-3 * float(
        (p1 - p0).norm(dim=-1).max() + (q1 - q0).norm(dim=-1).max()
    )


def test_capsule_pairs_cover_the_hand_self_collision(xhand: HandModel, gen: torch.Generator) -> None:
    pairs = capsule_pairs(xhand)
    q = xhand.sample_q(64, gen)
    fk = xhand.forward_kinematics(q)
    caps = xhand.capsules(fk)
    ci, cj = segment_closest_points(
        caps.a[:, pairs.i], caps.b[:, pairs.i], caps.a[:, pairs.j], caps.b[:, pairs.j]
    )
    ours = ((ci - cj).norm(dim=-1) - caps.radius[pairs.i] - caps.radius[pairs.j]).min(dim=1).values
    theirs = xhand.self_collision_distance(fk).min(dim=1).values
    # ours is a superset of link pairs, so never larger where theirs comes close
    close = theirs < 0.005
    assert bool(close.any())
    assert bool((ours[close] <= theirs[close] + 1e-9).all())


def test_capsule_distance_gradient_matches_finite_differences(xhand: HandModel, gen: torch.Generator) -> None:
    """The self-collision residual's joint gradient: n^T (dc_i/dq - dc_j/dq) with the closest
    points held on their links (as in ``solve._self_residual``) against central differences."""
    buf = joint_buffers(xhand)
    pairs = capsule_pairs(xhand)
    k = torch.arange(0, pairs.i.numel(), 37)  # a spread of pairs
    i, j = pairs.i[k], pairs.j[k]

    def dist(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, object]:
        fk = xhand.forward_kinematics(q, limits="ignore")
        caps = xhand.capsules(fk)
        ci, cj = segment_closest_points(caps.a[:, i], caps.b[:, i], caps.a[:, j], caps.b[:, j])
        return (ci - cj).norm(dim=-1) - caps.radius[i] - caps.radius[j], ci, cj, fk

    q = xhand.sample_q(2, gen)
    _, ci, cj, fk = dist(q)
    n = (ci - cj) / (ci - cj).norm(dim=-1, keepdim=True)  # (B, S, 3)
    S = k.numel()
    Ji = keypoint_jacobian(
        fk.T_world_link.repeat_interleave(S, 0),
        ci.reshape(-1, 1, 3),
        pairs.link_i[k].repeat(2),
        buf,
        per_row=True,
    ).reshape(2, S, 3, -1)
    Jj = keypoint_jacobian(
        fk.T_world_link.repeat_interleave(S, 0),
        cj.reshape(-1, 1, 3),
        pairs.link_j[k].repeat(2),
        buf,
        per_row=True,
    ).reshape(2, S, 3, -1)
    grad = (n[..., None] * (Ji - Jj)).sum(-2)  # (B, S, J)
    eps = 1e-6
    for jj in range(xhand.num_joints):
        dq = torch.zeros_like(q)
        dq[:, jj] = eps
        fd = (dist(q + dq)[0] - dist(q - dq)[0]) / (2 * eps)  # (B, S)
        torch.testing.assert_close(grad[..., jj], fd, atol=1e-6, rtol=1e-4)
