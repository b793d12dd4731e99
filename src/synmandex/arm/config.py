"""Settings of the arm stage: scene layout, GeoRT-IK, trajectories and MuJoCo rollouts.

One nested frozen config, :class:`ArmConfig` (STYLE.md point 7); ``docs/arm.md`` explains
every default. :func:`default_layout` returns the built-in layouts by name.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError, check_choice

LAYOUT_NAMES = ("bimanual", "right", "left")
#: Directions a pre-grasp can be backed off along (:class:`RolloutConfig` ``approaches``).
APPROACH_DIRECTIONS = ("palm", "up", "palm+up")


@dataclasses.dataclass(frozen=True)
class ArmPlacement(Config):
    """One UR5e standing on the table top, carrying ``hand`` on its flange.

    ``base_xy`` is the base's position on the table (m); ``base_yaw`` turns DH frame 0 about
    world z. The default yaw pi aligns Universal Robots' REP-103 ``base_link`` (x forward,
    towards the object) with world x; the arm at joint angles 0 then stretches towards +x.
    ``q_home`` is the arm's start and retreat configuration (rad).
    """

    hand: Literal["xhand_right", "xhand_left"] = "xhand_right"
    base_xy: tuple[float, float] = (0.0, -0.45)
    base_yaw: float = math.pi
    q_home: tuple[float, float, float, float, float, float] = (0.0, -2.0, 1.9, -1.47, -1.5708, 0.0)

    def __post_init__(self) -> None:
        if len(self.base_xy) != 2 or not all(math.isfinite(v) for v in self.base_xy):
            raise ConfigError(f"base_xy must be 2 finite numbers, got base_xy={self.base_xy!r}")
        if len(self.q_home) != 6 or not all(math.isfinite(v) for v in self.q_home):
            raise ConfigError(f"q_home must be 6 finite numbers, got q_home={self.q_home!r}")

    @property
    def side(self) -> str:
        """``"right"`` or ``"left"``, from the hand's name."""
        return "left" if self.hand.endswith("left") else "right"


@dataclasses.dataclass(frozen=True)
class LayoutConfig(Config):
    """The tabletop scene: table, arms and where objects go.

    The table is a box whose top is at ``table_height`` (m), spanning ``table_x`` and
    ``table_y`` (world x and y ranges). Objects rest on it near ``object_xy``.
    """

    name: str = "bimanual"
    table_height: float = 0.714
    table_x: tuple[float, float] = (-0.3, 1.1)
    table_y: tuple[float, float] = (-0.9, 0.9)
    object_xy: tuple[float, float] = (0.55, 0.0)
    arms: tuple[ArmPlacement, ...] = (
        ArmPlacement("xhand_left", (0.0, 0.45)),
        ArmPlacement("xhand_right", (0.0, -0.45)),
    )

    def __post_init__(self) -> None:
        require_in_range("table_height", self.table_height, 0.0, 3.0)
        if not 1 <= len(self.arms) <= 2:
            raise ConfigError(f"a layout needs 1 or 2 arms, got {len(self.arms)}")
        hands = [a.hand for a in self.arms]
        if len(set(hands)) != len(hands):
            raise ConfigError(f"the arms of a layout must carry different hands, got {hands}")
        for lo_hi, key in ((self.table_x, "table_x"), (self.table_y, "table_y")):
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
                raise ConfigError(f"{key} must be (low, high) with low < high, got {key}={lo_hi!r}")
        for a in self.arms:
            if not (self.table_x[0] <= a.base_xy[0] <= self.table_x[1]) or not (
                self.table_y[0] <= a.base_xy[1] <= self.table_y[1]
            ):
                raise ConfigError(
                    f"arm base {a.base_xy} must stand on the table {self.table_x} x {self.table_y}"
                )

    @property
    def hand_names(self) -> tuple[str, ...]:
        """The hands of the arms, in arm order."""
        return tuple(a.hand for a in self.arms)


def default_layout(name: str) -> LayoutConfig:
    """The built-in layouts: ``bimanual`` (left arm at y = +0.45, right at -0.45), ``right``
    and ``left`` (one arm at its bimanual place)."""
    check_choice("layout", name, LAYOUT_NAMES)
    both = LayoutConfig()
    if name == "bimanual":
        return both
    return dataclasses.replace(both, name=name, arms=tuple(a for a in both.arms if a.side == name))


@dataclasses.dataclass(frozen=True)
class IKConfig(Config):
    """GeoRT-IK (paper eqs. geort_ik, ik_keypoint, app_ik_pose), solved by damped Gauss-Newton.

    Objective per arm: ``|p - p*|^2 + lambda_rot |log(R* R^T)|^2 + lambda_kpt sum_i |x_i - y_i*|^2
    + lambda_coll sum relu(margin - d)^2 + lambda_reg |q - q_home|^2 + lambda_hand |dtheta|^2``,
    over the 6 arm joints and (mode ``geort``) hand-joint offsets ``|dtheta| <= hand_delta_max``
    from the grasp's joints; mode ``wrist`` fixes the hand joints and drops the keypoint term.
    ``margin`` is ``collision_margin`` for the arm's capsules (table and object) and
    ``hand_table_margin`` for the hand's capsules against the table: the grasp fixes how close
    the hand comes to the table (a pinch of a thin object puts the fingertips a millimetre
    above it), and a larger hand margin would make IK miss the wrist target to keep it.
    Seeds: the closed-form branches of the wrist target plus ``random_seeds`` uniform draws.
    A problem stops early once its step (after projection onto the joint limits) is below
    ``step_tol`` (rad) in every joint; the seeds of a candidate that cost more than
    ``seed_prune_ratio`` times its best converged valid seed stop as well (``math.inf``: never).
    With two arms and ``arm_arm_objective``, a seed pair that is valid but for the arms
    overlapping is solved again on both objectives plus ``lambda_coll sum relu(arm_arm_margin
    - d_ij)^2`` over the arms' capsule pairs (``docs/arm.md``, GeoRT-IK step 5).

    ``kernels = "auto"`` evaluates the residuals and normal equations of float64 CPU states in
    the fused numba kernels of :mod:`synmandex.arm.fused` (the same values to float rounding);
    ``"torch"`` always uses the torch path (the reference, any device).

    Rejection: wrist error above ``max_wrist_pos_m`` / ``max_wrist_rot_deg``, mean keypoint
    error above ``max_keypoint_m``, a clearance below ``-max_penetration_m`` (table, object,
    other arm) or joints beyond their limits by more than ``max_limit_slack``.
    """

    mode: Literal["geort", "wrist"] = "geort"
    random_seeds: int = 2
    analytic_seeds: bool = True
    iterations: int = 20
    damping: float = 1e-3
    lambda_rot: float = 0.1
    lambda_kpt: float = 1.0
    lambda_coll: float = 100.0
    lambda_reg: float = 1e-6
    lambda_hand: float = 1e-3
    hand_delta_max: float = 0.15
    collision_margin: float = 0.01
    hand_table_margin: float = 0.0
    max_wrist_pos_m: float = 0.005
    max_wrist_rot_deg: float = 2.0
    max_keypoint_m: float = 0.01
    max_penetration_m: float = 0.002
    max_limit_slack: float = 1e-6
    step_tol: float = 1e-6
    seed_prune_ratio: float = 3.0
    arm_arm_objective: bool = True
    arm_arm_margin: float = 0.0
    kernels: Literal["auto", "torch"] = "auto"

    def __post_init__(self) -> None:
        check_choice("mode", self.mode, ("geort", "wrist"))
        check_choice("kernels", self.kernels, ("auto", "torch"))
        if not (isinstance(self.random_seeds, int) and self.random_seeds >= 0):
            raise ConfigError(f"random_seeds must be an integer >= 0, got random_seeds={self.random_seeds!r}")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ConfigError(f"iterations must be an integer >= 1, got iterations={self.iterations!r}")
        if not self.seed_prune_ratio > 1.0:
            raise ConfigError(
                f"seed_prune_ratio must exceed 1 (math.inf: never prune), got "
                f"seed_prune_ratio={self.seed_prune_ratio!r}"
            )
        for name in ("damping", "step_tol", "max_wrist_pos_m", "max_wrist_rot_deg", "max_keypoint_m"):
            require_positive(name, getattr(self, name))
        for name in (
            "lambda_rot",
            "lambda_kpt",
            "lambda_coll",
            "lambda_reg",
            "lambda_hand",
            "hand_delta_max",
            "collision_margin",
            "hand_table_margin",
            "max_penetration_m",
            "max_limit_slack",
            "arm_arm_margin",
        ):
            require_non_negative(name, getattr(self, name))


@dataclasses.dataclass(frozen=True)
class RolloutConfig(Config):
    """Grasp-and-lift trajectories and their MuJoCo execution.

    Phases (seconds of simulated time): ``approach`` from the pre-grasp (wrist backed off
    ``pregrasp_backoff_m`` against the palm normal, fingers at the open pose) to the grasp
    wrist pose; where that pre-grasp or its approach path is blocked (the table, the object,
    the other arm) the next of ``approaches`` is tried: ``(direction, fraction)`` moves the
    pre-grasp ``fraction * pregrasp_backoff_m`` back along ``"palm"`` (the palm normal),
    ``"up"`` (world z) or ``"palm+up"`` (their normalised sum), and the first that is
    reachable and clear wins (the approach path keeps the arm and hand capsules at least
    ``approach_clearance_m`` above the table, or no lower than the grasp itself where that
    is lower: the simulation labels any table contact during the approach); ``close``
    to the grasp joints; ``squeeze`` ``squeeze_rad`` further along the hand's closing
    direction; ``lift`` the wrists up by ``lift_height_m``; ``hold`` still.
    Paths between configurations are joint-space lines, collision-checked at
    ``path_checks`` points. The lift succeeds when the object's height rises more than
    ``lift_threshold_m`` at some step of the lift or hold phases and is still more than
    that above its start at the end, touching a hand (paper eq. lift).
    Arm joints are PD position servos (``arm_kp`` N m/rad, ``arm_kv`` N m s/rad, gravity
    compensated); hand joints use the hands' MuJoCo export gains scaled by ``hand_gain``.
    ``exclude_apart_pairs`` leaves out of collision detection the hand link pairs that never
    touch over the joint ranges (:func:`~synmandex.arm.exclusions.apart_link_pairs`; the
    same trajectories, less collision work).
    ``arm_clearance_m`` (two arms; ``None``: off): the approach and lift paths keep each
    arm's links (beyond the shoulder) at least this far from the other arm and from the other
    arm's hand, fingers included, with the joints moving as the rollout moves them; without it
    the arms may overlap by the IK's ``max_penetration_m`` and only the palms count, while the
    simulation labels any arm touch ``arm_collision``.
    """

    pregrasp_backoff_m: float = 0.1
    approaches: tuple[tuple[str, float], ...] = (
        ("palm", 1.0),
        ("palm+up", 1.0),
        ("up", 1.0),
        ("palm", 0.5),
        ("palm+up", 0.5),
        ("up", 0.5),
        ("palm", 0.25),
    )
    approach_s: float = 0.4
    close_s: float = 0.3
    squeeze_s: float = 0.2
    lift_s: float = 0.8
    hold_s: float = 0.3
    squeeze_rad: float = 0.25
    lift_height_m: float = 0.15
    lift_threshold_m: float = 0.1
    path_checks: int = 8
    approach_clearance_m: float = 0.0
    approach_object_clearance_m: float | None = None
    approach_preshape: bool = False
    arm_clearance_m: float | None = None
    timestep: float = 0.004
    control_every: int = 5
    arm_kp: float = 3000.0
    arm_kv: float = 150.0
    hand_gain: float = 2.0
    object_mass_kg: float = 0.1
    friction: float = 1.0
    exclude_apart_pairs: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.approach_preshape, bool):
            raise ConfigError(f"approach_preshape must be a bool, got {self.approach_preshape!r}")
        if not isinstance(self.exclude_apart_pairs, bool):
            raise ConfigError(f"exclude_apart_pairs must be a bool, got {self.exclude_apart_pairs!r}")
        for name in (
            "pregrasp_backoff_m",
            "approach_s",
            "close_s",
            "lift_s",
            "lift_height_m",
            "lift_threshold_m",
            "arm_kp",
            "hand_gain",
            "object_mass_kg",
            "friction",
        ):
            require_positive(name, getattr(self, name))
        if not self.approaches:
            raise ConfigError("approaches needs at least one (direction, fraction) pair")
        for a in self.approaches:
            if len(a) != 2 or a[0] not in APPROACH_DIRECTIONS or not 0.0 < float(a[1]) <= 2.0:
                raise ConfigError(
                    f"approaches must be (direction, fraction) pairs with direction in "
                    f"{APPROACH_DIRECTIONS} and 0 < fraction <= 2, got {a!r}"
                )
        for name in ("squeeze_s", "hold_s", "squeeze_rad", "arm_kv", "approach_clearance_m"):
            require_non_negative(name, getattr(self, name))
        if self.approach_object_clearance_m is not None:
            require_non_negative("approach_object_clearance_m", self.approach_object_clearance_m)
        if self.arm_clearance_m is not None:
            require_non_negative("arm_clearance_m", self.arm_clearance_m)
        require_in_range("timestep", self.timestep, 1e-4, 0.02)
        if not (isinstance(self.control_every, int) and self.control_every >= 1):
            raise ConfigError(
                f"control_every must be an integer >= 1, got control_every={self.control_every!r}"
            )
        if not (isinstance(self.path_checks, int) and self.path_checks >= 2):
            raise ConfigError(f"path_checks must be an integer >= 2, got path_checks={self.path_checks!r}")
        if self.lift_height_m <= self.lift_threshold_m:
            raise ConfigError(
                f"lift_height_m must exceed lift_threshold_m, got lift_height_m={self.lift_height_m!r}, "
                f"lift_threshold_m={self.lift_threshold_m!r}"
            )


@dataclasses.dataclass(frozen=True)
class ArmConfig(Config):
    """All settings of the arm stage."""

    layout: LayoutConfig = dataclasses.field(default_factory=LayoutConfig)
    ik: IKConfig = dataclasses.field(default_factory=IKConfig)
    rollout: RolloutConfig = dataclasses.field(default_factory=RolloutConfig)
