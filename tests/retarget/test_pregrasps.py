"""Object-frame pre-grasps from a human grasp set, their record, the grasp stage's initial state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.errors import ConfigError, DatasetError, ShapeError
from synmandex.grasp.config import GraspConfig
from synmandex.grasp.problem import build_grasp_problem
from synmandex.human.synthesis import HumanGraspSet
from synmandex.objects import prepare
from synmandex.retarget.pregrasps import (
    RobotPregrasps,
    load_pregrasps,
    retarget_grasp_set,
    save_pregrasps,
    seed_rows,
    to_grasp_state,
)
from synmandex.retarget.solve import retarget_keypoints


@pytest.fixture(scope="module")
def pre(grasp_set, xhand, xhand_left, tiny_map, tiny_map_left) -> RobotPregrasps:  # type: ignore[no-untyped-def]
    return retarget_grasp_set(grasp_set, {"right": (xhand, tiny_map), "left": (xhand_left, tiny_map_left)})


def test_rows_pairs_and_frames(pre: RobotPregrasps, grasp_set: HumanGraspSet, xhand, tiny_map) -> None:  # type: ignore[no-untyped-def]
    assert len(pre) == 3
    assert pre.hand_name == ("xhand_right", "xhand_right", "xhand_left")
    assert pre.pair.tolist() == [-1, 2, 1]
    assert pre.source_row.tolist() == [0, 1, 2]
    # the robot palm sits where the human palm was (object frame): wrist-to-palm-centre of the
    # human hand and the robot's palm centre are within a few centimetres
    human_palm = grasp_set.keypoints_pre[:, [0, 5, 9, 13, 17]].mean(1)
    fk = xhand.forward_kinematics(torch.as_tensor(pre.q[:2]), torch.as_tensor(pre.T_object_wrist[:2]))
    robot_mcp = fk.keypoints[:, [xhand.keypoint_names.index(n) for n in ("index_mcp", "little_mcp")]].mean(1)
    assert (
        float(np.linalg.norm(robot_mcp.numpy() - grasp_set.keypoints_pre[:2, [5, 17]].mean(1), axis=1).max())
        < 0.03
    )
    assert human_palm.shape == (3, 3)
    assert (pre.self_distance_open_m >= 0).all()
    # the rows the retargeting opened to clear a self-collision are flagged as its result does
    direct = retarget_keypoints(
        xhand, tiny_map, torch.as_tensor(grasp_set.keypoints_pre[:2], dtype=torch.float32)
    )
    assert pre.opened.dtype == bool
    assert pre.opened[:2].tolist() == direct.opened.tolist()
    # open pre-grasp: never more closed than the retargeted pose along the closing direction
    closing = xhand.closing_direction.numpy()
    assert ((pre.q - pre.q_retarget) @ closing <= 1e-6).all()


def test_round_trip(pre: RobotPregrasps, tmp_path: Path) -> None:
    save_pregrasps(pre, tmp_path / "p")
    back = load_pregrasps(tmp_path / "p.npz")
    for k in ("T_object_wrist", "q", "q_retarget", "pair", "fingertip_err_m", "opened"):
        np.testing.assert_array_equal(getattr(back, k), getattr(pre, k))
    assert back.hand_name == pre.hand_name
    assert back.grasp_type == pre.grasp_type
    (tmp_path / "bad.json").write_text('{"version": 99}')
    np.savez(tmp_path / "bad.npz", q=np.zeros(1))
    with pytest.raises(DatasetError, match="version"):
        load_pregrasps(tmp_path / "bad")
    (tmp_path / "bad.json").write_text('{"version": 1}')
    with pytest.raises(DatasetError, match="lack 'opened'"):
        load_pregrasps(tmp_path / "bad")
    with pytest.raises(DatasetError, match="cannot read"):
        load_pregrasps(tmp_path / "missing")


def test_to_grasp_state_one_and_two_hands(pre: RobotPregrasps, xhand, xhand_left) -> None:  # type: ignore[no-untyped-def]
    obj = prepare("apple")
    one = build_grasp_problem([xhand], obj, GraspConfig())
    st = to_grasp_state(pre, one)
    assert st.batch_size == 2
    torch.testing.assert_close(
        st.hands[0].T_object_wrist.double(), torch.as_tensor(pre.T_object_wrist[:2]), atol=1e-5, rtol=0
    )
    torch.testing.assert_close(st.hands[0].q.double(), torch.as_tensor(pre.q[:2]), atol=1e-6, rtol=0)
    two = build_grasp_problem([xhand, xhand_left], obj, GraspConfig())
    st2 = to_grasp_state(pre, two)
    assert st2.batch_size == 1
    assert seed_rows(pre, ("xhand_right", "xhand_left")).tolist() == [[1, 2]]
    torch.testing.assert_close(st2.hands[1].q.double(), torch.as_tensor(pre.q[2:3]), atol=1e-6, rtol=0)
    with pytest.raises(ShapeError, match="fits"):
        to_grasp_state(pre, build_grasp_problem([xhand, xhand], obj, GraspConfig()))


def test_bad_hand_maps(grasp_set: HumanGraspSet, xhand, tiny_map, tiny_map_left) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="left"):
        retarget_grasp_set(grasp_set, {"left": (xhand, tiny_map_left)})
    only_left = HumanGraspSet(**{**grasp_set.__dict__, "side": ("left", "left", "left")})
    with pytest.raises(ConfigError, match="no row"):
        retarget_grasp_set(only_left, {"right": (xhand, tiny_map)})
