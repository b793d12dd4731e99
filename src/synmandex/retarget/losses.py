"""GeoRT criteria (paper appendix "Retargeting Objective Terms") as pure batched kernels.

Shapes: B batch, F fingertips (or keypoints), P points of a reachable cloud, S pairs.
Every function returns a scalar (the batch mean of its per-sample sum) unless noted, is
differentiable in the robot positions, and never mutates its inputs.
"""

from __future__ import annotations

import torch


def direction_loss(dx_robot: torch.Tensor, delta_human: torch.Tensor, eps: float = 1e-9) -> torch.Tensor:
    """Motion preservation, eq. ``app_geort_dir``: sum_i E[1 - cos(dx_R_i, delta_i)].

    Args:
        dx_robot: (B, F, 3) robot keypoint displacements ``x_R(g(X + delta)) - x_R(g(X))``.
        delta_human: (B, F, 3) the human displacements, expressed in the robot's axes.
        eps: the paper's epsilon in the denominator.

    Returns:
        Scalar: mean over B of the sum over F.
    """
    dot = (dx_robot * delta_human).sum(-1)  # (B, F)
    den = dx_robot.norm(dim=-1) * delta_human.norm(dim=-1) + eps  # (B, F)
    out: torch.Tensor = (1.0 - dot / den).sum(-1).mean()
    return out


def chamfer_loss(x: torch.Tensor, cloud: torch.Tensor) -> torch.Tensor:
    """Coverage, eq. ``app_geort_cov``: per keypoint the symmetric Chamfer distance.

    ``CD(A, B) = mean_a min_b |a - b|^2 + mean_b min_a |a - b|^2`` between the batch's robot
    keypoints ``A = {x[m, i]}_m`` and the reachable cloud ``B = cloud[i]``, summed over i.

    Steps: the nearest neighbours in both directions are found without autograd from one
    batched matmul (``|a|^2 + |b|^2 - 2 a.b``); the distances to them are then recomputed
    exactly with autograd, so the backward pass touches (F, B + P, 3) tensors, never
    (F, B, P). The gradient is the same as that of the ``min`` (a subgradient at ties).

    Args:
        x: (B, F, 3) robot keypoints of the batch.
        cloud: (F, P, 3) FK-sampled reachable positions of each keypoint.

    Returns:
        Scalar (squared length units of the inputs).
    """
    a = x.transpose(0, 1)  # (F, B, 3)
    with torch.no_grad():
        d2 = (
            a.square().sum(-1, keepdim=True)
            + cloud.square().sum(-1)[:, None, :]
            - 2.0 * a @ cloud.transpose(1, 2)
        )  # (F, B, P)
        nn_ab = d2.argmin(dim=2)  # (F, B) nearest cloud point of each keypoint
        nn_ba = d2.argmin(dim=1)  # (F, P) nearest keypoint of each cloud point
    near_b = torch.gather(cloud, 1, nn_ab[..., None].expand(-1, -1, 3))  # (F, B, 3)
    near_a = torch.gather(a, 1, nn_ba[..., None].expand(-1, -1, 3))  # (F, P, 3)
    ab = (a - near_b).square().sum(-1).mean(dim=1)  # (F,)
    ba = (near_a - cloud).square().sum(-1).mean(dim=1)  # (F,)
    return (ab + ba).sum()


def flatness_loss(x_plus: torch.Tensor, x_mid: torch.Tensor, x_minus: torch.Tensor) -> torch.Tensor:
    """Flatness, eq. ``app_geort_flat``: E ||x(X + d) - 2 x(X) + x(X - d)||^2 summed over keypoints.

    Args:
        x_plus, x_mid, x_minus: (B, F, 3).

    Returns:
        Scalar (m^2).
    """
    return (x_plus - 2.0 * x_mid + x_minus).square().sum(-1).sum(-1).mean()


def pinch_loss(
    tips_human: torch.Tensor,
    tips_robot: torch.Tensor,
    pairs: torch.Tensor,
    tau_human: float,
    tau_robot: float,
) -> torch.Tensor:
    """Pinch preservation, eq. ``app_geort_pinch``.

    ``sum_(i,j) 1[|h_i - h_j| < tau_H] max(0, |r_i - r_j| - tau_R)^2``.

    Args:
        tips_human: (B, F, 3) human fingertips (any frame, human scale).
        tips_robot: (B, F, 3) robot fingertips.
        pairs: (S, 2) long, fingertip pairs.
        tau_human, tau_robot: thresholds (m).

    Returns:
        Scalar: mean over B of the per-sample sum over pairs.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    dh = (tips_human[:, i] - tips_human[:, j]).norm(dim=-1)  # (B, S)
    dr = (tips_robot[:, i] - tips_robot[:, j]).norm(dim=-1)  # (B, S)
    active = (dh < tau_human).to(dr.dtype)
    out: torch.Tensor = (active * torch.relu(dr - tau_robot).square()).sum(-1).mean()
    return out


def self_collision_loss(pair_distance: torch.Tensor, margin: float) -> torch.Tensor:
    """Self-collision: ``sum_pairs max(0, margin - d)^2`` per sample, batch mean.

    Args:
        pair_distance: (B, S) signed capsule-pair distances (``HandModel.self_collision_distance``).
        margin: the clearance asked for (m).
    """
    out: torch.Tensor = torch.relu(margin - pair_distance).square().sum(-1).mean()
    return out


def self_collision_per_sample(pair_distance: torch.Tensor, margin: float) -> torch.Tensor:
    """(B,) ``sum_pairs max(0, margin - d)^2``: the per-sample form of :func:`self_collision_loss`."""
    out: torch.Tensor = torch.relu(margin - pair_distance).square().sum(-1)
    return out
