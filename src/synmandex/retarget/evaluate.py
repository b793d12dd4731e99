"""Measurements of a retargeting run on human frames (``synmandex retarget bench``)."""

from __future__ import annotations

import dataclasses

import torch

from synmandex.errors import ConfigError
from synmandex.hands.model import HandModel
from synmandex.human.keypoints import check_keypoints
from synmandex.retarget.correspondence import correspondence
from synmandex.retarget.geort import GeoRTMap
from synmandex.retarget.solve import RetargetConfig, RetargetResult, retarget_keypoints

#: Human fingertips closer than this form a pinch pair (m).
PINCH_HUMAN_M = 0.02
#: A pinch is kept when the robot fingertips are closer than this (m).
PINCH_ROBOT_M = 0.025


@dataclasses.dataclass(frozen=True)
class BenchReport:
    """Figures of one run (``synmandex retarget bench --json`` keys).

    Attributes:
        n: frames.
        fingertip_err_mm: mean over frames and fingertips of the distance between robot and
            scaled human fingertips after eq. ``retarget``.
        fingertip_err_p95_mm: 95th percentile over frames of the per-frame mean.
        geort_fingertip_err_mm: the same for the seed alone (joints ``g_psi(X_H)``, wrist
            pose from the palm frames, no solve), a diagnostic of the map.
        pinch_pairs: (frame, pair) cases with human thumb-finger tips < 2 cm apart.
        pinch_ok_frac: fraction of them with robot tips < 2.5 cm apart (1.0 when none).
        self_collision_frac: frames whose retargeted pose has a capsule pair overlapping.
        self_collision_open_frac: the same for the relaxed (open) pre-grasp.
        frames_per_second: n / ``RetargetResult.seconds`` (the retargeting; best of the
            repeats).
        seconds: that wall time.
        cpu_seconds: process CPU time of the same span.
        frames_per_second_with_diagnostics: n / (``seconds`` + ``seconds_diagnostics``), the
            rate when the fingertip errors and the hand's own self-collision check are
            computed too.
        repeats: timed calls (the figures are those of the fastest).
    """

    n: int
    fingertip_err_mm: float
    fingertip_err_p95_mm: float
    geort_fingertip_err_mm: float
    pinch_pairs: int
    pinch_ok_frac: float
    self_collision_frac: float
    self_collision_open_frac: float
    frames_per_second: float
    seconds: float
    cpu_seconds: float
    frames_per_second_with_diagnostics: float
    repeats: int


def pinch_ok(frames: torch.Tensor, result: RetargetResult, hand: HandModel) -> tuple[int, float]:
    """``(pairs, ok fraction)`` of the pinch check on ``result`` for ``frames`` (N, 21, 3)."""
    corr = correspondence(hand)
    tips_h = frames[:, corr.tip_human].to(result.keypoints_robot.dtype)  # (N, F, 3) human scale
    tips_r = result.keypoints_robot[:, corr.tip_in_matched]  # (N, F, 3)
    i, j = corr.pinch_pairs[:, 0], corr.pinch_pairs[:, 1]
    dh = (tips_h[:, i] - tips_h[:, j]).norm(dim=-1)  # (N, S)
    dr = (tips_r[:, i] - tips_r[:, j]).norm(dim=-1)  # (N, S)
    mask = dh < PINCH_HUMAN_M
    n = int(mask.sum())
    return n, (float((dr[mask] < PINCH_ROBOT_M).float().mean()) if n else 1.0)


def bench_frames(
    hand: HandModel,
    gmap: GeoRTMap,
    frames: torch.Tensor,
    config: RetargetConfig | None = None,
    repeats: int = 1,
) -> BenchReport:
    """Retarget ``frames`` (N, 21, 3) in one batch and measure it (:class:`BenchReport`).

    A warm-up call on the first 4 frames builds the per-hand caches (the solver's buffers
    and capsule pairs) first, so ``frames_per_second`` is the steady-state throughput; with
    ``repeats`` > 1 the fastest of that many calls is reported (the results are identical:
    the solve is deterministic).
    """
    check_keypoints(frames, "frames")
    if not (isinstance(repeats, int) and repeats >= 1):
        raise ConfigError(f"repeats must be an integer >= 1, got repeats={repeats!r}")
    cfg = config or RetargetConfig()
    retarget_keypoints(hand, gmap, frames[:4], cfg)
    res = min((retarget_keypoints(hand, gmap, frames, cfg) for _ in range(repeats)), key=lambda r: r.seconds)
    seed_only = retarget_keypoints(
        hand, gmap, frames, dataclasses.replace(cfg, iterations=0, lambda_self=0.0)
    )
    n_pinch, ok = pinch_ok(frames, res, hand)
    err = res.fingertip_err_m * 1000.0
    n = int(frames.shape[0])
    return BenchReport(
        n=n,
        fingertip_err_mm=round(float(err.mean()), 3),
        fingertip_err_p95_mm=round(float(torch.quantile(err, 0.95)), 3),
        geort_fingertip_err_mm=round(float(seed_only.fingertip_err_m.mean() * 1000.0), 3),
        pinch_pairs=n_pinch,
        pinch_ok_frac=round(ok, 4),
        self_collision_frac=round(float((res.self_distance_m < 0).float().mean()), 4),
        self_collision_open_frac=round(float((res.self_distance_open_m < 0).float().mean()), 4),
        frames_per_second=round(n / res.seconds, 1),
        seconds=round(res.seconds, 4),
        cpu_seconds=round(res.cpu_seconds, 4),
        frames_per_second_with_diagnostics=round(n / (res.seconds + res.seconds_diagnostics), 1),
        repeats=repeats,
    )
