"""Batched forward kinematics as a pure kernel over precomputed buffers (STYLE.md point 2).

:func:`build_kinematic_buffers` turns a :class:`~synmandex.hands.tree.KinematicTree`
into tensors once; :func:`forward_kinematics` then maps joint values ``q (B, J)`` to link
poses ``T_root_link (B, L, 4, 4)`` with no Python work per link: all joint motions are built
in one vectorised Rodrigues step and the tree is composed level by level (one batched
matmul per tree depth). Everything is differentiable and keeps ``q``'s device and dtype.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.hands.tree import KinematicTree


class KinematicBuffers(NamedTuple):
    """Constant tensors of one kinematic tree (L links, J movable joints).

    ``joint_index[l]`` is the column of ``q`` that moves link ``l`` (``J`` for fixed joints
    and the root: that column is a zero pad). ``levels[d]`` holds the links at tree depth
    ``d``; ``level_parent_pos[d]`` their parents' positions in ``cat(levels[:d])``;
    ``link_pos`` the position of each link in ``cat(levels)``.
    """

    joint_index: torch.Tensor  # (L,) long
    is_prismatic: torch.Tensor  # (L,) bool
    axis: torch.Tensor  # (L, 3)
    K: torch.Tensor  # (L, 3, 3) hat(axis)
    K2: torch.Tensor  # (L, 3, 3) hat(axis) @ hat(axis)
    T_parent_origin: torch.Tensor  # (L, 4, 4)
    T_origin_child: torch.Tensor  # (L, 4, 4)
    levels: tuple[torch.Tensor, ...]  # each (L_d,) long
    level_parent_pos: tuple[torch.Tensor, ...]  # each (L_d,) long; empty for the root level
    link_pos: torch.Tensor  # (L,) long
    parent: tuple[int, ...]  # (L,) parent link index, -1 for the root
    num_joints: int  # J
    basis: torch.Tensor  # (L, 4, 16) local transform = [1, sin q, 1 - cos q, q] @ basis
    level_parent_prev: tuple[
        torch.Tensor | None, ...
    ]  # (L_d,) parents' positions in level d-1; None: identity
    level_slices: tuple[tuple[int, int], ...]  # (start, stop) of each level in cat(levels)
    order_joint_index: torch.Tensor  # (L,) long, joint_index in cat(levels) order
    order_basis: torch.Tensor  # (L, 4, 16) basis in cat(levels) order

    def to(self, device: torch.device | str, dtype: torch.dtype) -> KinematicBuffers:
        """The same buffers on ``device``, floating tensors cast to ``dtype``."""

        def f(t: torch.Tensor) -> torch.Tensor:
            return t.to(device=device, dtype=dtype) if t.is_floating_point() else t.to(device)

        return KinematicBuffers(
            f(self.joint_index),
            f(self.is_prismatic),
            f(self.axis),
            f(self.K),
            f(self.K2),
            f(self.T_parent_origin),
            f(self.T_origin_child),
            tuple(f(t) for t in self.levels),
            tuple(f(t) for t in self.level_parent_pos),
            f(self.link_pos),
            self.parent,
            self.num_joints,
            f(self.basis),
            tuple(None if t is None else f(t) for t in self.level_parent_prev),
            self.level_slices,
            f(self.order_joint_index),
            f(self.order_basis),
        )


def build_kinematic_buffers(tree: KinematicTree, joint_names: list[str]) -> KinematicBuffers:
    """Precompute the FK buffers of ``tree``; ``joint_names`` fixes the column order of ``q``."""
    names = tree.link_names
    index = {n: i for i, n in enumerate(names)}
    L = len(names)
    J = len(joint_names)
    jcol = {n: i for i, n in enumerate(joint_names)}
    joint_index = np.full(L, J, dtype=np.int64)
    is_prismatic = np.zeros(L, dtype=bool)
    axis = np.zeros((L, 3))
    T_po = np.tile(np.eye(4), (L, 1, 1))
    T_oc = np.tile(np.eye(4), (L, 1, 1))
    parent = [-1] * L
    depth = [0] * L
    for j in tree.joints:
        c = index[j.child]
        parent[c] = index[j.parent]
        depth[c] = depth[parent[c]] + 1
        T_po[c] = j.T_parent_origin
        T_oc[c] = j.T_origin_child
        if j.type != "fixed":
            joint_index[c] = jcol[j.name]
            is_prismatic[c] = j.type == "prismatic"
            axis[c] = j.axis
    Kn = np.zeros((L, 3, 3))
    Kn[:, 0, 1], Kn[:, 0, 2], Kn[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    Kn[:, 1, 0], Kn[:, 2, 0], Kn[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    Kn = Kn * (~is_prismatic)[:, None, None]  # prismatic joints do not rotate
    levels: list[list[int]] = []
    for i in range(L):
        while len(levels) <= depth[i]:
            levels.append([])
        levels[depth[i]].append(i)
    order = [i for lvl in levels for i in lvl]
    pos_in_order = {link: k for k, link in enumerate(order)}
    level_parent_pos = [[pos_in_order[parent[i]] for i in lvl] if d else [] for d, lvl in enumerate(levels)]
    link_pos = [pos_in_order[i] for i in range(L)]
    pos_in_level = {link: k for lvl in levels for k, link in enumerate(lvl)}
    level_parent_prev = [[pos_in_level[parent[i]] for i in lvl] if d else [] for d, lvl in enumerate(levels)]
    # T_parent_link(q) = T_po @ (I + sin q K + (1 - cos q) K^2 + q P) @ T_oc, with K, K^2 padded
    # to 4x4 and P the prismatic translation generator: expand into four constant matrices
    K4 = np.zeros((L, 4, 4))
    K4[:, :3, :3] = Kn
    K24 = np.zeros((L, 4, 4))
    K24[:, :3, :3] = Kn @ Kn
    P4 = np.zeros((L, 4, 4))
    P4[:, :3, 3] = axis * is_prismatic[:, None]
    slices, start = [], 0
    for lvl in levels:
        slices.append((start, start + len(lvl)))
        start += len(lvl)
    basis = np.stack([T_po @ M @ T_oc for M in (np.tile(np.eye(4), (L, 1, 1)), K4, K24, P4)], axis=1)
    dt = torch.float64
    return KinematicBuffers(
        torch.as_tensor(joint_index),
        torch.as_tensor(is_prismatic),
        torch.as_tensor(axis, dtype=dt),
        torch.as_tensor(Kn, dtype=dt),
        torch.as_tensor(Kn @ Kn, dtype=dt),
        torch.as_tensor(T_po, dtype=dt),
        torch.as_tensor(T_oc, dtype=dt),
        tuple(torch.as_tensor(lvl, dtype=torch.long) for lvl in levels),
        tuple(torch.as_tensor(p, dtype=torch.long) for p in level_parent_pos),
        torch.as_tensor(link_pos, dtype=torch.long),
        tuple(parent),
        J,
        torch.as_tensor(basis.reshape(L, 4, 16), dtype=dt),
        tuple(
            None if d and p == list(range(len(levels[d - 1]))) else torch.as_tensor(p, dtype=torch.long)
            for d, p in enumerate(level_parent_prev)
        ),
        tuple(slices),
        torch.as_tensor(joint_index[order]),
        torch.as_tensor(basis.reshape(L, 4, 16)[order], dtype=dt),
    )


def forward_kinematics_soa(
    q: torch.Tensor, buf: KinematicBuffers, T_world_root: torch.Tensor | None = None
) -> torch.Tensor:
    """Link poses as ``(L, 3, 4, B)`` top rows, the batch innermost, for ``q (B, J)``.

    Steps:

    1. gather one joint value per link (level order, links grouped by tree depth) as
       ``(L, B)`` rows and build every local transform at once,
       ``T_parent_link = basis_0 + sin q basis_1 + (1 - cos q) basis_2 + q basis_3``
       (``basis`` holds ``T_parent_origin @ G @ T_origin_child`` for ``G`` in ``(I, K, K^2, P)``,
       revolute generators zero for prismatic joints and vice versa), one batched product
       ``(L, 12, 4) @ (L, 4, B)``;
    2. compose the tree level by level, ``T[level d] = T[level d - 1][parents] T_local[level d]``,
       as three broadcast multiply-adds on ``(L_d, 3, 4, B)`` per depth (3x4 affine product,
       no small-matrix matmul); an optional ``T_world_root (B, 4, 4)`` is composed into the
       root, so every link comes out in the world frame at no extra cost;
    3. reorder the levels back to link order.

    The layout keeps the batch contiguous, so every step is a long vectorised loop.
    """
    if q.ndim != 2 or q.shape[1] != buf.num_joints:
        raise ShapeError(f"q must have shape (B, {buf.num_joints}), got {tuple(q.shape)}")
    B = q.shape[0]
    L = buf.order_basis.shape[0]
    q_pad = torch.cat([q.T, q.new_zeros(1, B)], dim=0)  # (J + 1, B)
    q_link = q_pad.index_select(0, buf.order_joint_index)  # (L, B) level order
    basis = buf.order_basis.view(L, 4, 4, 4)[:, :, :3].permute(0, 2, 3, 1).reshape(L, 12, 4)  # (L, 12, 4)
    coeff = torch.stack([torch.ones_like(q_link), torch.sin(q_link), 1.0 - torch.cos(q_link), q_link], 1)
    T_local = torch.bmm(basis, coeff).view(L, 3, 4, B)  # (L, 12, 4) @ (L, 4, B): (L, 3, 4, B)
    start, stop = buf.level_slices[0]
    prev = T_local[start:stop]  # (1, 3, 4, B) the root
    if T_world_root is not None:
        prev = compose_affine_soa(T_world_root[:, :3, :].permute(1, 2, 0)[None], prev)  # (1, 3, 4, B)
    done = [prev]
    for (start, stop), ppos in zip(buf.level_slices[1:], buf.level_parent_prev[1:], strict=True):
        parents = prev if ppos is None else prev.index_select(0, ppos)  # (L_d, 3, 4, B)
        prev = compose_affine_soa(parents, T_local[start:stop])  # (L_d, 3, 4, B)
        done.append(prev)
    return torch.cat(done, dim=0).index_select(0, buf.link_pos)  # (L, 3, 4, B) link order


def compose_affine_soa(T_ab: torch.Tensor, T_bc: torch.Tensor) -> torch.Tensor:
    """``T_ac = T_ab T_bc`` for affine top rows ``(N, 3, 4, B)`` (broadcasting over N).

    ``R_ac = R_ab R_bc`` and ``t_ac = R_ab t_bc + t_ab``, as three multiply-adds over the
    inner index plus the translation, each over contiguous ``B``.
    """
    out = T_ab[:, :, 0:1] * T_bc[:, None, 0]  # (N, 3, 4, B)
    out.addcmul_(T_ab[:, :, 1:2], T_bc[:, None, 1])
    out.addcmul_(T_ab[:, :, 2:3], T_bc[:, None, 2])
    out[:, :, 3] += T_ab[:, :, 3]
    return out


def soa_to_matrices(T_soa: torch.Tensor) -> torch.Tensor:
    """``(L, 3, 4, B)`` affine top rows to homogeneous matrices ``(B, L, 4, 4)`` (one copy)."""
    L, _, _, B = T_soa.shape
    bottom = T_soa.new_tensor([0.0, 0.0, 0.0, 1.0]).expand(B, L, 1, 4)
    return torch.cat([T_soa.permute(3, 0, 1, 2), bottom], dim=2)  # (B, L, 4, 4)


def forward_kinematics(
    q: torch.Tensor, buf: KinematicBuffers, T_world_root: torch.Tensor | None = None
) -> torch.Tensor:
    """Link poses ``T_world_link (B, L, 4, 4)`` for ``q (B, J)`` (the root frame when
    ``T_world_root`` is None); see :func:`forward_kinematics_soa` for the steps."""
    return soa_to_matrices(forward_kinematics_soa(q, buf, T_world_root))


def points_on_links(
    T_frame_link: torch.Tensor, link_index: torch.Tensor, p_link: torch.Tensor
) -> torch.Tensor:
    """Transform points fixed to links into the frame of ``T_frame_link``.

    Args:
        T_frame_link: (B, L, 4, 4) link poses.
        link_index: (N,) long, the link each point is fixed to.
        p_link: (N, 3) the points in their link's frame.

    Returns:
        (B, N, 3) points.
    """
    T = T_frame_link[:, link_index]  # (B, N, 4, 4)
    return (T[..., :3, :3] @ p_link[..., None]).squeeze(-1) + T[..., :3, 3]  # (B, N, 3)


def points_on_links_soa(T_soa: torch.Tensor, link_index: torch.Tensor, p_link: torch.Tensor) -> torch.Tensor:
    """:func:`points_on_links` on the link poses of :func:`forward_kinematics_soa`.

    Args:
        T_soa: (L, 3, 4, B) affine top rows, batch innermost.
        link_index: (N,) long, the link each point is fixed to.
        p_link: (N, 3) the points in their link's frame.

    Returns:
        (B, N, 3) points (contiguous): ``R p + t`` as three multiply-adds over ``(N, 3, B)``.
    """
    T = T_soa.index_select(0, link_index)  # (N, 3, 4, B)
    p = p_link[:, None, :, None]  # (N, 1, 3, 1)
    out = torch.addcmul(T[:, :, 3], T[:, :, 0], p[:, :, 0])  # (N, 3, B)
    out = out.addcmul(T[:, :, 1], p[:, :, 1]).addcmul(T[:, :, 2], p[:, :, 2])
    return out.permute(2, 0, 1).contiguous()  # (B, N, 3)


def rotate_on_links(
    T_frame_link: torch.Tensor, link_index: torch.Tensor, v_link: torch.Tensor
) -> torch.Tensor:
    """Rotate directions fixed to links (normals): (B, L, 4, 4), (N,), (N, 3) -> (B, N, 3)."""
    R = T_frame_link[:, link_index, :3, :3]  # (B, N, 3, 3)
    return (R @ v_link[..., None]).squeeze(-1)


def points_on_links_grouped(
    T_frame_link: torch.Tensor, p_link: torch.Tensor, link_slices: tuple[tuple[int, int, int], ...]
) -> torch.Tensor:
    """Faster :func:`points_on_links` for many points stored sorted by link.

    Args:
        T_frame_link: (B, L, 4, 4) link poses.
        p_link: (P, 3) points in their link's frame, sorted by link.
        link_slices: ``(link, start, stop)`` for every link that has points.

    Returns:
        (B, P, 3) points, as a transposed view of a point-major (P, B, 3) tensor. One GEMM per
        link, ``[p, 1] (P_l, 4) @ T (4, B * 3)`` on homogeneous points, instead of one
        gathered 3x3 matrix per point.
    """
    p_h = torch.cat([p_link, p_link.new_ones(p_link.shape[0], 1)], dim=1)  # (P, 4)
    return _grouped_transform(T_frame_link[..., :3, :], p_h, link_slices)


def _grouped_transform(
    M_link: torch.Tensor, v: torch.Tensor, link_slices: tuple[tuple[int, int, int], ...]
) -> torch.Tensor:
    """``M_link[:, link] @ v[start:stop].T`` for every link slice: (B, L, 3, K), (P, K) -> (B, P, 3).

    The link matrices are laid out once as ``(L, K, B * 3)``, so each link's product
    ``v[start:stop] (P_l, K) @ M (K, B * 3)`` fills whole contiguous rows of one point-major
    ``(P, B * 3)`` output, written in place by the GEMMs (:class:`_GroupedRows`; its backward
    is one GEMM per link too, no concatenation or slice copies).
    """
    B, L, _, K = M_link.shape
    P = v.shape[0]
    M = M_link.permute(1, 3, 0, 2).reshape(L, K, B * 3)  # (L, K, B * 3), one small copy
    out: torch.Tensor = _GroupedRows.apply(M, v, link_slices)  # type: ignore[no-untyped-call]
    return out.view(P, B, 3).transpose(0, 1)  # (B, P, 3)


class _GroupedRows(torch.autograd.Function):
    """``out[start:stop] = v[start:stop] @ M[link]`` for every link slice: (L, K, N), (P, K) -> (P, N)."""

    @staticmethod
    def forward(ctx: Any, *args: Any) -> torch.Tensor:
        M, v, link_slices = args
        out: torch.Tensor = M.new_empty(v.shape[0], M.shape[2])  # (P, N); every row in one slice
        for link, start, stop in link_slices:
            torch.mm(v[start:stop], M[link], out=out[start:stop])
        ctx.save_for_backward(M, v)
        ctx.link_slices = link_slices
        return out

    @staticmethod
    def backward(ctx: Any, *grads: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        (g,) = grads  # (P, N)
        M, v = ctx.saved_tensors
        g = g.contiguous()
        g_M = torch.zeros_like(M) if ctx.needs_input_grad[0] else None  # (L, K, N)
        g_v = torch.zeros_like(v) if ctx.needs_input_grad[1] else None  # (P, K)
        for link, start, stop in ctx.link_slices:
            if g_M is not None:
                g_M[link].addmm_(v[start:stop].T, g[start:stop])
            if g_v is not None:
                torch.mm(g[start:stop], M[link].T, out=g_v[start:stop])
        return g_M, g_v, None


def rotate_on_links_grouped(
    T_frame_link: torch.Tensor, v_link: torch.Tensor, link_slices: tuple[tuple[int, int, int], ...]
) -> torch.Tensor:
    """Directions version of :func:`points_on_links_grouped`: (B, L, 4, 4), (P, 3) -> (B, P, 3)."""
    return _grouped_transform(T_frame_link[..., :3, :3], v_link, link_slices)
