"""``ArmHand``: one UR5e on the table carrying a hand on its flange; a thin buffer holder.

Frames: ``T_world_base`` (DH frame 0 placed by the layout), arm bodies ``T_world_body``
(ur5e module docstring), ``T_world_flange``, and the hand's root ``T_world_wrist =
T_world_flange @ T_flange_wrist`` (the connector of ``data/ur5e.yaml``). Everything is
batched over B, differentiable and follows the device and dtype of the joint tensor.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch

from synmandex.arm.config import ArmPlacement, LayoutConfig
from synmandex.arm.ur5e import (
    AnalyticIK,
    ArmFK,
    ArmSpec,
    ur5e_analytic_ik,
    ur5e_forward_kinematics,
    ur5e_spec,
)
from synmandex.errors import ShapeError
from synmandex.grasp.problem import MountCapsules
from synmandex.hands import HandFK, HandModel, get_hand
from synmandex.hands.collision import Capsules


class ArmHandFK(NamedTuple):
    """Arm and hand kinematics of a batch, world frame."""

    arm: ArmFK  # bodies (B, 7, 4, 4), flange (B, 4, 4)
    T_world_wrist: torch.Tensor  # (B, 4, 4) the hand's root link
    hand: HandFK | None  # hand links and keypoints when hand joints were given


def base_transform(placement: ArmPlacement, table_height: float) -> np.ndarray:
    """``T_world_base`` (4, 4): the base on the table top at ``base_xy``, turned by ``base_yaw``."""
    c, s = math.cos(placement.base_yaw), math.sin(placement.base_yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [placement.base_xy[0], placement.base_xy[1], table_height]
    return T


class ArmHand:
    """A UR5e with a hand: kinematics, closed-form IK of the wrist, capsules.

    Attributes:
        spec: the arm description; hand: the :class:`HandModel` on the flange.
        placement: where it stands; T_world_base, T_flange_wrist: (4, 4) float64 arrays.
        lower, upper: (6,) float64 arm joint limits; q_home: (6,) home configuration.
    """

    def __init__(
        self,
        placement: ArmPlacement,
        table_height: float,
        hand: HandModel | None = None,
        spec: ArmSpec | None = None,
    ) -> None:
        self.spec = spec or ur5e_spec()
        self.placement = placement
        self.hand = hand or get_hand(placement.hand)
        self.name = f"{self.spec.name}_{placement.side}"
        self.T_world_base = base_transform(placement, table_height)
        self.T_flange_wrist = self.spec.connector(self.hand.name)
        self.lower = torch.tensor(self.spec.lower, dtype=torch.float64)
        self.upper = torch.tensor(self.spec.upper, dtype=torch.float64)
        self.q_home = torch.tensor(placement.q_home, dtype=torch.float64)
        caps = self.spec.capsules
        self.capsule_body = torch.tensor([c.body for c in caps], dtype=torch.long)
        self._cap_a = torch.tensor([c.a for c in caps], dtype=torch.float64)
        self._cap_b = torch.tensor([c.b for c in caps], dtype=torch.float64)
        self._cap_r = torch.tensor([c.radius for c in caps], dtype=torch.float64)
        self.table_capsules = torch.tensor(
            [i for i, c in enumerate(caps) if c.body in self.spec.table_check_bodies], dtype=torch.long
        )
        self._F = torch.as_tensor(self.spec.dh_transforms())
        self._cache: dict[tuple[str, torch.dtype], tuple[torch.Tensor, ...]] = {}
        self._fused_arrays: tuple[np.ndarray, ...] | None = None  # the IK's numba-kernel arrays

    def _buf(self, like: torch.Tensor) -> tuple[torch.Tensor, ...]:
        key = (str(like.device), like.dtype)
        if key not in self._cache:
            self._cache[key] = tuple(
                t.to(device=like.device, dtype=like.dtype)
                for t in (
                    self._F,
                    torch.as_tensor(self.T_world_base),
                    torch.as_tensor(self.T_flange_wrist),
                    self._cap_a,
                    self._cap_b,
                    self._cap_r,
                    self.lower,
                    self.upper,
                )
            )
        return self._cache[key]

    @property
    def num_dof(self) -> int:
        """6 arm joints plus the hand's joints."""
        return 6 + self.hand.num_joints

    def forward_kinematics(self, q_arm: torch.Tensor, q_hand: torch.Tensor | None = None) -> ArmHandFK:
        """Arm bodies, flange and wrist (B, ., 4, 4); hand links and keypoints if ``q_hand (B, J)``."""
        if not isinstance(q_arm, torch.Tensor) or q_arm.ndim != 2 or q_arm.shape[1] != 6:
            shape = tuple(q_arm.shape) if isinstance(q_arm, torch.Tensor) else type(q_arm).__name__
            raise ShapeError(f"q_arm must be a (B, 6) tensor, got {shape}")
        F, T_wb, T_fw, *_ = self._buf(q_arm)
        arm = ur5e_forward_kinematics(q_arm, F, T_wb)
        T_world_wrist = arm.T_world_flange @ T_fw  # (B, 4, 4)
        hand = None
        if q_hand is not None:
            hand = self.hand.forward_kinematics(q_hand, T_world_wrist, limits="ignore")
        return ArmHandFK(arm, T_world_wrist, hand)

    def wrist_pose(self, q_arm: torch.Tensor) -> torch.Tensor:
        """``T_world_wrist`` (B, 4, 4) of arm joints ``q_arm (B, 6)``."""
        return self.forward_kinematics(q_arm).T_world_wrist

    def arm_capsules(self, arm: ArmFK) -> Capsules:
        """The arm's capsules posed by ``arm``: endpoints (B, C, 3), radii (C,), body index (C,)."""
        _, _, _, a, b, r, *_ = self._buf(arm.T_world_flange)
        T = arm.T_world_body[:, self.capsule_body]  # (B, C, 4, 4)
        pa = (T[..., :3, :3] @ a[None, :, :, None])[..., 0] + T[..., :3, 3]  # (B, C, 3)
        pb = (T[..., :3, :3] @ b[None, :, :, None])[..., 0] + T[..., :3, 3]  # (B, C, 3)
        return Capsules(pa, pb, r, self.capsule_body.to(a.device))

    def mount_capsules(self) -> MountCapsules:
        """The arm's capsules that move with the hand, in the hand's wrist frame.

        The last body (wrist 3, rigid with the flange) exactly; the one before it (wrist 2,
        turning about joint 6's axis relative to the hand) as its envelope over joint 6: a
        capsule on that axis spanning its endpoints' axial range, its radius grown by their
        largest distance from the axis (the swept capsule lies inside it). The grasp
        optimiser keeps these clear of the object, the table and the other hand
        (:class:`~synmandex.grasp.problem.MountCapsules`).
        """
        F = self._F.numpy()
        last = len(F) - 1  # body 6 = body 5 @ F[4] @ Rz(q6); flange = body 6 @ F[5]
        T_wrist_body6 = np.linalg.inv(F[last] @ self.T_flange_wrist)  # (4, 4)
        F_inv = np.linalg.inv(F[last - 1])

        def to_wrist(p: np.ndarray) -> tuple[float, float, float]:
            x = T_wrist_body6[:3, :3] @ p + T_wrist_body6[:3, 3]
            return (float(x[0]), float(x[1]), float(x[2]))

        a_out, b_out, r_out = [], [], []
        for c in self.spec.capsules:
            if c.body == last + 1:
                a_out.append(to_wrist(np.asarray(c.a)))
                b_out.append(to_wrist(np.asarray(c.b)))
                r_out.append(float(c.radius))
            elif c.body == last:
                ends = [F_inv[:3, :3] @ np.asarray(e) + F_inv[:3, 3] for e in (c.a, c.b)]
                rho = max(float(np.hypot(e[0], e[1])) for e in ends)
                z = sorted(float(e[2]) for e in ends)
                a_out.append(to_wrist(np.array([0.0, 0.0, z[0]])))
                b_out.append(to_wrist(np.array([0.0, 0.0, z[1]])))
                r_out.append(float(c.radius) + rho)
        return MountCapsules(tuple(a_out), tuple(b_out), tuple(r_out))

    def analytic_ik(self, T_world_wrist: torch.Tensor) -> AnalyticIK:
        """The eight closed-form arm branches (B, 8, 6) reaching wrist poses ``(B, 4, 4)``."""
        _, T_wb, T_fw, *_ = self._buf(T_world_wrist)
        T_base_flange = torch.linalg.inv(T_wb) @ T_world_wrist @ torch.linalg.inv(T_fw)  # (B, 4, 4)
        return ur5e_analytic_ik(T_base_flange, self.spec)

    def limits(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Arm joint limits (6,), (6,) on ``like``'s device and dtype."""
        buf = self._buf(like)
        return buf[6], buf[7]


def build_arms(layout: LayoutConfig) -> list[ArmHand]:
    """The arms of a layout, in its order."""
    return [ArmHand(p, layout.table_height) for p in layout.arms]
