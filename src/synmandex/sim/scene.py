"""Validation scenes: one object (convex parts, free joint) and one or two mocap-welded hands.

:func:`scene_xml` is a pure function returning MJCF text, composed from the object's
``object_mjcf`` fragments and each hand's ``hand_to_mjcf`` model (its worldbody, weld,
contact excludes and actuators are merged with ElementTree). :class:`Scene` compiles it
once and is reused for every grasp of that object and hand set: :meth:`Scene.reset` puts a
record's pre-grasp into a fresh state, so results never depend on earlier grasps.

Layout: world ``<option>`` from :class:`SolverConfig`; an optional table plane at z = 0; the
body ``object`` (free joint; an explicit inertial at the configured mass, or with
``object_inertia="convex_parts"`` no inertial and a density on every part, the configured
mass kept as the custom numeric ``object_nominal_mass_kg``); per hand the mocap
body ``<hand>_mocap`` welded to the hand's root body (free joint), position actuators
``act_<joint>``, keypoint sites ``<hand>_kp_<name>``. Names come from the hand descriptions,
so two hands must differ in name.
"""

from __future__ import annotations

import dataclasses
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from synmandex.errors import ConfigError, SimulationError
from synmandex.sim.config import SimConfig
from synmandex.sim.record import GraspRecord, SimObject

if TYPE_CHECKING:  # torch-free at run time, so that validation workers need no torch
    from synmandex.hands import HandModel
    from synmandex.hands.mujoco_export import MujocoExportConfig
    from synmandex.objects import MassProperties

OBJECT_BODY = "object"
NOMINAL_MASS = "object_nominal_mass_kg"  # custom numeric of a scene whose parts carry the mass

# hand MJCF text per hand model and export settings, kept while the model lives
_HAND_MJCF: weakref.WeakKeyDictionary[HandModel, dict[MujocoExportConfig, str]] = weakref.WeakKeyDictionary()


def scaled_mass(mass: MassProperties, config: SimConfig) -> MassProperties:
    """The object's mass properties at the configured mass (or density), same COM."""
    if config.object_density_kg_m3 is not None:
        target = config.object_density_kg_m3 * mass.volume_m3
    else:
        target = config.object_mass_kg
    k = target / mass.mass_kg
    return dataclasses.replace(
        mass,
        mass_kg=float(target),
        density_kg_m3=float(mass.density_kg_m3 * k),
        inertia_com=np.asarray(mass.inertia_com) * k,
    )


def scene_xml(
    obj: SimObject, hands: Sequence[HandModel], config: SimConfig, table: bool, gravity: bool
) -> str:
    """MJCF text of a validation scene (layout in the module docstring).

    Args:
        obj: the object's convex parts and mass properties.
        hands: one or two hands with distinct names.
        config: solver, mass and actuator settings.
        table: add a plane at z = 0 (the lift protocol).
        gravity: gravity -z on; hands are gravity-compensated either way.
    """
    from synmandex.hands.mujoco_export import MujocoExportConfig, hand_to_mjcf
    from synmandex.objects import object_mjcf

    names = [h.name for h in hands]
    if len(set(names)) != len(names):
        raise ConfigError(f"the hands of a scene must have distinct names, got {names}")
    s = config.solver
    root = ET.Element("mujoco", model=f"synmandex_sim_{obj.name}")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=f"{s.timestep:g}",
        integrator=s.integrator,
        cone=s.cone,
        impratio=f"{s.impratio:g}",
        iterations=str(s.iterations),
        noslip_iterations=str(s.noslip_iterations),
        gravity="0 0 -9.81" if gravity else "0 0 0",
    )
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    equality = ET.SubElement(root, "equality")
    contact = ET.SubElement(root, "contact")
    actuator = ET.SubElement(root, "actuator")
    if table:
        fr = " ".join(f"{f:g}" for f in s.friction)
        ET.SubElement(world, "geom", name="table", type="plane", size="1 1 0.01", friction=fr, condim="3")
    mass = scaled_mass(obj.mass, config)
    mj = object_mjcf(OBJECT_BODY, obj.parts, mass, friction=s.friction)
    for el in ET.fromstring(f"<a>{mj.assets}</a>"):
        asset.append(el)
    body = ET.fromstring(mj.body)
    for geom in body.iter("geom"):
        geom.set("condim", str(s.condim))
        geom.set("contype", "1")
        geom.set("conaffinity", "3")  # collides with hands (type 2) and the table (type 1)
    if config.object_inertia == "convex_parts":
        _mass_from_parts(root, body, mass)
    world.append(body)
    export = MujocoExportConfig(
        kp=config.hand_kp,
        kv=config.hand_kv,
        force_limit=config.hand_force_limit,
        friction=s.friction,
        condim=s.condim,
        solimp=config.hand_solimp,
        timestep=s.timestep,
    )
    for hand in hands:
        per_hand = _HAND_MJCF.setdefault(hand, {})
        if export not in per_hand:  # the hand export is most of a scene's build time
            per_hand[export] = hand_to_mjcf(hand, export)
        _merge_hand(ET.fromstring(per_hand[export]), world, equality, contact, actuator, config, hand.name)
    for part in (equality, contact, actuator):
        if len(part) == 0:
            root.remove(part)
    return ET.tostring(root, encoding="unicode")


def _mass_from_parts(root: ET.Element, body: ET.Element, mass: MassProperties) -> None:
    """Let MuJoCo compute the object's mass and inertia from its convex parts: drop the
    explicit inertial, give every part the density that gives the prepared volume ``mass``
    (``mass.mass_kg / mass.volume_m3``), and keep ``mass.mass_kg`` as the scene's nominal mass."""
    inertial = body.find("inertial")
    if inertial is not None:
        body.remove(inertial)
    density = mass.mass_kg / mass.volume_m3
    for geom in body.iter("geom"):
        geom.set("density", f"{density:.17g}")
    custom = ET.SubElement(root, "custom")
    ET.SubElement(custom, "numeric", name=NOMINAL_MASS, data=f"{mass.mass_kg:.17g}")


def _merge_hand(
    h: ET.Element, world: ET.Element, equality: ET.Element, contact: ET.Element, actuator: ET.Element,
    config: SimConfig, prefix: str,
) -> None:  # fmt: skip
    """Move a hand model's worldbody, weld, excludes and actuators into the scene's sections;
    hand bodies are gravity-compensated, keypoint sites renamed ``<hand>_kp_<name>``, and hand
    geoms get collision type 2 / affinity 1 (object and table only) unless
    ``config.hand_self_collision``."""
    for section, target in (
        ("worldbody", world),
        ("equality", equality),
        ("contact", contact),
        ("actuator", actuator),
    ):
        el = h.find(section)
        for child in [] if el is None else list(el):
            if section == "worldbody":
                for b in child.iter("body"):
                    if b.get("mocap") != "true":
                        b.set("gravcomp", "1")
                for site in child.iter("site"):  # keypoint sites: unique per hand
                    site.set("name", f"{prefix}_{site.get('name')}")
                if not config.hand_self_collision:
                    for g in child.iter("geom"):
                        g.set("contype", "2")
                        g.set("conaffinity", "1")
            target.append(child)


class HandLayout(Protocol):
    """What a :class:`Scene` needs of a hand: its name and its link and joint names
    (a :class:`~synmandex.hands.HandModel`, or a :class:`HandNames` without torch)."""

    @property
    def name(self) -> str: ...

    @property
    def link_names(self) -> Sequence[str]: ...

    @property
    def joint_names(self) -> Sequence[str]: ...


@dataclasses.dataclass(frozen=True)
class HandNames:
    """A hand's name, link names (root first) and joint names: a picklable :class:`HandLayout`."""

    name: str
    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]

    @classmethod
    def of(cls, hand: HandLayout) -> HandNames:
        return cls(hand.name, tuple(hand.link_names), tuple(hand.joint_names))


@dataclasses.dataclass(frozen=True)
class _HandIndex:
    mocap: int
    root_qpos: int  # address of the hand root free joint's 7 values
    root_dof: int
    qpos: np.ndarray  # (J,) joint qpos addresses, hand.joint_names order
    dof: np.ndarray  # (J,)
    ctrl: np.ndarray  # (J,) actuator indices
    geoms: np.ndarray  # geom ids of the hand


class Scene:
    """A compiled validation scene and its data, reused across grasps of one object/hand set.

    Attributes:
        model, data: ``mujoco.MjModel`` / ``MjData``.
        hands: the hands, in record order.
        object_body: the object's body id; ``object_geoms`` its geom ids.
    """

    def __init__(self, xml: str, hands: Sequence[HandLayout]) -> None:
        import mujoco

        self._mj = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise SimulationError(f"cannot compile the validation scene: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self.hands = list(hands)
        m = self.model
        self.object_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
        jnt = m.body_jntadr[self.object_body]
        self.object_qpos = int(m.jnt_qposadr[jnt])
        self.object_dof = int(m.jnt_dofadr[jnt])
        self.object_geoms = np.nonzero(m.geom_bodyid == self.object_body)[0]
        self._index = [self._hand_index(h) for h in self.hands]
        self._geom_is_object = np.zeros(m.ngeom, bool)
        self._geom_is_object[self.object_geoms] = True
        self._geom_is_hand = np.zeros(m.ngeom, bool)
        for idx in self._index:
            self._geom_is_hand[idx.geoms] = True
        nid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, NOMINAL_MASS)
        #: the configured object mass (kg); the body's mass unless its parts carry the mass
        self.object_nominal_mass = float(m.numeric_data[m.numeric_adr[nid]]) if nid >= 0 else self.object_mass

    def _hand_index(self, hand: HandLayout) -> _HandIndex:
        mujoco, m = self._mj, self.model
        mocap_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{hand.name}_mocap")
        root_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, hand.link_names[0])
        rj = m.body_jntadr[root_body]
        qadr, dadr, act = [], [], []
        for jn in hand.joint_names:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jn)
            qadr.append(m.jnt_qposadr[j])
            dadr.append(m.jnt_dofadr[j])
            act.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"act_{jn}"))
        bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in hand.link_names]
        geoms = np.nonzero(np.isin(m.geom_bodyid, bodies))[0]
        return _HandIndex(
            mocap=int(m.body_mocapid[mocap_body]),
            root_qpos=int(m.jnt_qposadr[rj]),
            root_dof=int(m.jnt_dofadr[rj]),
            qpos=np.asarray(qadr),
            dof=np.asarray(dadr),
            ctrl=np.asarray(act),
            geoms=geoms,
        )

    # ------------------------------------------------------------------ state
    def reset(self, record: GraspRecord) -> None:
        """Fresh state: object at ``record.T_world_object`` at rest, every hand at its pre-grasp
        (wrist, joints, mocap target and joint targets)."""
        mujoco, d = self._mj, self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self.object_qpos : self.object_qpos + 7] = pose7(record.T_world_object)
        for hg, idx in zip(record.hands, self._index, strict=True):
            p7 = pose7(hg.T_world_wrist_pregrasp)
            d.qpos[idx.root_qpos : idx.root_qpos + 7] = p7
            d.qpos[idx.qpos] = hg.q_pregrasp
            d.mocap_pos[idx.mocap] = p7[:3]
            d.mocap_quat[idx.mocap] = p7[3:]
            d.ctrl[idx.ctrl] = hg.q_pregrasp
        mujoco.mj_forward(self.model, d)

    def set_targets(self, wrist7: Sequence[np.ndarray], q: Sequence[np.ndarray]) -> None:
        """Mocap targets (7,) ``(x, y, z, qw, qx, qy, qz)`` and joint targets (J,) per hand."""
        d = self.data
        for idx, p7, qq in zip(self._index, wrist7, q, strict=True):
            d.mocap_pos[idx.mocap] = p7[:3]
            d.mocap_quat[idx.mocap] = p7[3:]
            d.ctrl[idx.ctrl] = qq

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps; raise :class:`SimulationError` if the state became non-finite."""
        self._mj.mj_step(self.model, self.data, nstep=n)
        if not np.isfinite(self.data.qpos[self.object_qpos]):
            raise SimulationError("the simulation diverged (non-finite object state)")

    def object_speed(self) -> tuple[float, float]:
        """The object's linear (m/s) and angular (rad/s) speed."""
        v = self.data.qvel[self.object_dof : self.object_dof + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    def object_pose7(self) -> np.ndarray:
        """(7,) the object's current pose in the world."""
        return np.array(self.data.qpos[self.object_qpos : self.object_qpos + 7])

    def set_object_force(self, force_world: np.ndarray) -> None:
        """Apply a constant world-frame force (N) at the object's centre of mass."""
        self.data.xfrc_applied[self.object_body, :3] = force_world
        self.data.xfrc_applied[self.object_body, 3:] = 0.0

    @property
    def object_mass(self) -> float:
        return float(self.model.body_mass[self.object_body])

    def hand_object_penetration(self) -> float:
        """Deepest hand-object penetration (m, >= 0) among the current contacts."""
        d = self.data
        if d.ncon == 0:
            return 0.0
        g1 = d.contact.geom1[: d.ncon]
        g2 = d.contact.geom2[: d.ncon]
        dist = d.contact.dist[: d.ncon]
        obj1, obj2 = self._geom_is_object[g1], self._geom_is_object[g2]
        table = -1
        if self.model.ngeom and self.model.geom(0).name == "table":
            table = 0
        mask = (obj1 ^ obj2) & (g1 != table) & (g2 != table)
        return float(max(0.0, -dist[mask].min())) if mask.any() else 0.0

    def hand_self_penetration(self) -> float:
        """Deepest penetration (m, >= 0) among the current contacts between two hand geoms
        (links of one hand, or of two hands); pairs the scene excludes never touch."""
        d = self.data
        g1 = d.contact.geom1[: d.ncon]
        g2 = d.contact.geom2[: d.ncon]
        mask = self._geom_is_hand[g1] & self._geom_is_hand[g2]
        return float(max(0.0, -d.contact.dist[: d.ncon][mask].min())) if mask.any() else 0.0

    def get_state(self) -> np.ndarray:
        """The full physics state (for restoring between disturbance directions)."""
        spec = self._mj.mjtState.mjSTATE_INTEGRATION
        out = np.empty(self._mj.mj_stateSize(self.model, spec))
        self._mj.mj_getState(self.model, self.data, out, spec)
        return out

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state from :meth:`get_state` (and recompute derived quantities)."""
        self._mj.mj_setState(self.model, self.data, state, self._mj.mjtState.mjSTATE_INTEGRATION)
        self._mj.mj_forward(self.model, self.data)


def pose7(T: np.ndarray) -> np.ndarray:
    """(4, 4) -> (7,) ``(x, y, z, qw, qx, qy, qz)``, ``qw >= 0``."""
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3], dtype=np.float64).reshape(-1))
    if q[0] < 0:
        q = -q
    return np.concatenate([np.asarray(T[:3, 3], dtype=np.float64), q])


def matrix_from_pose7(p: np.ndarray) -> np.ndarray:
    """(7,) ``(x, y, z, qw, qx, qy, qz)`` -> (4, 4)."""
    import mujoco

    q = np.asarray(p[3:], dtype=np.float64)
    q = q / np.linalg.norm(q)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q)
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = p[:3]
    return T


def quat_angle_deg(qa: np.ndarray, qb: np.ndarray) -> float:
    """Angle (degrees) of the rotation between two wxyz unit quaternions."""
    c = abs(float(np.dot(qa, qb)) / float(np.linalg.norm(qa) * np.linalg.norm(qb)))
    return float(np.degrees(2.0 * np.arccos(min(1.0, c))))


def slerp(qa: np.ndarray, qb: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation of wxyz quaternions, shortest path."""
    qb = qb if np.dot(qa, qb) >= 0 else -qb
    c = float(np.clip(np.dot(qa, qb), -1.0, 1.0))
    if c > 0.9995:
        q = qa + t * (qb - qa)
        return np.asarray(q / np.linalg.norm(q))
    th = np.arccos(c)
    return np.asarray((np.sin((1 - t) * th) * qa + np.sin(t * th) * qb) / np.sin(th))
