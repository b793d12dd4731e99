"""The built-in UR5e: closed-form IK against FK, and kinematics against the vendor URDFs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from synmandex.arm import ArmHand, ArmPlacement, default_layout, load_arm_spec, ur5e_spec
from synmandex.arm.ur5e import ur5e_analytic_ik, ur5e_forward_kinematics, wrap_to_pi
from synmandex.errors import DescriptionError, ShapeError, UnknownNameError
from synmandex.hands.collision import Capsules, union_signed_distance

F64 = torch.float64


def _fk(q: torch.Tensor) -> torch.Tensor:
    F = torch.as_tensor(ur5e_spec().dh_transforms())
    return ur5e_forward_kinematics(q, F, torch.eye(4, dtype=F64)).T_world_flange


def test_zero_pose_matches_published_dh() -> None:
    T = _fk(torch.zeros(1, 6, dtype=F64))[0]
    s = ur5e_spec()
    # at q = 0 the flange sits at (a2 + a3, -(d4 + d6), d1 - d5), z6 along -y of the base
    assert np.allclose(T[:3, 3].numpy(), [s.a[1] + s.a[2], -(s.d[3] + s.d[5]), s.d[0] - s.d[4]], atol=1e-12)
    assert np.allclose(T[:3, 2].numpy(), [0, -1, 0], atol=1e-12)


def test_analytic_ik_recovers_random_configurations(gen: torch.Generator) -> None:
    q = (torch.rand(500, 6, generator=gen, dtype=F64) * 2 - 1) * math.pi
    T = _fk(q)
    ik = ur5e_analytic_ik(T)
    assert ik.q.shape == (500, 8, 6)
    # the generating configuration is one of the branches
    err = wrap_to_pi(ik.q - q[:, None]).abs().amax(-1)  # (B, 8)
    err = torch.where(ik.valid, err, torch.full_like(err, math.inf))
    assert float(err.min(1).values.max()) < 1e-8
    # and every valid branch reaches the same flange pose
    T_all = _fk(ik.q.reshape(-1, 6)).reshape(500, 8, 4, 4)
    pose_err = (T_all - T[:, None]).abs().amax((-1, -2))
    assert float(pose_err[ik.valid].max()) < 1e-9
    assert float(ik.valid.sum(1).float().mean()) > 4  # most targets have several branches


def test_analytic_ik_flags_unreachable_targets() -> None:
    T = torch.eye(4, dtype=F64)[None].clone()
    T[0, :3, 3] = torch.tensor([2.0, 0.0, 0.3])  # beyond the 0.85 m reach
    assert not ur5e_analytic_ik(T).valid.any()
    with pytest.raises(ShapeError, match=r"\(B, 4, 4\)"):
        ur5e_analytic_ik(torch.eye(4, dtype=F64))


def test_arm_hand_wrist_is_flange_times_connector(gen: torch.Generator) -> None:
    arm = ArmHand(ArmPlacement(), 0.714)
    q = (torch.rand(8, 6, generator=gen, dtype=F64) * 2 - 1) * math.pi
    fk = arm.forward_kinematics(q, arm.hand.q_open[None].repeat(8, 1))
    assert torch.allclose(fk.T_world_wrist, fk.arm.T_world_flange @ torch.as_tensor(arm.T_flange_wrist))
    assert fk.hand is not None
    assert torch.allclose(fk.hand.T_world_link[:, 0], fk.T_world_wrist)
    # the closed form of the wrist pose returns the configuration
    ik = arm.analytic_ik(fk.T_world_wrist)
    err = wrap_to_pi(ik.q - q[:, None]).abs().amax(-1)
    assert float(torch.where(ik.valid, err, torch.inf).min(1).values.max()) < 1e-8
    with pytest.raises(ShapeError, match=r"\(B, 6\)"):
        arm.forward_kinematics(q[:, :5])


def test_layouts_place_arms_on_the_table() -> None:
    lay = default_layout("bimanual")
    assert [a.base_xy[1] for a in lay.arms] == [0.45, -0.45]
    assert lay.table_height == pytest.approx(0.714)
    assert default_layout("right").hand_names == ("xhand_right",)
    assert default_layout("left").hand_names == ("xhand_left",)
    with pytest.raises(UnknownNameError, match="known: bimanual, left, right"):
        default_layout("trimanual")


def test_spec_file_errors(tmp_path: Path) -> None:
    with pytest.raises(DescriptionError, match="not found"):
        load_arm_spec(tmp_path / "none.yaml")
    raw = yaml.safe_load((Path(__file__).parents[2] / "src/synmandex/arm/data/ur5e.yaml").read_text())
    raw["dh"]["d"] = [0.1, 0.2]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(raw))
    with pytest.raises(DescriptionError, match=r"dh\.d must be a list of 6 numbers"):
        load_arm_spec(bad)
    with pytest.raises(UnknownNameError, match="xhand_left, xhand_right"):
        ur5e_spec().connector("shadow_right")


# ------------------------------------------------------------------ vendor URDF agreement
VENDOR_LINK = {  # vendor link -> (our body, offset along the body's z) ; see docs/arm.md
    "shoulder_link": (1, 0.1625),
    "upper_arm_link": (2, 0.0),
    "forearm_link": (3, 0.0),
    "wrist_1_link": (4, 0.1333),
    "wrist_2_link": (5, 0.0997),
    "wrist_3_link": (6, 0.0996),
}


def _vendor(assets_dir: Path, side: str):  # type: ignore[no-untyped-def]
    pk = pytest.importorskip("pytorch_kinematics")
    path = assets_dir / "ur5e_xhand" / f"ur5e_with_xhand_{side}.urdf"
    if not path.is_file():
        pytest.skip(f"vendor URDF not found: {path}")
    return pk.build_chain_from_urdf(path.read_bytes()).to(dtype=F64)


@pytest.mark.parametrize("side", ["right", "left"])
def test_kinematics_agree_with_vendor_urdf(assets_dir: Path, side: str, gen: torch.Generator) -> None:
    chain = _vendor(assets_dir, side)
    names = chain.get_joint_parameter_names()
    arm = ArmHand(ArmPlacement(hand=f"xhand_{side}"), 0.0)  # type: ignore[arg-type]
    B = 64
    q_arm = (torch.rand(B, 6, generator=gen, dtype=F64) * 2 - 1) * math.pi
    q_hand = arm.hand.sample_q(B, gen)
    full = torch.zeros(B, len(names), dtype=F64)
    for i, n in enumerate(names):
        if n in arm.spec.joint_names:
            full[:, i] = q_arm[:, arm.spec.joint_names.index(n)]
        elif n in arm.hand.joint_names:
            # the combined vendor URDF turns index_bend the other way than the XHand URDF
            # the built-in hand follows (a sign flip, reported in docs/arm.md)
            sign = -1.0 if "index_bend" in n else 1.0
            full[:, i] = sign * q_hand[:, arm.hand.joint_names.index(n)]
    ret = chain.forward_kinematics(full)
    T_vendor_base = ret["base_link_inertia"].get_matrix()  # (B, 4, 4) our DH frame 0
    ours = ArmHand(arm.placement, 0.0)
    T_world_base = torch.as_tensor(ours.T_world_base)
    fk = ours.forward_kinematics(q_arm, q_hand)
    T_base = torch.linalg.inv(T_world_base)
    for link, (body, dz) in VENDOR_LINK.items():
        T_link = torch.linalg.inv(T_vendor_base) @ ret[link].get_matrix()
        Tz = torch.eye(4, dtype=F64)
        Tz[2, 3] = dz
        mine = T_base @ fk.arm.T_world_body[:, body] @ Tz
        assert (mine - T_link).abs().amax() < 1e-6, (link, float((mine - T_link).abs().amax()))
    # the hand: links within 0.5 mm (fingertip frames differ by up to 0.42 mm) and 1e-4 in
    # rotation (the vendor rounds pi/2 to 1.57079 in the connector)
    assert fk.hand is not None
    for i, link in enumerate(arm.hand.link_names):
        T_link = torch.linalg.inv(T_vendor_base) @ ret[link].get_matrix()
        mine = T_base @ fk.hand.T_world_link[:, i]
        assert (mine[:, :3, 3] - T_link[:, :3, 3]).norm(dim=-1).max() < 5e-4, link
        assert (mine[:, :3, :3] - T_link[:, :3, :3]).abs().amax() < 1e-4, link


def test_capsules_cover_the_vendor_collision_spheres(assets_dir: Path) -> None:
    path = assets_dir / "ur5e_xhand" / "ur5e_with_xhand_right.yaml"
    if not path.is_file():
        pytest.skip(f"vendor sphere file not found: {path}")
    spheres = yaml.safe_load(path.read_text())["robot_cfg"]["kinematics"]["collision_spheres"]
    spec = ur5e_spec()
    for link, (body, dz) in VENDOR_LINK.items():
        c = torch.tensor([s["center"] for s in spheres[link]], dtype=F64) + torch.tensor(
            [0, 0, dz], dtype=F64
        )
        r = torch.tensor([s["radius"] for s in spheres[link]], dtype=F64)
        caps = [k for k in spec.capsules if k.body == body]
        a = torch.tensor([k.a for k in caps], dtype=F64)[None]
        b = torch.tensor([k.b for k in caps], dtype=F64)[None]
        rr = torch.tensor([k.radius for k in caps], dtype=F64)
        d = union_signed_distance(c[None], Capsules(a, b, rr, torch.zeros(len(caps), dtype=torch.long)))[0]
        # every vendor sphere centre lies inside our capsules, at least 40 % of its radius deep
        assert (d <= -0.4 * r).all(), (link, (d / r).tolist())
