"""Settings of the floating-hand validation: solver, derived configurations, protocols.

One nested frozen config, :class:`SimConfig`; ``docs/sim.md`` explains every default.
:meth:`SimConfig.preset` gives the named protocols of :data:`PRESETS`: ``synmandex`` (the
defaults) and ``dexgraspbench`` (DexGraspBench's published force-closure test, docs/sim.md
"Presets" gives the source of every value).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError, check_choice

#: The named validation protocols of :meth:`SimConfig.preset`.
PRESETS: tuple[str, ...] = ("synmandex", "dexgraspbench")


@dataclasses.dataclass(frozen=True)
class SolverConfig(Config):
    """MuJoCo ``<option>`` and contact settings of every validation scene.

    Defaults: timestep 4 ms with the ``implicitfast`` integrator (stable with the stiff
    position servos and the mocap weld at this step), elliptic friction cones with
    ``impratio`` 10 (less creep under a sustained load than pyramidal cones), Coulomb
    friction 1.0 with small torsional and rolling terms on every hand and object geom,
    ``condim`` 4, 50 solver iterations and no noslip pass (``noslip_iterations`` > 0 removes
    the remaining creep at a cost; see docs/sim.md for the measured effect).
    """

    timestep: float = 0.004
    integrator: Literal["Euler", "implicitfast", "implicit", "RK4"] = "implicitfast"
    cone: Literal["pyramidal", "elliptic"] = "elliptic"
    impratio: float = 10.0
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: Literal[1, 3, 4, 6] = 4
    iterations: int = 50
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        require_in_range("timestep", self.timestep, 1e-4, 0.02)
        require_positive("impratio", self.impratio)
        if len(self.friction) != 3 or any(f < 0 for f in self.friction):
            raise ConfigError(f"friction must be 3 numbers >= 0, got friction={self.friction!r}")
        require_positive("friction[0]", self.friction[0])
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ConfigError(f"iterations must be an integer >= 1, got iterations={self.iterations!r}")
        if not (isinstance(self.noslip_iterations, int) and self.noslip_iterations >= 0):
            raise ConfigError(
                f"noslip_iterations must be an integer >= 0, got noslip_iterations={self.noslip_iterations!r}"
            )


@dataclasses.dataclass(frozen=True)
class DeriveConfig(Config):
    """How pre-grasp and squeeze configurations are derived from an optimised grasp.

    ``method = "palm"`` (records without contacts, e.g. ``sim validate`` of optimiser runs):
    pre-grasp with the wrist backed off by ``pregrasp_backoff_m`` against the palm normal and
    the joints moved ``pregrasp_open_fraction`` of the way from the grasp towards the hand's
    open pose ``q_open``; squeeze with the joint targets moved ``squeeze_rad`` past the grasp
    along the hand's closing direction (scaled so its largest component is 1), clamped to
    the joint limits; the wrist stays at the grasp pose.

    ``method = "contact"`` (``generate``, which knows each grasp's contacts;
    :mod:`synmandex.sim.derive`): the pre-grasp joints move every contact
    ``contact_clearance_m`` away from the object along its normal and the squeeze joints
    press it ``contact_squeeze_m`` into the object (damped least squares on the contact
    Jacobians, damping ``contact_damping`` m^2); the wrist backs off ``contact_backoff_m``
    along the palm normal. A hand with no contact on a moving link uses the palm rule.

    ``squeeze_rule`` (with ``method = "contact"``): ``"depth"`` presses every contact
    ``contact_squeeze_m`` as above; ``"balanced"`` sets the squeeze targets so that the
    servos press contact forces that hold the object in equilibrium (friction cones of
    ``balanced_mu``, the hands of a grasp together), the most loaded joint's target
    ``balanced_peak_rad`` past the grasp (:func:`synmandex.sim.derive.torque_squeeze`; the
    caller computes the forces, as ``generate`` does). A grasp with no balanced forces keeps
    the depth rule.

    ``pregrasp_overlap_tol_m`` (with ``method = "contact"``, in ``generate``): the arms
    approach with the contact rule's pre-grasp joints pulled back towards the grasp until no
    link pair (within a hand, or between two hands) overlaps more than at the grasp plus
    this and no link dips towards the table (:func:`synmandex.pipeline.funnel.arm_pregrasps`);
    ``None`` keeps them as derived. The floating check always uses them as derived.
    """

    pregrasp_backoff_m: float = 0.03
    pregrasp_open_fraction: float = 1.0
    squeeze_rad: float = 0.2
    method: Literal["palm", "contact"] = "palm"
    contact_clearance_m: float = 0.015
    contact_squeeze_m: float = 0.02
    contact_backoff_m: float = 0.01
    contact_damping: float = 1e-4
    squeeze_rule: Literal["depth", "balanced"] = "depth"
    balanced_peak_rad: float = 0.25
    balanced_mu: float = 0.5
    pregrasp_overlap_tol_m: float | None = 0.001
    pregrasp_wrist_damping: float | None = None

    def __post_init__(self) -> None:
        require_non_negative("pregrasp_backoff_m", self.pregrasp_backoff_m)
        if self.pregrasp_wrist_damping is not None:
            require_positive("pregrasp_wrist_damping", self.pregrasp_wrist_damping)
        if self.pregrasp_overlap_tol_m is not None:
            require_non_negative("pregrasp_overlap_tol_m", self.pregrasp_overlap_tol_m)
        _require_literal("squeeze_rule", self.squeeze_rule, ("depth", "balanced"))
        require_positive("balanced_peak_rad", self.balanced_peak_rad)
        require_non_negative("balanced_mu", self.balanced_mu)
        require_in_range("pregrasp_open_fraction", self.pregrasp_open_fraction, 0.0, 1.0)
        require_non_negative("squeeze_rad", self.squeeze_rad)
        if self.method not in ("palm", "contact"):
            raise ConfigError(f"method must be one of ['palm', 'contact'], got method={self.method!r}")
        for name in ("contact_clearance_m", "contact_squeeze_m", "contact_backoff_m"):
            require_non_negative(name, getattr(self, name))
        require_positive("contact_damping", self.contact_damping)


@dataclasses.dataclass(frozen=True)
class SixDirConfig(Config):
    """The six-direction disturbance test (gravity off).

    Pre-grasp -> grasp over ``close_s``, grasp -> squeeze over ``squeeze_s`` (linear in the
    wrist pose and the joint targets), then, from the squeezed state each time, an external
    force of ``accel_m_s2`` times the object's mass on the object along +x, -x, +y, -y, +z,
    -z (world) for ``disturb_s``. Pass when the object stays within ``max_displacement_m``
    and ``max_rotation_deg`` of its initial pose while closing and squeezing, and of its
    squeezed pose under every disturbance (checked every ``check_every`` steps; the targets
    of the ramps are updated at the same rate). A direction ends early once the object is
    at rest under the load: after ``settle_min_s``, linear speed below ``settle_speed_m_s``
    (m/s) and angular speed below ``settle_angular_speed`` (rad/s); 0 disables it.

    The remaining fields select the protocol variant (the defaults are the one above):

    - ``reference``: the pose the disturbance checks measure from: ``"squeezed"`` (the
      object's pose after squeezing) or ``"initial"`` (the record's ``T_world_object``, so
      that motion while closing counts too, as DexGraspBench measures it).
    - ``check_closing``: check the bounds while closing and squeezing (every
      ``check_every`` steps); ``False`` only reports those phases' figures.
    - ``disturb_check_every``: steps between checks under a load (``None``: ``check_every``).
    - ``force_mass``: the mass the force is scaled by: ``"simulated"`` (the object body's
      mass in the scene) or ``"nominal"`` (the configured mass, ``object_mass_kg`` or
      density x prepared volume, even where the body's mass comes from its convex parts).
    """

    close_s: float = 0.2
    squeeze_s: float = 0.2
    disturb_s: float = 0.5
    accel_m_s2: float = 9.81
    max_displacement_m: float = 0.05
    max_rotation_deg: float = 15.0
    check_every: int = 5
    settle_min_s: float = 0.1
    settle_speed_m_s: float = 0.002
    settle_angular_speed: float = 0.02
    reference: Literal["squeezed", "initial"] = "squeezed"
    check_closing: bool = True
    disturb_check_every: int | None = None
    force_mass: Literal["simulated", "nominal"] = "simulated"

    def __post_init__(self) -> None:
        for name in ("close_s", "squeeze_s", "disturb_s", "max_displacement_m", "max_rotation_deg"):
            require_positive(name, getattr(self, name))
        require_non_negative("accel_m_s2", self.accel_m_s2)
        require_non_negative("settle_min_s", self.settle_min_s)
        require_non_negative("settle_speed_m_s", self.settle_speed_m_s)
        require_non_negative("settle_angular_speed", self.settle_angular_speed)
        _require_steps("check_every", self.check_every)
        if self.disturb_check_every is not None:
            _require_steps("disturb_check_every", self.disturb_check_every)
        _require_literal("reference", self.reference, ("squeezed", "initial"))
        _require_literal("force_mass", self.force_mass, ("simulated", "nominal"))
        if not isinstance(self.check_closing, bool):
            raise ConfigError(
                f"check_closing must be true or false, got check_closing={self.check_closing!r}"
            )


@dataclasses.dataclass(frozen=True)
class LiftConfig(Config):
    """The tabletop lift of a floating hand (gravity on, table plane at z = 0).

    The object rests on the table in the record's pose; pre-grasp -> grasp -> squeeze as in
    the six-direction test, then the wrist targets rise ``lift_m`` over ``lift_s`` and hold
    for ``hold_s``. Pass when the object rose at least ``min_rise_m`` at the end and turned
    less than ``max_rotation_deg``. The hands are gravity-compensated (``gravcomp``), as an
    arm would hold them.
    """

    close_s: float = 0.2
    squeeze_s: float = 0.2
    lift_m: float = 0.1
    lift_s: float = 0.5
    hold_s: float = 0.3
    min_rise_m: float = 0.08
    max_rotation_deg: float = 15.0
    settle_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("close_s", "squeeze_s", "lift_m", "lift_s", "min_rise_m", "max_rotation_deg"):
            require_positive(name, getattr(self, name))
        require_non_negative("hold_s", self.hold_s)
        require_non_negative("settle_s", self.settle_s)
        if self.min_rise_m > self.lift_m:
            raise ConfigError(
                "min_rise_m must not exceed lift_m, "
                f"got min_rise_m={self.min_rise_m!r}, lift_m={self.lift_m!r}"
            )


@dataclasses.dataclass(frozen=True)
class SimConfig(Config):
    """Everything the validation stage needs (SI units).

    The object's mass is ``object_mass_kg`` (default 0.1 kg, as DexGraspBench) unless
    ``object_density_kg_m3`` is given. ``object_inertia`` says how the body gets it:
    ``"prepared"`` (default) gives the body exactly that mass with the prepared
    (uniform-density) inertia scaled to it; ``"convex_parts"`` gives every convex part the
    density ``mass / prepared volume`` and lets MuJoCo compute mass, centre of mass and
    inertia from the parts, as DexGraspBench does (overlapping or bulging parts then weigh
    more than the configured mass; the configured one stays the "nominal" mass). The hands
    use the export gains ``hand_kp`` (N m/rad), ``hand_kv``, the torque limit
    ``hand_force_limit`` (N m) and the contact ``hand_solimp`` of :class:`MujocoExportConfig`.
    ``max_pregrasp_penetration_m`` rejects a pre-grasp that already cuts into the object;
    ``max_pregrasp_self_penetration_m`` (``None``: no check) one whose links already cut into
    each other (or into the other hand). ``hand_self_collision`` keeps contacts between the
    links of a hand and between two hands (on by default; off roughly halves the step time
    but lets fingers pass through each other while closing, which changes some verdicts;
    hand-object and hand-table contacts are always on).

    ``SimConfig.preset(name)`` gives a named protocol (:data:`PRESETS`).
    """

    solver: SolverConfig = dataclasses.field(default_factory=SolverConfig)
    derive: DeriveConfig = dataclasses.field(default_factory=DeriveConfig)
    six_dir: SixDirConfig = dataclasses.field(default_factory=SixDirConfig)
    lift: LiftConfig = dataclasses.field(default_factory=LiftConfig)
    object_mass_kg: float = 0.1
    object_density_kg_m3: float | None = None
    hand_kp: float = 2.0
    hand_kv: float = 0.05
    hand_force_limit: float = 1.5
    max_pregrasp_penetration_m: float = 0.01
    hand_self_collision: bool = True
    object_inertia: Literal["prepared", "convex_parts"] = "prepared"
    hand_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    max_pregrasp_self_penetration_m: float | None = None

    def __post_init__(self) -> None:
        require_positive("object_mass_kg", self.object_mass_kg)
        if self.object_density_kg_m3 is not None:
            require_positive("object_density_kg_m3", self.object_density_kg_m3)
        require_positive("hand_kp", self.hand_kp)
        require_non_negative("hand_kv", self.hand_kv)
        require_positive("hand_force_limit", self.hand_force_limit)
        require_positive("max_pregrasp_penetration_m", self.max_pregrasp_penetration_m)
        if self.max_pregrasp_self_penetration_m is not None:
            require_positive("max_pregrasp_self_penetration_m", self.max_pregrasp_self_penetration_m)
        _require_literal("object_inertia", self.object_inertia, ("prepared", "convex_parts"))
        si = self.hand_solimp
        if not (len(si) == 3 and all(0.0 < v < 1.0 for v in si[:2]) and si[0] <= si[1] and si[2] > 0):
            raise ConfigError(
                "hand_solimp must be (dmin, dmax, width) with 0 < dmin <= dmax < 1 and width > 0, "
                f"got hand_solimp={si!r}"
            )

    @classmethod
    def preset(cls, name: str) -> SimConfig:
        """The named validation protocol: ``"synmandex"`` (the defaults) or ``"dexgraspbench"``.

        ``dexgraspbench`` reproduces DexGraspBench's force-closure test (``FCMocap``, its
        ``main`` branch; the source of each value is in docs/sim.md, "Presets"): friction
        (0.6, 0.02), MuJoCo's default 100 solver iterations and 2 noslip iterations, hand
        contact solimp (0.5, 0.99, 0.0001); pre-grasp -> grasp and grasp -> squeeze over 0.4 s
        each (10 targets held 10 steps of 4 ms); per direction a force of 10 m/s^2 times the
        nominal 0.1 kg for 2 s, checked every 50 steps against the initial object pose (5 cm,
        15 degrees), no check while closing, no early end; object mass from the convex parts
        at the density that gives the prepared mesh 0.1 kg; a pre-grasp whose hand cuts into
        the object or into itself by more than 1 cm fails.

        Raises:
            UnknownNameError: ``name`` is not in :data:`PRESETS`.
        """
        check_choice("sim preset", name, PRESETS)
        if name == "synmandex":
            return cls()
        return cls(
            solver=SolverConfig(friction=(0.6, 0.02, 0.0001), iterations=100, noslip_iterations=2),
            six_dir=SixDirConfig(
                close_s=0.4,
                squeeze_s=0.4,
                disturb_s=2.0,
                accel_m_s2=10.0,
                max_displacement_m=0.05,
                max_rotation_deg=15.0,
                check_every=10,
                settle_speed_m_s=0.0,
                reference="initial",
                check_closing=False,
                disturb_check_every=50,
                force_mass="nominal",
            ),
            object_mass_kg=0.1,
            object_inertia="convex_parts",
            hand_solimp=(0.5, 0.99, 0.0001),
            max_pregrasp_penetration_m=0.01,
            max_pregrasp_self_penetration_m=0.01,
        )


def _require_steps(name: str, value: object) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        raise ConfigError(f"{name} must be an integer >= 1, got {name}={value!r}")


def _require_literal(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{name} must be one of {list(choices)}, got {name}={value!r}")
