"""Baselines: DexMV-style joint transfer and retarget-only closing to contact."""

from __future__ import annotations

import pytest
import torch

from synmandex.errors import ConfigError, ShapeError
from synmandex.geometry import make_transform, random_rotation_matrix
from synmandex.grasp.config import GraspConfig
from synmandex.grasp.problem import build_grasp_problem
from synmandex.grasp.state import state_from_poses
from synmandex.hands.model import HandModel
from synmandex.human.anthropometry import DOF_NAMES
from synmandex.objects import prepare
from synmandex.retarget.baselines import (
    XHAND_FROM_HUMAN,
    CloseConfig,
    close_to_contact,
    dexmv_transfer,
    finger_groups,
    transfer_matrix,
)
from synmandex.retarget.correspondence import correspondence, palm_frame


@pytest.mark.parametrize("side", ["right", "left"])
def test_transfer_matrix_and_wrist(
    side: str, xhand: HandModel, xhand_left: HandModel, gen: torch.Generator
) -> None:
    hand = xhand if side == "right" else xhand_left
    A = transfer_matrix(hand, XHAND_FROM_HUMAN)
    assert A.shape == (12, 24)
    i = hand.joint_names.index(f"{side}_hand_index_joint2")
    assert A[i, DOF_NAMES.index("index_pip_flex")] == 1.0
    assert A[i, DOF_NAMES.index("index_dip_flex")] == 0.5
    # a human pose that maps onto the robot's open pose: thumb abduction 0.3, all else 0
    pose = torch.zeros(2, 24, dtype=torch.float64)
    pose[:, DOF_NAMES.index("thumb_cmc_abd")] = 0.3
    T_h = make_transform(
        random_rotation_matrix(2, generator=gen, dtype=torch.float64),
        torch.randn(2, 3, generator=gen, dtype=torch.float64),
    )
    T, q = dexmv_transfer(hand, pose, T_h)
    torch.testing.assert_close(q, hand.q_open.expand(2, -1))
    kp = hand.forward_kinematics(q, T).keypoints
    got = palm_frame(kp[:, correspondence(hand).palm_robot], side)  # type: ignore[arg-type]
    torch.testing.assert_close(got, T_h, atol=1e-9, rtol=0)
    # clamped into the limits
    big = torch.full((1, 24), 3.0, dtype=torch.float64)
    _, q_big = dexmv_transfer(hand, big, T_h[:1])
    assert bool((q_big <= hand.upper + 1e-12).all())


def test_transfer_bad_inputs(xhand: HandModel) -> None:
    with pytest.raises(ShapeError, match=r"\(B, 24\)"):
        dexmv_transfer(xhand, torch.zeros(2, 23), torch.eye(4).expand(2, 4, 4))
    with pytest.raises(ShapeError, match="T_object_humanwrist"):
        dexmv_transfer(xhand, torch.zeros(2, 24), torch.eye(4).expand(3, 4, 4))
    with pytest.raises(ConfigError, match="no row"):
        transfer_matrix(xhand, {"thumb_bend_joint": (("thumb_cmc_abd", 1.0),)})
    with pytest.raises(ConfigError, match="unknown human DoF"):
        transfer_matrix(xhand, {**XHAND_FROM_HUMAN, "index_joint1": (("index_mcp_bend", 1.0),)})
    with pytest.raises(ConfigError, match="levels"):
        CloseConfig(levels=1)


def test_finger_groups(xhand: HandModel) -> None:
    g = finger_groups(xhand)
    names = xhand.joint_names
    assert int(g.joint_finger[names.index("right_hand_index_bend_joint")]) == -1  # does not close
    assert int(g.joint_finger[names.index("right_hand_thumb_rota_joint2")]) == 0
    assert int(g.joint_finger[names.index("right_hand_pinky_joint1")]) == 4
    assert set(g.point_finger.tolist()) == {-1, 0, 1, 2, 3, 4}


def test_close_to_contact_stops_at_the_surface(xhand: HandModel) -> None:
    obj = prepare("apple")
    problem = build_grasp_problem([xhand], obj, GraspConfig())
    # palm facing the apple from +x, 1 cm beyond its surface, fingers straight
    c = problem.centre.double()
    support = float((problem.object_points.double() - c)[:, 0].max())
    # columns: wrist x, y (palm normal) = -x world, z (fingers point along -z) = +z world
    R = torch.stack(
        [
            torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64),
            torch.tensor([-1.0, 0.0, 0.0], dtype=torch.float64),
            torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64),
        ],
        dim=1,
    )
    assert float(R[:, 1] @ torch.tensor([-1.0, 0, 0], dtype=torch.float64)) > 0.99  # palm normal faces -x
    kp_palm = xhand.forward_kinematics(xhand.q_open[None]).keypoints[
        0, xhand.keypoint_names.index("palm_center")
    ]
    t = c + torch.tensor([support + 0.03, 0.0, 0.0], dtype=torch.float64) - R @ kp_palm
    state = state_from_poses(problem, [make_transform(R, t)[None]], [xhand.q_open[None].clone()])
    fk0 = xhand.forward_kinematics(state.hands[0].q, state.hands[0].T_object_wrist)
    assert float(problem.sdf.query(xhand.surface_points(fk0).points).sdf.min()) > 0.005  # starts clear
    closed = close_to_contact(problem, state)
    q0, q1 = state.hands[0].q.double(), closed.hands[0].q.double()
    assert bool(((q1 - q0) @ xhand.closing_direction >= 0).all())
    assert float((q1 - q0).abs().max()) > 0.05  # some finger moved
    fk = xhand.forward_kinematics(closed.hands[0].q, closed.hands[0].T_object_wrist)
    d = problem.sdf.query(xhand.surface_points(fk).points).sdf  # (1, P)
    assert float(d.min()) > -0.004  # stopped at contact (2 mm band, 4 bisections), not through it
    assert float(xhand.self_collision_distance(fk).min()) > -0.002  # fingers stop at self-contact too
