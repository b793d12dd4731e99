"""The kinematic tree every description becomes: links, joints, and the small maths on frames.

A :class:`KinematicTree` is a list of links in topological order (every parent before its
children) and one joint per non-root link. Each joint maps its parent link's frame to the
child link's frame as::

    T_parent_child(q) = T_parent_origin @ M(axis, q) @ T_origin_child

where ``M`` is a rotation about ``axis`` by ``q`` (revolute), a translation along ``axis`` by
``q`` (prismatic) or the identity (fixed). URDF joints have ``T_origin_child = I``; MJCF
joints whose ``pos`` is not the body origin get ``T_origin_child = Trans(-pos)``.

This module holds the records (:class:`MeshRef`, :class:`Inertial`, :class:`JointSpec`,
:class:`LinkSpec`, :class:`KinematicTree`), the frame helpers (:func:`rpy_to_matrix`,
:func:`matrix_to_rpy`, :func:`make_T`) and ``_topological``, which both readers use to order
the links and joints they parsed into a tree. URDF is read and written by
:mod:`synmandex.hands.urdf`, MJCF read by :mod:`synmandex.hands.mjcf`;
:mod:`synmandex.hands.description` re-exports the public names of all three.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

import numpy as np

from synmandex.errors import DescriptionError

JointType = Literal["revolute", "prismatic", "fixed"]


@dataclasses.dataclass(frozen=True)
class MeshRef:
    """A mesh attached to a link: ``T_link_mesh`` places the mesh file's frame in the link."""

    path: Path
    T_link_mesh: np.ndarray  # (4, 4)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Inertial:
    """Mass (kg), centre of mass in the link frame (m) and inertia about it (kg m^2, 3x3)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """The joint that moves ``child`` relative to ``parent`` (see the module docstring)."""

    name: str
    type: JointType
    parent: str
    child: str
    T_parent_origin: np.ndarray  # (4, 4)
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float = 0.0
    T_origin_child: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))


@dataclasses.dataclass(frozen=True)
class LinkSpec:
    """A link: its name, optional inertial and the meshes its description attaches to it."""

    name: str
    inertial: Inertial | None = None
    visual_meshes: tuple[MeshRef, ...] = ()
    collision_meshes: tuple[MeshRef, ...] = ()


@dataclasses.dataclass(frozen=True)
class KinematicTree:
    """Links in topological order (root first) and, for every other link, its joint."""

    name: str
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]

    @property
    def root(self) -> str:
        """The root link's name."""
        return self.links[0].name

    @property
    def link_names(self) -> list[str]:
        """All link names, root first, parents before children."""
        return [link.name for link in self.links]

    @property
    def movable_joints(self) -> list[JointSpec]:
        """The non-fixed joints in description order."""
        return [j for j in self.joints if j.type != "fixed"]

    def joint_of(self, child: str) -> JointSpec | None:
        """The joint whose child is ``child`` (``None`` for the root)."""
        for j in self.joints:
            if j.child == child:
                return j
        return None

    def link(self, name: str) -> LinkSpec:
        """The link called ``name``; raises :class:`DescriptionError` listing the links."""
        for link in self.links:
            if link.name == name:
                return link
        raise DescriptionError(f"{self.name}: no link {name!r}; links: {', '.join(self.link_names)}")

    def subtree(self, root: str) -> KinematicTree:
        """The part of the tree below (and including) ``root``; ``root`` becomes the root."""
        self.link(root)
        keep = {root}
        for j in self.joints:  # joints are in topological order of their children
            if j.parent in keep:
                keep.add(j.child)
        links = tuple(link for link in self.links if link.name in keep)
        joints = tuple(j for j in self.joints if j.child in keep and j.child != root)
        return KinematicTree(self.name, links, joints)

    def with_limits(self, limits: dict[str, tuple[float, float]]) -> KinematicTree:
        """A copy whose named joints get new ``(lower, upper)`` limits."""
        unknown = sorted(set(limits) - {j.name for j in self.joints})
        if unknown:
            raise DescriptionError(f"{self.name}: no joint(s) {unknown} to set limits on")
        joints = tuple(
            dataclasses.replace(j, lower=limits[j.name][0], upper=limits[j.name][1])
            if j.name in limits
            else j
            for j in self.joints
        )
        return dataclasses.replace(self, joints=joints)


# ---------------------------------------------------------------------------------------
# small maths helpers (numpy, float64: descriptions are parsed once)


def rpy_to_matrix(rpy: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, then y, then z) to a (3, 3) rotation matrix."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    R: np.ndarray = Rz @ Ry @ Rx
    return R


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rpy_to_matrix` (pitch in [-pi/2, pi/2])."""
    pitch = math.asin(-max(-1.0, min(1.0, float(R[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
        yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = math.atan2(-float(R[0, 1]), float(R[1, 1]))
    return roll, pitch, yaw


def make_T(R: np.ndarray, t: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """Homogeneous (4, 4) transform from a rotation and a translation."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def _topological(name: str, links: dict[str, LinkSpec], joints: list[JointSpec], where: str) -> KinematicTree:
    """``links`` ordered root first, depth-first in description order, with ``joints`` as a
    tree; raises :class:`DescriptionError` for several roots (or a cycle) or unconnected
    links. ``where`` names the source in messages."""
    children = {j.child for j in joints}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise DescriptionError(
            f"{where}: expected exactly one root link, found {len(roots)}: {roots or '(a cycle)'}"
        )
    by_parent: dict[str, list[JointSpec]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    order: list[str] = []
    stack = [roots[0]]
    while stack:  # depth-first, keeping description order among siblings
        lk = stack.pop()
        order.append(lk)
        stack.extend(j.child for j in reversed(by_parent.get(lk, [])))
    if len(order) != len(links):
        unreachable = sorted(set(links) - set(order))
        raise DescriptionError(f"{where}: links not connected to the root {roots[0]!r}: {unreachable}")
    child_to_joint = {j.child: j for j in joints}
    return KinematicTree(name, tuple(links[n] for n in order), tuple(child_to_joint[lk] for lk in order[1:]))
