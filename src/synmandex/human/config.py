"""Validated configs of the human stage: keypoint fitting (:class:`FitConfig`) and grasp synthesis
(:class:`SynthConfig`). Light (no torch, no numpy at import), so the command line can show defaults.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError

__all__ = ["FitConfig", "ShapeLevel", "SynthConfig"]

ShapeLevel = Literal["none", "scale", "digit", "bone"]


@dataclasses.dataclass(frozen=True)
class FitConfig(Config):
    """Settings of :func:`fit_keypoints`.

    Attributes:
        iterations: Adam steps per chunk.
        lr: peak learning rate (joint logits, rotation in rad, shape in log ratio, translation
            in mm all move by about ``lr`` per step); decays by a cosine to ``lr / 100``.
        restarts: starts per frame (>= 1); the best is kept.
        restart_rotation_deg: angle of the random rotation applied to the Kabsch start of
            restarts 2 and up.
        fit_shape: which shape terms are free: ``none`` (shape 0), ``scale``, ``digit``
            (scale + digit lengths) or ``bone`` (all: also per-bone lengths and palm angles).
        shape_sharing: ``per_frame`` (each frame its own shape) or ``shared`` (one shape).
        fit_translation: also fit the wrist position (else the data wrist keypoint is used).
        w_scale, w_digit, w_bone: prior weights (mm^2 per squared log ratio) on the shape terms.
        lm_iterations: Levenberg-Marquardt steps polishing the best restart of each frame
            (float64, per frame; skipped for ``shape_sharing="shared"``).
        w_angle: prior weight (mm^2 per squared radian) on the palm-angle shape terms.
        chunk_frames: frames fitted together in one batch (``per_frame`` only).
        seed: seed of the restart sampler when no generator is passed.
    """

    iterations: int = 150
    lr: float = 0.05
    restarts: int = 2
    restart_rotation_deg: float = 20.0
    fit_shape: ShapeLevel = "bone"
    shape_sharing: Literal["per_frame", "shared"] = "per_frame"
    fit_translation: bool = True
    w_scale: float = 1e-4
    w_digit: float = 1e-3
    w_bone: float = 1e-2
    w_angle: float = 1e-2
    lm_iterations: int = 10
    chunk_frames: int = 1024
    seed: int = 0

    def __post_init__(self) -> None:
        if (
            isinstance(self.lm_iterations, bool)
            or not isinstance(self.lm_iterations, int)
            or self.lm_iterations < 0
        ):
            raise ConfigError(
                f"lm_iterations must be an integer >= 0, got lm_iterations={self.lm_iterations!r}"
            )
        for name in ("iterations", "restarts", "chunk_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {name}={value!r}")
        require_positive("lr", self.lr)
        require_non_negative("restart_rotation_deg", self.restart_rotation_deg)
        for name in ("w_scale", "w_digit", "w_bone", "w_angle"):
            require_non_negative(name, getattr(self, name))
        if self.fit_shape not in ("none", "scale", "digit", "bone"):
            raise ConfigError(
                f"fit_shape must be one of none, scale, digit, bone, got fit_shape={self.fit_shape!r}"
            )
        if self.shape_sharing not in ("per_frame", "shared"):
            raise ConfigError(
                f"shape_sharing must be per_frame or shared, got shape_sharing={self.shape_sharing!r}"
            )


@dataclasses.dataclass(frozen=True)
class SynthConfig(Config):
    """Settings of :func:`~synmandex.human.synthesis.synthesize_grasps`.

    Attributes:
        oversample: candidates drawn per missing grasp (failures are rejected).
        rounds: draws of single-hand candidates at most (each for the shortfall).
        types: restrict to these single-hand types (empty: all that suit the object).
        bimanual_fraction: share of grasps that are two-hand patterns where the object allows.
        max_penetration_m: accepted skin penetration into the object.
        close_tol_m: penetration at which a digit stops closing (and the approach stops).
        contact_m: a digit or the palm touches when its skin is within this of the surface.
        close_levels: levels of the per-digit closing ladder; ``bisect_steps`` refinements.
        close_beyond: path parameter at which a non-free digit stops closing without contact
            (1 = the type's closed target, 2 = as far again along the synergy, clamped).
        require_opposition: reject grasps below their type's ``MIN_OPPOSITION``.
        posture: use of the posture prior (:mod:`synmandex.human.posture`): ``"rank"`` keeps,
            of the candidates that pass every check, the ones with the lowest Mahalanobis
            distance (the most human-like finger postures) instead of the first drawn;
            ``"reject"`` also drops every grasp outside its ``posture_level`` region (few
            synthesised grasps are inside it: the real frames are free hand motion, not
            grasps; BENCHMARKS.md); ``"off"`` ignores it.
        posture_path: posture prior JSON ('' = the shipped one, or the limits fallback).
        pregrasp_posture: ``"project"`` moves a pre-grasp's joints outside the posture prior's
            ``posture_level`` region onto its boundary (along the ray to the prior's mean: the
            hand relaxes toward the real frames' average posture; the pre-grasp touches
            nothing, so no contact is lost, and it is checked for penetration afterwards);
            ``"off"`` keeps ``start + pre_close (grasp - start)``.
        table: ``"stable"``: the object rests on a table in its most probable stable pose
            (``obj.stable_poses[0]``); ``"frame"``: upright as its frame has it (z up), the
            table at its lowest point. Grasps are stored in the object frame either way.
        min_wrap_flex_deg: least MCP + PIP + DIP flexion of a wrap type's finger in contact.
        wrap_roll_deg: roll of the hand about the approach normal for diameter wraps, away from
            fingers straight across the part's long axis (positive: toward the thumb for a
            right hand; mirrored for a left one), so the part lies obliquely across the palm.
        forearm_m, wrist_clear_m: the wrist and a point ``forearm_m`` behind it (-x of the
            wrist) must be ``wrist_clear_m`` above the table (the arm comes from above or the
            side), at the grasp and the pre-grasp.
        backoff_m: pre-grasp back-off along the approach (0.2 s at 0.25 m/s).
        pre_close: pre-grasp joints = start + pre_close (grasp - start), start = the digit path start.
        shape_scale_std: std of the log hand size drawn per grasp (other shape terms zero).
        seed: generator seed.
    """

    oversample: int = 4
    rounds: int = 2
    types: tuple[str, ...] = ()
    bimanual_fraction: float = 0.25
    max_penetration_m: float = 0.002
    close_tol_m: float = 0.0012
    contact_m: float = 0.004
    close_levels: int = 11
    bisect_steps: int = 4
    close_beyond: float = 2.0
    require_opposition: bool = True
    posture: Literal["rank", "reject", "off"] = "rank"
    posture_level: float = 0.95
    posture_path: str = ""
    pregrasp_posture: Literal["project", "off"] = "project"
    table: Literal["stable", "frame"] = "stable"
    min_wrap_flex_deg: float = 45.0
    wrap_roll_deg: float = 0.0
    forearm_m: float = 0.15
    wrist_clear_m: float = 0.02
    backoff_m: float = 0.05
    pre_close: float = 0.3
    shape_scale_std: float = 0.06
    seed: int = 0

    def __post_init__(self) -> None:
        require_positive("oversample", self.oversample)
        require_positive("rounds", self.rounds)
        from synmandex.human.taxonomy import grasp_type  # numpy: kept off the CLI's start-up

        for t in self.types:
            grasp_type(t)
        require_in_range("bimanual_fraction", self.bimanual_fraction, 0.0, 1.0)
        require_positive("max_penetration_m", self.max_penetration_m)
        require_positive("close_tol_m", self.close_tol_m)
        require_positive("contact_m", self.contact_m)
        require_positive("close_levels", self.close_levels)
        require_in_range("close_beyond", self.close_beyond, 1.0, 3.0)
        require_in_range("posture_level", self.posture_level, 0.5, 0.9999)
        require_positive("forearm_m", self.forearm_m)
        require_positive("backoff_m", self.backoff_m)
        require_in_range("pre_close", self.pre_close, 0.0, 1.0)
        require_in_range("shape_scale_std", self.shape_scale_std, 0.0, 0.3)
