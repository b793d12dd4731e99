"""The built-in UR5e: its description file, batched forward kinematics and closed-form IK.

Kinematics follow the standard Denavit-Hartenberg convention with Universal Robots'
published UR5e parameters (``data/ur5e.yaml``). With ``F_k = Tz(d_k) Tx(a_k) Rx(alpha_k)``:

- body 0 is the base (DH frame 0, z along joint 1);
- body ``k`` (k = 1..6) is DH frame ``k-1`` turned by ``q_k`` about its z axis,
  ``T_base_body[k] = T_base_body[k-1] @ F_{k-1} @ Rz(q_k)`` (``F_0 = I``);
- the flange is DH frame 6, ``T_base_flange = T_base_body[6] @ F_6``.

Collision capsules are given in body frames. :func:`ur5e_forward_kinematics` is a pure
batched kernel (STYLE.md point 2); :func:`ur5e_analytic_ik` returns the eight closed-form
branches (shoulder left/right, wrist up/down, elbow up/down) of a flange pose.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
import yaml

from synmandex.errors import DescriptionError, ShapeError, UnknownNameError

NUM_ARM_JOINTS = 6


@dataclasses.dataclass(frozen=True)
class ArmCapsule:
    """One collision capsule fixed to arm body ``body`` (endpoints in that body's frame)."""

    body: int
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclasses.dataclass(frozen=True)
class ArmSpec:
    """A 6-joint revolute arm in DH form with capsules and hand connectors (``ur5e.yaml``)."""

    name: str
    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    joint_names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    capsules: tuple[ArmCapsule, ...]
    table_check_bodies: tuple[int, ...]
    connectors: dict[str, np.ndarray]  # hand name -> (4, 4) T_flange_wrist

    def connector(self, hand_name: str) -> np.ndarray:
        """``T_flange_wrist`` (4, 4) of a known hand; unknown names raise with the list."""
        if hand_name not in self.connectors:
            raise UnknownNameError("hand connector", hand_name, self.connectors)
        return self.connectors[hand_name].copy()

    def dh_transforms(self) -> np.ndarray:
        """The fixed parts ``F_k = Tz(d_k) Tx(a_k) Rx(alpha_k)``, (6, 4, 4)."""
        out = np.zeros((NUM_ARM_JOINTS, 4, 4))
        for k in range(NUM_ARM_JOINTS):
            ca, sa = math.cos(self.alpha[k]), math.sin(self.alpha[k])
            out[k] = np.array([[1, 0, 0, self.a[k]], [0, ca, -sa, 0], [0, sa, ca, self.d[k]], [0, 0, 0, 1]])
        return out


def rpy_matrix(xyz: Any, rpy: Any) -> np.ndarray:
    """A (4, 4) transform from a translation and URDF roll-pitch-yaw (``Rz(y) Ry(p) Rx(r)``)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = [float(v) for v in xyz]
    return T


def _vec(raw: Any, n: int, what: str, where: str) -> tuple[float, ...]:
    if not (isinstance(raw, list) and len(raw) == n and all(isinstance(v, int | float) for v in raw)):
        raise DescriptionError(f"{where}: {what} must be a list of {n} numbers, got {raw!r}")
    return tuple(float(v) for v in raw)


def load_arm_spec(path: str | Path) -> ArmSpec:
    """Read an arm description YAML (the layout of ``data/ur5e.yaml``)."""
    p = Path(path)
    if not p.is_file():
        raise DescriptionError(f"arm description not found: {p}")
    raw = yaml.safe_load(p.read_text())
    where = str(p)
    try:
        dh = raw["dh"]
        caps = tuple(
            ArmCapsule(
                int(c["body"]),
                _vec(c["a"], 3, "capsule a", where),  # type: ignore[arg-type]
                _vec(c["b"], 3, "capsule b", where),  # type: ignore[arg-type]
                float(c["radius"]),
            )
            for c in raw["capsules"]
        )
        spec = ArmSpec(
            name=str(raw["name"]),
            d=_vec(dh["d"], 6, "dh.d", where),
            a=_vec(dh["a"], 6, "dh.a", where),
            alpha=_vec(dh["alpha"], 6, "dh.alpha", where),
            joint_names=tuple(str(j) for j in raw["joints"]),
            lower=_vec(raw["lower"], 6, "lower", where),
            upper=_vec(raw["upper"], 6, "upper", where),
            capsules=caps,
            table_check_bodies=tuple(int(b) for b in raw["table_check_bodies"]),
            connectors={
                str(k): rpy_matrix(_vec(v["xyz"], 3, "xyz", where), _vec(v["rpy"], 3, "rpy", where))
                for k, v in raw["connectors"].items()
            },
        )
    except (KeyError, TypeError) as exc:
        raise DescriptionError(f"{where}: malformed arm description ({exc!r})") from exc
    if len(spec.joint_names) != NUM_ARM_JOINTS:
        raise DescriptionError(f"{where}: expected 6 joint names, got {list(spec.joint_names)}")
    if any(lo >= hi for lo, hi in zip(spec.lower, spec.upper, strict=True)):
        raise DescriptionError(f"{where}: every lower limit must be below its upper limit")
    if any(not 0 <= c.body <= NUM_ARM_JOINTS or c.radius <= 0 for c in spec.capsules):
        raise DescriptionError(f"{where}: capsules need body in 0..6 and radius > 0")
    return spec


@cache
def ur5e_spec() -> ArmSpec:
    """The built-in UR5e description (``synmandex/arm/data/ur5e.yaml``)."""
    path = resources.files("synmandex.arm") / "data" / "ur5e.yaml"
    return load_arm_spec(Path(str(path)))


class ArmFK(NamedTuple):
    """Arm forward kinematics: body poses (B, 7, 4, 4) and the flange pose (B, 4, 4)."""

    T_world_body: torch.Tensor  # (B, 7, 4, 4), body 0 = base
    T_world_flange: torch.Tensor  # (B, 4, 4)


def _rz(q: torch.Tensor) -> torch.Tensor:
    """(B,) angles -> (B, 4, 4) rotations about z."""
    c, s = torch.cos(q), torch.sin(q)
    o, z = torch.ones_like(q), torch.zeros_like(q)
    return torch.stack([c, -s, z, z, s, c, z, z, z, z, o, z, z, z, z, o], dim=-1).reshape(-1, 4, 4)


def ur5e_forward_kinematics(q: torch.Tensor, F: torch.Tensor, T_world_base: torch.Tensor) -> ArmFK:
    """Batched FK of a 6R DH arm.

    Args:
        q: (B, 6) joint angles.
        F: (6, 4, 4) fixed DH parts ``F_k`` (:meth:`ArmSpec.dh_transforms`), q's dtype/device.
        T_world_base: (4, 4) or (B, 4, 4) pose of the base.

    Returns:
        :class:`ArmFK`; differentiable in ``q`` and ``T_world_base``.

    Steps: ``T_0 = T_world_base``; ``T_k = T_{k-1} F_{k-1} Rz(q_k)``; flange ``T_6 F_6``.
    """
    if q.ndim != 2 or q.shape[1] != NUM_ARM_JOINTS:
        raise ShapeError(f"arm joints q must have shape (B, 6), got {tuple(q.shape)}")
    B = q.shape[0]
    T = T_world_base.expand(B, 4, 4)  # (B, 4, 4)
    bodies = [T]
    for k in range(NUM_ARM_JOINTS):
        pre = T if k == 0 else T @ F[k - 1]  # (B, 4, 4) DH frame k-1
        T = pre @ _rz(q[:, k])  # (B, 4, 4) body k+1
        bodies.append(T)
    return ArmFK(torch.stack(bodies, dim=1), T @ F[NUM_ARM_JOINTS - 1])


def wrap_to_pi(x: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to [-pi, pi)."""
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi


class AnalyticIK(NamedTuple):
    """The eight closed-form branches: joints (B, 8, 6) in [-pi, pi) and validity (B, 8)."""

    q: torch.Tensor  # (B, 8, 6)
    valid: torch.Tensor  # (B, 8) bool: the branch exists (target inside the workspace)


def ur5e_analytic_ik(T_base_flange: torch.Tensor, spec: ArmSpec | None = None) -> AnalyticIK:
    """Closed-form IK of a UR-type arm (offset wrist; d2 = d3 = 0, a1 = a4 = a5 = a6 = 0).

    Args:
        T_base_flange: (B, 4, 4) flange poses in the base frame.
        spec: the arm (default: the built-in UR5e).

    Steps (derived for this DH layout; docs/arm.md):
      1. wrist centre ``p5 = p6 - d6 z6``; joint 2's axis ``z1 = (sin q1, -cos q1, 0)`` satisfies
         ``p5 . z1 = d4``: ``q1 = atan2(p5y, p5x) + asin(d4 / r)`` or ``+ pi - asin(d4 / r)``;
      2. ``p6 . z1 = d4 + d6 cos q5``: ``q5 = +- acos((p6 . z1 - d4) / d6)``;
      3. ``z1`` seen from the flange is ``(s5 c6, -s5 s6, c5)``: ``q6`` from its x, y parts
         (free when ``sin q5 = 0``; set to 0);
      4. with ``T14 = T01^-1 T06 T56^-1 T45^-1`` the planar two-link problem in frame 1 gives
         ``q3 = +- acos(...)``, ``q2``, and ``q4`` from ``T34``.
    Unreachable branches are marked invalid (their joints are finite but meaningless).
    """
    s = spec or ur5e_spec()
    if T_base_flange.ndim != 3 or T_base_flange.shape[1:] != (4, 4):
        raise ShapeError(f"T_base_flange must have shape (B, 4, 4), got {tuple(T_base_flange.shape)}")
    T = T_base_flange
    dt, dev = T.dtype, T.device
    F = torch.as_tensor(s.dh_transforms(), dtype=dt, device=dev)  # (6, 4, 4)
    d4, d6 = s.d[3], s.d[5]
    a2, a3 = s.a[1], s.a[2]
    p6, z6 = T[:, :3, 3], T[:, :3, 2]  # (B, 3)
    p5 = p6 - d6 * z6  # (B, 3)
    r = torch.hypot(p5[:, 0], p5[:, 1])  # (B,)
    ratio = d4 / r.clamp_min(1e-12)
    ok1 = ratio.abs() <= 1.0
    phi = torch.atan2(p5[:, 1], p5[:, 0])
    asn = torch.asin(ratio.clamp(-1, 1))
    q1s = [phi + asn, phi + math.pi - asn]  # 2 x (B,)
    sols: list[torch.Tensor] = []
    valid: list[torch.Tensor] = []
    T_inv = torch.linalg.inv(T)  # (B, 4, 4)
    for q1 in q1s:
        z1 = torch.stack([torch.sin(q1), -torch.cos(q1), torch.zeros_like(q1)], -1)  # (B, 3)
        c5 = ((p6 * z1).sum(-1) - d4) / d6
        ok5 = ok1 & (c5.abs() <= 1.0 + 1e-9)
        acs = torch.acos(c5.clamp(-1, 1))
        for q5 in (acs, -acs):
            v = (T_inv[:, :3, :3] @ z1[..., None])[..., 0]  # (B, 3) z1 in the flange frame
            s5 = torch.sin(q5)
            small = s5.abs() < 1e-9
            s5s = torch.where(small, torch.ones_like(s5), s5)
            q6 = torch.where(small, torch.zeros_like(q5), torch.atan2(-v[:, 1] / s5s, v[:, 0] / s5s))
            T01 = _rz(q1) @ F[0]  # (B, 4, 4)
            T45 = _rz(q5) @ F[4]
            T56 = _rz(q6) @ F[5]
            T14 = torch.linalg.inv(T01) @ T @ torch.linalg.inv(T56) @ torch.linalg.inv(T45)  # (B, 4, 4)
            px, py = T14[:, 0, 3], T14[:, 1, 3]
            c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            ok3 = ok5 & (c3.abs() <= 1.0 + 1e-9)
            acs3 = torch.acos(c3.clamp(-1, 1))
            for q3 in (acs3, -acs3):
                q2 = torch.atan2(py, px) - torch.atan2(a3 * torch.sin(q3), a2 + a3 * torch.cos(q3))
                T13 = _rz(q2) @ F[1] @ _rz(q3) @ F[2]  # (B, 4, 4)
                T34 = torch.linalg.inv(T13) @ T14
                q4 = torch.atan2(T34[:, 1, 0], T34[:, 0, 0])
                sols.append(torch.stack([q1, q2, q3, q4, q5, q6], -1))  # (B, 6)
                valid.append(ok3)
    q = wrap_to_pi(torch.stack(sols, 1))  # (B, 8, 6)
    return AnalyticIK(q, torch.stack(valid, 1))
