"""Human-robot keypoint correspondence, the palm frame of a keypoint set, and the scale.

The correspondence comes from the hand YAML (``keypoints:`` with a ``human:`` MediaPipe index,
see docs/hands.md); nothing here is hand-specific. Three things are derived from it:

- the matched pairs ``(robot keypoint, human keypoint)`` used by eq. ``retarget``;
- the fingertips (MediaPipe 4, 8, 12, 16, 20, those the robot has) and the pinch pairs
  (thumb tip with each other fingertip) used by the pinch term and the pinch check;
- the **palm frame** of a keypoint set, computed the same way for a human and a robot hand
  from the wrist and the index, middle and little MCPs, so that a human keypoint set can be
  expressed in a frame that means the same thing on the robot.

Palm frame (both sides right-handed, as the human wrist frame of docs/human.md): origin at
the wrist keypoint; +x from the wrist toward the middle MCP; +y in the palm plane toward the
little finger on a right hand and toward the thumb on a left hand; +z = x cross y, out of the
palm.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import torch

from synmandex.errors import DescriptionError, ShapeError
from synmandex.geometry import make_transform
from synmandex.hands.model import HandModel
from synmandex.human.keypoints import check_keypoints

Side = Literal["left", "right"]

#: MediaPipe fingertips, thumb first.
HUMAN_TIPS: tuple[int, ...] = (4, 8, 12, 16, 20)
#: MediaPipe points that define the palm frame: wrist, index MCP, middle MCP, little MCP.
PALM_FRAME_POINTS: tuple[int, int, int, int] = (0, 5, 9, 17)
#: MediaPipe path whose length is the hand length used for scaling: wrist, middle MCP, PIP, DIP, tip.
HAND_LENGTH_PATH: tuple[int, ...] = (0, 9, 10, 11, 12)


class Correspondence(NamedTuple):
    """Matched keypoints of one robot hand (from its YAML).

    Attributes:
        robot_index: (M,) long, rows of ``HandFK.keypoints`` that have a human match.
        human_index: (M,) long, their MediaPipe indices.
        names: M robot keypoint names.
        tip_robot: (F,) long, robot keypoint rows of the fingertips, thumb first.
        tip_human: (F,) long, the MediaPipe fingertips they match.
        tip_in_matched: (F,) long, positions of the fingertips within the M matched pairs.
        pinch_pairs: (P, 2) long, pairs of positions in ``tip_*`` (thumb with each finger).
        palm_robot: (4,) long, robot keypoint rows of wrist, index, middle and little MCP.
        length_robot: (k,) long, robot keypoint rows along the hand-length path that it has.
    """

    robot_index: torch.Tensor
    human_index: torch.Tensor
    names: tuple[str, ...]
    tip_robot: torch.Tensor
    tip_human: torch.Tensor
    tip_in_matched: torch.Tensor
    pinch_pairs: torch.Tensor
    palm_robot: torch.Tensor
    length_robot: torch.Tensor


def correspondence(hand: HandModel) -> Correspondence:
    """The keypoint correspondence of ``hand`` from its YAML ``keypoints`` list.

    Raises:
        DescriptionError: the hand lacks a thumb tip, another fingertip, or one of the palm
            frame points (wrist, index/middle/little MCP, MediaPipe 0, 5, 9, 17).
    """
    rows = [(i, h) for i, h in enumerate(hand.keypoint_human_index) if h >= 0]
    by_human = {h: i for i, h in rows}
    missing = [h for h in PALM_FRAME_POINTS if h not in by_human]
    if missing:
        raise DescriptionError(
            f"{hand.name}: retargeting needs robot keypoints matched to MediaPipe {list(PALM_FRAME_POINTS)} "
            f"(wrist, index/middle/little MCP); missing {missing}"
        )
    tips = [h for h in HUMAN_TIPS if h in by_human]
    if 4 not in tips or len(tips) < 2:
        raise DescriptionError(
            f"{hand.name}: retargeting needs the thumb tip (4) and at least one other fingertip "
            f"matched; got {tips}"
        )
    human_sorted = [h for _, h in rows]
    tip_in_matched = [human_sorted.index(h) for h in tips]
    pinch = [(0, k) for k in range(1, len(tips))]
    return Correspondence(
        robot_index=torch.tensor([i for i, _ in rows], dtype=torch.long),
        human_index=torch.tensor(human_sorted, dtype=torch.long),
        names=tuple(hand.keypoint_names[i] for i, _ in rows),
        tip_robot=torch.tensor([by_human[h] for h in tips], dtype=torch.long),
        tip_human=torch.tensor(tips, dtype=torch.long),
        tip_in_matched=torch.tensor(tip_in_matched, dtype=torch.long),
        pinch_pairs=torch.tensor(pinch, dtype=torch.long).reshape(-1, 2),
        palm_robot=torch.tensor([by_human[h] for h in PALM_FRAME_POINTS], dtype=torch.long),
        length_robot=torch.tensor([by_human[h] for h in HAND_LENGTH_PATH if h in by_human], dtype=torch.long),
    )


def palm_frame(palm_points: torch.Tensor, side: Side) -> torch.Tensor:
    """Palm frames ``T_input_palm`` (B, 4, 4) from (B, 4, 3) wrist, index, middle, little MCP.

    Steps: x = unit(middle - wrist); y0 = little - index (right) or index - little (left);
    y = unit(y0 - (y0 . x) x); z = x cross y; origin = wrist.

    Raises:
        ShapeError: ``palm_points`` is not (B, 4, 3).
    """
    if palm_points.dim() != 3 or palm_points.shape[1:] != (4, 3):
        raise ShapeError(f"palm_points must have shape (B, 4, 3), got {tuple(palm_points.shape)}")
    wrist, index, middle, little = palm_points.unbind(dim=1)  # (B, 3) each
    x = middle - wrist
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    y0 = little - index if side == "right" else index - little
    y = y0 - (y0 * x).sum(-1, keepdim=True) * x
    y = y / y.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    z = torch.linalg.cross(x, y, dim=-1)
    R = torch.stack([x, y, z], dim=-1)  # (B, 3, 3) columns
    return make_transform(R, wrist)


def human_palm_frame(keypoints: torch.Tensor, side: Side) -> torch.Tensor:
    """``T_input_palm`` (N, 4, 4) of human keypoints (N, 21, 3) in any frame."""
    check_keypoints(keypoints)
    return palm_frame(keypoints[:, list(PALM_FRAME_POINTS)], side)


def path_length(points: torch.Tensor) -> torch.Tensor:
    """(B,) summed segment lengths of polylines (B, k, 3)."""
    out: torch.Tensor = (points[:, 1:] - points[:, :-1]).norm(dim=-1).sum(dim=-1)
    return out


def human_hand_length(keypoints: torch.Tensor) -> torch.Tensor:
    """(N,) wrist -> middle MCP -> PIP -> DIP -> tip path length of keypoints (N, 21, 3)."""
    return path_length(keypoints[:, list(HAND_LENGTH_PATH)])


def robot_hand_length(hand: HandModel, corr: Correspondence) -> float:
    """The robot's wrist -> middle MCP -> ... -> tip path length (pose-invariant), metres."""
    kp = hand.forward_kinematics(hand.q_open[None]).keypoints  # (1, N, 3)
    return float(path_length(kp[:, corr.length_robot])[0])
