"""MuJoCo scene of the arms, their hands, a table and one object, built programmatically.

:func:`arm_scene_xml` is a pure function returning MJCF text:

- a table box whose top is at the layout's ``table_height``;
- per arm a static base body at ``T_world_base`` and six bodies chained by the DH fixed parts
  (body ``k`` at ``F_{k-1}`` in body ``k-1``), one hinge about local z per joint, the
  description's capsules as geoms and the UR5e data sheet's link masses; every robot body
  is gravity-compensated (``gravcomp``), as a position-controlled arm is;
- the hand from :func:`~synmandex.hands.mujoco_export.hand_to_mjcf`, its free joint, mocap
  body and weld removed and its root body mounted on body 6 at ``F_6 @ T_flange_wrist``;
  its keypoint sites renamed ``<hand>_kp_<name>``;
- the object's convex parts (``object_mjcf``) with a free joint;
- position servos: ``act_<arm>_<joint>`` for arm joints (``arm_kp``, ``arm_kv``, force range
  the UR5e's 150 / 28 N m) and the hand's own actuators (gains scaled by ``hand_gain``).

Everything collides with everything except a hand's excluded link pairs (those its
self-collision filter never sees within 1 cm, and with ``exclude_apart_pairs`` those that never
touch over the joint ranges: :func:`~synmandex.arm.exclusions.apart_link_pairs`), a body and its
parent (also the base and link 1), and the last three arm bodies with the hand's root (they touch
at the connector).
:class:`~synmandex.arm.simulate.ArmScene` (torch-free, re-exported here) compiles it and reads and
writes joint states by arm.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from synmandex.arm.config import LayoutConfig, RolloutConfig
from synmandex.arm.exclusions import apart_link_pairs
from synmandex.arm.robot import ArmHand
from synmandex.arm.simulate import OBJECT_BODY, ArmScene
from synmandex.geometry import matrix_to_quat
from synmandex.hands.mujoco_export import MujocoExportConfig, hand_to_mjcf
from synmandex.objects import MassProperties, object_mjcf
from synmandex.objects.convex import ConvexPart

__all__ = ["OBJECT_BODY", "UR5E_EFFORT", "UR5E_MASSES", "ArmScene", "arm_scene_xml"]

# UR5e link masses (kg), Universal Robots' published dynamics parameters
UR5E_MASSES = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
UR5E_EFFORT = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


def _v(x: object) -> str:
    return " ".join(f"{float(v):.10g}" for v in np.asarray(x, dtype=np.float64).reshape(-1))


def _quat(R: np.ndarray) -> np.ndarray:
    import torch

    q: np.ndarray = matrix_to_quat(torch.as_tensor(np.asarray(R, dtype=np.float64))).numpy()
    return q


def _pose_attrs(T: np.ndarray) -> dict[str, str]:
    return {"pos": _v(T[:3, 3]), "quat": _v(_quat(T[:3, :3]))}


def _arm_bodies(arm: ArmHand, parent: ET.Element) -> ET.Element:
    """Append the arm's base and joint bodies under ``parent``; returns body 6."""
    F = arm.spec.dh_transforms()  # (6, 4, 4)
    p = arm.name
    body = ET.SubElement(parent, "body", {"name": f"{p}_base", **_pose_attrs(arm.T_world_base)})
    caps = arm.spec.capsules

    def geoms(el: ET.Element, k: int) -> None:
        for i, c in enumerate(caps):
            if c.body != k:
                continue
            attrs = {"name": f"{p}_c{i}", "size": f"{c.radius:.10g}", "rgba": "0.6 0.65 0.7 1", "mass": "0"}
            if np.allclose(c.a, c.b):
                ET.SubElement(el, "geom", {"type": "sphere", "pos": _v(c.a), **attrs})
            else:
                ET.SubElement(el, "geom", {"type": "capsule", "fromto": f"{_v(c.a)} {_v(c.b)}", **attrs})

    geoms(body, 0)
    for k in range(1, 7):
        T = np.eye(4) if k == 1 else F[k - 2]
        body = ET.SubElement(body, "body", {"name": f"{p}_link{k}", "gravcomp": "1", **_pose_attrs(T)})
        ET.SubElement(
            body, "inertial", pos="0 0 0", mass=f"{UR5E_MASSES[k - 1]:g}", diaginertia="0.01 0.01 0.01"
        )
        lo, hi = arm.spec.lower[k - 1], arm.spec.upper[k - 1]
        ET.SubElement(
            body,
            "joint",
            name=f"{p}_{arm.spec.joint_names[k - 1]}",
            type="hinge",
            axis="0 0 1",
            range=f"{lo:.10g} {hi:.10g}",
            damping="2",
            armature="0.1",
        )
        geoms(body, k)
    return body


def arm_scene_xml(
    arms: Sequence[ArmHand],
    layout: LayoutConfig,
    parts: Sequence[ConvexPart],
    mass: MassProperties,
    config: RolloutConfig | None = None,
) -> str:
    """MJCF text of the scene (module docstring). ``mass`` is rescaled to ``object_mass_kg``."""
    cfg = config or RolloutConfig()
    root = ET.Element("mujoco", model="synmandex_arm_scene")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=f"{cfg.timestep:g}",
        integrator="implicitfast",
        cone="elliptic",
        jacobian="sparse",
        impratio="10",
        gravity="0 0 -9.81",
    )
    ET.SubElement(root, "size", memory="20M")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    contact = ET.SubElement(root, "contact")
    actuator = ET.SubElement(root, "actuator")
    fr = f"{cfg.friction:g} 0.005 0.0001"
    (x0, x1), (y0, y1), h = layout.table_x, layout.table_y, layout.table_height
    ET.SubElement(
        world,
        "geom",
        name="table",
        type="box",
        pos=_v([(x0 + x1) / 2, (y0 + y1) / 2, h - 0.025]),
        size=_v([(x1 - x0) / 2, (y1 - y0) / 2, 0.025]),
        friction=fr,
        rgba="0.85 0.8 0.7 1",
    )
    export = MujocoExportConfig(
        kp=2.0 * cfg.hand_gain,
        kv=0.05 * cfg.hand_gain,
        force_limit=1.5 * cfg.hand_gain,
        timestep=cfg.timestep,
    )
    for arm in arms:
        last = _arm_bodies(arm, world)
        F6 = arm.spec.dh_transforms()[5]
        hx = ET.fromstring(hand_to_mjcf(arm.hand, export))
        hw = hx.find("worldbody")
        assert hw is not None
        hand_root = next(b for b in hw.findall("body") if b.get("mocap") != "true")
        fj = hand_root.find("freejoint")
        if fj is not None:
            hand_root.remove(fj)
        for key, val in _pose_attrs(F6 @ arm.T_flange_wrist).items():
            hand_root.set(key, val)
        for b in hand_root.iter("body"):
            b.set("gravcomp", "1")
        for site in hand_root.iter("site"):
            site.set("name", f"{arm.hand.name}_{site.get('name')}")
        for g in hand_root.iter("geom"):
            g.set("friction", fr)
        last.append(hand_root)
        for section, target in (("contact", contact), ("actuator", actuator)):
            el = hx.find(section)
            for child in [] if el is None else list(el):
                target.append(child)
        if cfg.exclude_apart_pairs:
            for x, y in apart_link_pairs(arm.hand):
                ET.SubElement(contact, "exclude", body1=x, body2=y)
        # the base is welded to the world, which MuJoCo's parent filter does not cover
        ET.SubElement(contact, "exclude", body1=f"{arm.name}_base", body2=f"{arm.name}_link1")
        for kk in (4, 5, 6):
            ET.SubElement(contact, "exclude", body1=f"{arm.name}_link{kk}", body2=arm.hand.link_names[0])
        for j, name in enumerate(arm.spec.joint_names):
            ET.SubElement(
                actuator,
                "position",
                name=f"act_{arm.name}_{name}",
                joint=f"{arm.name}_{name}",
                kp=f"{cfg.arm_kp:g}",
                kv=f"{cfg.arm_kv:g}",
                forcerange=f"{-UR5E_EFFORT[j]:g} {UR5E_EFFORT[j]:g}",
                ctrlrange=f"{arm.spec.lower[j]:.10g} {arm.spec.upper[j]:.10g}",
            )
    scaled = dataclasses.replace(
        mass,
        mass_kg=float(cfg.object_mass_kg),
        inertia_com=np.asarray(mass.inertia_com) * (cfg.object_mass_kg / mass.mass_kg),
    )
    mj = object_mjcf(OBJECT_BODY, parts, scaled, friction=(cfg.friction, 0.005, 0.0001))
    for el in ET.fromstring(f"<a>{mj.assets}</a>"):
        asset.append(el)
    world.append(ET.fromstring(mj.body))
    if len(contact) == 0:
        root.remove(contact)
    return ET.tostring(root, encoding="unicode")
