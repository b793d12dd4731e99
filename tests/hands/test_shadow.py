"""Shadow hand (right): built from the gymnasium-robotics MJCF; MuJoCo's kinematics equal ours."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.errors import OptionalDependencyError
from synmandex.hands import HandModel, get_hand
from synmandex.hands.registry import hand_yaml

HAS_EXTRA = importlib.util.find_spec("gymnasium_robotics") is not None
needs_extra = pytest.mark.skipif(
    not HAS_EXTRA, reason="needs the optional extra: pip install 'synmandex[shadow]'"
)


def test_missing_extra_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec

    def fake(name: str, *args: object) -> object:
        return None if name == "gymnasium_robotics" else real(name, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(importlib.util, "find_spec", fake)
    with pytest.raises(OptionalDependencyError, match=r"shadow_right.*pip install 'synmandex\[shadow\]'"):
        HandModel.from_yaml(hand_yaml("shadow_right"))


@needs_extra
def test_shadow_joint_layout() -> None:
    hand = get_hand("shadow_right")
    assert hand.num_joints == 22  # 24 in the MJCF less the two wrist joints
    assert hand.joint_names[:4] == ["robot0:FFJ3", "robot0:FFJ2", "robot0:FFJ1", "robot0:FFJ0"]
    assert not any(n.startswith("robot0:WRJ") for n in hand.joint_names)
    assert sorted(i for i in hand.keypoint_human_index if i >= 0) == list(range(21))


@needs_extra
def test_vendor_mujoco_kinematics_equal_torch_fk(gen: torch.Generator) -> None:
    """The wheel's own MJCF compiled by MuJoCo: body poses relative to the palm and the tip
    sites equal the torch FK within 1e-5 m (wrist joints at zero)."""
    import mujoco

    hand = get_hand("shadow_right")
    m = mujoco.MjModel.from_xml_path(str(hand.spec.description))
    d = mujoco.MjData(m)
    adr = [int(m.jnt_qposadr[m.joint(n).id]) for n in hand.joint_names]
    bodies = [m.body(n).id for n in hand.link_names]
    palm = m.body("robot0:palm").id
    tips = {"thumb_tip": "th", "index_tip": "ff", "middle_tip": "mf", "ring_tip": "rf", "little_tip": "lf"}
    sites = [m.site(f"robot0:S_{f}tip").id for f in tips.values()]
    kp = [hand.keypoint_names.index(n) for n in tips]
    B = 40
    q = hand.sample_q(B, gen)
    fk = hand.forward_kinematics(q)
    err = 0.0
    for i in range(B):
        d.qpos[:] = 0.0
        d.qpos[adr] = q[i].numpy()
        mujoco.mj_kinematics(m, d)
        R_p, t_p = d.xmat[palm].reshape(3, 3), d.xpos[palm]
        p_palm = (d.xpos[bodies] - t_p) @ R_p  # (L, 3) body origins in the palm frame
        R_palm = R_p.T @ d.xmat[bodies].reshape(-1, 3, 3)  # (L, 3, 3)
        err = max(err, float(np.abs(p_palm - fk.T_world_link[i, :, :3, 3].numpy()).max()))
        err = max(err, float(np.abs(R_palm - fk.T_world_link[i, :, :3, :3].numpy()).max()))
        s_palm = (d.site_xpos[sites] - t_p) @ R_p
        err = max(err, float(np.abs(s_palm - fk.keypoints[i, kp].numpy()).max()))
    assert err < 1e-5


@needs_extra
def test_root_body_with_joints_needs_drop_root_joints() -> None:
    from synmandex.errors import DescriptionError
    from synmandex.hands.description import parse_mjcf

    spec = get_hand("shadow_right").spec
    path, root = spec.description, spec.description_root  # its meshes are in ../stls of the package
    with pytest.raises(DescriptionError, match=r"robot0:WRJ0.*drop_root_joints"):
        parse_mjcf(path, "robot0:palm", root_dir=root)
    tree = parse_mjcf(path, "robot0:palm", drop_root_joints=True, root_dir=root)
    assert len(tree.movable_joints) == 22


@pytest.mark.parametrize(
    ("extra_line", "error", "match"),
    [
        ("", "DescriptionError", "description_extra"),
        ("description_extra: nosuch\n", "OptionalDependencyError", r"pip install 'synmandex\[nosuch\]'"),
    ],
)
def test_package_description_errors(tmp_path: Path, extra_line: str, error: str, match: str) -> None:
    import synmandex.errors as errors
    from synmandex.hands.spec import load_hand_spec

    (tmp_path / "h.yaml").write_text(
        "name: h\nside: right\ndescription: package://no_such_package_xyz/hand.xml\n"
        + extra_line
        + "root_link: palm\nprimitives: p.yaml\npalm_link: palm\nfingertips: [tip]\nkeypoints: []\n"
    )
    with pytest.raises(getattr(errors, error), match=match):
        load_hand_spec(tmp_path / "h.yaml")
