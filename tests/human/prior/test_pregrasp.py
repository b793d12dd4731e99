"""Two-hand layout, labels, the skin projection, MMD and type coverage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from synmandex.errors import ShapeError
from synmandex.geometry import rot6d_to_matrix
from synmandex.human.hand_model import HumanHand
from synmandex.human.prior.evaluation import keypoint_mmd, random_pregrasps, type_coverage
from synmandex.human.prior.pregrasp import (
    HandParams,
    ProjectConfig,
    feature_names,
    grasp_labels,
    pregrasp_prior_data,
    pregrasp_quality,
    project_hands,
    skin_distance,
)

from .conftest import BoxData


def _as_pair(g: object) -> object:
    """The first two rows of ``g`` relabelled as a bimanual pair (right, left), the rest single."""
    n = len(g)  # type: ignore[arg-type]
    pair = np.full(n, -1)
    pair[0], pair[1] = 1, 0
    side = ("right", "left", *g.side[2:])  # type: ignore[attr-defined]
    pattern = ("two_hand_support", "two_hand_support", *g.pattern[2:])  # type: ignore[attr-defined]
    return dataclasses.replace(g, pair=pair, side=side, pattern=pattern)  # type: ignore[type-var]


def test_layout_round_trips_the_pregrasp(box_data: BoxData) -> None:
    g = _as_pair(box_data.grasps)
    data = pregrasp_prior_data([g], [box_data.obj])  # type: ignore[list-item]
    H = 64
    assert data.feature_names == feature_names()
    assert data.features.shape == (len(box_data.grasps) - 1, 2 * H)
    labs = grasp_labels(g)  # type: ignore[arg-type]
    assert labs[0] == (f"two_hand_support:{g.grasp_type[0]}+{g.grasp_type[1]}", [0, 1])  # type: ignore[attr-defined]
    for k, (lab, rows) in enumerate(labs):
        assert data.label_names[data.labels[k]] == lab
        f = torch.as_tensor(data.features[k], dtype=torch.float64)
        for half, r in enumerate(rows if len(rows) == 2 else [rows[0]]):
            h = f[half * H : (half + 1) * H]
            T = g.T_object_wrist_pre[r]  # type: ignore[attr-defined]
            np.testing.assert_allclose(h[:3].numpy(), T[:3, 3], atol=1e-6)
            np.testing.assert_allclose(rot6d_to_matrix(h[3:9]).numpy(), T[:3, :3], atol=1e-5)
            np.testing.assert_allclose(h[9:33].numpy(), g.pose_pre[r], atol=1e-6)  # type: ignore[attr-defined]
        mask = data.masks()[data.labels[k]]
        assert mask[:H].all()
        assert mask[H:].all() == (len(rows) == 2)
        if len(rows) == 1:
            assert (data.features[k, H:] == 0).all()


def test_projection_pushes_out_and_pulls_in(box_data: BoxData) -> None:
    hand = HumanHand("right")
    obj = box_data.obj
    R = torch.eye(3).expand(2, 3, 3).clone()  # palm (+z) faces -z: hands above the box top
    R[:, 1, 1], R[:, 2, 2] = -1.0, -1.0
    top = float(obj.mesh.bounds[1][2])
    t = torch.tensor([[-0.05, 0.0, top + 0.005], [-0.05, 0.0, top + 0.07]])
    p = HandParams(R, t, hand.zero_pose(2), hand.zero_shape(2))
    d0 = skin_distance(hand, obj, p)
    assert float(-d0[0].min()) > 0.005  # the first hand penetrates deeper than 5 mm
    assert float(d0[1].min()) > 0.03  # the second is further than 3 cm
    q = project_hands(hand, obj, p, ProjectConfig(steps=40))
    d1 = skin_distance(hand, obj, q)
    # Independent check of the depth: sparse skin points against the object SDF.
    Tw = torch.eye(4).repeat(2, 1, 1)
    Tw[:, :3, :3], Tw[:, :3, 3] = q.R, q.t
    depth = hand.penetration(hand.forward(q.pose, q.shape, Tw), lambda x: obj.sdf.query(x).sdf)
    assert float(depth[0]) < 0.003
    assert float(-d1[0].min()) < 0.003
    assert 0.0 < float(d1[1].min()) < 0.03
    assert torch.equal(q.R, p.R)
    assert torch.equal(q.pose, p.pose)


def test_mmd_matches_direct_sum_and_orders_shifts(gen: torch.Generator) -> None:
    x = torch.randn(12, 21, 3, generator=gen).double().numpy() * 0.02
    y = torch.randn(15, 21, 3, generator=gen).double().numpy() * 0.02
    s = 0.1
    a, b = x.reshape(12, -1), y.reshape(15, -1)

    def k(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.exp(-((u - v) ** 2).sum() / (2 * s * s)))

    kxx = sum(k(a[i], a[j]) for i in range(12) for j in range(12) if i != j) / (12 * 11)
    kyy = sum(k(b[i], b[j]) for i in range(15) for j in range(15) if i != j) / (15 * 14)
    kxy = sum(k(a[i], b[j]) for i in range(12) for j in range(15)) / (12 * 15)
    assert keypoint_mmd(x, y, s) == pytest.approx(kxx + kyy - 2 * kxy, rel=1e-9, abs=1e-12)
    near = keypoint_mmd(x + 0.005, y)
    far = keypoint_mmd(x + 0.05, y)
    assert far > near
    with pytest.raises(ShapeError):
        keypoint_mmd(x[:1], y)


def test_type_coverage_closed_form() -> None:
    c = type_coverage({"tripod": 3, "hook": 1}, {"tripod": 2, "small_diameter": 2})
    assert c.covered_frac == 0.5
    assert c.foreign_frac == 0.25
    assert c.tv_distance == pytest.approx(0.5 * (abs(0.75 - 0.5) + 0.25 + 0.5))
    with pytest.raises(ShapeError):
        type_coverage({}, {"tripod": 1})


def test_random_baseline_and_quality(box_data: BoxData) -> None:
    g = random_pregrasps(box_data.obj, 40, torch.Generator().manual_seed(0))
    assert len(g) == 40
    assert set(g.grasp_type) == {"random"}
    q = pregrasp_quality(g, box_data.obj)
    assert q.n_rows == 40
    assert 0.0 <= q.both_frac <= min(q.pen_le_5mm_frac, q.within_3cm_frac)
    ref = pregrasp_quality(box_data.grasps, box_data.obj)
    assert ref.pen_le_5mm_frac == 1.0  # synthesised pre-grasps penetrate <= 2 mm
