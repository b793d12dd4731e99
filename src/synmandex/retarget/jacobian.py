"""Analytic keypoint Jacobians of a robot hand, for the Levenberg-Marquardt retargeting solve.

For a revolute joint j with world axis ``a_j`` through the point ``o_j`` and a point ``p`` on
a link below it, ``dp/dq_j = a_j x (p - o_j)``; for a prismatic joint ``dp/dq_j = a_j``; zero
when the point's link is not below the joint. Axes and origins come from the posed child
links: a joint frame is ``T_world_child T_origin_child^-1`` (the rotation about the axis
leaves the axis fixed), so ``a_j = R_world_child R_oc^T axis`` and
``o_j = p_child - R_world_child R_oc^T t_oc``. Only public ``HandModel`` data are used.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from synmandex.hands.model import HandModel


class JointBuffers(NamedTuple):
    """Per-joint constants of a hand (J joints, L links, N keypoints)."""

    child: torch.Tensor  # (J,) long, child link of each joint
    axis_child: torch.Tensor  # (J, 3) joint axis in the child frame
    origin_child: torch.Tensor  # (J, 3) joint origin in the child frame
    revolute: torch.Tensor  # (J,) bool
    below: torch.Tensor  # (J, L) bool: link l moves with joint j
    keypoint_link: torch.Tensor  # (N,) long
    keypoint_offset: torch.Tensor  # (N, 3) in the keypoint's link frame


def joint_buffers(hand: HandModel) -> JointBuffers:
    """Build :class:`JointBuffers` (float64, CPU) from the hand's kinematic tree and YAML."""
    L = hand.num_links
    parent = [-1] * L
    for jt in hand.tree.joints:
        parent[hand.link_index(jt.child)] = hand.link_index(jt.parent)
    child, axis_c, origin_c, rev, below = [], [], [], [], []
    for jt in hand.tree.movable_joints:
        c = hand.link_index(jt.child)
        T_oc = np.asarray(jt.T_origin_child, dtype=np.float64)
        R_oc, t_oc = T_oc[:3, :3], T_oc[:3, 3]
        child.append(c)
        axis_c.append(R_oc.T @ np.asarray(jt.axis, dtype=np.float64))
        origin_c.append(-R_oc.T @ t_oc)
        rev.append(jt.type != "prismatic")
        row = np.zeros(L, dtype=bool)
        for lk in range(L):
            k = lk
            while k >= 0 and k != c:
                k = parent[k]
            row[lk] = k == c
        below.append(row)
    return JointBuffers(
        child=torch.tensor(child, dtype=torch.long),
        axis_child=torch.tensor(np.array(axis_c)),
        origin_child=torch.tensor(np.array(origin_c)),
        revolute=torch.tensor(rev, dtype=torch.bool),
        below=torch.tensor(np.array(below)),
        keypoint_link=torch.tensor([hand.link_index(k.link) for k in hand.spec.keypoints], dtype=torch.long),
        keypoint_offset=torch.tensor([list(k.offset) for k in hand.spec.keypoints], dtype=torch.float64),
    )


def keypoint_jacobian(
    T_world_link: torch.Tensor,
    points: torch.Tensor,
    point_link: torch.Tensor,
    buf: JointBuffers,
    per_row: bool = False,
) -> torch.Tensor:
    """``d points / d q``: (B, M, 3, J).

    Args:
        T_world_link: (B, L, 4, 4) posed links (``HandFK.T_world_link``).
        points: (B, M, 3) world points, each fixed to link ``point_link[m]``.
        point_link: (M,) long, or (B,) with ``per_row`` (M = 1: one link per row).
        buf: :func:`joint_buffers` of the hand.
        per_row: ``point_link`` gives the link of each row's single point.
    """
    dt, dev = T_world_link.dtype, T_world_link.device
    Tc = T_world_link[:, buf.child.to(dev)]  # (B, J, 4, 4)
    Rc, pc = Tc[..., :3, :3], Tc[..., :3, 3]  # (B, J, 3, 3), (B, J, 3)
    a = (Rc @ buf.axis_child.to(dev, dt)[None, :, :, None]).squeeze(-1)  # (B, J, 3)
    o = pc + (Rc @ buf.origin_child.to(dev, dt)[None, :, :, None]).squeeze(-1)  # (B, J, 3)
    diff = points[:, :, None] - o[:, None]  # (B, M, J, 3)
    a_b = a[:, None].expand_as(diff)  # (B, M, J, 3)
    rev = buf.revolute.to(dev)[None, None, :, None]  # (1, 1, J, 1)
    col = torch.where(rev, torch.linalg.cross(a_b, diff, dim=-1), a_b)  # (B, M, J, 3)
    if per_row:
        mask = buf.below.to(dev)[:, point_link.to(dev)].T[:, None]  # (B, 1, J)
    else:
        mask = buf.below.to(dev)[:, point_link.to(dev)].T[None]  # (1, M, J)
    col = col * mask[..., None].to(dt)
    return col.transpose(2, 3)  # (B, M, 3, J)


class CapsulePairs(NamedTuple):
    """Capsule pairs of the hand's self-collision link pairs (every capsule pair of each)."""

    i: torch.Tensor  # (S,) long capsule index
    j: torch.Tensor  # (S,) long capsule index
    link_i: torch.Tensor  # (S,) long link of capsule i
    link_j: torch.Tensor  # (S,) long link of capsule j


def capsule_pairs(
    hand: HandModel, samples: int = 2048, margin_m: float = 0.005, seed: int = 0
) -> CapsulePairs:
    """Capsule pairs between the links of ``hand.self_collision_pairs`` that can come close.

    Every capsule pair of those link pairs whose distance drops below ``margin_m`` in at least
    one of ``samples`` seeded uniform in-limit configurations (or the open pose) is kept, the
    same kind of sampled "never close" filter that ``HandModel`` applies to its own pairs.
    """
    key = (id(hand), samples, margin_m, seed)
    if key in _PAIR_CACHE:
        return _PAIR_CACHE[key]
    cap_link = hand.capsule_link_index  # (C,)
    ii: list[int] = []
    jj: list[int] = []
    for a_name, b_name in hand.self_collision_pairs:
        a, b = hand.link_index(a_name), hand.link_index(b_name)
        for x in torch.nonzero(cap_link == a).flatten().tolist():
            for y in torch.nonzero(cap_link == b).flatten().tolist():
                ii.append(x)
                jj.append(y)
    i, j = torch.tensor(ii, dtype=torch.long), torch.tensor(jj, dtype=torch.long)
    gen = torch.Generator().manual_seed(seed)
    q = torch.cat([hand.q_open[None], hand.sample_q(samples, gen)])  # (S + 1, J)
    best = torch.full((len(ii),), float("inf"), dtype=torch.float64)
    for chunk in torch.split(q, 256):
        caps = hand.capsules(hand.forward_kinematics(chunk))
        ci, cj = segment_closest_points(caps.a[:, i], caps.b[:, i], caps.a[:, j], caps.b[:, j])
        d = (ci - cj).norm(dim=-1) - caps.radius[i] - caps.radius[j]  # (s, P)
        best = torch.minimum(best, d.min(dim=0).values)
    keep = best < margin_m
    out = CapsulePairs(i[keep], j[keep], cap_link[i[keep]], cap_link[j[keep]])
    _PAIR_CACHE[key] = out
    return out


_PAIR_CACHE: dict[tuple[int, int, float, int], CapsulePairs] = {}


def segment_closest_points(
    p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Closest points of segments ``[p0, p1]`` and ``[q0, q1]`` (each (..., 3)).

    Steps (Ericson, *Real-Time Collision Detection*, 5.1.9): minimise over ``s, t in [0, 1]``;
    ``s`` from the unconstrained solution clamped, ``t`` from ``s`` clamped, ``s`` again from
    the clamped ``t``. Degenerate (point) segments are handled by the clamps.

    Returns:
        ``(c_p, c_q)``, each (..., 3).
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = (d1 * d1).sum(-1)
    e = (d2 * d2).sum(-1)
    f = (d2 * r).sum(-1)
    c = (d1 * r).sum(-1)
    b = (d1 * d2).sum(-1)
    tiny = 1e-12
    denom = a * e - b * b
    s = torch.where(denom > tiny, ((b * f - c * e) / denom.clamp_min(tiny)).clamp(0, 1), torch.zeros_like(a))
    t = (b * s + f) / e.clamp_min(tiny)
    t_c = t.clamp(0, 1)
    s = torch.where(t != t_c, ((b * t_c - c) / a.clamp_min(tiny)).clamp(0, 1), s)
    # degenerate segments: q a point (t = 0, s from p's line), p a point (s = 0, t from q's line)
    q_point, p_point = e <= tiny, a <= tiny
    s = torch.where(q_point, (-c / a.clamp_min(tiny)).clamp(0, 1), s)
    t_c = torch.where(q_point, torch.zeros_like(t_c), t_c)
    s = torch.where(p_point, torch.zeros_like(s), s)
    t_c = torch.where(p_point & ~q_point, (f / e.clamp_min(tiny)).clamp(0, 1), t_c)
    return p0 + d1 * s[..., None], q0 + d2 * t_c[..., None]
