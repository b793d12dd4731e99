"""Left hands by mirroring right-hand grasps: the identity S (R k + t) and the sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from synmandex.errors import DatasetError, ShapeError
from synmandex.human.hand_model import HumanHand
from synmandex.human.prior.dataset import default_checkpoint
from synmandex.human.prior.model import load_checkpoint
from synmandex.human.prior.pregrasp import (
    OBJECT_MIRROR,
    HandParams,
    ProjectConfig,
    _decode_hand,
    label_uses,
    mirror_right_to_left,
    sample_left_by_mirroring,
)

from .conftest import BoxData


def _keypoints(hand: HumanHand, p: HandParams) -> np.ndarray:
    """(n, 21, 3) object-frame keypoints of hands ``p``."""
    T = torch.eye(4, dtype=p.R.dtype).repeat(p.R.shape[0], 1, 1)
    T[:, :3, :3], T[:, :3, 3] = p.R, p.t
    with torch.no_grad():
        return hand.forward(p.pose, p.shape, T_world_wrist=T).keypoints.numpy()


@pytest.mark.parametrize("reflection", [(-1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, -1.0)])
def test_mirrored_left_hand_is_the_reflection_of_the_right(reflection: tuple[float, float, float]) -> None:
    g = torch.Generator().manual_seed(0)
    right, left = HumanHand("right"), HumanHand("left")
    n = 16
    R = torch.as_tensor(Rotation.random(n, random_state=1).as_matrix())
    lo, hi = right.limits(torch.float64)
    p = HandParams(
        R, 0.1 * torch.randn(n, 3, generator=g, dtype=torch.float64),
        lo + (hi - lo) * torch.rand(n, lo.shape[0], generator=g, dtype=torch.float64),
        0.5 * torch.randn(n, 31, generator=g, dtype=torch.float64),
    )  # fmt: skip
    q = mirror_right_to_left(p, reflection)
    S = np.diag(reflection)
    np.testing.assert_allclose(_keypoints(left, q), _keypoints(right, p) @ S, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(q.R.numpy()), 1.0, atol=1e-12)  # still rotations
    assert torch.equal(q.pose, p.pose)
    assert torch.equal(q.shape, p.shape)


def test_bad_reflection_is_refused() -> None:
    p = HandParams(torch.eye(3)[None], torch.zeros(1, 3), torch.zeros(1, 24), torch.zeros(1, 31))
    with pytest.raises(ShapeError, match="permutation of"):
        mirror_right_to_left(p, (-1.0, -1.0, 1.0))


def test_sampled_left_hands_mirror_right_samples_on_the_mirrored_object(box_data: BoxData) -> None:
    model = load_checkpoint(default_checkpoint())
    obj = box_data.obj
    out = sample_left_by_mirroring(model, obj, 6, torch.Generator().manual_seed(3), num_steps=4)
    assert out.grasps.side == ("left",) * 6
    assert set(out.grasps.pattern) == {"single"}
    # the same draw by hand: right hands conditioned on S p, keypoints reflected by S
    S = torch.tensor(OBJECT_MIRROR)
    allowed = torch.tensor([label_uses(lab) == (True, False) for lab in model.label_names])
    s = model.sample(obj.surface_points[:1024] * S, 6, torch.Generator().manual_seed(3), 4, allowed=allowed)
    p = _decode_hand(s.h.float()[:, :64], HumanHand("right"))
    kp_right = _keypoints(HumanHand("right"), p)  # (6, 21, 3) on the mirrored object
    np.testing.assert_allclose(out.raw.keypoints_pre, kp_right * S.numpy(), atol=1e-5)
    assert out.raw.grasp_type == tuple(model.label_names[int(i)] for i in s.label)
    # the projection moves the wrist only, on the real object
    proj = sample_left_by_mirroring(
        model, obj, 6, torch.Generator().manual_seed(3), num_steps=4, project=ProjectConfig(steps=10)
    )
    np.testing.assert_array_equal(proj.raw.keypoints_pre, out.raw.keypoints_pre)
    R_proj, R_raw = proj.grasps.T_object_wrist_pre[:, :3, :3], out.raw.T_object_wrist_pre[:, :3, :3]
    np.testing.assert_array_equal(R_proj, R_raw)
    assert (proj.grasps.penetration_m <= out.raw.penetration_m + 1e-6).all()


def test_a_prior_without_right_hands_is_refused(box_data: BoxData) -> None:
    model = load_checkpoint(default_checkpoint())
    model.label_names = tuple(lab + "@left" if ":" not in lab else lab for lab in model.label_names)
    with pytest.raises(DatasetError, match="no single right-hand"):
        sample_left_by_mirroring(model, box_data.obj, 2, torch.Generator().manual_seed(0), num_steps=2)
