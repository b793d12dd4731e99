"""Solver kinematics against the hand's own FK, analytic Jacobians against autograd and finite
differences (closest points: tests/kernels/test_capsules.py)."""

from __future__ import annotations

import pytest
import torch

from synmandex.geometry import make_transform, random_rotation_matrix
from synmandex.hands.model import HandModel
from synmandex.kernels.capsules import segment_segment_closest_points
from synmandex.retarget.jacobian import (
    capsule_axes,
    capsule_pairs,
    joint_axes,
    joint_buffers,
    link_poses,
    pair_distance,
    point_jacobian,
    points_on_links,
)


def _pose(hand: HandModel, B: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    q = hand.sample_q(B, gen)
    R = random_rotation_matrix(B, generator=gen, dtype=torch.float64)
    t = torch.randn(B, 3, generator=gen, dtype=torch.float64)
    return q, R, t


@pytest.mark.parametrize("side", ["right", "left"])
def test_solver_kinematics_match_the_hand(side: str, xhand: HandModel, xhand_left: HandModel, gen) -> None:  # type: ignore[no-untyped-def]
    hand = xhand if side == "right" else xhand_left
    buf = joint_buffers(hand)
    q, R, t = _pose(hand, 5, gen)
    fk = hand.forward_kinematics(q, make_transform(R, t))
    T = link_poses(buf, q, R, t)  # (L, 3, 4, B)
    torch.testing.assert_close(T.permute(3, 0, 1, 2), fk.T_world_link[:, :, :3])
    kp = points_on_links(T, buf.keypoint_link, buf.keypoint_offset)  # (N, 3, B)
    torch.testing.assert_close(kp.permute(2, 0, 1), fk.keypoints)
    a, d = capsule_axes(T, buf)  # (C, 3, B)
    caps = hand.capsules(fk)
    torch.testing.assert_close(a.permute(2, 0, 1), caps.a)
    torch.testing.assert_close((a + d).permute(2, 0, 1), caps.b)


@pytest.mark.parametrize("side", ["right", "left"])
def test_point_jacobian_matches_autograd(side: str, xhand: HandModel, xhand_left: HandModel, gen) -> None:  # type: ignore[no-untyped-def]
    hand = xhand if side == "right" else xhand_left
    buf = joint_buffers(hand)
    B = 3
    q, R, t = _pose(hand, B, gen)
    T = link_poses(buf, q, R, t)
    x = points_on_links(T, buf.keypoint_link, buf.keypoint_offset)  # (N, 3, B)
    a, o = (v.permute(2, 0, 1) for v in joint_axes(T, buf))  # (B, J, 3)
    mask = buf.below.to(torch.float64)[:, buf.keypoint_link]  # (J, N)
    J = point_jacobian(x.permute(2, 1, 0).contiguous(), mask[:, None], a, o, buf.revolute)  # (B, J, 3, N)
    for b in range(B):

        def f(qb: torch.Tensor, b: int = b) -> torch.Tensor:
            return hand.forward_kinematics(
                qb[None], make_transform(R[b : b + 1], t[b : b + 1]), "ignore"
            ).keypoints[0]

        ref = torch.autograd.functional.jacobian(f, q[b])  # (N, 3, J)
        torch.testing.assert_close(J[b].permute(2, 1, 0), ref, atol=1e-10, rtol=1e-8)


def test_capsule_pairs_cover_the_hand_self_collision(xhand: HandModel, gen: torch.Generator) -> None:
    pairs = capsule_pairs(xhand)
    buf = joint_buffers(xhand)
    q = xhand.sample_q(64, gen)
    eye = torch.eye(3, dtype=torch.float64).expand(64, 3, 3)
    a, d = capsule_axes(link_poses(buf, q, eye, torch.zeros(64, 3, dtype=torch.float64)), buf)
    ours = pair_distance(a, d, pairs, buf.capsule_radius).amin(0)  # (B,)
    theirs = xhand.self_collision_distance(xhand.forward_kinematics(q)).min(dim=1).values
    # ours holds every capsule pair that came within 5 mm in 2048 samples: where the hand's
    # own check comes close, ours finds the same closest pair or a closer one
    close = theirs < 0.005
    assert bool(close.any())
    assert bool((ours[close] <= theirs[close] + 1e-9).all())


def test_capsule_distance_gradient_matches_finite_differences(xhand: HandModel, gen: torch.Generator) -> None:
    """The self-collision residual's joint gradient: n^T (dc_i/dq - dc_j/dq) with the closest
    points held on their links (as in ``solve_residuals._self_residual``) against central differences."""
    buf = joint_buffers(xhand)
    pairs = capsule_pairs(xhand)
    k = torch.arange(0, pairs.i.numel(), 37)  # a spread of pairs
    i, j = pairs.i[k], pairs.j[k]
    B = 2
    eye = torch.eye(3, dtype=torch.float64).expand(B, 3, 3)
    zero = torch.zeros(B, 3, dtype=torch.float64)

    def dist(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        T = link_poses(buf, q, eye, zero)
        a, d = capsule_axes(T, buf)  # (C, 3, B)
        ci, cj = segment_segment_closest_points(a[i], a[i] + d[i], a[j], a[j] + d[j], dim=-2)  # (S, 3, B)
        n = (ci - cj).norm(dim=1) - buf.capsule_radius[i, None] - buf.capsule_radius[j, None]
        return n, ci, cj, T

    q = xhand.sample_q(B, gen)
    _, ci, cj, T = dist(q)
    n = ((ci - cj) / (ci - cj).norm(dim=1, keepdim=True)).permute(2, 1, 0)  # (B, 3, S)
    a, o = (v.permute(2, 0, 1) for v in joint_axes(T, buf))
    below = buf.below.to(torch.float64)
    Ji = point_jacobian(
        ci.permute(2, 1, 0).contiguous(), below[:, None, pairs.link_i[k]], a, o, buf.revolute
    )  # (B, J, 3, S)
    Jj = point_jacobian(cj.permute(2, 1, 0).contiguous(), below[:, None, pairs.link_j[k]], a, o, buf.revolute)
    grad = (n[:, None] * (Ji - Jj)).sum(2)  # (B, J, S)
    eps = 1e-6
    for jj in range(xhand.num_joints):
        dq = torch.zeros_like(q)
        dq[:, jj] = eps
        fd = (dist(q + dq)[0] - dist(q - dq)[0]) / (2 * eps)  # (S, B)
        torch.testing.assert_close(grad[:, jj], fd.T, atol=1e-6, rtol=1e-4)
