"""The records of GeoRT-IK (:mod:`synmandex.arm.ik`): the scene, the per-arm targets, the
problem and the results, and the row selection of :class:`ArmTargets` the solver repeats
per seed.

:func:`~synmandex.arm.ik.build_ik_problem` fills :class:`ArmTargets` and :class:`IKProblem`;
:func:`~synmandex.arm.ik.solve_ik` returns :class:`IKResult`. ``synmandex.arm.ik``
re-exports every public name here.
"""

from __future__ import annotations

import dataclasses

import torch

from synmandex.arm.config import IKConfig
from synmandex.arm.robot import ArmHand
from synmandex.objects.sdf import SDFGrid


@dataclasses.dataclass(frozen=True)
class SceneGeometry:
    """What the arms must not hit: the table top plane and optionally one object."""

    table_height: float
    sdf: SDFGrid | None = None
    T_world_object: torch.Tensor | None = None  # (B, 4, 4) or (4, 4)


@dataclasses.dataclass(frozen=True)
class ArmTargets:
    """Targets of one arm for B candidates (world frame)."""

    T_world_wrist: torch.Tensor  # (B, 4, 4)
    q_hand: torch.Tensor  # (B, J) grasp joints
    keypoints: torch.Tensor  # (B, N, 3) the grasp's keypoints y*
    kp_wrist: torch.Tensor  # (B, N, 3) keypoints in the wrist frame at q_hand
    kp_jac: torch.Tensor  # (B, N, 3, J) d kp_wrist / d q_hand
    cap_a: torch.Tensor  # (B, K, 3) the K hand capsules lowest at the target (wrist frame, q_hand)
    cap_b: torch.Tensor  # (B, K, 3)
    cap_r: torch.Tensor  # (B, K)
    palm_a: torch.Tensor  # (B, Cp, 3) the palm's capsules (arm-arm checks), wrist frame
    palm_b: torch.Tensor  # (B, Cp, 3)
    palm_r: torch.Tensor  # (Cp,)


@dataclasses.dataclass(frozen=True)
class IKProblem:
    """Targets per arm and the scene; see :func:`build_ik_problem`."""

    arms: tuple[ArmHand, ...]
    targets: tuple[ArmTargets, ...]
    scene: SceneGeometry
    config: IKConfig

    @property
    def num_candidates(self) -> int:
        """B."""
        return int(self.targets[0].T_world_wrist.shape[0])


@dataclasses.dataclass(frozen=True)
class ArmIKResult:
    """The kept IK solution of one arm per candidate and its residuals (all (B,) unless noted)."""

    q_arm: torch.Tensor  # (B, 6)
    q_hand: torch.Tensor  # (B, J) grasp joints plus the solved offsets
    wrist_pos_err_m: torch.Tensor
    wrist_rot_err_deg: torch.Tensor
    keypoint_err_m: torch.Tensor  # mean over keypoints
    table_clearance_m: torch.Tensor  # arm and hand capsules vs the table top
    object_clearance_m: torch.Tensor  # arm capsules vs the object (inf without one)
    limit_slack: torch.Tensor  # largest excess beyond a joint limit (0 inside)
    reachable: torch.Tensor  # bool: wrist, keypoint and limit thresholds met
    collision_free: torch.Tensor  # bool: table and object clearances above -max_penetration_m

    def rejection(self, b: int, cfg: IKConfig) -> str:
        """Which of ``cfg``'s reachability thresholds candidate ``b`` misses, in words, with
        the residual and the threshold; ``""`` when it misses none. The keypoint error is named
        only when the wrist and the limits are within theirs (only keypoint IK checks it)."""
        pos_mm = 1000.0 * float(self.wrist_pos_err_m[b])
        rot = float(self.wrist_rot_err_deg[b])
        slack = float(self.limit_slack[b])
        kpt_mm = 1000.0 * float(self.keypoint_err_m[b])
        out = []
        if pos_mm > 1000.0 * cfg.max_wrist_pos_m:
            out.append(f"wrist position off by {pos_mm:.1f} mm (max {1000.0 * cfg.max_wrist_pos_m:g})")
        if rot > cfg.max_wrist_rot_deg:
            out.append(f"wrist rotation off by {rot:.1f} deg (max {cfg.max_wrist_rot_deg:g})")
        if slack > cfg.max_limit_slack:
            out.append(f"a joint {slack:.3g} rad beyond its limit (max {cfg.max_limit_slack:g})")
        if not out and kpt_mm > 1000.0 * cfg.max_keypoint_m:
            out.append(f"keypoints off by {kpt_mm:.1f} mm on average (max {1000.0 * cfg.max_keypoint_m:g})")
        return ", ".join(out)


@dataclasses.dataclass(frozen=True)
class IKResult:
    """IK of every arm; ``valid`` (B,) needs every arm reachable and collision free and the two
    arms apart (``arm_arm_clearance_m``, inf with one arm)."""

    arms: tuple[ArmIKResult, ...]
    arm_arm_clearance_m: torch.Tensor  # (B,)
    valid: torch.Tensor  # (B,) bool
    seconds: float

    @property
    def reachable(self) -> torch.Tensor:
        """(B,) bool: every arm reaches its wrist target."""
        out = self.arms[0].reachable.clone()
        for a in self.arms[1:]:
            out &= a.reachable
        return out


#: The per-candidate fields of :class:`ArmTargets` (one row per candidate).
_PER_CANDIDATE = (
    "T_world_wrist",
    "q_hand",
    "keypoints",
    "kp_wrist",
    "kp_jac",
    "cap_a",
    "cap_b",
    "cap_r",
    "palm_a",
    "palm_b",
)


def _expand(tg: ArmTargets, S: int) -> ArmTargets:
    """Every per-candidate field repeated S times (row b * S + s)."""
    return dataclasses.replace(tg, **{k: getattr(tg, k).repeat_interleave(S, 0) for k in _PER_CANDIDATE})


def _rows(tg: ArmTargets, idx: torch.Tensor) -> ArmTargets:
    """The rows ``idx`` of an expanded :class:`ArmTargets`."""
    return dataclasses.replace(tg, **{k: getattr(tg, k)[idx] for k in _PER_CANDIDATE})
