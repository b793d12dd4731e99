"""Shared fixtures: the XHands, a tiny trained GeoRT map, a small human grasp set."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synmandex.geometry import make_transform
from synmandex.hands import get_hand
from synmandex.hands.model import HandModel
from synmandex.human.hand_model import HumanHand
from synmandex.human.synthesis import HumanGraspSet
from synmandex.human.taxonomy import GRASP_TYPES
from synmandex.retarget.geort import GeoRTConfig, GeoRTMap, train_geort

TINY = GeoRTConfig(steps=20, hidden=32, batch_size=16, self_batch=8, human_samples=256, cloud_points=128)


@pytest.fixture(scope="session")
def xhand() -> HandModel:
    return get_hand("xhand_right")


@pytest.fixture(scope="session")
def xhand_left() -> HandModel:
    return get_hand("xhand_left")


@pytest.fixture(scope="session")
def tiny_map(xhand: HandModel) -> GeoRTMap:
    return train_geort(xhand, TINY).map


@pytest.fixture(scope="session")
def tiny_map_left(xhand_left: HandModel) -> GeoRTMap:
    return train_geort(xhand_left, TINY).map


def _facing(n: torch.Tensor) -> torch.Tensor:
    """Wrist rotations (B, 3, 3) whose palm normal (+z) is ``-n`` (n: unit, (B, 3))."""
    z = -n
    ref = torch.tensor([0.0, 0.0, 1.0], dtype=n.dtype).expand_as(n)
    x = torch.linalg.cross(ref, z, dim=-1)
    x = x / x.norm(dim=-1, keepdim=True)
    y = torch.linalg.cross(z, x, dim=-1)
    return torch.stack([x, y, z], dim=-1)


@pytest.fixture(scope="session")
def grasp_set() -> HumanGraspSet:
    return make_grasp_set()


def make_grasp_set() -> HumanGraspSet:
    """Three rows around an apple-sized object at the origin: one right hand and a bimanual pair."""
    sides = ("right", "right", "left")
    dirs = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]], dtype=torch.float64)
    R = _facing(dirs)
    t = dirs * 0.09  # the palm 9 cm from the centre
    T = make_transform(R, t)
    pose = torch.tensor(np.stack([GRASP_TYPES["power_sphere"].preshape] * 3), dtype=torch.float64)
    kps = []
    for i, side in enumerate(sides):
        hand = HumanHand(side)  # type: ignore[arg-type]
        kps.append(hand.forward(pose[i : i + 1], None, T[i : i + 1]).keypoints[0])
    kp = torch.stack(kps).numpy()
    shape = np.zeros((3, 31))
    return HumanGraspSet(
        object_name="test_ball",
        T_object_wrist=T.numpy(),
        pose=pose.numpy(),
        shape=shape,
        keypoints=kp,
        T_object_wrist_pre=T.numpy(),
        pose_pre=pose.numpy(),
        keypoints_pre=kp,
        grasp_type=("power_sphere", "large_diameter", "large_diameter"),
        pattern=("single", "two_hand_support", "two_hand_support"),
        side=sides,
        role=("none", "support", "support"),
        pair=np.array([-1, 2, 1]),
        part=("body", "body", "body"),
        penetration_m=np.zeros(3),
        contacts=np.zeros((3, 6), dtype=bool),
        dof_names=HumanHand.dof_names,
        shape_names=HumanHand.shape_names,
    )
