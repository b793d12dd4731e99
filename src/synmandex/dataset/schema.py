"""What the generation job stores per object: :class:`ObjectEntry` (schema version 1).

One entry holds every candidate of one object, admitted or not, in the order of the seeds.
N candidates, H hands (1 or 2, in :attr:`ObjectEntry.hands` order), J joints per hand (the
same for every hand of a run), R contact regions per hand, K rollouts that reached the arm
simulation and T control steps over all of them (trajectories are stored ragged: rollout k
covers steps ``traj_offsets[k]:traj_offsets[k + 1]``).

Frames: ``T_object_*`` are in the object frame; ``T_world_object`` places the object on the
table of the run's layout (world frame, z up, metres); candidate i's arm IK and rollout
used that pose turned by ``object_yaw[i]`` about the world z axis through the object's
origin (:meth:`ObjectEntry.T_world_object_of`). Joint angles in radians, in the hand's
``joint_names`` order.

``first_failed`` names the first gate a candidate failed (:data:`FAILURE_LABELS`), or is
``""`` when the candidate was admitted; ``reason`` says why in words. The admission funnel
(:data:`FUNNEL_STAGES`) is a function of ``first_failed`` alone (:func:`funnel_counts`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from synmandex.errors import NonFiniteError, ShapeError

SCHEMA_VERSION = 1

#: Funnel stages, in order: a candidate counted at a stage passed every gate before it.
FUNNEL_STAGES = ("proposals", "retargeted", "grounded", "stable", "ik_valid", "lift_admitted")

#: First-failed labels, in gate order, with the funnel stage each one stops a candidate before.
FAILURE_STAGE: dict[str, str] = {
    "retarget": "retargeted",  # the retargeted pre-grasp is unusable (self-collision, non-finite)
    "penetration": "grounded",  # hand-object / self / hand-hand penetration above the threshold
    "contact": "grounded",  # fewer than 3 contact regions on distinct links
    "fc": "grounded",  # Q_FC <= 0
    "stable": "stable",  # the floating-hand MuJoCo validation dropped the object
    "wrist_unreachable": "ik_valid",  # arm IK residual or limits
    "approach_collision": "ik_valid",  # the approach path collides (table, object)
    "arm_collision": "ik_valid",  # arm-arm / arm-table collision at the grasp
    "slip_or_object_loss": "lift_admitted",  # the 36-DoF lift rollout did not lift and hold
}
FAILURE_LABELS = tuple(FAILURE_STAGE)

#: Rollout phases whose control-step ranges ``traj_phases`` stores (arm.rollout.PHASES).
PHASES = ("approach", "close", "squeeze", "lift", "hold")


@dataclasses.dataclass(frozen=True)
class ObjectEntry:
    """Every candidate of one object (see the module docstring for N, H, J, R, K, T).

    Attributes:
        name: object name (library name or mesh stem); the entry's key in the store.
        source: the library name or mesh path it was made from.
        hands: hand names, e.g. ``("xhand_right", "xhand_left")``.
        joint_names: per hand, its J joint names.
        region_names: per hand, its R contact-region names.
        T_world_object: (4, 4) the object's resting pose on the table.
        object_yaw: (N,) float64 heading (rad) of candidate i's object about world z.
        seed_index: (N,) int64 index of each candidate's seed in the run's seed sequence.
        T_object_wrist_pregrasp, q_pregrasp: (N, H, 4, 4), (N, H, J) the open pre-grasp that
            started the force-closure optimisation (retargeted human or random).
        T_object_wrist_grasp, q_grasp: (N, H, 4, 4), (N, H, J) the optimised grasp.
        q_squeeze: (N, H, J) the squeeze targets used in simulation.
        contact_links: (N, H, R) bool, region in contact at the grasp.
        contact_points, contact_normals: (N, H, R, 3) object-frame contact points and outward
            normals (zero where not in contact).
        metrics: name to (N,) float64; always ``g1``, ``pen_mm``, ``n_contact_links``; NaN where
            a candidate did not reach the stage that measures it.
        first_failed: (N,) str, a :data:`FAILURE_LABELS` entry or ``""`` for admitted.
        reason: (N,) str, the failure in words (``""`` for admitted).
        traj_candidate: (K,) int64 candidate index of each rollout.
        traj_offsets: (K + 1,) int64 ragged offsets into the ``traj_*`` step arrays.
        traj_t: (T,) float64 seconds since that rollout's approach began.
        traj_q_arm: (T, H, 6) measured arm joints.
        traj_q_hand: (T, H, J) measured hand joints.
        traj_object_pose7: (T, 7) object position and wxyz quaternion (world frame).
        traj_phases: (K, len(PHASES), 2) int64 ``(start, stop)`` step range of each phase,
            relative to the rollout's first step.
        provenance: JSON-serialisable dict: ``prior``, ``package_version``, ``config_hash``,
            ``seed``, per-stage ``seconds`` and whatever else the job records.
    """

    name: str
    source: str
    hands: tuple[str, ...]
    joint_names: tuple[tuple[str, ...], ...]
    region_names: tuple[tuple[str, ...], ...]
    T_world_object: np.ndarray
    object_yaw: np.ndarray
    seed_index: np.ndarray
    T_object_wrist_pregrasp: np.ndarray
    q_pregrasp: np.ndarray
    T_object_wrist_grasp: np.ndarray
    q_grasp: np.ndarray
    q_squeeze: np.ndarray
    contact_links: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    metrics: Mapping[str, np.ndarray]
    first_failed: np.ndarray
    reason: np.ndarray
    traj_candidate: np.ndarray
    traj_offsets: np.ndarray
    traj_t: np.ndarray
    traj_q_arm: np.ndarray
    traj_q_hand: np.ndarray
    traj_object_pose7: np.ndarray
    traj_phases: np.ndarray
    provenance: Mapping[str, Any]

    @property
    def n(self) -> int:
        """N, the number of candidates."""
        return int(self.seed_index.shape[0])

    @property
    def admitted(self) -> np.ndarray:
        """(N,) bool: passed every gate."""
        return np.asarray(self.first_failed == "", dtype=bool)

    def T_world_object_of(self, i: int) -> np.ndarray:
        """(4, 4) candidate ``i``'s object pose in its rollout (``T_world_object`` turned by
        ``object_yaw[i]`` about world z through the object's origin)."""
        return np.asarray(yaw_about_object(self.T_world_object, self.object_yaw[i : i + 1])[0])

    def trajectory(self, k: int) -> dict[str, np.ndarray]:
        """Rollout ``k``'s step arrays (``t``, ``q_arm``, ``q_hand``, ``object_pose7``)."""
        if not 0 <= k < self.traj_candidate.shape[0]:
            raise IndexError(f"rollout {k} out of range: the entry has {self.traj_candidate.shape[0]}")
        a, b = int(self.traj_offsets[k]), int(self.traj_offsets[k + 1])
        return {
            "t": self.traj_t[a:b],
            "q_arm": self.traj_q_arm[a:b],
            "q_hand": self.traj_q_hand[a:b],
            "object_pose7": self.traj_object_pose7[a:b],
        }

    def check(self) -> None:
        """Raise :class:`ShapeError` / :class:`NonFiniteError` when the arrays do not fit together."""
        check_entry(self)


def _shape(name: str, a: np.ndarray, shape: Sequence[int | None]) -> None:
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"ObjectEntry.{name}: expected shape {want}, got {tuple(a.shape)}")


def check_entry(e: ObjectEntry) -> None:
    """Check an entry's shapes, dtypes, labels, ragged offsets and finiteness.

    Raises:
        ShapeError: arrays of the wrong shape, unknown labels, inconsistent offsets.
        NonFiniteError: NaN or inf in poses, joints or trajectories.
    """
    n, h = e.n, len(e.hands)
    if h not in (1, 2) or len(e.joint_names) != h or len(e.region_names) != h:
        raise ShapeError(f"ObjectEntry {e.name!r}: {h} hands with {len(e.joint_names)} joint-name lists")
    j = len(e.joint_names[0])
    if any(len(names) != j for names in e.joint_names):
        counts = [len(x) for x in e.joint_names]
        raise ShapeError(f"ObjectEntry {e.name!r}: hands with different joint counts {counts}")
    r = len(e.region_names[0])
    _shape("T_world_object", e.T_world_object, (4, 4))
    _shape("seed_index", e.seed_index, (n,))
    _shape("object_yaw", e.object_yaw, (n,))
    for name in ("T_object_wrist_pregrasp", "T_object_wrist_grasp"):
        _shape(name, getattr(e, name), (n, h, 4, 4))
    for name in ("q_pregrasp", "q_grasp", "q_squeeze"):
        _shape(name, getattr(e, name), (n, h, j))
    _shape("contact_links", e.contact_links, (n, h, r))
    _shape("contact_points", e.contact_points, (n, h, r, 3))
    _shape("contact_normals", e.contact_normals, (n, h, r, 3))
    for key in ("g1", "pen_mm", "n_contact_links"):
        if key not in e.metrics:
            raise ShapeError(f"ObjectEntry {e.name!r}: metrics lack {key!r} (have {sorted(e.metrics)})")
    for key, v in e.metrics.items():
        _shape(f"metrics[{key!r}]", np.asarray(v), (n,))
    _shape("first_failed", e.first_failed, (n,))
    _shape("reason", e.reason, (n,))
    bad = sorted(set(e.first_failed.tolist()) - set(FAILURE_LABELS) - {""})
    if bad:
        raise ShapeError(f"ObjectEntry {e.name!r}: unknown failure labels {bad}; expected {FAILURE_LABELS}")
    k = e.traj_candidate.shape[0]
    _shape("traj_candidate", e.traj_candidate, (k,))
    _shape("traj_offsets", e.traj_offsets, (k + 1,))
    steps = e.traj_t.shape[0]
    if k and (e.traj_candidate.min() < 0 or e.traj_candidate.max() >= n):
        raise ShapeError(f"ObjectEntry {e.name!r}: traj_candidate outside [0, {n})")
    offs = e.traj_offsets
    if offs[0] != 0 or offs[-1] != steps or np.any(np.diff(offs) < 0):
        raise ShapeError(
            f"ObjectEntry {e.name!r}: traj_offsets must rise from 0 to {steps}, got {list(offs)}"
        )
    _shape("traj_t", e.traj_t, (steps,))
    _shape("traj_q_arm", e.traj_q_arm, (steps, h, 6))
    _shape("traj_q_hand", e.traj_q_hand, (steps, h, j))
    _shape("traj_object_pose7", e.traj_object_pose7, (steps, 7))
    _shape("traj_phases", e.traj_phases, (k, len(PHASES), 2))
    for name in (
        "T_world_object", "object_yaw", "T_object_wrist_pregrasp", "q_pregrasp", "T_object_wrist_grasp",
        "q_grasp", "q_squeeze", "traj_t", "traj_q_arm", "traj_q_hand", "traj_object_pose7",
    ):  # fmt: skip
        if not np.isfinite(getattr(e, name)).all():
            raise NonFiniteError(f"ObjectEntry {e.name!r}: {name} holds NaN or inf")


def yaw_about_object(T_world_object: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``(K, 4, 4)`` object poses turned by ``yaw (K,)`` about the world z axis through the
    object's origin (the same resting pose on the table, another heading)."""
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.zeros((yaw.shape[0], 4, 4))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = c, -s, s, c
    Rz[:, 2, 2] = Rz[:, 3, 3] = 1.0
    out = np.einsum("kij,jl->kil", Rz, T_world_object)
    out[:, :3, 3] = T_world_object[:3, 3]
    return np.asarray(out)


def funnel_counts(first_failed: np.ndarray) -> dict[str, int]:
    """The admission funnel (:data:`FUNNEL_STAGES` to counts) of a ``first_failed`` array."""
    labels = np.asarray(first_failed)
    out = {"proposals": int(labels.shape[0])}
    stopped = 0
    for stage in FUNNEL_STAGES[1:]:
        stopped += int(sum(int(np.sum(labels == lab)) for lab, st in FAILURE_STAGE.items() if st == stage))
        out[stage] = out["proposals"] - stopped
    return out
