"""Settings of ``synmandex generate``: one validated config, hashed into every entry's provenance."""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Literal

from synmandex.arm.config import ArmConfig, default_layout
from synmandex.config import Config, require_in_range, require_non_negative
from synmandex.errors import ConfigError
from synmandex.grasp.config import EnergyConfig, GraspConfig
from synmandex.retarget.solve import RetargetConfig
from synmandex.sim.config import DeriveConfig, SimConfig

MODES = ("bimanual", "right", "left")
PRIORS = ("human", "random", "retarget-only")
PAIRS = ("prior", "composed")


@dataclasses.dataclass(frozen=True)
class ProposalConfig(Config):
    """Human pre-grasp proposals from the object-conditioned prior (``prior sample``).

    ``checkpoint`` ``None`` is the shipped prior; ``ddim_steps`` and ``project_steps`` are
    those of ``synmandex prior sample``. A single-hand mode keeps the rows of its side and
    draws again (at most ``max_draws`` times) until it has ``oversample x seeds`` of them
    and, with ``oversample > 1``, until ``seeds`` of them clear the table margin.

    Scene-aware selection: the prior draws ``oversample`` times ``seeds`` proposals and the
    ``seeds`` best for the resting object and the arms are kept
    (:func:`~synmandex.pipeline.scene.scene_scores`): every keypoint ``table_margin_m``
    above the table, the forearm not pointing into it, the arms able to reach the wrists at
    the best object heading. ``oversample = 1`` keeps the prior's first ``seeds`` as drawn.

    Before force-closure optimisation every retargeted pre-grasp hand moves along its palm
    normal until it is ``approach_gap_m`` from the object, by at most ``approach_max_m``
    (0 disables; :func:`~synmandex.grasp.state.approach_until_near`): a pre-grasp stops short
    of contact, and the optimiser's seed regulariser would otherwise hold it there.

    Two-hand pairs (``mode = "bimanual"``): ``pairs = "prior"`` samples the prior's own pairs
    (it learned them from 34 training pairs); ``"composed"`` pairs ``oversample x seeds``
    single right-hand samples with as many left hands mirrored from right-hand samples on the
    mirrored object, by scene score (:mod:`synmandex.pipeline.pairs`).
    """

    checkpoint: str | None = None
    ddim_steps: int = 20
    project_steps: int = 40
    max_draws: int = 4
    oversample: int = 4
    table_margin_m: float = 0.015
    approach_gap_m: float = 0.01
    approach_max_m: float = 0.08
    pairs: Literal["prior", "composed"] = "composed"

    def __post_init__(self) -> None:
        require_in_range("table_margin_m", self.table_margin_m, 0.0, 0.2)
        if self.pairs not in PAIRS:
            raise ConfigError(f"pairs must be one of {PAIRS}, got {self.pairs!r}")
        for name in ("ddim_steps", "max_draws", "oversample"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        require_non_negative("approach_gap_m", self.approach_gap_m)
        require_non_negative("approach_max_m", self.approach_max_m)
        if not (isinstance(self.project_steps, int) and self.project_steps >= 0):
            raise ConfigError(f"project_steps must be an integer >= 0, got {self.project_steps!r}")


@dataclasses.dataclass(frozen=True)
class GenerateConfig(Config):
    """One generation run (paper Algorithm 1).

    Per object: ``seeds`` proposals from ``prior`` (``human``: the diffusion prior, retargeted
    with GeoRT; ``random``: the optimisation-only initialiser; ``retarget-only``: human
    proposals retargeted and closed to contact, without force-closure optimisation), grounding
    by the force-closure optimiser with the table plane of the layout (``table``), the grasp
    gates (penetration, contact, FC), the floating-hand six-direction validation
    (``stable``), arm IK and the 36-DoF lift rollout. Before IK each candidate's object
    heading on the table is the best of ``placement_yaws`` headings for the arms (1: keep
    the object's default heading); a candidate whose arm plan fails at it (unreachable,
    approach or arm collision) is planned again at the next ``heading_retries`` best
    headings, and the first that plans cleanly is kept. The default grasp settings keep the
    palm and the proximal phalanges ``table_margin_m`` = 12 mm above the table, beyond the
    arm IK's 10 mm collision margin for the arm, and the fingertip-carrying distal phalanges
    ``table_margin_tip_m`` = 1 mm, so that fingertips can pinch the sides of thin and low
    objects (a phone, a hammer or a flute lying flat), with the table term ten times the grasp
    stage's default weight (``w_table`` 3000: at 300 the optimiser traded fingers 6-16 mm
    through the table for force closure, which the penetration gate now rejects); the IK keeps
    no extra margin for the hand (``IKConfig.hand_table_margin``), so it does not trade wrist
    accuracy for the
    clearance the grasp chose. The floating-hand check
    approaches and squeezes with configurations derived from each grasp's contacts
    (``sim.derive.method = "contact"``, :mod:`synmandex.sim.derive`); with ``arm_pregrasp``
    ``"contact"`` (default) the arms approach with those pre-grasp joints too, ``"open"`` with
    the hands open, ``"auto"`` contact for two hands and open for one, the one hand falling
    back to the contact-derived joints where the open hand's approach is not clear (its
    fingers would reach into the table at the grasp's wrist pose). Measured on the 25-class
    subset, 16 candidates each, one hand: ``"contact"`` and ``"auto"`` both admit 193 of 400
    (human prior), but ``"contact"`` leaves 2 classes with none instead of 4
    (docs/generate.md). ``arm_approach`` ``"preshaped"`` (default): the hands start each
    approach open and close to those joints on the way (``RolloutConfig.approach_preshape``;
    a finger held curled round the object's far side from 10 cm back sweeps through it and
    knocks it before the grasp), their capsules no closer to the object on the way than where
    the approach ends (``approach_object_clearance_m`` = 0); where no direction allows that,
    the approach with the joints held is planned as before. ``"held"``: the joints held
    throughout, only the arms' capsules checked against the object. Measured on the 25-class
    subset, 16 candidates each, human prior: one hand 193 -> 215 admitted, two hands
    242 -> 246, admitted demonstrations knocked on the approach 35 -> 6 and 79 -> 56
    (docs/generate.md). With two arms the approach and lift paths also keep each arm off the
    other arm and the other hand, fingers included (``RolloutConfig.arm_clearance_m`` = 0; the
    IK's arm-arm check sees the palms only and allows 2 mm of overlap, the simulation labels
    any arm touch ``arm_collision``; docs/generate.md). It sets the default arm set-up
    (``arm`` unset); a given ``arm`` is used as it is.
    With ``arm_mounts`` the grasp optimiser also keeps the arm links that move with each
    wrist (:meth:`~synmandex.arm.robot.ArmHand.mount_capsules`) out of the object, above the
    table and clear of the other hand, so that two arms fit beside each other (docs/generate.md).
    ``hand`` is a hand family: the run uses
    ``{hand}_right`` and/or ``{hand}_left`` as ``mode`` asks. ``seed`` and the object's name
    give every random draw (:func:`object_seed`), so an object's entry does not depend on
    which other objects run or in which order.
    """

    mode: Literal["bimanual", "right", "left"] = "bimanual"
    hand: str = "xhand"
    prior: Literal["human", "random", "retarget-only"] = "human"
    seeds: int = 240
    seed: int = 0
    table: bool = True
    placement_yaws: int = 12
    heading_retries: int = 5
    arm_pregrasp: Literal["auto", "contact", "open"] = "contact"
    arm_squeeze: Literal["derived", "closing"] = "derived"
    arm_approach: Literal["preshaped", "held"] = "preshaped"
    arm_mounts: bool = True
    proposals: ProposalConfig = dataclasses.field(default_factory=ProposalConfig)
    retarget: RetargetConfig = dataclasses.field(default_factory=RetargetConfig)
    grasp: GraspConfig = dataclasses.field(
        default_factory=lambda: GraspConfig(
            energy=EnergyConfig(table_margin_m=0.012, table_margin_tip_m=0.001, w_table=3000.0)
        )
    )
    sim: SimConfig = dataclasses.field(
        default_factory=lambda: SimConfig(
            derive=DeriveConfig(
                method="contact", squeeze_rule="balanced", balanced_peak_rad=0.6, pregrasp_wrist_damping=0.1
            )
        )
    )
    arm: ArmConfig | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.prior not in PRIORS:
            raise ConfigError(f"prior must be one of {PRIORS}, got {self.prior!r}")
        if self.arm_approach not in ("preshaped", "held"):
            raise ConfigError(f"arm_approach must be 'preshaped' or 'held', got {self.arm_approach!r}")
        if not isinstance(self.arm_mounts, bool):
            raise ConfigError(f"arm_mounts must be a bool, got {self.arm_mounts!r}")
        if self.arm_pregrasp not in ("auto", "contact", "open"):
            raise ConfigError(f"arm_pregrasp must be 'auto', 'contact' or 'open', got {self.arm_pregrasp!r}")
        if self.arm_squeeze not in ("derived", "closing"):
            raise ConfigError(f"arm_squeeze must be 'derived' or 'closing', got {self.arm_squeeze!r}")
        if not (isinstance(self.heading_retries, int) and self.heading_retries >= 0):
            raise ConfigError(f"heading_retries must be an integer >= 0, got {self.heading_retries!r}")
        if not (isinstance(self.placement_yaws, int) and self.placement_yaws >= 1):
            raise ConfigError(f"placement_yaws must be an integer >= 1, got {self.placement_yaws!r}")
        if not (isinstance(self.seeds, int) and self.seeds >= 1):
            raise ConfigError(f"seeds must be an integer >= 1, got {self.seeds!r}")
        if self.arm is not None and self.arm.layout.name != self.mode:
            raise ConfigError(
                f"arm.layout is {self.arm.layout.name!r} but mode is {self.mode!r}; leave arm unset "
                "for the mode's default layout"
            )

    @property
    def hand_names(self) -> tuple[str, ...]:
        """The run's hands, in the order of every ``(.., H, ..)`` axis: right first."""
        sides = ("right", "left") if self.mode == "bimanual" else (self.mode,)
        return tuple(f"{self.hand}_{s}" for s in sides)

    @property
    def arm_config(self) -> ArmConfig:
        """``arm``, or the arm defaults with the mode's built-in layout and the approach
        ``arm_approach`` asks for."""
        if self.arm is not None:
            return self.arm
        cfg = ArmConfig(layout=default_layout(self.mode))
        pre = self.arm_approach == "preshaped"
        rollout = dataclasses.replace(
            cfg.rollout,
            approach_preshape=pre,
            approach_object_clearance_m=0.0 if pre else None,
            arm_clearance_m=0.0,
        )
        return dataclasses.replace(cfg, rollout=rollout)

    def config_hash(self) -> str:
        """16 hex digits of the SHA-256 of the canonical JSON (provenance, resume checks)."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]


def object_seed(seed: int, name: str) -> int:
    """The RNG seed of one object: a hash of the run seed and the object's name."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:8], "little") & ((1 << 63) - 1)
