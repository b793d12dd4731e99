"""Problem building and the random initialiser."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from synmandex.errors import ConfigError, ShapeError
from synmandex.grasp.config import GraspConfig
from synmandex.grasp.problem import TablePlane, build_grasp_problem
from synmandex.grasp.state import random_init, state_from_poses

D = torch.float64
CFG = GraspConfig(dtype="float64")


def test_problem_tables(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand], apple, CFG)
    reg = p.regions[0]
    assert "palm" in reg.names
    assert reg.is_thumb.any()
    assert int(reg.is_finger.sum()) == 4  # index, middle, ring, little fingertips
    # Every region's capsules lie on the region's link.
    cap_link = xhand.capsule_link_index
    for r in range(reg.capsule_table.shape[0]):
        caps = reg.capsule_table[r][reg.capsule_table[r] >= 0]
        assert caps.numel() > 0
        assert (cap_link[caps] == reg.link_index[r]).all()
    assert p.radius >= 0.5 * float(max(apple.frame.dims_m)) - 1e-6
    assert p.opt_hands[0].config.num_surface_points == CFG.opt_surface_points
    assert p.object_points.shape == (CFG.num_object_points, 3)


def test_problem_rejects_three_hands(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="1 or 2 hands"):
        build_grasp_problem([xhand, xhand, xhand], apple, CFG)


@pytest.mark.parametrize(("side", "palm_axis"), [("right", 1.0), ("left", -1.0)])
def test_random_init_faces_object_and_is_seeded(apple, xhand, xhand_left, side, palm_axis) -> None:  # type: ignore[no-untyped-def]
    # The palm (not the back of the hand) faces the object: XHand right +y, left -y.
    xhand = xhand if side == "right" else xhand_left
    p = build_grasp_problem([xhand], apple, CFG)
    a = random_init(p, 16, torch.Generator().manual_seed(3))
    b = random_init(p, 16, torch.Generator().manual_seed(3))
    assert torch.equal(a.hands[0].q, b.hands[0].q)
    assert torch.equal(a.hands[0].t_object_wrist, b.hands[0].t_object_wrist)
    hs = a.hands[0]
    assert (hs.q >= xhand.lower - 1e-9).all()
    assert (hs.q <= xhand.upper + 1e-9).all()
    T = hs.T_object_wrist
    fk = xhand.forward_kinematics(hs.q, T)
    palm = fk.keypoints[:, xhand.keypoint_names.index("palm_center")]
    palm_normal = palm_axis * T[:, :3, 1]  # out of the palm
    to_centre = p.centre - palm
    cos = (palm_normal * to_centre).sum(-1) / to_centre.norm(dim=-1)
    assert (cos > 0.99).all()
    # The palm starts outside the object, within the configured gap of its support plane.
    assert (apple.sdf.query(palm).sdf > 0).all()
    # Thumb always active, 2..4 fingertips.
    reg = p.regions[0]
    assert hs.active_regions[:, reg.is_thumb].all()
    n_f = hs.active_regions[:, reg.is_finger].sum(-1)
    assert ((n_f >= 2) & (n_f <= 4)).all()


def test_random_init_respects_table(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    z0 = float(apple.surface_points[:, 2].min())
    p = build_grasp_problem([xhand], apple, CFG, table=TablePlane((0.0, 0.0, 1.0), z0))
    s = random_init(p, 64, torch.Generator().manual_seed(0))
    hs = s.hands[0]
    palm = xhand.forward_kinematics(hs.q, hs.T_object_wrist).keypoints[
        :, xhand.keypoint_names.index("palm_center")
    ]
    # Approach directions are reflected above the table: the palm never starts below the centre.
    assert (palm[:, 2] >= p.centre[2] - 1e-9).all()
    # The forearm (wrist +z) never points into the table, and the palm still faces the object.
    T = hs.T_object_wrist
    assert (T[:, 2, 2] >= -1e-6).all()
    to_centre = p.centre - palm
    cos = (T[:, :3, 1] * to_centre).sum(-1) / to_centre.norm(dim=-1)
    assert (cos > 0.99).all()


def test_bimanual_init_opposite_sides(apple, xhand, xhand_left) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand, xhand_left], apple, CFG)
    s = random_init(p, 32, torch.Generator().manual_seed(1))
    d0 = s.hands[0].t_object_wrist - p.centre
    d1 = s.hands[1].t_object_wrist - p.centre
    cos = (d0 * d1).sum(-1) / (d0.norm(dim=-1) * d1.norm(dim=-1))
    assert (cos < 0.5).float().mean() > 0.9


def test_state_from_poses(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand], apple, CFG)
    s = random_init(p, 4, torch.Generator().manual_seed(0))
    T = s.hands[0].T_object_wrist
    s2 = state_from_poses(p, [T], [s.hands[0].q])
    torch.testing.assert_close(s2.hands[0].T_object_wrist, T)
    assert s2.hands[0].active_regions.all()
    with pytest.raises(ShapeError, match="expected T"):
        state_from_poses(p, [T[:, :3]], [s.hands[0].q])
    with pytest.raises(ShapeError, match="one wrist pose"):
        state_from_poses(p, [T, T], [s.hands[0].q])


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="contact_tol_m must lie in"):
        dataclasses.replace(CFG.gates, contact_tol_m=0.01)
    with pytest.raises(ConfigError, match="w_fc"):
        dataclasses.replace(CFG.energy, w_fc=-1.0)
    assert GraspConfig.from_yaml(CFG.to_yaml()) == CFG
