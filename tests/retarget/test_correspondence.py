"""Keypoint correspondence from the hand YAMLs, the palm frame and the hand length."""

from __future__ import annotations

import pytest
import torch

from synmandex.errors import NonFiniteError, ShapeError
from synmandex.geometry import make_transform, random_rotation_matrix
from synmandex.hands import get_hand, list_hands
from synmandex.human.hand_model import HumanHand
from synmandex.retarget.correspondence import (
    correspondence,
    human_hand_length,
    human_palm_frame,
    palm_frame,
    robot_hand_length,
)


@pytest.mark.parametrize("name", ["xhand_right", "xhand_left"])
def test_xhand_correspondence(name: str) -> None:
    hand = get_hand(name)
    corr = correspondence(hand)
    assert corr.human_index.tolist() == [0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 12, 13, 14, 16, 17, 18, 20]
    assert corr.tip_human.tolist() == [4, 8, 12, 16, 20]
    assert corr.human_index[corr.tip_in_matched].tolist() == [4, 8, 12, 16, 20]
    assert [hand.keypoint_names[i] for i in corr.tip_robot] == [
        "thumb_tip",
        "index_tip",
        "middle_tip",
        "ring_tip",
        "little_tip",
    ]
    assert corr.pinch_pairs.tolist() == [[0, 1], [0, 2], [0, 3], [0, 4]]
    # every matched robot keypoint sits on a link of the right finger
    for r, h in zip(corr.robot_index.tolist(), corr.human_index.tolist(), strict=True):
        link = hand.spec.keypoints[r].link
        finger = {1: "thumb", 2: "thumb", 3: "thumb", 4: "thumb", 5: "index", 6: "index", 8: "index"}
        if h in finger:
            assert finger[h] in link


def test_every_shipped_hand_has_a_correspondence() -> None:
    for name in list_hands():
        try:
            hand = get_hand(name)
        except ImportError:
            continue
        corr = correspondence(hand)
        assert corr.tip_human[0] == 4
        assert len(corr.tip_human) >= 2


def test_palm_frame_is_a_rotation_and_equivariant(gen: torch.Generator) -> None:
    hand = HumanHand("right")
    kp = hand.forward(hand.closed_pose(torch.rand(6, generator=gen) * 0.5)).keypoints.double()
    T = human_palm_frame(kp, "right")
    R = T[:, :3, :3]
    torch.testing.assert_close(R.transpose(1, 2) @ R, torch.eye(3, dtype=R.dtype).expand(6, 3, 3))
    assert torch.allclose(torch.linalg.det(R), torch.ones(6, dtype=R.dtype))
    # a rigid motion of the keypoints moves the frame with it
    G = make_transform(
        random_rotation_matrix(6, generator=gen).double(), torch.randn(6, 3, generator=gen).double()
    )
    kp2 = kp @ G[:, :3, :3].transpose(1, 2) + G[:, None, :3, 3]
    torch.testing.assert_close(human_palm_frame(kp2, "right"), G @ T)


def test_palm_frame_matches_the_human_wrist_frame_convention() -> None:
    # flat human hand: x toward the middle MCP, +y toward the little finger (right) / thumb (left)
    for side, y_sign in (("right", 1.0), ("left", -1.0)):
        hand = HumanHand(side)  # type: ignore[arg-type]
        kp = hand.rest_keypoints()
        R = human_palm_frame(kp, side)[0, :3, :3]  # type: ignore[arg-type]
        little = kp[0, 17] - kp[0, 5]
        assert float(little @ R[:, 1]) * y_sign > 0
        assert float(R[:, 0] @ kp[0, 9]) > 0
        # the left frame is the right one mirrored (M = diag(1, -1, 1))
    M = torch.diag(torch.tensor([1.0, -1.0, 1.0]))
    Rr = human_palm_frame(HumanHand("right").rest_keypoints(), "right")[0, :3, :3]
    Rl = human_palm_frame(HumanHand("left").rest_keypoints(), "left")[0, :3, :3]
    torch.testing.assert_close(Rl, M @ Rr @ M, atol=1e-5, rtol=0)


def test_hand_lengths_are_pose_invariant(gen: torch.Generator) -> None:
    hand = HumanHand("right")
    lo, hi = hand.limits()
    pose = lo + (hi - lo) * torch.rand(8, hand.num_dofs, generator=gen)
    L = human_hand_length(hand.forward(pose).keypoints)
    torch.testing.assert_close(L, L[:1].expand(8), atol=1e-5, rtol=0)
    robot = get_hand("xhand_right")
    corr = correspondence(robot)
    kp = robot.forward_kinematics(robot.sample_q(5, gen)).keypoints
    from synmandex.retarget.correspondence import path_length

    torch.testing.assert_close(
        path_length(kp[:, corr.length_robot]),
        torch.full((5,), robot_hand_length(robot, corr), dtype=kp.dtype),
    )


def test_palm_frame_bad_inputs() -> None:
    with pytest.raises(ShapeError, match=r"\(B, 4, 3\)"):
        palm_frame(torch.zeros(2, 3, 3), "right")
    with pytest.raises(ShapeError, match=r"\(N, 21, 3\)"):
        human_palm_frame(torch.zeros(2, 20, 3), "right")
    bad = torch.zeros(2, 21, 3)
    bad[1, 3, 0] = float("nan")
    with pytest.raises(NonFiniteError, match="frame 1"):
        human_palm_frame(bad, "right")
