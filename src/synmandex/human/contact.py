"""Where a posed human hand meets the scene: the table, the skin's axis samples and the grasp checks.

The object rests on a table (:func:`table_frame`: its ``up`` and offset in the object frame);
:func:`scene_sdf` is the distance to the object or the table. A hand's skin is tested through
spheres on its capsule axes (:func:`skin_wrist`, radii :func:`axis_radii`): ``r - sdf(c)``
over the :data:`AXIS_SAMPLES` points ``c`` of a capsule bounds the depth of every point of its
skin. :func:`group_min` reduces such distances to the six contact groups (:data:`CONTACT_NAMES`),
:func:`contact_rule` says whether a type's contacts are met, :func:`thumb_opposition` measures
how the thumb opposes the fingers or the palm, and :func:`arm_clear` keeps wrist and forearm
above the table. All tensors are batched over B candidates.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from synmandex.human.config import SynthConfig
from synmandex.human.hand_model import HumanHand, HumanHandFK
from synmandex.human.taxonomy import FINGER_GROUPS, GraspType
from synmandex.objects import PreparedObject

__all__ = [
    "AXIS_SAMPLES",
    "CONTACT_NAMES",
    "THUMB_DISTAL",
    "Table",
    "arm_clear",
    "axis_radii",
    "contact_rule",
    "group_min",
    "scene_sdf",
    "skin_wrist",
    "table_frame",
    "thumb_opposition",
    "to_object",
]

#: The six contact groups: the five digits and the palm (``FINGER_GROUPS``' order).
CONTACT_NAMES: tuple[str, ...] = tuple(FINGER_GROUPS)
#: Capsule index of the thumb's distal phalanx (``HumanHand.capsule_names``).
THUMB_DISTAL = 2
AXIS_SAMPLES = 9  # spheres per capsule axis for the penetration and contact tests


def skin_wrist(hand: HumanHand, pose: torch.Tensor, shape: torch.Tensor) -> tuple[HumanHandFK, torch.Tensor]:
    """FK in the wrist frame and sphere centres on the capsule axes, (B, C * AXIS_SAMPLES, 3).

    A capsule penetrates an object by ``max(0, r - sdf(c))`` over its axis points ``c``: as
    the SDF is 1-Lipschitz this bounds the depth of every point of its skin (up to the axis
    sampling), unlike a sparse sample of skin points, which can miss the deepest one.
    """
    fk = hand.forward(pose, shape)
    caps = hand.capsules(fk)
    t = torch.linspace(0.0, 1.0, AXIS_SAMPLES, dtype=pose.dtype)  # (Q,)
    c = caps.a[:, :, None] + t[None, None, :, None] * (caps.b - caps.a)[:, :, None]  # (B, C, Q, 3)
    return fk, c.reshape(c.shape[0], -1, 3)


def axis_radii(hand: HumanHand, shape: torch.Tensor) -> torch.Tensor:
    """(B, C * AXIS_SAMPLES) capsule radius of every axis point."""
    fk = hand.forward(hand.zero_pose(shape.shape[0], shape.dtype), shape)
    return hand.capsules(fk).radius.repeat_interleave(AXIS_SAMPLES, dim=1)


def group_min(d: torch.Tensor, n_caps: int) -> torch.Tensor:
    """(..., C * Q) signed distances -> (..., 6) minimum per contact group."""
    per_cap = d.reshape(*d.shape[:-1], n_caps, -1).amin(-1)  # (..., C)
    return torch.stack([per_cap[..., list(idx)].amin(-1) for idx in FINGER_GROUPS.values()], dim=-1)


def table_frame(obj: PreparedObject, mode: str = "stable") -> tuple[torch.Tensor, float]:
    """The table under the object, in the object frame: unit ``up`` (3,) and offset ``h0`` such
    that a point's height above the table is ``p . up + h0``.

    ``"stable"``: the object rests in ``obj.stable_poses[0]`` (``up = R^T e_z``, ``h0 = t_z`` of
    ``T_table_object``); ``"frame"`` (or no stable pose): z up, the table at the lowest mesh point.
    """
    if mode == "stable" and obj.stable_poses:
        T = np.asarray(obj.stable_poses[0].T_table_object, dtype=np.float64)
        up = T[2, :3]  # (R^T e_z) = third row of R
        verts = np.asarray(obj.mesh.vertices, dtype=np.float64)
        h0 = -float((verts @ up).min())  # the lowest vertex touches the table
        return torch.tensor(up / np.linalg.norm(up), dtype=torch.float32), h0
    return torch.tensor([0.0, 0.0, 1.0]), -float(obj.mesh.bounds[0][2])


Table = tuple[torch.Tensor, float]


def scene_sdf(obj: PreparedObject, table: Table, p: torch.Tensor) -> torch.Tensor:
    """Distance to the object or the table under it, (B, P): the hand may touch neither."""
    up, h0 = table
    return torch.minimum(obj.sdf.query(p).sdf, p @ up.to(p.dtype) + h0)


def to_object(R: torch.Tensor, t: torch.Tensor, p_wrist: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3), (B, 3), (B, P, 3) -> (B, P, 3) object-frame points."""
    return torch.einsum("bij,bpj->bpi", R, p_wrist) + t[:, None, :]


def contact_rule(t: GraspType, c: list[bool]) -> bool:
    """Whether contacts ``c`` (thumb, index, middle, ring, pinky, palm) satisfy type ``t``:
    its active digits touch, at least ``min_fingers`` of the four fingers touch and, for
    ``thumb_or_palm``, the thumb or the palm."""
    names = list(CONTACT_NAMES)
    ok = all(c[names.index(a)] for a in t.active) and sum(c[1:5]) >= t.min_fingers
    if t.thumb_or_palm:
        ok &= bool(c[0] or c[5])
    return bool(ok)


#: Keypoints of the fingertips.
_TIPS = (8, 12, 16, 20)


def thumb_opposition(
    obj: PreparedObject,
    kp_object: torch.Tensor,
    contacts: torch.Tensor,
    rules: Sequence[str],
    n_palm: torch.Tensor | None = None,
    thumb_tip_contact: torch.Tensor | None = None,
) -> torch.Tensor:
    """(B,) thumb opposition: ``-n_thumb . n_other`` of object surface normals.

    ``n_thumb`` is the SDF gradient (outward normal of the nearest surface) at the thumb tip.
    ``"pads"``: ``n_other`` is the normalised mean of the gradients at the tips of the fingers
    in contact (1: the thumb pad pushes straight against the finger pads, antipodal; 0: at
    right angles; -1: from the same side). ``"across"`` and ``"none"``: ``n_other`` is the
    palm's approach normal ``n_palm`` (the outward normal the palm was put against; without it
    the wrist's -z is used, from the keypoints: palm normal = -(wrist->index MCP x
    wrist->pinky MCP) orientation-free, so pass ``n_palm`` when it is known); a thumb lying
    beside the palm on the same face gives -1, one pressing from the far side 1. -1 where the
    thumb (or, for ``"pads"``, every finger) is off the object.

    Args:
        obj: the prepared object.
        kp_object: (B, 21, 3) keypoints, object frame.
        contacts: (B, 6) bool, ``CONTACT_NAMES``.
        rules: B opposition rules (``GraspType.opposition``).
        n_palm: (B, 3) outward surface normal under the palm (the approach normal).
        thumb_tip_contact: (B,) bool, the thumb's distal phalanx touches; without it the
            thumb's contact group (``contacts[:, 0]``) is used.
    """
    B = kp_object.shape[0]
    tips = kp_object[:, list(_TIPS)]  # (B, 4, 3)
    pts = torch.cat([kp_object[:, 4:5], tips], dim=1)  # (B, 5, 3)
    g = obj.sdf.query(pts).grad  # (B, 5, 3)
    g = g / g.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    w = contacts[:, 1:5].float()  # (B, 4)
    n_f = (g[:, 1:] * w[..., None]).sum(1)  # (B, 3)
    if n_palm is None:
        a = kp_object[:, 5] - kp_object[:, 0]
        b = kp_object[:, 17] - kp_object[:, 0]
        n_palm = torch.linalg.cross(a, b)  # (B, 3); sign fixed below by the palm's side
        palm_c = kp_object[:, [0, 5, 9, 13, 17]].mean(1)
        g_p = obj.sdf.query(palm_c[:, None]).grad[:, 0]
        n_palm = torch.where(((n_palm * g_p).sum(-1) < 0)[:, None], -n_palm, n_palm)
    pads = torch.tensor([r == "pads" for r in rules])  # (B,)
    n_o = torch.where(pads[:, None], n_f, n_palm.to(n_f.dtype))
    n_o = n_o / n_o.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    opp = -(g[:, 0] * n_o).sum(-1)  # (B,)
    thumb = contacts[:, 0] if thumb_tip_contact is None else thumb_tip_contact
    valid = thumb & ((w.sum(1) > 0) | ~pads)
    return torch.where(valid, opp, torch.full((B,), -1.0))


def arm_clear(table: Table, R: torch.Tensor, t: torch.Tensor, cfg: SynthConfig) -> torch.Tensor:
    """(B,) True where the wrist and a point ``forearm_m`` behind it (along -x of the wrist) lie
    at least ``wrist_clear_m`` above the table: the arm comes from above or the side."""
    up, h0 = table
    elbow = t - cfg.forearm_m * R[:, :, 0]  # (B, 3)
    h_w = t @ up + h0
    h_e = elbow @ up + h0
    return (h_w >= cfg.wrist_clear_m) & (h_e >= cfg.wrist_clear_m)
