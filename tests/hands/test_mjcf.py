"""MJCF descriptions (through MuJoCo's compiler): FK equals MuJoCo's, hands build from MJCF."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from synmandex.errors import DescriptionError
from synmandex.hands import HandModel
from synmandex.hands.description import parse_mjcf
from synmandex.hands.kinematics import build_kinematic_buffers, forward_kinematics

TOY_MJCF = """<mujoco model="toy">
  <compiler angle="degree"/>
  <default><joint limited="true" range="-60 60"/></default>
  <worldbody>
    <body name="base" pos="0.1 0 0.2" euler="10 0 0">
      <geom type="box" size="0.02 0.02 0.01"/>
      <body name="f1" pos="0 0.03 0.01" quat="0.9 0.1 0.2 0.3">
        <joint name="a1" axis="1 0 0" pos="0 0 -0.01"/>
        <joint name="a2" axis="0 1 1" pos="0.005 0 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <body name="f2" pos="0 0 0.04">
          <joint name="a3" type="slide" axis="0 0 1" range="0 3"/>
          <geom type="sphere" size="0.007"/>
          <body name="tip" pos="0 0 0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def toy_mjcf(tmp_path: Path) -> Path:
    p = tmp_path / "toy.xml"
    p.write_text(TOY_MJCF)
    return p


def test_mjcf_fk_equals_mujoco(toy_mjcf: Path, gen: torch.Generator) -> None:
    tree = parse_mjcf(toy_mjcf, "base")
    names = [j.name for j in tree.movable_joints]
    assert names == ["a1", "a2", "a3"]
    assert "f1__a1" in tree.link_names  # a body with two joints gets an intermediate link
    buf = build_kinematic_buffers(tree, names)
    m = mujoco.MjModel.from_xml_path(str(toy_mjcf))
    d = mujoco.MjData(m)
    q = torch.rand(20, 3, generator=gen, dtype=torch.float64) - 0.5
    T = forward_kinematics(q, buf)
    base = m.body("base").id
    for i in range(20):
        d.qpos[:] = q[i].numpy()
        mujoco.mj_kinematics(m, d)
        R0, p0 = d.xmat[base].reshape(3, 3), d.xpos[base]
        for ln in ("f1", "f2", "tip"):
            b = m.body(ln).id
            p_base = R0.T @ (d.xpos[b] - p0)
            R_base = R0.T @ d.xmat[b].reshape(3, 3)
            k = tree.link_names.index(ln)
            np.testing.assert_allclose(T[i, k, :3, 3].numpy(), p_base, atol=1e-9)
            np.testing.assert_allclose(T[i, k, :3, :3].numpy(), R_base, atol=1e-9)
    slide = tree.joint_of("f2")
    assert slide is not None
    assert slide.type == "prismatic"
    assert slide.upper == pytest.approx(3.0)  # slide ranges are lengths, not degrees


def test_mjcf_errors(toy_mjcf: Path, tmp_path: Path) -> None:
    with pytest.raises(DescriptionError, match="no body 'palm'"):
        parse_mjcf(toy_mjcf, "palm")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='bogus'/></body></worldbody></mujoco>")
    with pytest.raises(DescriptionError, match="MuJoCo cannot compile it"):
        parse_mjcf(bad, "x")


def test_hand_from_mjcf_yaml(toy_mjcf: Path, tmp_path: Path) -> None:
    (tmp_path / "toy_primitives.yaml").write_text(
        "links:\n"
        "  base: {capsules: [{a: [0, 0, 0], b: [0, 0, 0], radius: 0.02}]}\n"
        "  f1: {capsules: [{a: [0, 0, 0], b: [0, 0, 0.04], radius: 0.008}]}\n"
        "  f2: {capsules: [{a: [0, 0, 0], b: [0, 0, 0], radius: 0.007}]}\n"
    )
    (tmp_path / "toy.yaml").write_text(
        "name: toy\nside: right\ndescription: toy.xml\nroot_link: base\nprimitives: toy_primitives.yaml\n"
        "palm_link: base\nfingertips: [tip]\n"
        "keypoints: [{name: wrist, link: base, offset: [0, 0, 0], human: 0},"
        " {name: tip, link: tip, human: 8}]\n"
        "contact_regions: [{name: pad, link: f1, normal: [0, 1, 0], cone_deg: 60, count: 3}]\n"
    )
    hand = HandModel.from_yaml(tmp_path / "toy.yaml")
    assert hand.joint_names == ["a1", "a2", "a3"]
    fk = hand.forward_kinematics(hand.q_open[None])
    assert fk.keypoints.shape == (1, 2, 3)
    assert hand.contact_candidates(fk).points.shape == (1, 3, 3)
    # the export of an MJCF-derived hand (joint anchors off the body origin) matches too
    from synmandex.hands.mujoco_export import hand_to_mjmodel

    m = hand_to_mjmodel(hand)
    d = mujoco.MjData(m)
    q = torch.tensor([[0.3, -0.2, 0.01]], dtype=torch.float64)
    d.qpos[:3] = 0.0
    d.qpos[3:7] = [1, 0, 0, 0]
    d.qpos[7:] = q[0].numpy()
    mujoco.mj_kinematics(m, d)
    T = hand.forward_kinematics(q).T_world_link
    for ln in ("f1", "f2", "tip"):
        p_torch = T[0, hand.link_names.index(ln), :3, 3].numpy()
        np.testing.assert_allclose(d.xpos[m.body(ln).id], p_torch, atol=1e-9)


# ---------------------------------------------------------- issue 22, item 5: confinement

MESH_MJCF = """<mujoco model="m">
  <compiler {compiler}/>
  <asset><mesh name="m" file="{file}"/></asset>
  <worldbody><body name="base"><geom type="mesh" mesh="m"/></body></worldbody>
</mujoco>
"""


def _hand_with_mesh(tmp_path: Path, file: str, compiler: str = "") -> Path:
    import trimesh

    (tmp_path / "hand" / "meshes").mkdir(parents=True, exist_ok=True)
    trimesh.creation.box((0.02, 0.02, 0.02)).export(tmp_path / "hand" / "meshes" / "box.stl")
    trimesh.creation.box((0.02, 0.02, 0.02)).export(tmp_path / "outside.stl")  # exists, outside
    p = tmp_path / "hand" / "hand.xml"
    p.write_text(MESH_MJCF.format(file=file, compiler=compiler))
    return p


def test_mjcf_meshes_inside_the_folder_compile(tmp_path: Path) -> None:
    assert parse_mjcf(_hand_with_mesh(tmp_path, "meshes/box.stl"), "base").root == "base"
    assert parse_mjcf(_hand_with_mesh(tmp_path, "box.stl", 'meshdir="meshes"'), "base").root == "base"


@pytest.mark.parametrize(
    ("file", "compiler", "what"),
    [
        ("../outside.stl", "", "file '../outside.stl'"),
        ("{abs}", "", "file '{abs}'"),
        ("outside.stl", 'meshdir=".."', "<compiler meshdir> '..'"),
        ("outside.stl", 'assetdir="{tmp}"', "<compiler assetdir> '{tmp}'"),
    ],
)
def test_mjcf_files_outside_the_folder_are_refused(
    tmp_path: Path, file: str, compiler: str, what: str
) -> None:
    """Item 5: MJCF mesh paths anywhere on disk used to be opened (URDF was confined)."""
    fill = {"abs": str(tmp_path / "outside.stl"), "tmp": str(tmp_path)}
    p = _hand_with_mesh(tmp_path, file.format(**fill), compiler.format(**fill))
    with pytest.raises(DescriptionError, match="escapes the description's folder") as exc:
        parse_mjcf(p, "base")
    assert what.format(**fill) in str(exc.value)


def test_mjcf_refusals_do_not_tell_whether_a_file_exists(tmp_path: Path) -> None:
    messages = []
    for name in ("outside.stl", "absent.stl"):
        with pytest.raises(DescriptionError) as exc:
            parse_mjcf(_hand_with_mesh(tmp_path, f"../{name}"), "base")
        messages.append(str(exc.value).replace(name, "NAME"))
    assert messages[0] == messages[1]


def test_mjcf_includes_are_confined_and_checked(tmp_path: Path) -> None:
    hand = _hand_with_mesh(tmp_path, "meshes/box.stl").parent
    (tmp_path / "evil.xml").write_text(
        '<mujoco><asset><mesh name="e" file="/etc/hostname"/></asset></mujoco>'
    )
    (hand / "parts.xml").write_text(
        '<mujoco><asset><mesh name="p" file="../../outside.stl"/></asset></mujoco>'
    )
    top = '<mujoco><include file="{}"/><worldbody><body name="base"/></worldbody></mujoco>'
    (hand / "a.xml").write_text(top.format("../evil.xml"))
    with pytest.raises(DescriptionError, match=r"include file '\.\./evil\.xml' escapes"):
        parse_mjcf(hand / "a.xml", "base")
    (hand / "b.xml").write_text(top.format("parts.xml"))
    with pytest.raises(DescriptionError, match=r"parts\.xml <mesh>: file '../../outside.stl' escapes"):
        parse_mjcf(hand / "b.xml", "base")


def test_fit_primitives_cli_refuses_an_escaping_mjcf(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from synmandex.cli import main

    p = _hand_with_mesh(tmp_path, "../outside.stl")
    rc = main(["hands", "fit-primitives", str(p), "--root", "base", "--out", str(tmp_path / "prims.yaml")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ")
    assert "escapes the description's folder" in err
    assert not (tmp_path / "prims.yaml").exists()
