"""``HumanHand``: an articulated 21-keypoint human hand with batched, differentiable FK.

**Wrist frame** (both hands right-handed): origin at the wrist keypoint; **+x** points from
the wrist toward the middle-finger MCP; **+z** is the palm normal pointing out of the palm
(the side a grasp approaches from); **+y = z x x** lies in the palm plane and points toward
the little finger on the **right** hand and toward the thumb on the **left** hand.
The left hand is the mirror image of the right: ``p_left = M p_right`` and
``R_left = M R_right M`` with ``M = diag(1, -1, 1)``, so a DoF has the same anatomical meaning
(and the same limits) on both sides.

**Pose** ``(B, D)``, ``D = 24``: joint angles in radians in the order of
:data:`~synmandex.human.anthropometry.DOF_NAMES`. **Shape** ``(B, S)``, ``S = 31``:
in the order of :data:`~synmandex.human.anthropometry.SHAPE_NAMES`: natural-log length
ratios (overall scale, five digit lengths, twenty bones), then five palm-angle offsets in radians
(index, ring and pinky splay, thumb CMC azimuth and elevation); zero is the anthropometric
table.

The kinematic tree has 25 frames: ``wrist``; for the thumb ``thumb_cmc, thumb_mcp, thumb_ip,
thumb_tip``; for each finger ``<f>_cmc, <f>_mcp, <f>_pip, <f>_dip, <f>_tip`` (see
:data:`FRAME_NAMES`). Every frame has +x along its bone (distal) and, for the fingers, +z
toward the palm side; flexion is a rotation about the frame's -y axis. The 21 keypoints are the
origins of the MediaPipe-named frames.

This module holds :class:`HumanHand` (limits, the closing synergy, the DIP-PIP coupling, pose
checks, forward kinematics, capsules and skin queries) and its settings
(:class:`HumanHandConfig`). The rest lives in one module per concept, and this one re-exports
every public name it defined before the split: the tree's names (``Side``, ``SIDES``,
``NUM_DOFS``, ``NUM_SHAPE``, :data:`FRAME_NAMES`, :data:`KEYPOINT_FRAMES`, ``CAPSULE_SPECS``)
and its precomputed buffers (:class:`LevelKinematics`, :class:`HandKinematics`,
:func:`build_kinematics`) in :mod:`synmandex.human.hand_tree`; the forward kinematics kernel
(:func:`human_hand_fk`, :class:`HumanHandFK`, :func:`bone_lengths_from_shape`, :func:`mm33`)
in :mod:`synmandex.human.hand_fk`; the skin sampling and penetration kernels the capsule
queries use in :mod:`synmandex.human.skin`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch

from synmandex.config import Config, require_in_range, require_positive
from synmandex.errors import ConfigError, ShapeError, check_choice
from synmandex.geometry import assert_finite
from synmandex.human import anthropometry as anth
from synmandex.human.hand_fk import HumanHandFK, human_hand_fk, mm33
from synmandex.human.hand_fk import bone_lengths_from_shape as bone_lengths_from_shape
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
