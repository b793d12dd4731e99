"""The torch-free side of the rollouts: the compiled arm scene and the execution of keyframes.

Everything here (and everything it imports: MuJoCo, numpy, the arm configs) is importable
without torch, so that a rollout worker process (:func:`~synmandex.arm.rollout.execute_rollouts`)
starts in a fraction of a second; the parent builds the scene's MJCF text
(:func:`~synmandex.arm.scene.arm_scene_xml`) and sends it with the arms' names
(:class:`ArmNames`) and each rollout's :class:`Keyframes`, never a torch model.

:func:`execute_keyframes` runs one rollout from the pre-grasp: a 0.05 s settle, then approach,
close, squeeze, lift and hold, every joint under a position servo. The joint targets of every
control step (``control_every`` physics steps) are precomputed as one (T, nu) array, straight
lines between the phase keyframes; each control step is one ``mj_step(..., nstep)`` call,
then one read of the recorded joints and the object's pose and one contact check.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from synmandex.arm.config import RolloutConfig
from synmandex.errors import SimulationError

if TYPE_CHECKING:
    from synmandex.arm.robot import ArmHand

OBJECT_BODY = "object"
PHASES = ("approach", "close", "squeeze", "lift", "hold")
SETTLE_S = 0.05  # the object settles on the table before the approach begins
ARM_HIT, TABLE_HIT, HELD = 1, 2, 4  # bits of ArmScene.contact_code


@dataclasses.dataclass(frozen=True)
class ArmNames:
    """What a compiled scene needs to know of one arm: its MJCF names (picklable, torch-free)."""

    name: str
    joint_names: tuple[str, ...]  # the arm's 6 joints (prefixed ``<name>_`` in the scene)
    hand: str
    hand_joint_names: tuple[str, ...]
    hand_link_names: tuple[str, ...]

    @classmethod
    def of(cls, arm: ArmHand | ArmNames) -> ArmNames:
        """The names of an :class:`~synmandex.arm.robot.ArmHand` (an ``ArmNames`` is returned as is)."""
        if isinstance(arm, ArmNames):
            return arm
        return cls(
            arm.name,
            tuple(arm.spec.joint_names),
            arm.hand.name,
            tuple(arm.hand.joint_names),
            tuple(arm.hand.link_names),
        )

    @property
    def num_hand_joints(self) -> int:
        """J."""
        return len(self.hand_joint_names)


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
        model, data: ``mujoco.MjModel`` / ``MjData``; arms: the arms as given (``ArmHand`` or
        :class:`ArmNames`), names: their :class:`ArmNames`, in layout order.
    """

    def __init__(self, xml: str, arms: Sequence[ArmHand | ArmNames]) -> None:
        import mujoco

        self._mj = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:
            raise SimulationError(f"cannot compile the arm scene: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self.arms = list(arms)
        self.names = [ArmNames.of(a) for a in arms]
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
        for arm in self.names:
            jn = [f"{arm.name}_{n}" for n in arm.joint_names]
            arm_bodies = [bid(f"{arm.name}_base")] + [bid(f"{arm.name}_link{k}") for k in range(1, 7)]
            hand_bodies = [bid(n) for n in arm.hand_link_names]
            self.index.append(
                _ArmIndex(
                    np.array([m.jnt_qposadr[jid(n)] for n in jn]),
                    np.array([aid(f"act_{n}") for n in jn]),
                    np.array([m.jnt_qposadr[jid(n)] for n in arm.hand_joint_names]),
                    np.array([aid(f"act_{n}") for n in arm.hand_joint_names]),
                    np.nonzero(np.isin(m.geom_bodyid, arm_bodies))[0],
                    np.nonzero(np.isin(m.geom_bodyid, hand_bodies))[0],
                )
            )
        self._arm_geom = np.zeros(m.ngeom, bool)
        self._hand_geom = np.zeros(m.ngeom, bool)
        for idx in self.index:
            self._arm_geom[idx.arm_geoms] = True
            self._hand_geom[idx.hand_geoms] = True
        self._robot_geom = self._arm_geom | self._hand_geom
        self._object_geom = np.zeros(m.ngeom, bool)
        self._object_geom[self.object_geoms] = True
        self._table_geom = np.zeros(m.ngeom, bool)
        self._table_geom[self.table_geom] = True
        # contact_code: the flags a contact between geoms g1 and g2 raises, at g1 * ngeom + g2
        arm_g, robot, table = self._arm_geom, self._robot_geom, self._table_geom
        obj, hand = self._object_geom, self._hand_geom
        other = table | obj | robot
        arm_hit = (arm_g[:, None] & other[None]) | (arm_g[None] & other[:, None])
        table_hit = (robot[:, None] & table[None]) | (robot[None] & table[:, None])
        held = (hand[:, None] & obj[None]) | (hand[None] & obj[:, None])
        self._contact_code = (
            (arm_hit * ARM_HIT | table_hit * TABLE_HIT | held * HELD).astype(np.uint8).ravel()
        )
        # one gather per control step: every arm's joints, every hand's joints, the object's pose
        self._record = np.concatenate(
            [i.arm_qpos for i in self.index]
            + [i.hand_qpos for i in self.index]
            + [np.arange(self.object_qpos, self.object_qpos + 7)]
        )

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

    def ctrl_vector(self, q_arm: Sequence[np.ndarray], q_hand: Sequence[np.ndarray]) -> np.ndarray:
        """(nu,) the actuator targets of :meth:`set_targets` (other actuators at the current ctrl)."""
        c = np.array(self.data.ctrl)
        for idx, qa, qh in zip(self.index, q_arm, q_hand, strict=True):
            c[idx.arm_ctrl] = qa
            c[idx.hand_ctrl] = qh
        return c

    def step(self, n: int) -> None:
        """Advance ``n`` steps; raise :class:`SimulationError` on a non-finite state."""
        self._mj.mj_step(self.model, self.data, nstep=n)
        if not math.isfinite(self.data.qpos[self.object_qpos]):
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

    def contact_code(self) -> int:
        """The current contacts as bits: ``ARM_HIT`` (an arm link touches the table, the object
        or a robot geom), ``TABLE_HIT`` (a robot geom touches the table), ``HELD`` (a hand
        touches the object); one table lookup per contact. Hand-hand contacts between the two
        robots are allowed (bimanual grasps may bring fingers together)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return 0
        g = d.contact.geom[:n]  # (n, 2)
        return int(np.bitwise_or.reduce(self._contact_code[g[:, 0] * self.model.ngeom + g[:, 1]]))

    def contact_flags(self) -> tuple[bool, bool, bool]:
        """:meth:`contact_code` as (arm link hit, robot geom on the table, hand holds the object)."""
        c = self.contact_code()
        return bool(c & ARM_HIT), bool(c & TABLE_HIT), bool(c & HELD)


@dataclasses.dataclass(frozen=True)
class Keyframes:
    """The joint keyframes of one rollout, per arm h: ``q_arm_<key>[h]`` (6,), ``q_hand_<key>[h]`` (J,)."""

    q_arm_pre: tuple[np.ndarray, ...]
    q_arm_grasp: tuple[np.ndarray, ...]
    q_arm_lift: tuple[np.ndarray, ...]
    q_hand_open: tuple[np.ndarray, ...]
    q_hand_grasp: tuple[np.ndarray, ...]
    q_hand_squeeze: tuple[np.ndarray, ...]
    object_pose7: np.ndarray  # (7,) the object's start pose
    #: where the hands start the approach (``RolloutConfig.approach_preshape``: the open hand,
    #: moving to ``q_hand_open`` over the approach); empty: ``q_hand_open`` throughout
    q_hand_start: tuple[np.ndarray, ...] = ()


@dataclasses.dataclass(frozen=True)
class RolloutResult:
    """One rollout: label, lift figures and synchronised trajectories (T control steps).

    ``q_arm`` (T, H, 6) and ``q_hand`` (T, H, J) are the measured joints, ``object_pose7``
    (T, 7) the object's pose, ``t`` (T,) seconds since the approach began; ``phases`` maps
    each phase to its ``(start, stop)`` control-step range. Rollouts rejected before
    simulation have T = 0.
    """

    label: str
    lift_m: float  # max over the lift and hold phases of z_t - z_0 (nan without simulation)
    final_rise_m: float
    held: bool
    t: np.ndarray
    q_arm: np.ndarray
    q_hand: np.ndarray
    object_pose7: np.ndarray
    phases: dict[str, tuple[int, int]]

    @property
    def success(self) -> bool:
        """The label is ``success``."""
        return self.label == "success"


def empty_result(label: str, H: int, J: int) -> RolloutResult:
    """The result of a rollout rejected before simulation (T = 0)."""
    return RolloutResult(
        label,
        math.nan,
        math.nan,
        False,
        np.zeros(0),
        np.zeros((0, H, 6)),
        np.zeros((0, H, J)),
        np.zeros((0, 7)),
        {},
    )


def phase_schedule(cfg: RolloutConfig) -> list[tuple[str, int]]:
    """``(phase, control steps)`` of the five phases (module docstring)."""
    dt = cfg.timestep * cfg.control_every
    durations = (cfg.approach_s, cfg.close_s, cfg.squeeze_s, cfg.lift_s, cfg.hold_s)
    return [(p, max(1, round(s / dt)) if s > 0 else 0) for p, s in zip(PHASES, durations, strict=True)]


def execute_keyframes(scene: ArmScene, kf: Keyframes, cfg: RolloutConfig) -> RolloutResult:
    """Simulate one rollout from its keyframes and label it (module docstring of
    :mod:`synmandex.arm.rollout`)."""
    H = len(scene.index)
    J = scene.names[0].num_hand_joints
    start = kf.q_hand_start or kf.q_hand_open
    scene.reset(list(kf.q_arm_pre), list(start), kf.object_pose7)
    dt = cfg.timestep * cfg.control_every
    scene.step(max(1, round(SETTLE_S / cfg.timestep)))
    z0 = float(scene.data.qpos[scene.object_qpos + 2])
    ends = {
        "approach": ((kf.q_arm_pre, kf.q_arm_grasp), (start, kf.q_hand_open)),
        "close": ((kf.q_arm_grasp, kf.q_arm_grasp), (kf.q_hand_open, kf.q_hand_grasp)),
        "squeeze": ((kf.q_arm_grasp, kf.q_arm_grasp), (kf.q_hand_grasp, kf.q_hand_squeeze)),
        "lift": ((kf.q_arm_grasp, kf.q_arm_lift), (kf.q_hand_squeeze, kf.q_hand_squeeze)),
        "hold": ((kf.q_arm_lift, kf.q_arm_lift), (kf.q_hand_squeeze, kf.q_hand_squeeze)),
    }
    # the targets of every control step: straight lines between the keyframes, s = (i + 1) / ticks
    blocks, phases, step = [], {}, 0
    for name, ticks in phase_schedule(cfg):
        (a0, a1), (h0, h1) = ends[name]
        c0, c1 = scene.ctrl_vector(a0, h0), scene.ctrl_vector(a1, h1)
        s = (np.arange(ticks) + 1.0) / max(ticks, 1)
        blocks.append(c0[None] + s[:, None] * (c1 - c0)[None])
        phases[name] = (step, step + ticks)
        step += ticks
    ctrl = np.concatenate(blocks)  # (T, nu)
    T = ctrl.shape[0]
    rec = np.empty((T, scene._record.shape[0]))
    codes = np.zeros(T, np.uint8)
    m, d, mj_step, code = scene.model, scene.data, scene._mj.mj_step, scene.contact_code
    ce, rec_idx, zq = cfg.control_every, scene._record, scene.object_qpos
    for k in range(T):
        d.ctrl[:] = ctrl[k]
        mj_step(m, d, nstep=ce)
        if not math.isfinite(d.qpos[zq]):
            raise SimulationError("the arm simulation diverged (non-finite object state)")
        rec[k] = d.qpos[rec_idx]
        codes[k] = code()
    flags = (codes[:, None] & np.array([ARM_HIT, TABLE_HIT, HELD], np.uint8)) != 0  # (T, 3)
    q_arm = rec[:, : 6 * H].reshape(T, H, 6)
    q_hand = rec[:, 6 * H : 6 * H + J * H].reshape(T, H, J)
    obj = rec[:, 6 * H + J * H :]
    z = obj[:, 2] - z0
    after = z[phases["lift"][0] :]
    lift_m = float(after.max()) if after.size else math.nan
    final = float(z[-1])
    held = bool(flags[-1, 2])
    p0, p1 = phases["approach"]
    if flags[:, 0].any():
        label = "arm_collision"
    elif flags[p0:p1, 1].any():
        label = "approach_collision"
    elif lift_m > cfg.lift_threshold_m and final > cfg.lift_threshold_m and held:
        label = "success"
    else:
        label = "slip_or_object_loss"
    t = (np.arange(T) + 1.0) * dt
    return RolloutResult(label, lift_m, final, held, t, q_arm, q_hand, obj, phases)


_SCENES: dict[str, ArmScene] = {}
_MAX_SCENES = 8  # keep a worker's memory bounded over many objects


def cached_scene(xml: str, arms: Sequence[ArmHand | ArmNames]) -> ArmScene:
    """The compiled scene of ``xml`` (compiled once per process; every rollout resets it)."""
    key = hashlib.sha256(xml.encode()).hexdigest()
    if key not in _SCENES:
        if len(_SCENES) >= _MAX_SCENES:
            _SCENES.clear()
        _SCENES[key] = ArmScene(xml, arms)
    return _SCENES[key]


def run_chunk(
    xml: str, arms: Sequence[ArmNames], keyframes: Sequence[Keyframes], config: RolloutConfig
) -> list[RolloutResult]:
    """What a rollout worker runs: the rollouts of ``keyframes`` in the cached scene, in order."""
    scene = cached_scene(xml, arms)
    return [execute_keyframes(scene, kf, config) for kf in keyframes]
