"""Per-sample retargeting: closed loop on robot-made keypoints, relaxation, bad inputs."""

from __future__ import annotations

import pytest
import torch

from synmandex.errors import ConfigError, NonFiniteError, ShapeError
from synmandex.geometry import make_transform, random_rotation_matrix, rotation_angle
from synmandex.hands.model import HandModel
from synmandex.retarget.correspondence import correspondence
from synmandex.retarget.geort import GeoRTMap
from synmandex.retarget.solve import RetargetConfig, relax_open, retarget_keypoints, scale_keypoints


def _robot_keypoints_as_human(hand: HandModel, q: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """A 21-point MediaPipe set made by robot FK: matched points, DIPs halfway PIP -> tip."""
    corr = correspondence(hand)
    kp_r = hand.forward_kinematics(q, T).keypoints  # (B, N, 3)
    out = torch.zeros(q.shape[0], 21, 3, dtype=q.dtype)
    out[:, corr.human_index] = kp_r[:, corr.robot_index]
    for dip in (7, 11, 15, 19):
        out[:, dip] = 0.5 * (out[:, dip - 1] + out[:, dip + 1])
    return out


@pytest.mark.parametrize("side", ["right", "left"])
def test_closed_loop_recovers_robot_pose(side, xhand, xhand_left, tiny_map, tiny_map_left, gen) -> None:  # type: ignore[no-untyped-def]
    hand, gmap = (xhand, tiny_map) if side == "right" else (xhand_left, tiny_map_left)
    B = 8
    span = (hand.upper - hand.lower) * hand.closing_direction.clamp(0, 1)
    q_true = hand.q_open + 0.4 * torch.rand(B, hand.num_joints, generator=gen, dtype=torch.float64) * span
    R = random_rotation_matrix(B, generator=gen, dtype=torch.float64)
    T_true = make_transform(R, 0.2 * torch.randn(B, 3, generator=gen, dtype=torch.float64))
    kp = _robot_keypoints_as_human(hand, q_true, T_true)
    cfg = RetargetConfig(scale=1.0, lambda_psi=1e-6, lambda_self=0.0, iterations=60, w_wrist=1.0)
    res = retarget_keypoints(hand, gmap, kp, cfg)
    assert float(res.fingertip_err_m.max()) < 5e-4
    err = (res.keypoints_robot - res.keypoints_target.to(res.keypoints_robot)).norm(dim=-1)
    assert float(err.max()) < 1e-3
    ang = rotation_angle(res.T_input_wrist[:, :3, :3].double().transpose(1, 2) @ T_true[:, :3, :3])
    assert float(ang.max()) < 0.02
    assert float((res.T_input_wrist[:, :3, 3].double() - T_true[:, :3, 3]).norm(dim=-1).max()) < 2e-3
    assert bool(((res.q >= hand.lower.float() - 1e-6) & (res.q <= hand.upper.float() + 1e-6)).all())


def test_self_collision_is_removed(xhand, tiny_map, gen) -> None:  # type: ignore[no-untyped-def]
    # thumb pressed into the palm: the keypoint targets ask for a self-colliding hand
    q = xhand.q_open.clone()[None].repeat(4, 1)
    names = xhand.joint_names
    q[:, names.index("right_hand_thumb_bend_joint")] = 1.8
    q[:, names.index("right_hand_thumb_rota_joint1")] = 1.7
    q[:, names.index("right_hand_thumb_rota_joint2")] = 1.7
    for f in ("index", "mid", "ring", "pinky"):
        q[:, names.index(f"right_hand_{f}_joint1")] = 1.2
    kp = _robot_keypoints_as_human(xhand, q, torch.eye(4, dtype=torch.float64).expand(4, 4, 4))
    free = retarget_keypoints(
        xhand, tiny_map, kp, RetargetConfig(scale=1.0, lambda_self=0.0, lambda_psi=1e-6)
    )
    fixed = retarget_keypoints(xhand, tiny_map, kp, RetargetConfig(scale=1.0, lambda_psi=1e-6))
    assert float(free.self_distance_m.min()) < 0  # the targets themselves collide
    assert float(fixed.self_distance_m.min()) >= 0
    assert float(fixed.self_distance_open_m.min()) >= 0


def test_relax_open_moves_closing_joints_only(xhand: HandModel, gen: torch.Generator) -> None:
    q = xhand.sample_q(5, gen)
    r = relax_open(xhand, q, 0.25)
    closing = xhand.closing_direction != 0
    torch.testing.assert_close(r[:, closing], q[:, closing] + 0.25 * (xhand.q_open[closing] - q[:, closing]))
    torch.testing.assert_close(r[:, ~closing], q[:, ~closing])
    torch.testing.assert_close(relax_open(xhand, q, 1.0)[:, closing], xhand.q_open[closing].expand(5, -1))


def test_scale_keypoints_about_the_centroid(gen: torch.Generator) -> None:
    kp = torch.randn(3, 21, 3, generator=gen, dtype=torch.float64)
    out, s = scale_keypoints(kp, 1.0, scale=2.0)
    torch.testing.assert_close(out.mean(1), kp.mean(1))
    torch.testing.assert_close(out - out.mean(1, keepdim=True), 2.0 * (kp - kp.mean(1, keepdim=True)))
    assert s.tolist() == [2.0, 2.0, 2.0]


def test_bad_inputs(xhand: HandModel, tiny_map: GeoRTMap, tiny_map_left: GeoRTMap) -> None:
    with pytest.raises(ShapeError, match=r"\(N, 21, 3\)"):
        retarget_keypoints(xhand, tiny_map, torch.zeros(2, 21, 2))
    kp = torch.zeros(1, 21, 3)
    kp[0, 0, 0] = float("inf")
    with pytest.raises(NonFiniteError):
        retarget_keypoints(xhand, tiny_map, kp)
    with pytest.raises(ConfigError, match="joints"):
        retarget_keypoints(xhand, tiny_map_left, torch.rand(1, 21, 3))
    with pytest.raises(ConfigError, match="relax"):
        RetargetConfig(relax=1.5)
    with pytest.raises(ConfigError, match="iterations"):
        RetargetConfig(iterations=-1)
