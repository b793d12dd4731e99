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

Everything collides with everything except a hand's excluded link pairs, a body and its
parent (also the base and link 1), and the last three arm bodies with the hand's root (they touch
at the connector).
:class:`ArmScene` compiles it and reads/writes joint states by arm.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from synmandex.arm.config import LayoutConfig, RolloutConfig
from synmandex.arm.robot import ArmHand
from synmandex.errors import SimulationError
from synmandex.geometry import matrix_to_quat
from synmandex.hands.mujoco_export import MujocoExportConfig, hand_to_mjcf
from synmandex.objects import MassProperties, object_mjcf
from synmandex.objects.convex import ConvexPart

OBJECT_BODY = "object"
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


@dataclasses.dataclass(frozen=True)
class _ArmIndex:
    arm_qpos: np.ndarray  # (6,)
    arm_ctrl: np.ndarray  # (6,)
    hand_qpos: np.ndarray  # (J,)
    hand_ctrl: np.ndarray  # (J,)
    arm_geoms: np.ndarray  # geom ids of the arm links (not the hand)
    hand_geoms: np.ndarray


class ArmScene:
    """A compiled arm scene and its data; reused for every rollout with the same object.

    Attributes:
        model, data: ``mujoco.MjModel`` / ``MjData``; arms: the arms in layout order.
    """

    def __init__(self, xml: str, arms: Sequence[ArmHand]) -> None:
        import mujoco

        self._mj = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise SimulationError(f"cannot compile the arm scene: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self.arms = list(arms)
        m = self.model

        def jid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name))

        def aid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name))

        def bid(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))

        self.object_body = bid(OBJECT_BODY)
        self.object_qpos = int(m.jnt_qposadr[m.body_jntadr[self.object_body]])
        self.object_geoms = np.nonzero(m.geom_bodyid == self.object_body)[0]
        self.table_geom = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table"))
        self.index = []
        for arm in self.arms:
            jn = [f"{arm.name}_{n}" for n in arm.spec.joint_names]
            arm_bodies = [bid(f"{arm.name}_base")] + [bid(f"{arm.name}_link{k}") for k in range(1, 7)]
            hand_bodies = [bid(n) for n in arm.hand.link_names]
            self.index.append(
                _ArmIndex(
                    np.array([m.jnt_qposadr[jid(n)] for n in jn]),
                    np.array([aid(f"act_{n}") for n in jn]),
                    np.array([m.jnt_qposadr[jid(n)] for n in arm.hand.joint_names]),
                    np.array([aid(f"act_{n}") for n in arm.hand.joint_names]),
                    np.nonzero(np.isin(m.geom_bodyid, arm_bodies))[0],
                    np.nonzero(np.isin(m.geom_bodyid, hand_bodies))[0],
                )
            )
        self._arm_geom = np.zeros(m.ngeom, bool)
        self._hand_geom = np.zeros(m.ngeom, bool)
        self._owner = np.full(m.ngeom, -1)
        for h, idx in enumerate(self.index):
            self._arm_geom[idx.arm_geoms] = True
            self._hand_geom[idx.hand_geoms] = True
            self._owner[idx.arm_geoms] = h
            self._owner[idx.hand_geoms] = h
        self._object_geom = np.zeros(m.ngeom, bool)
        self._object_geom[self.object_geoms] = True

    def reset(
        self, q_arm: Sequence[np.ndarray], q_hand: Sequence[np.ndarray], object_pose7: np.ndarray
    ) -> None:
        """Fresh state: arms and hands at the given joints (also their targets), object at rest."""
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        for idx, qa, qh in zip(self.index, q_arm, q_hand, strict=True):
            d.qpos[idx.arm_qpos] = qa
            d.qpos[idx.hand_qpos] = qh
            d.ctrl[idx.arm_ctrl] = qa
            d.ctrl[idx.hand_ctrl] = qh
        d.qpos[self.object_qpos : self.object_qpos + 7] = object_pose7
        mj.mj_forward(self.model, d)

    def set_targets(self, q_arm: Sequence[np.ndarray], q_hand: Sequence[np.ndarray]) -> None:
        """Joint targets of every arm (6,) and hand (J,)."""
        d = self.data
        for idx, qa, qh in zip(self.index, q_arm, q_hand, strict=True):
            d.ctrl[idx.arm_ctrl] = qa
            d.ctrl[idx.hand_ctrl] = qh

    def step(self, n: int) -> None:
        """Advance ``n`` steps; raise :class:`SimulationError` on a non-finite state."""
        self._mj.mj_step(self.model, self.data, nstep=n)
        if not np.isfinite(self.data.qpos[self.object_qpos]):
            raise SimulationError("the arm simulation diverged (non-finite object state)")

    def joint_state(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Current arm (6,) and hand (J,) joint positions per arm."""
        d = self.data
        return [d.qpos[i.arm_qpos].copy() for i in self.index], [
            d.qpos[i.hand_qpos].copy() for i in self.index
        ]

    def object_pose7(self) -> np.ndarray:
        """(7,) ``(x, y, z, qw, qx, qy, qz)`` of the object."""
        return np.array(self.data.qpos[self.object_qpos : self.object_qpos + 7])

    def contact_flags(self) -> tuple[bool, bool, bool]:
        """Current contacts: (an arm link touches the table, the object or a robot geom, any
        robot geom touches the table, a hand touches the object). Hand-hand contacts between
        the two robots are allowed (bimanual grasps may bring fingers together)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False, False, False
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        arm1, arm2 = self._arm_geom[g1], self._arm_geom[g2]
        robot1, robot2 = arm1 | self._hand_geom[g1], arm2 | self._hand_geom[g2]
        table1, table2 = g1 == self.table_geom, g2 == self.table_geom
        obj1, obj2 = self._object_geom[g1], self._object_geom[g2]
        arm_hit = bool(((arm1 & (table2 | obj2 | robot2)) | (arm2 & (table1 | obj1 | robot1))).any())
        table_hit = bool(((robot1 & table2) | (robot2 & table1)).any())
        held = bool(((self._hand_geom[g1] & obj2) | (self._hand_geom[g2] & obj1)).any())
        return arm_hit, table_hit, held
