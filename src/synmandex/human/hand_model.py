"""``HumanHand``: an articulated 21-keypoint human hand with batched, differentiable FK.

**Wrist frame** (both hands right-handed): origin at the wrist keypoint; **+x** points from
the wrist toward the middle-finger MCP; **+z** is the palm normal pointing out of the palm
(the side a grasp approaches from); **+y = z x x** lies in the palm plane and points toward
the little finger on the **right** hand and toward the thumb on the **left** hand.
The left hand is the mirror image of the right: ``p_left = M p_right`` and
``R_left = M R_right M`` with ``M = diag(1, -1, 1)``, so a DoF has the same anatomical meaning
(and the same limits) on both sides.

**Pose** ``(B, D)``, ``D = 24``: joint angles in radians in the order of
:data:`~synmandex.human.anthropometry.DOF_NAMES`. **Shape** ``(B, S)``, ``S = 26``:
natural-log length ratios in the order of :data:`~synmandex.human.anthropometry.SHAPE_NAMES`
(overall scale, five digit lengths, twenty bones); zero is the anthropometric table.

The kinematic tree has 25 frames: ``wrist``; for the thumb ``thumb_cmc, thumb_mcp, thumb_ip,
thumb_tip``; for each finger ``<f>_cmc, <f>_mcp, <f>_pip, <f>_dip, <f>_tip`` (see
:data:`FRAME_NAMES`). Every frame has +x along its bone (distal) and, for the fingers, +z
toward the palm side; flexion is a rotation about the frame's -y axis. The 21 keypoints are the
origins of the MediaPipe-named frames.

The tree's names (``Side``, ``SIDES``, ``NUM_DOFS``, ``NUM_SHAPE``, :data:`FRAME_NAMES`,
:data:`KEYPOINT_FRAMES`, ``CAPSULE_SPECS``) and its precomputed buffers
(:class:`LevelKinematics`, :class:`HandKinematics`, :func:`build_kinematics`) live in
:mod:`synmandex.human.hand_tree`; this module re-exports them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import torch

from synmandex.config import Config, require_in_range, require_positive
from synmandex.errors import ConfigError, ShapeError, check_choice
from synmandex.geometry import assert_finite
from synmandex.human import anthropometry as anth
from synmandex.human.hand_tree import CAPSULE_SPECS as CAPSULE_SPECS
from synmandex.human.hand_tree import (
    FRAME_NAMES,
    KEYPOINT_FRAMES,
    NUM_DOFS,
    NUM_SHAPE,
    HandKinematics,
    LevelKinematics,
    Side,
)
from synmandex.human.hand_tree import SIDES as SIDES
from synmandex.human.hand_tree import build_kinematics as build_kinematics
from synmandex.human.keypoints import FINGERS, NUM_KEYPOINTS
from synmandex.kernels.capsules import Capsules

__all__ = [
    "FRAME_NAMES",
    "KEYPOINT_FRAMES",
    "NUM_DOFS",
    "NUM_SHAPE",
    "Capsules",
    "HandKinematics",
    "HumanHand",
    "HumanHandConfig",
    "HumanHandFK",
    "LevelKinematics",
    "Side",
    "human_hand_fk",
    "mm33",
]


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
        joint_frames: (B, 25, 4, 4) the :data:`FRAME_NAMES` frames in the same frame as ``keypoints``.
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


@dataclasses.dataclass(frozen=True)
class HumanHandConfig(Config):
    """Settings of :class:`HumanHand`.

    Attributes:
        hand_length_m: hand length (wrist crease to middle fingertip) that ``shape = 0`` gives.
        dip_pip_coupling: if set, every finger's DIP angle is this ratio times its PIP angle
            (clamped into the DIP limits) and the DIP entries of the input pose are ignored;
            2/3 is the ratio of Lin et al. (2000). ``None`` leaves the DIPs free.
        skin_rings: rings of surface points along each capsule's cylinder (>= 2, ends included).
        skin_around: points per ring (>= 3).
        skin_cap: points on each hemispherical end cap (>= 1).
    """

    hand_length_m: float = anth.HAND_LENGTH_M
    dip_pip_coupling: float | None = None
    skin_rings: int = 4
    skin_around: int = 8
    skin_cap: int = 5

    def __post_init__(self) -> None:
        require_in_range("hand_length_m", self.hand_length_m, 0.08, 0.30)
        if self.dip_pip_coupling is not None:
            require_positive("dip_pip_coupling", self.dip_pip_coupling)
            require_in_range("dip_pip_coupling", self.dip_pip_coupling, 0.0, 1.5)
        for name, low in (("skin_rings", 2), ("skin_around", 3), ("skin_cap", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f"{name} must be an integer >= {low}, got {name}={value!r}")


class HumanHand:
    """An articulated human hand (left or right): FK, joint limits, capsule skin.

    Holds precomputed buffers only; the maths is in :func:`human_hand_fk` and
    :mod:`synmandex.human.skin`. Example::

        hand = HumanHand("right")
        fk = hand.forward(hand.zero_pose(8), hand.zero_shape(8))   # fk.keypoints: (8, 21, 3)
    """

    dof_names: tuple[str, ...] = anth.DOF_NAMES
    shape_names: tuple[str, ...] = anth.SHAPE_NAMES
    frame_names: tuple[str, ...] = FRAME_NAMES
    capsule_names: tuple[str, ...] = tuple(n for n, _, _ in CAPSULE_SPECS)

    def __init__(self, side: Side = "right", config: HumanHandConfig | None = None) -> None:
        self.side: Side = check_choice("hand side", side, SIDES)  # type: ignore[assignment]
        self.config = config if config is not None else HumanHandConfig()
        self._kin64 = build_kinematics(self.side, self.config.hand_length_m)
        self._cache: dict[tuple[torch.dtype, str], HandKinematics] = {}

    @property
    def num_dofs(self) -> int:
        """D, the length of the pose vector."""
        return NUM_DOFS

    @property
    def num_shape(self) -> int:
        """S, the length of the shape vector."""
        return NUM_SHAPE

    def kinematics(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
    ) -> HandKinematics:
        """The kinematic buffers on ``dtype``/``device`` (cached)."""
        key = (dtype, str(torch.device(device)))
        if key not in self._cache:
            self._cache[key] = self._kin64.to(dtype, device)
        return self._cache[key]

    def limits(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint limits ``(lower (D,), upper (D,))`` in radians."""
        kin = self.kinematics(dtype, device)
        return kin.lower, kin.upper

    @property
    def lower(self) -> torch.Tensor:
        """(D,) lower joint limits, radians (float32)."""
        return self.limits()[0]

    @property
    def upper(self) -> torch.Tensor:
        """(D,) upper joint limits, radians (float32)."""
        return self.limits()[1]

    def zero_pose(
        self, batch: int, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """(B, D) zeros: the flat rest pose (inside all limits)."""
        return torch.zeros(batch, NUM_DOFS, dtype=dtype, device=device)

    def zero_shape(
        self, batch: int, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """(B, S) zeros: the anthropometric table at ``hand_length_m``."""
        return torch.zeros(batch, NUM_SHAPE, dtype=dtype, device=device)

    def closing_direction(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
    ) -> torch.Tensor:
        """(D,) unit vector in pose space that closes the hand into a power grasp (a synergy)."""
        q = self.kinematics(dtype, device).closed_pose
        return torch.div(q, torch.linalg.vector_norm(q))

    def closed_pose(
        self,
        amount: torch.Tensor | float = 1.0,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
    ) -> torch.Tensor:
        """Pose ``amount * closed`` along the closing synergy; ``amount`` (B,) or a float in [0, 1].

        Returns:
            (B, D) (B = 1 for a float ``amount``), inside the joint limits for amount in [0, 1].
        """
        q = self.kinematics(dtype, device).closed_pose  # (D,)
        a = torch.as_tensor(amount, dtype=dtype, device=device).reshape(-1, 1)  # (B, 1)
        return a * q

    def apply_coupling(self, pose: torch.Tensor) -> torch.Tensor:
        """Apply the configured DIP-PIP coupling (identity when ``dip_pip_coupling`` is None).

        Args:
            pose: (B, D).

        Returns:
            (B, D) with each finger's DIP = ratio * PIP, clamped into the DIP limits.
        """
        ratio = self.config.dip_pip_coupling
        if ratio is None:
            return pose
        lower, upper = self.limits(pose.dtype, pose.device)
        cols = list(pose.unbind(dim=1))
        for fin in FINGERS[1:]:
            pip = self.dof_names.index(f"{fin}_pip_flex")
            dip = self.dof_names.index(f"{fin}_dip_flex")
            cols[dip] = torch.clamp(ratio * cols[pip], float(lower[dip]), float(upper[dip]))
        return torch.stack(cols, dim=1)

    def in_limits(self, pose: torch.Tensor, tol: float = 0.0) -> torch.Tensor:
        """(B,) True where every joint of ``pose`` (B, D) lies in ``[lower - tol, upper + tol]``."""
        lower, upper = self.limits(pose.dtype, pose.device)
        return ((pose >= lower - tol) & (pose <= upper + tol)).all(dim=1)

    def check_pose(self, pose: torch.Tensor, name: str = "pose") -> None:
        """Raise :class:`ShapeError` / :class:`NonFiniteError` unless ``pose`` is a finite (B, D) tensor."""
        if not isinstance(pose, torch.Tensor) or not pose.is_floating_point():
            raise ShapeError(f"{name} must be a floating torch.Tensor of shape (B, {NUM_DOFS})")
        if pose.dim() != 2 or pose.shape[1] != NUM_DOFS:
            dofs = ", ".join(self.dof_names)
            raise ShapeError(
                f"{name} must have shape (B, {NUM_DOFS}) (DoFs: {dofs}), got {tuple(pose.shape)}"
            )
        assert_finite(pose, name)

    def forward(
        self,
        pose: torch.Tensor,
        shape: torch.Tensor | None = None,
        T_world_wrist: torch.Tensor | None = None,
    ) -> HumanHandFK:
        """Forward kinematics.

        Args:
            pose: (B, D) joint angles, radians (not clamped: callers keep them in limits).
            shape: (B, S) shape vector; None means zeros.
            T_world_wrist: optional (B, 4, 4); keypoints and frames are then in the world frame.

        Returns:
            :class:`HumanHandFK`.
        """
        self.check_pose(pose)
        if shape is None:
            shape = self.zero_shape(pose.shape[0], pose.dtype, pose.device)
        kin = self.kinematics(pose.dtype, pose.device)
        return human_hand_fk(self.apply_coupling(pose), shape, kin, T_world_wrist)

    __call__ = forward

    def rest_keypoints(self, shape: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 21, 3) keypoints of the zero pose (B = 1 when ``shape`` is None)."""
        if shape is None:
            shape = self.zero_shape(1)
        return self.forward(self.zero_pose(shape.shape[0], shape.dtype, shape.device), shape).keypoints

    def capsules(self, fk: HumanHandFK) -> Capsules:
        """The capsule skin of ``fk``: (B, C, 3) end points and (B, C) radii (they scale with the
        hand size), in ``fk``'s frame; no ``link_index``."""
        kin = self.kinematics(fk.keypoints.dtype, fk.keypoints.device)
        origins = fk.joint_frames[..., :3, 3]  # (B, F, 3)
        a = origins.index_select(1, kin.capsule_a)  # (B, C, 3)
        b = origins.index_select(1, kin.capsule_b)  # (B, C, 3)
        radius = kin.capsule_radius * fk.radius_scale[:, None]  # (B, C)
        return Capsules(a, b, radius)

    def skin_points(self, fk: HumanHandFK) -> tuple[torch.Tensor, torch.Tensor]:
        """Points and outward normals sampled on the capsule skin, ``(B, P, 3)`` each."""
        from synmandex.human.skin import capsule_surface_points

        cfg = self.config
        return capsule_surface_points(self.capsules(fk), cfg.skin_rings, cfg.skin_around, cfg.skin_cap)

    def penetration(self, fk: HumanHandFK, sdf: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
        """(B,) deepest penetration (metres, >= 0) of the skin points into an object ``sdf``.

        ``sdf(points (B, P, 3)) -> (B, P)`` must be negative inside the object, in ``fk``'s frame.
        """
        from synmandex.human.skin import skin_penetration

        points, _ = self.skin_points(fk)
        return skin_penetration(sdf, points).max_depth

    def __repr__(self) -> str:
        return f"HumanHand(side={self.side!r}, dofs={NUM_DOFS}, keypoints={NUM_KEYPOINTS})"
