"""The records of the per-sample retargeting (:mod:`synmandex.retarget.solve`).

Its settings (:class:`RetargetConfig`) and its result (:class:`RetargetResult`), and the two
records its batched Levenberg-Marquardt passes around: ``_Problem``, the constants of one
batched solve (built by ``synmandex.retarget.solve._build_problem``; ``_Problem.rows``
restricts it to some frames, as the self-collision passes do), and ``_State``, one evaluated
iterate (``_State.where`` merges two of them frame by frame). ``synmandex.retarget.solve``
re-exports the public names here.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import torch

from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError
from synmandex.retarget.jacobian import CapsulePairs, JointBuffers


@dataclasses.dataclass(frozen=True)
class RetargetConfig(Config):
    """Settings of :func:`~synmandex.retarget.solve.retarget_keypoints` (defaults documented in
    docs/retarget.md)."""

    iterations: int = 6
    self_iterations: int = 4
    damping: float = 1e-3
    self_damping: float = 0.1
    tolerance: float = 1e-4
    lambda_psi: float = 0.5
    lambda_self: float = 10000.0
    self_margin_m: float = 0.002
    self_near_m: float = 0.01
    self_pairs: int = 16
    self_passes: int = 1
    lambda_pinch: float = 1000.0
    pinch_human_m: float = 0.02
    pinch_robot_m: float = 0.015
    w_tip: float = 5.0
    w_wrist: float = 0.2
    scale: float | None = None
    relax: float = 0.3

    def __post_init__(self) -> None:
        if not (isinstance(self.iterations, int) and self.iterations >= 0):
            raise ConfigError(f"iterations must be an integer >= 0, got iterations={self.iterations!r}")
        if not (isinstance(self.self_iterations, int) and self.self_iterations >= 0):
            raise ConfigError(
                f"self_iterations must be an integer >= 0, got self_iterations={self.self_iterations!r}"
            )
        if not (isinstance(self.self_passes, int) and self.self_passes >= 0):
            raise ConfigError(f"self_passes must be an integer >= 0, got self_passes={self.self_passes!r}")
        if not (isinstance(self.self_pairs, int) and self.self_pairs >= 1):
            raise ConfigError(f"self_pairs must be an integer >= 1, got self_pairs={self.self_pairs!r}")
        require_positive("damping", self.damping)
        require_positive("self_damping", self.self_damping)
        require_non_negative("tolerance", self.tolerance)
        for name in (
            "lambda_psi",
            "lambda_self",
            "self_margin_m",
            "self_near_m",
            "w_tip",
            "w_wrist",
            "lambda_pinch",
        ):
            require_non_negative(name, getattr(self, name))
        if self.scale is not None:
            require_positive("scale", self.scale)
        require_in_range("relax", self.relax, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class RetargetResult:
    """Retargeted robot hands for N frames, in the frame of the input keypoints.

    Attributes:
        T_input_wrist: (N, 4, 4) robot wrist poses.
        q: (N, J) retargeted joints (eq. ``retarget``), inside the limits.
        q_open: (N, J) the same relaxed toward the open hand
            (:func:`~synmandex.retarget.solve_relax.relax_open`).
        q_geort: (N, J) the GeoRT seeds ``g_psi(X_H)``.
        scale: (N,) human-to-robot scale used.
        keypoints_target: (N, M, 3) the scaled human keypoints matched to robot keypoints.
        keypoints_robot: (N, M, 3) the robot's matched keypoints at ``(T, q)``.
        fingertip_err_m: (N,) mean fingertip distance between the two, metres.
        self_distance_m: (N,) smallest capsule-pair distance of ``q`` (negative: collision).
        self_distance_open_m: (N,) the same for ``q_open``.
        opened: (N,) bool, frames that still self-collided after the self-collision passes
            and whose ``q`` was opened toward the open hand until free
            (``synmandex.retarget.solve_relax._open_until_free``).
        seconds: wall time of the retargeting (scaling, GeoRT seed, eq. ``retarget`` with its
            self-collision passes, relaxation); the diagnostics below are not included.
        cpu_seconds: process CPU time of the same span.
        seconds_diagnostics: wall time of the diagnostics ``keypoints_robot``,
            ``fingertip_err_m``, ``self_distance_m``, ``self_distance_open_m`` (the hand's own
            forward kinematics and ``HandModel.self_collision_distance``).
    """

    T_input_wrist: torch.Tensor
    q: torch.Tensor
    q_open: torch.Tensor
    q_geort: torch.Tensor
    scale: torch.Tensor
    keypoints_target: torch.Tensor
    keypoints_robot: torch.Tensor
    fingertip_err_m: torch.Tensor
    self_distance_m: torch.Tensor
    self_distance_open_m: torch.Tensor
    opened: torch.Tensor
    seconds: float
    cpu_seconds: float = 0.0
    seconds_diagnostics: float = 0.0


class _Problem(NamedTuple):
    """Constants of one batched solve (lengths in cm inside the costs; batch innermost)."""

    buf: JointBuffers  # in the solve's dtype and device
    kp_link: torch.Tensor  # (M,) long, links of the matched robot keypoints
    kp_offset: torch.Tensor  # (M, 3) their offsets in the link frames
    kp_weight: torch.Tensor  # (J, 3, M) 100 sqrt(w_m) where keypoint m moves with joint j, else 0
    sw: torch.Tensor  # (M,) sqrt of the keypoint weights
    target_cm: torch.Tensor  # (M, 3, B) scaled human keypoints
    theta0: torch.Tensor  # (B, J) GeoRT seeds (prior)
    lower: torch.Tensor  # (J,)
    upper: torch.Tensor  # (J,)
    pairs: CapsulePairs  # solver capsule pairs, on the device
    pinch_i: torch.Tensor  # (S,) long, rows among the M matched keypoints (thumb tip)
    pinch_j: torch.Tensor  # (S,) long (the other fingertip)
    pinch_mask: torch.Tensor  # (S, B) 1 where the human fingertips pinch
    cfg: RetargetConfig

    def rows(self, rows: torch.Tensor) -> _Problem:
        """The same problem restricted to the frames ``rows`` (long)."""
        return self._replace(
            target_cm=self.target_cm[..., rows],
            theta0=self.theta0[rows],
            pinch_mask=self.pinch_mask[:, rows],
        )


class _State(NamedTuple):
    """One evaluated iterate: posed links, matched keypoints, the cost and, when the
    self-collision term is on, each frame's closest capsule pairs (reused by the next step's
    normal equations instead of measuring every pair again)."""

    T: torch.Tensor  # (L, 3, 4, B) link poses (affine top rows)
    x: torch.Tensor  # (M, 3, B) matched robot keypoints, m
    cost: torch.Tensor  # (B,)
    self_d: torch.Tensor | None = None  # (K, B) distances of the K closest pairs, m
    self_k: torch.Tensor | None = None  # (K, B) long, their rows in ``_Problem.pairs``

    def where(self, ok: torch.Tensor, other: _State) -> _State:
        """Frame by frame ``self`` where ``ok (B,)``, else ``other``."""
        T = torch.where(ok, self.T, other.T)
        x, cost = torch.where(ok, self.x, other.x), torch.where(ok, self.cost, other.cost)
        if self.self_d is None or other.self_d is None or self.self_k is None or other.self_k is None:
            return _State(T, x, cost)
        d_k, k = torch.where(ok, self.self_d, other.self_d), torch.where(ok, self.self_k, other.self_k)
        return _State(T, x, cost, d_k, k)
