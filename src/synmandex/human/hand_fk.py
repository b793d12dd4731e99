"""Forward kinematics of :class:`~synmandex.human.hand_model.HumanHand`: the batched,
differentiable kernel and its result.

:func:`human_hand_fk` walks the buffers of :mod:`synmandex.human.hand_tree` one depth of the
tree at a time and returns :class:`HumanHandFK` (keypoints, the 25 frames, bone lengths, the
capsule radius scale). Its pieces: :func:`bone_lengths_from_shape` (bone lengths from the shape
vector), ``_base_frames`` (the depth-1 offset directions and rest rotations from the palm
angles) and :func:`mm33` (the batched 3x3 product the rotations are chained with).
:meth:`HumanHand.forward <synmandex.human.hand_model.HumanHand.forward>` checks the pose, applies
the DIP-PIP coupling and calls the kernel. The frame and pose conventions are in the docstring of
:mod:`synmandex.human.hand_model`, which re-exports every public name here.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from synmandex.errors import ShapeError
from synmandex.human.hand_tree import KEYPOINT_FRAMES, NUM_DOFS, NUM_SHAPE, HandKinematics


def mm33(A: torch.Tensor, B: torch.Tensor) -> torch.Tensor:
    """Batched 3x3 matrix product ``A @ B`` as three broadcast multiply-adds.

    On CPU this is several times faster than ``torch.matmul`` for many tiny matrices, forward
    and backward. Args: A (..., 3, 3), B (..., 3, 3) (broadcastable). Returns (..., 3, 3).
    """
    return A[..., :, 0:1] * B[..., 0:1, :] + A[..., :, 1:2] * B[..., 1:2, :] + A[..., :, 2:3] * B[..., 2:3, :]


class HumanHandFK(NamedTuple):
    """Forward kinematics of a batch of hands.

    Attributes:
        keypoints: (B, 21, 3) MediaPipe-order keypoints, in the wrist frame or, when a
            ``T_world_wrist`` was given, in the world frame.
        joint_frames: (B, 25, 4, 4) the :data:`~synmandex.human.hand_tree.FRAME_NAMES` frames in the same
            frame as ``keypoints``.
        bone_lengths: (B, 20) bone lengths in metres (order of ``BONE_NAMES``).
        radius_scale: (B,) factor on the rest capsule radii (the overall size ``exp(shape[:, 0])``).
        pose: (B, D) the joint angles used (after the DIP-PIP coupling, if configured).
    """

    keypoints: torch.Tensor
    joint_frames: torch.Tensor
    bone_lengths: torch.Tensor
    radius_scale: torch.Tensor
    pose: torch.Tensor


def bone_lengths_from_shape(shape: torch.Tensor, kin: HandKinematics) -> torch.Tensor:
    """Bone lengths ``L0 * exp(scale + digit_length * mask + bone)``.

    Args:
        shape: (B, S) shape vector (order of ``SHAPE_NAMES``).
        kin: buffers on ``shape``'s dtype and device.

    Returns:
        (B, 20) bone lengths in metres.
    """
    n_bones = kin.bone_rest.shape[0]
    scale = shape[:, :1]  # (B, 1)
    digit = shape[:, 1:6].index_select(1, kin.bone_digit) * kin.digit_mask  # (B, 20)
    return kin.bone_rest * torch.exp(scale + digit + shape[:, 6 : 6 + n_bones])  # (B, 20)


def _base_frames(shape_pad: torch.Tensor, kin: HandKinematics) -> tuple[torch.Tensor, torch.Tensor]:
    """Depth-1 offset directions (B, 5, 3) and rest rotations (B, 5, 3, 3) from the shape."""
    az = kin.base_az + shape_pad.index_select(1, kin.az_shape)  # (B, 5)
    el = kin.base_el + shape_pad.index_select(1, kin.el_shape)  # (B, 5)
    ca, sa, ce, se = torch.cos(az), torch.sin(az), torch.cos(el), torch.sin(el)
    zero = torch.zeros_like(az)
    direction = torch.stack([ce * ca, -ce * sa, se], dim=-1)  # (B, 5, 3)
    # Rz(-az) @ Ry(-el): first column is ``direction``.
    R = torch.stack(
        [
            torch.stack([ca * ce, sa, -ca * se], dim=-1),
            torch.stack([-sa * ce, ca, sa * se], dim=-1),
            torch.stack([se, zero, ce], dim=-1),
        ],
        dim=-2,
    )  # (B, 5, 3, 3)
    R = torch.where(kin.is_thumb[:, None, None], kin.R_thumb, R)
    return direction, R


def human_hand_fk(
    pose: torch.Tensor,
    shape: torch.Tensor,
    kin: HandKinematics,
    T_world_wrist: torch.Tensor | None = None,
) -> HumanHandFK:
    """Batched forward kinematics of the human hand (pure kernel).

    Steps: (1) bone lengths and palm angles from the shape vector; (2) walk the tree one depth
    at a time (all digits together): ``p_s = p_parent + R_parent (dir_s frac_s L_bone)``,
    ``R_s = R_parent R_fixed_s prod_j exp(q_j K_j)`` with Rodrigues
    ``exp(qK) = I + sin q K + (1 - cos q) K^2``; (3) mirror for the left hand
    (``p -> M p``, ``R -> M R M``, ``M = diag(1, -1, 1)``); (4) apply ``T_world_wrist``.

    Args:
        pose: (B, D) joint angles (radians).
        shape: (B, S) shape vector.
        kin: kinematic buffers on the same dtype and device.
        T_world_wrist: optional (B, 4, 4) wrist pose.

    Returns:
        :class:`HumanHandFK`.
    """
    if pose.dim() != 2 or pose.shape[1] != NUM_DOFS:
        raise ShapeError(f"pose must have shape (B, {NUM_DOFS}), got {tuple(pose.shape)}")
    B = pose.shape[0]
    if shape.shape != (B, NUM_SHAPE):
        raise ShapeError(f"shape must have shape ({B}, {NUM_SHAPE}) to match pose, got {tuple(shape.shape)}")
    if T_world_wrist is not None and T_world_wrist.shape != (B, 4, 4):
        raise ShapeError(f"T_world_wrist must have shape ({B}, 4, 4), got {tuple(T_world_wrist.shape)}")
    lengths = bone_lengths_from_shape(shape, kin)  # (B, 20)
    pad = pose.new_zeros(B, 1)
    q_pad = torch.cat([pose, pad], dim=1)  # (B, D + 1)
    sin_q, cos_q = torch.sin(q_pad), torch.cos(q_pad)
    eye = torch.eye(3, dtype=pose.dtype, device=pose.device)
    R_levels: list[torch.Tensor] = []
    p_levels: list[torch.Tensor] = []
    R_prev = p_prev = pose.new_zeros(0)
    for depth, lv in enumerate(kin.levels):
        seg_len = lengths.index_select(1, lv.bone) * lv.frac  # (B, G)
        if depth == 0:
            direction, R = _base_frames(torch.cat([shape, pad], dim=1), kin)  # (B, G, 3), (B, G, 3, 3)
            p = direction * seg_len[..., None]  # (B, G, 3)
        else:
            R_par = R_prev.index_select(1, lv.parent_pos)  # (B, G, 3, 3)
            p = p_prev.index_select(1, lv.parent_pos) + R_par[..., :, 0] * seg_len[..., None]  # (B, G, 3)
            R = mm33(R_par, lv.R_fixed)  # (B, G, 3, 3)
        for j in range(lv.dof.shape[0]):
            s = sin_q.index_select(1, lv.dof[j])[..., None, None]  # (B, G, 1, 1)
            c = cos_q.index_select(1, lv.dof[j])[..., None, None]
            R = mm33(R, eye + s * lv.K[j] + (1 - c) * lv.K2[j])  # (B, G, 3, 3)
        R_levels.append(R)
        p_levels.append(p)
        R_prev, p_prev = R, p
    R_all = torch.cat(R_levels, dim=1).index_select(1, kin.frame_perm)  # (B, F - 1, 3, 3)
    p_all = torch.cat(p_levels, dim=1).index_select(1, kin.frame_perm)  # (B, F - 1, 3)
    R_all = torch.cat([eye.expand(B, 1, 3, 3), R_all], dim=1)  # (B, F, 3, 3)
    p_all = torch.cat([pose.new_zeros(B, 1, 3), p_all], dim=1)  # (B, F, 3)
    m = kin.mirror
    R_all = R_all * (m[:, None] * m[None, :])  # M R M, (B, F, 3, 3)
    p_all = p_all * m  # M p, (B, F, 3)
    if T_world_wrist is not None:
        R_w, t_w = T_world_wrist[:, None, :3, :3], T_world_wrist[:, None, :3, 3]  # (B, 1, 3, 3), (B, 1, 3)
        R_all = mm33(R_w, R_all)
        p_all = (R_w * p_all[..., None, :]).sum(-1) + t_w  # (B, F, 3)
    bottom = torch.zeros(B, R_all.shape[1], 1, 4, dtype=pose.dtype, device=pose.device)
    bottom[..., 0, 3] = 1.0
    frames = torch.cat([torch.cat([R_all, p_all[..., None]], dim=-1), bottom], dim=-2)  # (B, F, 4, 4)
    idx = torch.tensor(KEYPOINT_FRAMES, device=pose.device)
    keypoints = p_all.index_select(1, idx)  # (B, 21, 3)
    return HumanHandFK(keypoints, frames, lengths, torch.exp(shape[:, 0]), pose)
