"""Closing a hand onto an object in MuJoCo: a grasp from a wrist pose alone.

:func:`close_until_contact` holds the object still, drives the joint targets from the open
pose along the closing direction until the fingers stall on the object, then searches (by
bisection along the same open-to-stalled path, kinematically) for the most closed
configuration whose hand-object penetration exceeds the open hand's by at most
``max_penetration_m``. It gives
known grasps for tests and a baseline for hand-only grasps; the optimiser's grasps do not
need it.
"""

from __future__ import annotations

import numpy as np

from synmandex.errors import ConfigError
from synmandex.hands import HandModel
from synmandex.sim.record import GraspRecord, HandGrasp, squeeze_direction
from synmandex.sim.scene import Scene, pose7


def close_until_contact(
    scene: Scene,
    hand_index: int,
    T_world_object: np.ndarray,
    T_world_wrist: np.ndarray,
    max_penetration_m: float = 0.001,
    close_s: float = 0.6,
    bisection_steps: int = 12,
) -> np.ndarray:
    """(J,) joints of ``scene.hands[hand_index]`` closed onto the object at ``T_world_wrist``.

    Other hands of the scene stay open at their current records' poses (they are placed at
    the same wrist pose if none was set; pass a one-hand scene for the usual case).
    """
    models = [h for h in scene.hands if isinstance(h, HandModel)]
    if len(models) != len(scene.hands):
        raise ConfigError("close_until_contact needs a Scene built from HandModels (limits and open poses)")
    hand = models[hand_index]
    lo, hi = hand.lower.numpy(), hand.upper.numpy()
    q_open = hand.q_open.numpy().astype(np.float64)
    q_target = np.clip(q_open + 4.0 * squeeze_direction(hand), lo, hi)
    hands = []
    for i, h in enumerate(models):
        qo = h.q_open.numpy().astype(np.float64)
        T = np.asarray(T_world_wrist, dtype=np.float64) if i == hand_index else np.eye(4)
        hands.append(HandGrasp(h.name, T, T, T, qo, qo, qo))
    record = GraspRecord("close", np.asarray(T_world_object, dtype=np.float64), tuple(hands))
    scene.reset(record)
    d, idx = scene.data, scene._index[hand_index]
    o, od = scene.object_qpos, scene.object_dof
    obj7 = d.qpos[o : o + 7].copy()
    wrist7 = [pose7(h.T_world_wrist_grasp) for h in hands]
    steps = max(1, round(close_s / scene.model.opt.timestep))
    for i in range(steps):
        t = min(1.0, 2.0 * (i + 1) / steps)  # ramp over the first half, then let it stall
        q = [h.q_open.numpy() for h in models]
        q[hand_index] = (1 - t) * q_open + t * q_target
        scene.set_targets(wrist7, q)
        scene.step()
        d.qpos[o : o + 7] = obj7  # the object is held still
        d.qvel[od : od + 6] = 0.0
    q_stall = np.clip(np.array(d.qpos[idx.qpos]), lo, hi)
    # kinematic bisection on s in [0, 1] along q_open -> q_stall, hand at the wrist pose
    import mujoco

    def penetration(s: float) -> float:
        d.qpos[idx.root_qpos : idx.root_qpos + 7] = wrist7[hand_index]
        d.qpos[idx.qpos] = q_open + s * (q_stall - q_open)
        d.qpos[o : o + 7] = obj7
        mujoco.mj_forward(scene.model, d)
        return scene.hand_object_penetration()

    limit = penetration(0.0) + max_penetration_m  # the open hand's own overlap is not the fingers'
    if penetration(1.0) <= limit:
        return np.asarray(q_stall, dtype=np.float64)
    a, b = 0.0, 1.0
    for _ in range(bisection_steps):
        mid = 0.5 * (a + b)
        if penetration(mid) <= limit:
            a = mid
        else:
            b = mid
    return np.asarray(q_open + a * (q_stall - q_open))
