"""Tabletop lift of a floating hand (gravity on, table plane at z = 0).

1. Reset: the object in the record's pose (resting on the table), the hands at their
   pre-grasp; let the object settle for ``settle_s`` with the hands held there. Reject a
   pre-grasp that penetrates the object by more than ``max_pregrasp_penetration_m``.
2. Pre-grasp -> grasp over ``close_s``, grasp -> squeeze over ``squeeze_s``.
3. Raise every wrist target by ``lift_m`` (world +z) over ``lift_s``, hold ``hold_s``.

Pass when the object's centre rose at least ``min_rise_m`` from its settled height and it
turned less than ``max_rotation_deg``. Phase results: ``pregrasp`` (penetration),
``grasp``/``squeeze`` (informative: motion on the table is allowed), ``lift`` with the rise
shortfall ``lift_m - rise`` as displacement.
"""

from __future__ import annotations

import numpy as np

from synmandex.sim.config import SimConfig
from synmandex.sim.protocol import (
    PhaseResult,
    PoseTracker,
    Verdict,
    approach_and_squeeze,
    interpolate_phase,
    never_stop,
    verdict_from_phases,
)
from synmandex.sim.record import GraspRecord
from synmandex.sim.scene import Scene, pose7, quat_angle_deg


def run_lift(scene: Scene, record: GraspRecord, config: SimConfig) -> Verdict:
    """Run the lift test on ``record`` in ``scene`` (a scene with a table and gravity)."""
    c = config.lift
    dt = config.solver.timestep
    scene.reset(record)
    if c.settle_s > 0:
        scene.step(max(1, round(c.settle_s / dt)))
    ref7 = scene.object_pose7()
    tracker = PoseTracker(scene, ref7)
    phases = approach_and_squeeze(scene, record, tracker, c.close_s, c.squeeze_s, config, 5, never_stop)
    if not phases[-1].passed:
        return verdict_from_phases("lift", phases, record.source)
    start7 = [pose7(h.T_world_wrist_squeeze) for h in record.hands]
    end7 = [np.concatenate([p[:3] + np.array([0.0, 0.0, c.lift_m]), p[3:]]) for p in start7]
    q = [h.q_squeeze for h in record.hands]
    tracker.reset()
    interpolate_phase(scene, start7, end7, q, q, round(c.lift_s / dt), tracker, 10, never_stop)
    if c.hold_s > 0:
        scene.step(max(1, round(c.hold_s / dt)))
    p = scene.object_pose7()
    rise = float(p[2] - ref7[2])
    rot = quat_angle_deg(p[3:], ref7[3:])
    ok = rise >= c.min_rise_m and rot < c.max_rotation_deg
    phases.append(PhaseResult("lift", max(0.0, c.lift_m - rise), rot, ok))
    return Verdict(
        ok, "lift", max(0.0, c.lift_m - rise), rot, None if ok else "lift", tuple(phases), record.source
    )
