"""Vendor meshes on a HandModel: mesh-accurate penetration against known answers, typed errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from synmandex.errors import AssetNotFoundError, ConfigError, DescriptionError, ShapeError
from synmandex.hands import get_hand
from synmandex.hands.description import parse_urdf
from synmandex.hands.model import HandModel
from synmandex.hands.vendor_meshes import posed_vendor_meshes

TIP = "right_hand_mid_link2"


@pytest.fixture(scope="module")
def vendor_hand(assets_dir: Path) -> HandModel:
    return get_hand("xhand_right").with_vendor_meshes(
        assets_dir / "xhand" / "xhand_right.urdf", samples_per_link=300
    )


def _open_fk(hand: HandModel) -> tuple[object, np.ndarray, np.ndarray]:
    """FK at the open pose, the finger direction u and the middle fingertip's raw STL in the world."""
    fk = hand.forward_kinematics(hand.q_open[None])
    kp = fk.keypoints[0].numpy()
    names = hand.keypoint_names
    u = kp[names.index("middle_tip")] - kp[names.index("wrist")]
    u /= np.linalg.norm(u)
    assert hand.vendor_meshes is not None
    ref = parse_urdf(hand.vendor_meshes.source).link(TIP).collision_meshes[0]
    raw = trimesh.load(str(ref.path), force="mesh")  # read independently of the loader
    T = fk.T_world_link[0, hand.link_index(TIP)].numpy() @ ref.T_link_mesh
    v = np.asarray(raw.vertices) @ T[:3, :3].T + T[:3, 3]
    return fk, u, trimesh.Trimesh(v, np.asarray(raw.faces))


@pytest.mark.assets
def test_plane_and_box_pushed_into_fingertip(vendor_hand: HandModel) -> None:
    """An object face pushed 3 mm past the middle fingertip's farthest vertex: the mesh check
    gives 3 mm exactly (plane as a callable, box as a mesh); the capsules within their fit."""
    hand = vendor_hand
    fk, u, tip = _open_fk(hand)
    h_tip = float((tip.vertices @ u).max())
    depth = 0.003
    h0 = h_tip - depth  # the object fills u . x >= h0
    u_t = torch.as_tensor(u)

    def plane_sdf(x: torch.Tensor) -> torch.Tensor:
        return h0 - x @ u_t  # (B, S), negative inside

    pen = hand.mesh_penetration(fk, plane_sdf)
    assert pen.hand_into_object_mm.shape == (1,)
    assert float(pen.hand_into_object_mm[0]) == pytest.approx(depth * 1e3, abs=1e-9)
    assert float(pen.object_into_hand_mm[0]) == 0.0
    # a box whose face lies on the plane: exact (libigl) distance, same answer
    R = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], u)
    R[:3, 3] = (h0 + 0.1) * u + (np.eye(3) - np.outer(u, u)) @ tip.centroid
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2), transform=R)
    pen_box = hand.mesh_penetration(fk, box)
    assert float(pen_box.hand_into_object_mm[0]) == pytest.approx(depth * 1e3, abs=1e-5)  # libigl: nm
    # primitive-based penetration of the same plane: within the capsule fit's tolerance
    prim = torch.relu(-hand.plane_distance(fk, -u_t, -h0)).max() * 1e3
    assert abs(float(prim) - depth * 1e3) <= 3.0
    # pulled back 1 mm past the tip: no penetration either way
    clear = hand.mesh_penetration(fk, lambda x: (h_tip + 0.001) - x @ u_t)
    assert float(clear.max_mm[0]) == 0.0


@pytest.mark.assets
def test_object_points_inside_fingertip(vendor_hand: HandModel) -> None:
    """Object points inside the fingertip mesh: depth equals trimesh's own signed distance."""
    hand = vendor_hand
    fk, u, tip = _open_fk(hand)
    rng = np.random.default_rng(0)
    cand = tip.bounds[0] + rng.random((400, 3)) * (tip.bounds[1] - tip.bounds[0])
    cand = cand[cand @ u > np.percentile(tip.vertices @ u, 70)]  # the distal part: no other link there
    sd = trimesh.proximity.signed_distance(tip, cand)  # positive inside
    inside = cand[[int(np.argmax(sd))]]
    expected = float(sd.max())
    assert expected > 0.001
    far = np.array([[1.0, 1.0, 1.0]])
    pts = torch.as_tensor(np.concatenate([inside, far]))
    pen = hand.mesh_penetration(fk, lambda x: x.new_ones(x.shape[:2]), object_points=pts)
    assert float(pen.object_into_hand_mm[0]) == pytest.approx(expected * 1e3, abs=1e-6)
    assert float(pen.max_mm[0]) == pytest.approx(expected * 1e3, abs=1e-6)
    assert float(pen.hand_into_object_mm[0]) == 0.0
    with pytest.raises(ShapeError, match="object_points"):
        hand.mesh_penetration(fk, lambda x: x[..., 0], object_points=torch.zeros(2, 5, 3))


@pytest.mark.assets
def test_vendor_points_follow_fk_and_are_differentiable(vendor_hand: HandModel, gen: torch.Generator) -> None:
    hand = vendor_hand
    assert hand.vendor_meshes is not None
    assert get_hand("xhand_right").vendor_meshes is None  # the shared hand is not modified
    q = hand.sample_q(3, gen).requires_grad_(True)
    fk = hand.forward_kinematics(q)
    pen = hand.mesh_penetration(fk, lambda x: 0.02 - x[..., 2])  # half-space z >= 0.02
    pen.hand_into_object_mm.sum().backward()
    assert q.grad is not None
    assert torch.isfinite(q.grad).all()
    posed = posed_vendor_meshes(hand.vendor_meshes, fk, index=1)
    assert len(posed) == len(hand.vendor_meshes.links)
    k = hand.vendor_meshes.links.index(TIP)
    v_link = hand.vendor_meshes.vertices[k]
    T = fk.T_world_link[1, hand.link_index(TIP)].detach().numpy()
    np.testing.assert_allclose(posed[k][0], v_link @ T[:3, :3].T + T[:3, 3], atol=1e-12)
    with pytest.raises(ShapeError, match="object_sdf"):
        hand.mesh_penetration(fk, 3.0)


def test_no_vendor_meshes_is_a_config_error() -> None:
    hand = get_hand("xhand_right")
    fk = hand.forward_kinematics(hand.q_open[None])
    with pytest.raises(ConfigError, match="with_vendor_meshes"):
        hand.mesh_penetration(fk, lambda x: x[..., 0])


@pytest.mark.parametrize(
    ("filename", "error", "match"),
    [
        ("../outside.stl", DescriptionError, "escapes"),
        ("/etc/hostname", DescriptionError, "escapes"),
        ("meshes/missing.stl", AssetNotFoundError, "not found"),
    ],
)
def test_bad_vendor_mesh_paths(tmp_path: Path, filename: str, error: type[Exception], match: str) -> None:
    (tmp_path / "outside.stl").write_text("solid x\nendsolid x\n")
    d = tmp_path / "vendor"
    d.mkdir()
    urdf = d / "hand.urdf"
    urdf.write_text(
        '<robot name="v"><link name="right_hand_link"><collision><geometry>'
        f'<mesh filename="{filename}"/></geometry></collision></link></robot>'
    )
    with pytest.raises(error, match=match):
        get_hand("xhand_right").with_vendor_meshes(urdf)
