"""Problem building and the random initialiser."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from synmandex.errors import ConfigError, ShapeError
from synmandex.grasp.config import GraspConfig
from synmandex.grasp.problem import TablePlane, build_grasp_problem
from synmandex.grasp.state import GraspState, approach_until_near, random_init, state_from_poses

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


PALM_CFG = dataclasses.replace(CFG, init=dataclasses.replace(CFG.init, pinch_frac=0.0))


@pytest.mark.parametrize(("side", "palm_axis"), [("right", 1.0), ("left", -1.0)])
def test_random_init_faces_object_and_is_seeded(apple, xhand, xhand_left, side, palm_axis) -> None:  # type: ignore[no-untyped-def]
    # The palm-anchored init without lateral offsets: the palm (not the back of the hand) faces
    # the centre; XHand right +y, left -y.
    xhand = xhand if side == "right" else xhand_left
    p = build_grasp_problem([xhand], apple, PALM_CFG)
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


def _palm(xhand, hs):  # type: ignore[no-untyped-def]
    """Palm centres (B, 3) of a hand state."""
    return xhand.forward_kinematics(hs.q, hs.T_object_wrist).keypoints[
        :, xhand.keypoint_names.index("palm_center")
    ]


def _pinch_points(xhand, hs):  # type: ignore[no-untyped-def]
    """Palm normals (B, 3) and thumb-finger midpoints (B, 3) of an initial hand state."""
    fk = xhand.forward_kinematics(hs.q, hs.T_object_wrist)
    kn = xhand.keypoint_names
    tips = fk.keypoints[:, [kn.index("index_tip"), kn.index("middle_tip")]].mean(1)
    return hs.T_object_wrist[:, :3, 1], 0.5 * (fk.keypoints[:, kn.index("thumb_tip")] + tips)


def test_pinch_init_puts_a_local_surface_between_thumb_and_fingers(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand], apple, CFG)  # the default: every candidate pinch-anchored
    ic = CFG.init
    assert ic.pinch_frac == 1.0
    hs = random_init(p, 48, torch.Generator().manual_seed(5)).hands[0]
    normal, pinch = _pinch_points(xhand, hs)
    d = -normal  # the approach direction, object -> hand
    # Brute force over the object points: the extent along d of those within the support
    # radius of the line through the pinch point along d (the line's lateral offset).
    rel = p.object_points.unsqueeze(0) - pinch.unsqueeze(1)  # (B, P, 3)
    along = (rel * d.unsqueeze(1)).sum(-1)  # (B, P) height of each point above the pinch point
    perp = (rel - along.unsqueeze(-1) * d.unsqueeze(1)).norm(dim=-1)
    near = perp <= ic.pinch_support_radius_m
    assert near.any(dim=1).all()  # every line meets the object
    depth = along.masked_fill(~near, -float("inf")).max(dim=1).values  # support above the pinch point
    assert (depth >= -1e-9).all()
    assert (depth <= ic.pinch_depth_max_m + 1e-9).all()
    assert depth.std() > 0.2 * ic.pinch_depth_max_m / 3**0.5  # depths really are spread
    # The lines are offset from the centre (not all through it), within the object's extent.
    lateral = (p.centre - pinch) - ((p.centre - pinch) * d).sum(-1, keepdim=True) * d
    extent = (p.object_points - p.centre).norm(dim=-1).max()
    assert (lateral.norm(dim=-1) <= extent + 1e-9).all()
    assert (lateral.norm(dim=-1) > 0.01).float().mean() > 0.5
    # The palm itself stays out of the apple (the fingers are about 8 cm long).
    palm = _palm(xhand, hs)
    assert (apple.sdf.query(palm).sdf > 0).all()
    # Seeded: the same generator state gives the same candidates, another one different ones.
    again = random_init(p, 48, torch.Generator().manual_seed(5)).hands[0]
    other = random_init(p, 48, torch.Generator().manual_seed(6)).hands[0]
    assert torch.equal(again.t_object_wrist, hs.t_object_wrist)
    assert torch.equal(again.q, hs.q)
    assert not torch.allclose(other.t_object_wrist, hs.t_object_wrist)


def test_pinch_fraction_mixes_the_anchors(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    half = dataclasses.replace(CFG, init=dataclasses.replace(CFG.init, pinch_frac=0.5, gap_min_m=0.01))
    p = build_grasp_problem([xhand], apple, half)
    hs = random_init(p, 200, torch.Generator().manual_seed(0)).hands[0]
    normal, pinch = _pinch_points(xhand, hs)
    palm = _palm(xhand, hs)
    # Palm-anchored candidates have the palm gap_min..gap_max beyond the whole object's extent
    # along d (no lateral offset by default); pinch-anchored ones have their thumb-finger
    # midpoint at most pinch_depth_max below the extent near their line, so the palm is far
    # beyond it (the thumb-finger midpoint is 7-12 cm out of the palm).
    d = -normal
    support = ((p.object_points - p.centre) @ d.T).max(dim=0).values
    palm_gap = ((palm - p.centre) * d).sum(-1) - support
    palm_anchor = (palm_gap >= 0.01 - 1e-9) & (palm_gap <= half.init.gap_max_m + 1e-9)
    assert 0.35 < float(palm_anchor.float().mean()) < 0.65
    pinch_gap = ((pinch - p.centre) * d).sum(-1) - support
    assert (pinch_gap[~palm_anchor] <= 1e-9).all()  # a midpoint never starts beyond the object


def test_lateral_offsets_of_the_palm_anchor(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    cfg = dataclasses.replace(CFG, init=dataclasses.replace(PALM_CFG.init, lateral_offset_max=1.0))
    p = build_grasp_problem([xhand], apple, cfg)
    hs = random_init(p, 64, torch.Generator().manual_seed(1)).hands[0]
    palm = _palm(xhand, hs)
    d = -hs.T_object_wrist[:, :3, 1]
    rel = palm - p.centre
    lateral = (rel - (rel * d).sum(-1, keepdim=True) * d).norm(dim=-1)
    extent = (p.object_points - p.centre).norm(dim=-1).max()
    assert (lateral <= extent + 1e-9).all()
    assert (lateral > 0.005).float().mean() > 0.5
    assert (apple.sdf.query(palm).sdf > 0).all()  # still outside: the palm sits beyond the local support


def test_random_init_respects_table(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    z0 = float(apple.surface_points[:, 2].min())
    p = build_grasp_problem([xhand], apple, CFG, table=TablePlane((0.0, 0.0, 1.0), z0))
    s = random_init(p, 64, torch.Generator().manual_seed(0))
    hs = s.hands[0]
    palm = xhand.forward_kinematics(hs.q, hs.T_object_wrist).keypoints[
        :, xhand.keypoint_names.index("palm_center")
    ]
    # Approach directions are reflected above the table: every palm faces down or sideways and
    # starts above the table plane.
    approach = -hs.T_object_wrist[:, :3, 1]  # object -> hand
    assert (approach[:, 2] >= -1e-9).all()
    assert (palm[:, 2] > z0).all()  # pinch starts with a keypoint under the table fall back
    palm_cfg = build_grasp_problem([xhand], apple, PALM_CFG, table=TablePlane((0.0, 0.0, 1.0), z0))
    hs = random_init(palm_cfg, 64, torch.Generator().manual_seed(0)).hands[0]
    palm = xhand.forward_kinematics(hs.q, hs.T_object_wrist).keypoints[
        :, xhand.keypoint_names.index("palm_center")
    ]
    assert (palm[:, 2] >= p.centre[2] - 1e-9).all()  # palm anchor: never below the centre
    # The forearm (wrist +z) never points into the table, and the palm still faces the object.
    T = hs.T_object_wrist
    assert (T[:, 2, 2] >= -1e-6).all()
    to_centre = p.centre - palm
    cos = (T[:, :3, 1] * to_centre).sum(-1) / to_centre.norm(dim=-1)
    assert (cos > 0.99).all()


def test_bimanual_init_opposite_sides(apple, xhand, xhand_left) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand, xhand_left], apple, CFG)
    s = random_init(p, 32, torch.Generator().manual_seed(1))
    n0 = s.hands[0].T_object_wrist[:, :3, 1]  # palm normals (right +y, left -y): along -d
    n1 = -s.hands[1].T_object_wrist[:, :3, 1]
    assert ((n0 * n1).sum(-1) < -0.5).float().mean() > 0.9


def test_pairs_use_the_palm_anchor_by_default(apple, xhand, xhand_left) -> None:  # type: ignore[no-untyped-def]
    p = build_grasp_problem([xhand, xhand_left], apple, CFG)
    s = random_init(p, 32, torch.Generator().manual_seed(2))
    for hand, hs, palm_axis in zip((xhand, xhand_left), s.hands, (1.0, -1.0), strict=True):
        d = -palm_axis * hs.T_object_wrist[:, :3, 1]
        palm = _palm(hand, hs)
        support = ((p.object_points - p.centre) @ d.T).max(dim=0).values
        gap = ((palm - p.centre) * d).sum(-1) - support  # the palm 0-3 cm beyond the object
        assert (gap >= CFG.init.gap_min_m - 1e-9).all()
        assert (gap <= CFG.init.gap_max_m + 1e-9).all()
    pinch = dataclasses.replace(CFG, init=dataclasses.replace(CFG.init, pinch_frac_pair=1.0))
    s2 = random_init(
        build_grasp_problem([xhand, xhand_left], apple, pinch), 32, torch.Generator().manual_seed(2)
    )
    assert not torch.allclose(s2.hands[0].t_object_wrist, s.hands[0].t_object_wrist)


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


def _min_clearance(p, s) -> torch.Tensor:  # type: ignore[no-untyped-def]
    """(B,) the smallest SDF of each seed's hand surface points."""
    hand, hs = p.opt_hands[0], s.hands[0]
    fk = hand.forward_kinematics(hs.q, hs.T_object_wrist, limits="clamp")
    return p.sdf.query(hand.surface_points(fk).points).sdf.amin(-1)


def test_approach_until_near(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    """Seeds backed off along their palm normal come back to ``gap_m`` (within one step);
    a seed facing away, or already closer, stays; rotations and joints never change."""
    p = build_grasp_problem([xhand], apple, CFG)
    s = random_init(p, 6, torch.Generator().manual_seed(0))
    h = s.hands[0]
    n = h.T_object_wrist[:, :3, :3] @ torch.tensor([0.0, 1.0, 0.0], dtype=h.q.dtype)  # palm normal
    back = dataclasses.replace(h, t_object_wrist=h.t_object_wrist - 0.06 * n)
    start = GraspState((back,))
    gap, travel, steps = 0.01, 0.12, 61
    out = approach_until_near(p, start, gap, travel, steps)
    d0, d1 = _min_clearance(p, start), _min_clearance(p, out)
    moved = (out.hands[0].t_object_wrist - back.t_object_wrist).norm(dim=-1)
    far = d0 > gap + travel / (steps - 1)
    assert far.any()
    assert (d1[far] >= gap - 1e-6).all()
    assert (d1[far] < d0[far]).all()  # nearer, never further
    # most stop at the gap within a step (a line that passes beside the object stops nearest it)
    assert (d1[far] <= gap + 2 * travel / (steps - 1)).double().mean() >= 0.5
    assert (moved[far] > 0.01).all()
    torch.testing.assert_close(out.hands[0].rot6d_object_wrist, back.rot6d_object_wrist)
    torch.testing.assert_close(out.hands[0].q, back.q)
    away = GraspState((dataclasses.replace(h, t_object_wrist=h.t_object_wrist - 0.3 * n,
                                           rot6d_object_wrist=-h.rot6d_object_wrist),))  # fmt: skip
    still = approach_until_near(p, away, gap, travel, steps)
    torch.testing.assert_close(still.hands[0].t_object_wrist, away.hands[0].t_object_wrist)
    close = approach_until_near(p, out, 0.5, travel, steps)  # already closer than 50 cm: stays
    torch.testing.assert_close(close.hands[0].t_object_wrist, out.hands[0].t_object_wrist)


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="contact_tol_m must lie in"):
        dataclasses.replace(CFG.gates, contact_tol_m=0.01)
    with pytest.raises(ConfigError, match="w_fc"):
        dataclasses.replace(CFG.energy, w_fc=-1.0)
    assert GraspConfig.from_yaml(CFG.to_yaml()) == CFG
    with pytest.raises(ConfigError, match="pinch_frac must lie in"):
        dataclasses.replace(CFG.init, pinch_frac=1.5)
    with pytest.raises(ConfigError, match="pinch_support_radius_m"):
        dataclasses.replace(CFG.init, pinch_support_radius_m=0.0)
    with pytest.raises(ConfigError, match="lateral_offset_max must lie in"):
        dataclasses.replace(CFG.init, lateral_offset_max=-0.1)


def _fingers_down(p, xhand, gap_m: float):  # type: ignore[no-untyped-def]
    """An open hand with the fingers pointing straight down (-z, object frame) and the table
    plane ``gap_m`` below its lowest fingertip capsule; the state and the table."""
    T = torch.eye(4, dtype=torch.float64)[None]
    q = xhand.q_open[None].double()
    s = state_from_poses(p, [T], [q])
    fk = xhand.forward_kinematics(q, T)
    d = xhand.plane_distance(fk, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))[0]  # (C,) to z = 0
    tip = xhand.fingertip_capsule_mask
    return s, TablePlane((0.0, 0.0, 1.0), float(d[tip].min()) - gap_m), d - float(d[tip].min()) + gap_m


def test_fingertips_keep_their_own_table_margin(apple, xhand) -> None:  # type: ignore[no-untyped-def]
    """A pinch of a thin part puts the fingertips close to the table: with
    ``table_margin_tip_m`` they may come within it while the palm and the rest of the hand
    keep ``table_margin_m``."""
    from synmandex.grasp.config import EnergyConfig
    from synmandex.grasp.objective import evaluate_energy

    base = build_grasp_problem([xhand], apple, CFG)
    s, table, clearance = _fingers_down(base, xhand, 0.003)
    tip = xhand.fingertip_capsule_mask
    assert float(clearance[~tip].min()) > 0.012  # only the fingertips are within 12 mm
    energies = {}
    for tip_m in (None, 0.001, 0.005):
        cfg = dataclasses.replace(CFG, energy=EnergyConfig(table_margin_m=0.012, table_margin_tip_m=tip_m))
        p = build_grasp_problem([xhand], apple, cfg, table=table)
        m = p.table_margins[0]
        assert m.shape == tip.shape
        assert bool((m[~tip] == 0.012).all())
        assert bool((m[tip] == (0.012 if tip_m is None else tip_m)).all())
        energies[tip_m] = float(evaluate_energy(p, s, s).table[0])
    expected = float(torch.relu(0.012 - clearance).sum())
    assert energies[None] == pytest.approx(expected, rel=1e-9)
    assert expected > 0
    assert energies[0.001] == 0.0  # 3 mm above the table is fine for a fingertip
    assert energies[0.005] == pytest.approx(float(torch.relu(0.005 - clearance[tip]).sum()), rel=1e-9)
    with pytest.raises(ConfigError, match="table_margin_tip_m"):
        EnergyConfig(table_margin_tip_m=-0.001)
