"""Baselines for the later tables: retarget-only closing and a DexMV-style joint transfer.

- :func:`close_to_contact` ("retarget-only"): the retargeted open pre-grasp, each finger
  closed along the hand's closing direction until it touches the object (or the table), the
  wrist kept; no force-closure optimisation.
- :func:`dexmv_transfer` ("DexMV-style"): human joint angles copied to robot joints through a
  fixed table (:data:`XHAND_FROM_HUMAN`), the robot palm frame put on the human wrist frame; no
  keypoint matching and no object.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, NamedTuple

import torch

from synmandex.config import Config, require_positive
from synmandex.errors import ConfigError, ShapeError
from synmandex.geometry import make_transform, se3_inverse
from synmandex.hands.model import HandFK, HandModel
from synmandex.human.anthropometry import DOF_NAMES
from synmandex.retarget.correspondence import correspondence, palm_frame

if TYPE_CHECKING:
    from synmandex.grasp.problem import GraspProblem
    from synmandex.grasp.state import GraspState


@dataclasses.dataclass(frozen=True)
class CloseConfig(Config):
    """Settings of :func:`close_to_contact`: ``levels`` closing stages, then ``bisections``;
    a finger is in contact when its surface is within ``contact_m`` of the object."""

    levels: int = 21
    bisections: int = 4
    contact_m: float = 0.002

    def __post_init__(self) -> None:
        if not (isinstance(self.levels, int) and self.levels >= 2):
            raise ConfigError(f"levels must be an integer >= 2, got levels={self.levels!r}")
        if not (isinstance(self.bisections, int) and self.bisections >= 0):
            raise ConfigError(f"bisections must be an integer >= 0, got bisections={self.bisections!r}")
        require_positive("contact_m", self.contact_m)


class FingerGroups(NamedTuple):
    """Which joints and surface points belong to each finger (F fingers, J joints, P points)."""

    joint_finger: torch.Tensor  # (J,) long finger of each closing joint, -1 for none
    point_finger: torch.Tensor  # (P,) long finger of each surface point, -1 for the palm
    pair_fingers: torch.Tensor  # (pairs, F) bool, fingers of each self-collision link pair


def finger_groups(hand: HandModel) -> FingerGroups:
    """Fingers from the kinematic tree: the links on the path from the root to each fingertip."""
    parent: dict[str, str] = {j.child: j.parent for j in hand.tree.joints}
    root = hand.link_names[0]
    link_finger = dict.fromkeys(hand.link_names, -1)
    for f, tip in enumerate(hand.fingertip_links):
        k = tip
        while k != root:
            link_finger[k] = f
            k = parent[k]
    joint_finger = [
        link_finger[j.child] if float(hand.closing_direction[i]) != 0 else -1
        for i, j in enumerate(hand.tree.movable_joints)
    ]
    point_finger = [link_finger[hand.link_names[int(lk)]] for lk in hand.surface_link_index]
    F = len(hand.fingertip_links)
    pair_fingers = torch.zeros(len(hand.self_collision_pairs), F, dtype=torch.bool)
    for row, (a, b) in enumerate(hand.self_collision_pairs):
        for f in (link_finger[a], link_finger[b]):
            if f >= 0:
                pair_fingers[row, f] = True
    return FingerGroups(torch.tensor(joint_finger), torch.tensor(point_finger), pair_fingers)


def _finger_clearance(
    hand: HandModel,
    groups: FingerGroups,
    T_object_wrist: torch.Tensor,
    q: torch.Tensor,
    problem: GraspProblem,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, F) smallest object (and table) signed distance of each finger's surface points, and
    (B, F) bool: the finger is in a self-colliding link pair."""
    fk: HandFK = hand.forward_kinematics(q, T_object_wrist, limits="clamp")
    pts = hand.surface_points(fk).points  # (B, P, 3)
    d = problem.sdf.query(pts).sdf  # (B, P)
    if problem.table is not None:
        n = torch.tensor(problem.table.normal, dtype=pts.dtype, device=pts.device)
        d = torch.minimum(d, pts @ (n / n.norm()) - problem.table.offset)
    F = len(hand.fingertip_links)
    pf = groups.point_finger.to(pts.device)
    out = []
    for f in range(F):
        out.append(d[:, pf == f].min(dim=1).values)
    overlap = hand.self_collision_distance(fk) < 0  # (B, pairs)
    self_hit = (overlap[:, :, None] & groups.pair_fingers.to(overlap.device)[None]).any(dim=1)  # (B, F)
    return torch.stack(out, dim=1), self_hit  # (B, F) each


def _closed(hand: HandModel, groups: FingerGroups, q: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Joints (B, J) with each finger f closed by ``s[:, f]`` (fraction of its range)."""
    jf = groups.joint_finger.to(q.device)
    lo, hi = hand.lower.to(q), hand.upper.to(q)
    step = hand.closing_direction.to(q).clamp(-1, 1) * (hi - lo)  # (J,)
    s_j = torch.where(jf >= 0, s[:, jf.clamp_min(0)], torch.zeros_like(q))  # (B, J)
    return torch.maximum(torch.minimum(q + s_j * step, hi), lo)


def close_to_contact(
    problem: GraspProblem, state: GraspState, config: CloseConfig | None = None
) -> GraspState:
    """Close every finger of every hand until it touches (retarget-only baseline).

    Steps, per hand: for ``levels`` closing amounts ``s`` in [0, 1] (a finger's closing
    joints move by ``s * closing_direction * (upper - lower)``, clamped), the smallest signed
    distance of each finger's surface points to the object and the table; each finger stops
    at the first level where it is within ``contact_m`` or is part of an overlapping
    self-collision link pair (a finger curling into the palm or another finger), refined by
    ``bisections`` between that level and the one before (fingers that never stop close
    fully). The wrist is kept.

    Returns:
        A new ``GraspState`` with the closed joints (active regions kept).
    """
    from synmandex.grasp.state import GraspState, HandState

    cfg = config or CloseConfig()
    hands_out = []
    with torch.no_grad():
        for hand, hs in zip(problem.hands, state.hands, strict=True):
            groups = finger_groups(hand)
            T, q = hs.T_object_wrist, hs.q
            B, F = q.shape[0], len(hand.fingertip_links)
            levels = torch.linspace(0, 1, cfg.levels, dtype=q.dtype, device=q.device)
            hit = torch.full((B, F), cfg.levels - 1, dtype=torch.long, device=q.device)
            found = torch.zeros(B, F, dtype=torch.bool, device=q.device)
            for k, s in enumerate(levels):
                clear, self_hit = _finger_clearance(
                    hand, groups, T, _closed(hand, groups, q, s.expand(B, F)), problem
                )
                new = ((clear <= cfg.contact_m) | self_hit) & ~found
                hit[new] = k
                found |= new
            hi = levels[hit]  # (B, F)
            lo = torch.where(found, levels[(hit - 1).clamp_min(0)], hi)
            for _ in range(cfg.bisections):
                mid = 0.5 * (lo + hi)
                clear, self_hit = _finger_clearance(hand, groups, T, _closed(hand, groups, q, mid), problem)
                touch = (clear <= cfg.contact_m) | self_hit
                hi = torch.where(found & touch, mid, hi)
                lo = torch.where(found & ~touch, mid, lo)
            q_new = _closed(hand, groups, q, hi)
            hands_out.append(HandState(hs.t_object_wrist, hs.rot6d_object_wrist, q_new, hs.active_regions))
    return GraspState(tuple(hands_out))


#: DexMV-style table: XHand joint (name without the ``right_hand_`` / ``left_hand_`` prefix)
#: = sum of coefficient x human DoF (docs/human.md names). The XHand has no DIP joints, so a
#: finger's second joint takes the PIP plus half the DIP (its rigid middle+distal link then
#: points where the human's middle and distal phalanges point on average).
XHAND_FROM_HUMAN: dict[str, tuple[tuple[str, float], ...]] = {
    "thumb_bend_joint": (("thumb_cmc_abd", 1.0),),
    "thumb_rota_joint1": (("thumb_cmc_flex", 1.0), ("thumb_mcp_flex", 1.0)),
    "thumb_rota_joint2": (("thumb_ip_flex", 1.0),),
    "index_bend_joint": (("index_mcp_abd", -1.0),),
    "index_joint1": (("index_mcp_flex", 1.0),),
    "index_joint2": (("index_pip_flex", 1.0), ("index_dip_flex", 0.5)),
    "mid_joint1": (("middle_mcp_flex", 1.0),),
    "mid_joint2": (("middle_pip_flex", 1.0), ("middle_dip_flex", 0.5)),
    "ring_joint1": (("ring_mcp_flex", 1.0),),
    "ring_joint2": (("ring_pip_flex", 1.0), ("ring_dip_flex", 0.5)),
    "pinky_joint1": (("pinky_mcp_flex", 1.0),),
    "pinky_joint2": (("pinky_pip_flex", 1.0), ("pinky_dip_flex", 0.5)),
}


def transfer_matrix(hand: HandModel, table: dict[str, tuple[tuple[str, float], ...]]) -> torch.Tensor:
    """(J, 24) matrix ``A`` with ``q_robot = A q_human`` from a joint table.

    Raises:
        ConfigError: a robot joint has no table row or a row names an unknown human DoF.
    """
    A = torch.zeros(hand.num_joints, len(DOF_NAMES), dtype=torch.float64)
    for i, name in enumerate(hand.joint_names):
        key = name.split(f"{hand.side}_hand_", 1)[-1]
        if key not in table:
            raise ConfigError(f"joint table has no row for {name!r} ({hand.name}); rows: {sorted(table)}")
        for dof, c in table[key]:
            if dof not in DOF_NAMES:
                raise ConfigError(f"joint table row {key!r} names unknown human DoF {dof!r}")
            A[i, DOF_NAMES.index(dof)] += c
    return A


def dexmv_transfer(
    hand: HandModel,
    pose: torch.Tensor,
    T_object_humanwrist: torch.Tensor,
    table: dict[str, tuple[tuple[str, float], ...]] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """DexMV-style direct transfer: ``(T_object_wrist (B, 4, 4), q (B, J))`` for the robot.

    ``q = clamp(A pose)`` with ``A`` = :func:`transfer_matrix` of ``table`` (default
    :data:`XHAND_FROM_HUMAN`); the wrist is placed so that the robot's palm frame (at its open
    pose, :func:`~synmandex.retarget.correspondence.palm_frame`) coincides with the human
    wrist frame: ``T_object_wrist = T_object_humanwrist (T_wrist_palm)^-1``.

    Args:
        hand: robot hand of the human hand's side.
        pose: (B, 24) human joint angles (docs/human.md order).
        T_object_humanwrist: (B, 4, 4) human wrist poses.
    """
    if pose.dim() != 2 or pose.shape[1] != len(DOF_NAMES):
        raise ShapeError(f"pose must have shape (B, {len(DOF_NAMES)}), got {tuple(pose.shape)}")
    if T_object_humanwrist.shape != (pose.shape[0], 4, 4):
        raise ShapeError(
            f"T_object_humanwrist must have shape ({pose.shape[0]}, 4, 4), "
            f"got {tuple(T_object_humanwrist.shape)}"
        )
    A = transfer_matrix(hand, XHAND_FROM_HUMAN if table is None else table).to(pose)
    q = pose @ A.T  # (B, J)
    q = torch.maximum(torch.minimum(q, hand.upper.to(pose)), hand.lower.to(pose))
    corr = correspondence(hand)
    kp = hand.forward_kinematics(hand.q_open[None]).keypoints  # (1, N, 3)
    T_wrist_palm = palm_frame(kp[:, corr.palm_robot], "left" if hand.side == "left" else "right").to(pose)
    T = T_object_humanwrist @ se3_inverse(T_wrist_palm)  # (B, 4, 4)
    return make_transform(T[:, :3, :3], T[:, :3, 3]), q
