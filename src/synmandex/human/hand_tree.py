"""The kinematic tree of :class:`~synmandex.human.hand_model.HumanHand` and its precomputed buffers.

The tree's names and sizes: the hand sides (``Side``, ``SIDES``), the pose and shape lengths
(``NUM_DOFS``, ``NUM_SHAPE``), the 25 frames (:data:`FRAME_NAMES`; the wrist, then per digit
its CMC frame, its joints and its tip), the frame of each MediaPipe keypoint
(:data:`KEYPOINT_FRAMES`) and the 21 capsules between frame origins (:data:`CAPSULE_SPECS`).
The buffers the forward kinematics reads, one hand side on one dtype and device:
:class:`LevelKinematics` (the segments of one depth of the tree) inside
:class:`HandKinematics`, and :func:`build_kinematics`, which fills them from the
anthropometric tables of :mod:`synmandex.human.anthropometry` (segment table, joint axes, rest
rotations, bone lengths, capsule radii, limits, the closing synergy, the left hand's mirror).

The frame and pose conventions are in the docstring of :mod:`synmandex.human.hand_model`, which
re-exports every public name here; the forward kinematics that walks these buffers is
:func:`~synmandex.human.hand_fk.human_hand_fk`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import torch

from synmandex.human import anthropometry as anth
from synmandex.human.keypoints import FINGERS, MEDIAPIPE_NAMES

Side = Literal["right", "left"]
SIDES: tuple[Side, ...] = ("right", "left")

NUM_DOFS = len(anth.DOF_NAMES)
NUM_SHAPE = len(anth.SHAPE_NAMES)

FRAME_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    *(f"{f}_{j}" for f in FINGERS[1:] for j in ("cmc", "mcp", "pip", "dip", "tip")),
)
#: Frame index of each MediaPipe keypoint.
KEYPOINT_FRAMES: tuple[int, ...] = tuple(FRAME_NAMES.index(n) for n in MEDIAPIPE_NAMES)

#: Capsules as (name, frame a, frame b): the segment between two frame origins.
CAPSULE_SPECS: tuple[tuple[str, str, str], ...] = (
    ("thumb_metacarpal", "thumb_cmc", "thumb_mcp"),
    ("thumb_proximal", "thumb_mcp", "thumb_ip"),
    ("thumb_distal", "thumb_ip", "thumb_tip"),
    *(
        spec
        for f in FINGERS[1:]
        for spec in (
            (f"{f}_proximal", f"{f}_mcp", f"{f}_pip"),
            (f"{f}_middle", f"{f}_pip", f"{f}_dip"),
            (f"{f}_distal", f"{f}_dip", f"{f}_tip"),
        )
    ),
    *((f"palm_{f}", f"{f}_cmc", f"{f}_mcp") for f in FINGERS[1:]),
    ("palm_knuckles", "index_mcp", "pinky_mcp"),
    ("palm_thenar", "wrist", "thumb_cmc"),
)

_NEG_X = (-1.0, 0.0, 0.0)
_NEG_Y = (0.0, -1.0, 0.0)
_NEG_Z = (0.0, 0.0, -1.0)


def _rot(axis: tuple[float, float, float], angle_deg: float) -> torch.Tensor:
    """(3, 3) float64 rotation about a unit ``axis`` by ``angle_deg``."""
    a = torch.tensor(axis, dtype=torch.float64)
    t = math.radians(angle_deg)
    K = torch.tensor([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]], dtype=torch.float64)
    return torch.eye(3, dtype=torch.float64) + math.sin(t) * K + (1 - math.cos(t)) * (K @ K)


def _hat(axis: tuple[float, float, float]) -> list[list[float]]:
    x, y, z = axis
    return [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]


def _to(value: object, dtype: torch.dtype, device: torch.device | str | None) -> object:
    if isinstance(value, torch.Tensor):
        return value.to(device=device, dtype=dtype if value.is_floating_point() else value.dtype)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(
            value, **{f.name: _to(getattr(value, f.name), dtype, device) for f in dataclasses.fields(value)}
        )
    if isinstance(value, tuple):
        return tuple(_to(v, dtype, device) for v in value)
    return value


@dataclasses.dataclass(frozen=True)
class LevelKinematics:
    """The G segments at one depth of the kinematic tree, processed together.

    Attributes:
        frames: (G,) frame index (into FRAME_NAMES) of each segment.
        parent_pos: (G,) position of the parent in the previous level (unused at depth 1).
        bone: (G,) bone index of the segment's offset; frac: (G,) fraction of that bone.
        R_fixed: (G, 3, 3) rest rotation relative to the parent (depth >= 2).
        dof: (J, G) DoF index of joint slot j (``NUM_DOFS`` = padding, angle 0).
        K, K2: (J, G, 3, 3) skew matrix of each slot's unit axis and its square.
    """

    frames: torch.Tensor
    parent_pos: torch.Tensor
    bone: torch.Tensor
    frac: torch.Tensor
    R_fixed: torch.Tensor
    dof: torch.Tensor
    K: torch.Tensor
    K2: torch.Tensor


@dataclasses.dataclass(frozen=True)
class HandKinematics:
    """Precomputed buffers of the kinematic tree (one hand side, one dtype and device).

    F = 25 frames, frame 0 is the wrist; the other 24 are grouped by depth into ``levels``.
    A segment at depth >= 2 sits along its parent's x axis::

        p_s = p_parent + R_parent[:, 0] * frac_s * length[bone_s]
        R_s = R_parent @ R_fixed_s @ prod_j exp(q[dof_j] * K_j)

    At depth 1 (the thumb CMC and the four finger CMC frames) the offset from the wrist points
    along azimuth ``az`` (toward the thumb) and elevation ``el`` (toward the palm),
    ``dir = (cos el cos az, -cos el sin az, sin el)`` on the right hand, with ``az``/``el`` the
    rest values plus shape offsets; a finger CMC frame is ``R_fixed = Rz(-az) Ry(-el)`` (x along
    ``dir``), the thumb CMC frame has the constant ``R_thumb``.

    Attributes:
        levels: per depth, a :class:`LevelKinematics`.
        base_az, base_el: (5,) rest azimuth/elevation (radians) of the depth-1 segments.
        az_shape, el_shape: (5,) shape index of their offsets (``NUM_SHAPE`` = none).
        is_thumb: (5,) True for the thumb CMC; R_thumb: (3, 3).
        frame_perm: (24,) for frames 1..24, their position in the level-order concatenation.
        bone_rest: (20,) rest bone lengths in metres (shape zero).
        digit_mask: (20,) 1 where the digit-length ratio applies; bone_digit: (20,) digit index.
        capsule_a, capsule_b: (C,) frame indices of capsule end points; capsule_radius: (C,) m.
        mirror: (3,) (1, -1, 1) for the left hand, ones for the right.
        closed_pose: (D,) the power-grasp closure pose; lower, upper: (D,) limits (radians).
    """

    levels: tuple[LevelKinematics, ...]
    base_az: torch.Tensor
    base_el: torch.Tensor
    az_shape: torch.Tensor
    el_shape: torch.Tensor
    is_thumb: torch.Tensor
    R_thumb: torch.Tensor
    frame_perm: torch.Tensor
    bone_rest: torch.Tensor
    digit_mask: torch.Tensor
    bone_digit: torch.Tensor
    capsule_a: torch.Tensor
    capsule_b: torch.Tensor
    capsule_radius: torch.Tensor
    mirror: torch.Tensor
    closed_pose: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor

    def to(self, dtype: torch.dtype, device: torch.device | str | None = None) -> HandKinematics:
        """A copy with every floating buffer on ``dtype`` and every buffer on ``device``."""
        out = _to(self, dtype, device)
        assert isinstance(out, HandKinematics)
        return out


# Segment table: (frame name, bone, joint slots as (axis, dof name)); depth-1 offsets are
# handled by the azimuth/elevation rule, deeper ones run along the parent's x axis.
def _segment_table() -> list[tuple[str, str, float, list[tuple[tuple[float, float, float], str]]]]:
    rows: list[tuple[str, str, float, list[tuple[tuple[float, float, float], str]]]] = [
        (
            "thumb_cmc",
            "thumb_carpal",
            1.0,
            [(_NEG_Y, "thumb_cmc_flex"), (_NEG_Z, "thumb_cmc_abd"), (_NEG_X, "thumb_cmc_rot")],
        ),
        ("thumb_mcp", "thumb_metacarpal", 1.0, [(_NEG_Z, "thumb_mcp_abd"), (_NEG_Y, "thumb_mcp_flex")]),
        ("thumb_ip", "thumb_proximal", 1.0, [(_NEG_Y, "thumb_ip_flex")]),
        ("thumb_tip", "thumb_distal", 1.0, []),
    ]
    for fin in FINGERS[1:]:
        carpal = anth.CARPAL_RATIO / anth.BONE_RATIOS[f"{fin}_palm"]
        cmc = [(_NEG_Y, f"{fin}_cmc_flex")] if f"{fin}_cmc_flex" in anth.DOF_NAMES else []
        rows += [
            (f"{fin}_cmc", f"{fin}_palm", carpal, cmc),
            (
                f"{fin}_mcp",
                f"{fin}_palm",
                1.0 - carpal,
                [(_NEG_Z, f"{fin}_mcp_abd"), (_NEG_Y, f"{fin}_mcp_flex")],
            ),
            (f"{fin}_pip", f"{fin}_proximal", 1.0, [(_NEG_Y, f"{fin}_pip_flex")]),
            (f"{fin}_dip", f"{fin}_middle", 1.0, [(_NEG_Y, f"{fin}_dip_flex")]),
            (f"{fin}_tip", f"{fin}_distal", 1.0, []),
        ]
    return rows


def build_kinematics(side: Side, hand_length_m: float = anth.HAND_LENGTH_M) -> HandKinematics:
    """Build the float64 CPU kinematic buffers of one hand side from the anthropometric tables."""
    f64 = torch.float64
    dof = {n: i for i, n in enumerate(anth.DOF_NAMES)}
    bone = {n: i for i, n in enumerate(anth.BONE_NAMES)}
    shape_idx = {n: i for i, n in enumerate(anth.SHAPE_NAMES)}
    frame_index = {n: i for i, n in enumerate(FRAME_NAMES)}
    rows = _segment_table()
    depth = {"wrist": 0}
    parent_of: dict[str, str] = {}
    for name, *_ in rows:
        digit, joint = name.split("_", 1)
        chain = ["cmc", "mcp", "ip", "tip"] if digit == "thumb" else ["cmc", "mcp", "pip", "dip", "tip"]
        k = chain.index(joint)
        parent_of[name] = "wrist" if k == 0 else f"{digit}_{chain[k - 1]}"
        depth[name] = k + 1
    levels: list[LevelKinematics] = []
    order: list[str] = []
    prev: list[str] = ["wrist"]
    eye = torch.eye(3, dtype=f64)
    for d in range(1, max(depth.values()) + 1):
        segs = [r for r in rows if depth[r[0]] == d]
        n_slots = max(1, max(len(r[3]) for r in segs))
        dofs = torch.full((n_slots, len(segs)), NUM_DOFS, dtype=torch.long)
        K = torch.zeros(n_slots, len(segs), 3, 3, dtype=f64)
        R_fixed = []
        for g, (name, _, _, joints) in enumerate(segs):
            for j, (axis, dname) in enumerate(joints):
                dofs[j, g] = dof[dname]
                K[j, g] = torch.tensor(_hat(axis), dtype=f64)
            fin = name.split("_", 1)[0]
            # A finger MCP frame undoes the palm arch: a zero-pose finger is parallel to the palm plane.
            arch = anth.FINGER_ARCH_DEG.get(fin, 0.0) if name.endswith("_mcp") and fin != "thumb" else 0.0
            R_fixed.append(_rot(_NEG_Y, -arch) if arch else eye)
        levels.append(
            LevelKinematics(
                frames=torch.tensor([frame_index[r[0]] for r in segs], dtype=torch.long),
                parent_pos=torch.tensor([prev.index(parent_of[r[0]]) for r in segs], dtype=torch.long),
                bone=torch.tensor([bone[r[1]] for r in segs], dtype=torch.long),
                frac=torch.tensor([r[2] for r in segs], dtype=f64),
                R_fixed=torch.stack(R_fixed),
                dof=dofs,
                K=K,
                K2=K @ K,
            )
        )
        prev = [r[0] for r in segs]
        order += prev
    tb = anth.THUMB_BASE
    level1 = [r[0] for r in rows if depth[r[0]] == 1]
    az = [tb.cmc_azimuth if n == "thumb_cmc" else anth.FINGER_SPLAY_DEG[n.split("_")[0]] for n in level1]
    el = [tb.cmc_elevation if n == "thumb_cmc" else anth.FINGER_ARCH_DEG[n.split("_")[0]] for n in level1]
    none = NUM_SHAPE
    az_shape = [
        shape_idx["thumb_cmc_azimuth"]
        if n == "thumb_cmc"
        else shape_idx.get(f"{n.split('_')[0]}_splay", none)
        for n in level1
    ]
    el_shape = [shape_idx["thumb_cmc_elevation"] if n == "thumb_cmc" else none for n in level1]
    closed = [math.radians(anth.CLOSED_POSE_DEG.get(n, 0.0)) for n in anth.DOF_NAMES]
    return HandKinematics(
        levels=tuple(levels),
        base_az=torch.tensor([math.radians(a) for a in az], dtype=f64),
        base_el=torch.tensor([math.radians(e) for e in el], dtype=f64),
        az_shape=torch.tensor(az_shape, dtype=torch.long),
        el_shape=torch.tensor(el_shape, dtype=torch.long),
        is_thumb=torch.tensor([n == "thumb_cmc" for n in level1]),
        R_thumb=_rot(_NEG_Z, tb.splay) @ _rot(_NEG_X, tb.pronation),
        frame_perm=torch.tensor([order.index(n) for n in FRAME_NAMES[1:]], dtype=torch.long),
        bone_rest=torch.tensor([anth.BONE_RATIOS[n] * hand_length_m for n in anth.BONE_NAMES], dtype=f64),
        digit_mask=torch.tensor(
            [0.0 if n.endswith(("_carpal", "_palm")) else 1.0 for n in anth.BONE_NAMES], dtype=f64
        ),
        bone_digit=torch.tensor(anth.BONE_DIGIT, dtype=torch.long),
        capsule_a=torch.tensor([frame_index[a] for _, a, _ in CAPSULE_SPECS], dtype=torch.long),
        capsule_b=torch.tensor([frame_index[b] for _, _, b in CAPSULE_SPECS], dtype=torch.long),
        capsule_radius=torch.tensor(
            [anth.CAPSULE_RADII_M[n] * hand_length_m / anth.HAND_LENGTH_M for n, _, _ in CAPSULE_SPECS],
            dtype=f64,
        ),
        mirror=torch.tensor([1.0, -1.0 if side == "left" else 1.0, 1.0], dtype=f64),
        closed_pose=torch.tensor(closed, dtype=f64),
        lower=torch.tensor([d.lower for d in anth.DOFS], dtype=f64),
        upper=torch.tensor([d.upper for d in anth.DOFS], dtype=f64),
    )
