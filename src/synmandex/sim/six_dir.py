"""Six-direction disturbance test of a floating-hand grasp (gravity off).

1. Reset to the pre-grasp; reject a pre-grasp that already penetrates the object by more
   than ``max_pregrasp_penetration_m`` (or, when ``max_pregrasp_self_penetration_m`` is set,
   whose links penetrate each other by more than that).
2. Pre-grasp -> grasp over ``close_s``, grasp -> squeeze over ``squeeze_s``.
3. From the squeezed state each time (restored exactly), apply ``m * accel`` to the object
   along +x, -x, +y, -y, +z, -z (world) for ``disturb_s``, or until the object has come to
   rest under the load (after at least ``settle_min_s``, linear speed below
   ``settle_speed_m_s`` and angular speed below ``settle_angular_speed``): a grasp at rest
   under a constant load is in equilibrium and stays there (``settle_speed_m_s = 0`` always
   runs the full ``disturb_s``).

The object must stay within ``max_displacement_m`` and ``max_rotation_deg`` of its initial
pose (the record's ``T_world_object``) while the hand closes and squeezes, and within the same
bounds of its squeezed pose under each disturbance; the first phase or direction that leaves
the bounds is the verdict's ``failed_phase`` and ends the test.

Variants (:class:`~synmandex.sim.config.SixDirConfig`): ``reference="initial"`` measures the
disturbance checks from the initial pose instead of the squeezed one; ``check_closing=False``
checks nothing while closing and squeezing; ``disturb_check_every`` spaces the checks under
a load; ``force_mass="nominal"`` scales the force by the configured mass rather than the
simulated body's (the ``dexgraspbench`` preset uses all four).
"""

from __future__ import annotations

import numpy as np

from synmandex.sim.config import SimConfig
from synmandex.sim.protocol import (
    PhaseResult,
    PoseTracker,
    Verdict,
    approach_and_squeeze,
    never_stop,
    verdict_from_phases,
)
from synmandex.sim.record import GraspRecord
from synmandex.sim.scene import Scene, pose7

#: Disturbance directions, world frame, in the order they are applied.
DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("+x", (1.0, 0.0, 0.0)),
    ("-x", (-1.0, 0.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)),
    ("-y", (0.0, -1.0, 0.0)),
    ("+z", (0.0, 0.0, 1.0)),
    ("-z", (0.0, 0.0, -1.0)),
)


def run_six_dir(scene: Scene, record: GraspRecord, config: SimConfig) -> Verdict:
    """Run the six-direction test on ``record`` in ``scene`` (a gravity-free scene)."""
    c = config.six_dir
    scene.reset(record)
    tracker = PoseTracker(scene, pose7(record.T_world_object))

    def out_of_bounds(t: PoseTracker) -> bool:
        return t.max_disp >= c.max_displacement_m or t.max_rot >= c.max_rotation_deg

    phases = approach_and_squeeze(
        scene, record, tracker, c.close_s, c.squeeze_s, config, c.check_every,
        out_of_bounds if c.check_closing else never_stop,
    )  # fmt: skip
    if not phases[-1].passed:
        return verdict_from_phases("six-dir", phases, record.source)
    squeezed = scene.get_state()
    tracker_ref = scene.object_pose7() if c.reference == "squeezed" else pose7(record.T_world_object)
    mass = scene.object_mass if c.force_mass == "simulated" else scene.object_nominal_mass
    force = mass * c.accel_m_s2
    steps = max(1, round(c.disturb_s / config.solver.timestep))
    min_steps = round(c.settle_min_s / config.solver.timestep)
    every = c.check_every if c.disturb_check_every is None else c.disturb_check_every
    for name, direction in DIRECTIONS:
        scene.set_state(squeezed)
        scene.set_object_force(force * np.asarray(direction))
        tracker = PoseTracker(scene, tracker_ref)
        if c.reference == "squeezed":
            tracker.update()  # zero: the squeezed state is the reference
        ok = not out_of_bounds(tracker)
        done = 0
        while ok and done < steps:
            n = min(every, steps - done)
            scene.step(n)
            done += n
            tracker.update()
            ok = not out_of_bounds(tracker)
            if ok and done >= min_steps and c.settle_speed_m_s > 0:
                lin, ang = scene.object_speed()
                if lin < c.settle_speed_m_s and ang < c.settle_angular_speed:
                    break  # at rest under the load: an equilibrium, it stays
        phases.append(PhaseResult(name, tracker.max_disp, tracker.max_rot, ok))
        if not ok:
            break
    scene.set_object_force(np.zeros(3))
    return verdict_from_phases("six-dir", phases, record.source)
