"""The typed records a :class:`~synmandex.hands.model.HandModel` returns, and its limit error.

``HandFK`` (link poses and keypoints of a batch), ``SurfacePoints``, ``ContactCandidates``,
the geometry records of the model's buffers (``CapsuleGeometry``, ``KeypointGeometry``,
``JointLimits``), the joint-limit policy ``LimitMode`` and ``JointLimitError``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Literal, NamedTuple

import torch

from synmandex.errors import SynmandexError

LimitMode = Literal["raise", "clamp", "ignore"]


class JointLimitError(SynmandexError, ValueError):
    """Joint values outside the hand's limits (or not finite) where limits are enforced."""


class HandFK(NamedTuple):
    """Forward kinematics of a batch: link poses and keypoints, in one frame.

    The frame is ``world`` when a wrist pose was given, else the hand's root (wrist) frame.
    """

    T_world_link: torch.Tensor  # (B, L, 4, 4)
    keypoints: torch.Tensor  # (B, N, 3)

    @property
    def link_poses(self) -> torch.Tensor:
        """Alias of ``T_world_link``, (B, L, 4, 4)."""
        return self.T_world_link


class ContactCandidates(NamedTuple):
    """Contact candidate points and outward normals, with the link each belongs to."""

    points: torch.Tensor  # (B, K, 3)
    normals: torch.Tensor  # (B, K, 3)
    link_index: torch.Tensor  # (K,) long


class SurfacePoints:
    """Points on the hand's primitive surface (B, P, 3) and their outward normals (B, P, 3).

    ``normals`` is computed on first access, under the autograd mode of that access (most
    callers, e.g. penetration into an object SDF, only need the points, and the normals are
    another (B, P, 3) output to write); it is kept afterwards. Unpacks as ``points, normals``.
    """

    __slots__ = ("_make_normals", "_normals", "points")

    def __init__(self, points: torch.Tensor, make_normals: Callable[[], torch.Tensor]) -> None:
        self.points = points
        self._normals: torch.Tensor | None = None
        self._make_normals = make_normals

    @property
    def normals(self) -> torch.Tensor:
        """(B, P, 3) unit outward normals."""
        if self._normals is None:
            self._normals = self._make_normals()
        return self._normals

    def __iter__(self) -> Iterator[torch.Tensor]:
        return iter((self.points, self.normals))


class CapsuleGeometry(NamedTuple):
    """The hand's C capsules in their links' frames (:meth:`HandModel.capsule_geometry`)."""

    link: torch.Tensor  # (C,) long, index into link_names
    a: torch.Tensor  # (C, 3) first endpoint, link frame
    b: torch.Tensor  # (C, 3) second endpoint, link frame
    radius: torch.Tensor  # (C,)


class KeypointGeometry(NamedTuple):
    """The hand's N keypoints as offsets in their links' frames (:meth:`HandModel.keypoint_geometry`)."""

    link: torch.Tensor  # (N,) long, index into link_names
    offset: torch.Tensor  # (N, 3) link frame


class JointLimits(NamedTuple):
    """Joint limits (:meth:`HandModel.joint_limits`)."""

    lower: torch.Tensor  # (J,)
    upper: torch.Tensor  # (J,)
