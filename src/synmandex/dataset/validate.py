"""Checks of a stored dataset (``synmandex dataset validate``) and its summary (``dataset info``).

:func:`check_dataset` never raises on a damaged store: every exception a read meets becomes a
listed problem. It checks, in order: the root (schema version, seal, ``meta_hash``); per
object its seal (:mod:`synmandex.dataset.integrity`: a deleted, truncated, edited or extra
file, edited attributes), that every array and attribute reads, the entry's shapes, labels,
offsets and dtypes (:func:`entry_problems`), its values (:func:`value_problems`: rigid
transforms, unit quaternions, joints within the hand's limits, admitted rollouts that lift),
its hands, the commit summary against the arrays; then ``report.json``'s funnel.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from synmandex.dataset.rates import FunnelRates, RunCost, object_seconds, per_admitted
from synmandex.dataset.schema import FUNNEL_STAGES, PHASES, ObjectEntry, check_entry, funnel_counts
from synmandex.dataset.store import Dataset, commit_summary, corrupt_error, open_dataset
from synmandex.errors import AssetNotFoundError, DatasetError

__all__ = [
    "LIFT_RISE_FRACTION",
    "Validation",
    "check_dataset",
    "dataset_info",
    "entry_problems",
    "hand_joint_limits",
    "require_valid_objects",
    "validate_dataset",
    "value_problems",
]

#: dtype kinds the schema asks for: f float, i signed integer, b bool.
_KINDS = {
    "T_world_object": "f", "object_yaw": "f", "seed_index": "i", "T_object_wrist_pregrasp": "f",
    "q_pregrasp": "f", "T_object_wrist_grasp": "f", "q_grasp": "f", "q_squeeze": "f", "contact_links": "b",
    "contact_points": "f", "contact_normals": "f", "traj_candidate": "i", "traj_offsets": "i",
    "traj_t": "f", "traj_q_arm": "f", "traj_q_hand": "f", "traj_object_pose7": "f", "traj_phases": "i",
}  # fmt: skip

#: Largest ``max |R^T R - I|`` and ``|det R - 1|`` of a stored rotation (float64 round-off is
#: ~1e-15; the optimiser's float32 wrists ~1e-6; a scaled or sheared matrix is far above).
RIGID_TOL = 1e-4
#: Largest ``| |q| - 1 |`` of a stored object quaternion (MuJoCo normalises them).
QUAT_TOL = 1e-3
#: How far a stored hand joint may lie outside the hand's limits, rad (MuJoCo's soft limits:
#: up to 0.04 rad in the rollouts of a 2-object, 12-seed bimanual run; the squeeze targets
#: are clamped to the limits).
JOINT_SLACK_RAD = 0.2
#: Bound on every joint (hand joints of a hand whose limits are unknown, arm joints), rad.
ANY_JOINT_BOUND_RAD = 2.0 * math.pi + JOINT_SLACK_RAD
#: An admitted rollout must raise the object, over its lift and hold phases, above its height
#: at the rollout's first step by more than this fraction of the run's ``lift_threshold_m``.
LIFT_RISE_FRACTION = 0.5
#: The lift threshold when the run's meta does not record one (``RolloutConfig``'s default), m.
DEFAULT_LIFT_THRESHOLD_M = 0.1

_HAND_JOINT_FIELDS = ("q_pregrasp", "q_grasp", "q_squeeze", "traj_q_hand")


@dataclasses.dataclass(frozen=True)
class Validation:
    """The outcome of :func:`check_dataset`.

    Attributes:
        problems: what is wrong, one line each, naming the object and array; empty: valid.
        notes: what could not be checked and why (objects written before checksums, a hand
            whose joint limits are unknown); never a reason to reject.
    """

    problems: tuple[str, ...]
    notes: tuple[str, ...] = ()

    @property
    def valid(self) -> bool:
        """No problems."""
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        """``{"valid", "problems", "notes"}`` (what ``dataset validate --json`` prints)."""
        return {"valid": self.valid, "problems": list(self.problems), "notes": list(self.notes)}


def entry_problems(e: ObjectEntry) -> list[str]:
    """What is wrong with one entry's structure (empty when nothing): shapes and labels
    (:func:`check_entry`), dtypes, and admitted candidates without finite metrics or a rollout."""
    try:
        check_entry(e)
    except (ValueError, IndexError) as exc:
        return [f"{e.name}: {exc}"]
    out = [
        f"{e.name}: {field} has dtype {getattr(e, field).dtype}, expected kind {kind!r}"
        for field, kind in _KINDS.items()
        if getattr(e, field).dtype.kind != kind
    ]
    adm = np.flatnonzero(e.admitted)
    for key, v in e.metrics.items():
        bad = adm[~np.isfinite(np.asarray(v, np.float64)[adm])]
        if bad.size:
            out.append(f"{e.name}: admitted candidate(s) {bad.tolist()[:10]} have non-finite metric {key!r}")
    steps = np.diff(e.traj_offsets)
    with_traj = set(e.traj_candidate[steps > 0].tolist())
    lacking = [int(i) for i in adm if int(i) not in with_traj]
    if lacking:
        out.append(f"{e.name}: admitted candidate(s) {lacking[:10]} have no rollout trajectory")
    return out


@functools.lru_cache(maxsize=8)
def hand_joint_limits(hand: str, joint_names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray] | str:
    """``(lower, upper)`` (J,) rad of built-in hand ``hand`` in ``joint_names`` order, or why
    not (an unknown hand, a missing extra, joint names that are not the hand's).

    Reads the hand's description the way :meth:`HandModel.from_yaml` does (its kinematic
    tree, root subtree and limit overrides) without building the model (10x faster).
    """
    from synmandex.errors import SynmandexError

    try:
        from synmandex.hands.description import parse_mjcf, parse_urdf
        from synmandex.hands.registry import hand_yaml
        from synmandex.hands.spec import load_hand_spec

        spec = load_hand_spec(hand_yaml(hand))
        if spec.description_format == "urdf":
            tree = parse_urdf(spec.description, check_meshes=False)
            tree = tree.subtree(spec.root_link) if spec.root_link else tree
        else:
            tree = parse_mjcf(spec.description, spec.root_link or "", spec.drop_root_joints)
        tree = tree.with_limits(spec.limits) if spec.limits else tree
    except (SynmandexError, ImportError, OSError) as exc:
        return f"hand {hand!r}: joint limits unknown ({exc})"
    joints = {j.name: j for j in tree.movable_joints}
    if tuple(joints) != joint_names:
        return f"hand {hand!r}: stored joint names are not the built-in hand's, so its limits do not apply"
    lower = np.array([joints[n].lower for n in joint_names], np.float64)  # (J,)
    upper = np.array([joints[n].upper for n in joint_names], np.float64)
    return lower, upper


def _first(mask: np.ndarray, limit: int = 5) -> list[list[int]]:
    """Indices (as lists) of the first ``limit`` true entries of ``mask``."""
    return [list(map(int, ix)) for ix in np.argwhere(mask)[:limit]]


def _rigid_problems(e: ObjectEntry) -> list[str]:
    out = []
    for field in ("T_world_object", "T_object_wrist_pregrasp", "T_object_wrist_grasp"):
        T = np.asarray(getattr(e, field), np.float64)  # (..., 4, 4)
        R = T[..., :3, :3]
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))  # (...)
        det = np.linalg.det(R)
        row = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
        bad = (err > RIGID_TOL) | (np.abs(det - 1.0) > RIGID_TOL) | (row > RIGID_TOL)
        if bad.any():
            worst = float(np.max(np.where(bad, np.maximum(err, np.abs(det - 1.0)), 0.0)))
            at = "" if T.ndim == 2 else f" at [candidate, hand] {_first(bad)}"
            out.append(
                f"{e.name}: {field} is not a rigid transform{at} ({int(bad.sum())} in all; rotation "
                f"off orthonormal by up to {worst:.3g}, expected <= {RIGID_TOL:g}, or a last row "
                "other than [0, 0, 0, 1])"
            )
    quat = np.asarray(e.traj_object_pose7, np.float64)[:, 3:]  # (T, 4)
    bad_q = np.abs(np.linalg.norm(quat, axis=-1) - 1.0) > QUAT_TOL
    if bad_q.any():
        out.append(
            f"{e.name}: traj_object_pose7 holds {int(bad_q.sum())} quaternion(s) that are not unit "
            f"(steps {np.flatnonzero(bad_q)[:5].tolist()}; expected | |q| - 1 | <= {QUAT_TOL:g})"
        )
    return out


def _joint_problems(e: ObjectEntry, notes: list[str]) -> list[str]:
    out = []
    for h, hand in enumerate(e.hands):
        limits = hand_joint_limits(hand, tuple(e.joint_names[h]))
        if isinstance(limits, str):
            notes.append(
                f"{e.name}: {limits}; its joints were checked against +-{ANY_JOINT_BOUND_RAD:.2f} rad only"
            )
            lower = np.full(len(e.joint_names[h]), -ANY_JOINT_BOUND_RAD)
            upper = -lower
        else:
            lower, upper = limits[0] - JOINT_SLACK_RAD, limits[1] + JOINT_SLACK_RAD
        for field in _HAND_JOINT_FIELDS:
            q = np.asarray(getattr(e, field), np.float64)[..., h, :]  # (N, J) or (T, J)
            bad = (q < lower) | (q > upper)
            if bad.any():
                i, j = (int(x) for x in np.argwhere(bad)[0])
                out.append(
                    f"{e.name}: {field} of hand {hand!r} lies far outside its limits at {int(bad.sum())} "
                    f"value(s), first [{'step' if field.startswith('traj') else 'candidate'} {i}] "
                    f"{e.joint_names[h][j]} = {q[i, j]:.3g} rad (expected within "
                    f"[{lower[j]:.3g}, {upper[j]:.3g}])"
                )
    q_arm = np.asarray(e.traj_q_arm, np.float64)
    bad_arm = np.abs(q_arm) > ANY_JOINT_BOUND_RAD
    if bad_arm.any():
        out.append(
            f"{e.name}: traj_q_arm holds {int(bad_arm.sum())} joint value(s) beyond "
            f"+-{ANY_JOINT_BOUND_RAD:.2f} rad (largest {float(np.abs(q_arm).max()):.3g})"
        )
    return out


def _lift_threshold(meta: Mapping[str, Any]) -> float:
    """The run's ``arm.rollout.lift_threshold_m`` from its meta, else the default."""
    config = meta.get("config")
    arm = config.get("arm") if isinstance(config, dict) else None
    rollout = arm.get("rollout") if isinstance(arm, dict) else None
    value = rollout.get("lift_threshold_m") if isinstance(rollout, dict) else None
    return float(value) if isinstance(value, int | float) and value > 0 else DEFAULT_LIFT_THRESHOLD_M


def _lift_problems(e: ObjectEntry, threshold_m: float) -> list[str]:
    need = LIFT_RISE_FRACTION * threshold_m
    lift_phase = PHASES.index("lift")
    z = np.asarray(e.traj_object_pose7, np.float64)[:, 2]  # (T,)
    flat = []
    for k, i in enumerate(e.traj_candidate.tolist()):
        if not e.admitted[i]:
            continue
        a, b = int(e.traj_offsets[k]), int(e.traj_offsets[k + 1])
        start = a + int(e.traj_phases[k, lift_phase, 0])
        if b <= a:
            continue  # no rollout at all: entry_problems says so
        rise = float(z[min(start, b - 1) : b].max() - z[a]) if start < b else -math.inf
        if not rise > need:
            flat.append((i, k, rise))
    if not flat:
        return []
    i, k, rise = flat[0]
    return [
        f"{e.name}: {len(flat)} admitted candidate(s) whose rollout never lifts the object "
        f"(candidates {[c for c, _, _ in flat[:10]]}; candidate {i}, rollout {k} rose {rise * 100:.1f} cm "
        f"over lift and hold, expected more than {need * 100:.1f} cm)"
    ]


def value_problems(e: ObjectEntry, meta: Mapping[str, Any] | None = None) -> tuple[list[str], list[str]]:
    """Values of a structurally sound entry that no generation run can produce, and notes.

    Checks: every wrist and object transform is rigid (orthonormal rotation, det +1, last row
    [0, 0, 0, 1]); object quaternions are unit; hand joints lie within the hand's limits
    widened by :data:`JOINT_SLACK_RAD` (within +-:data:`ANY_JOINT_BOUND_RAD` when the limits
    are unknown, with a note), arm joints within +-:data:`ANY_JOINT_BOUND_RAD`; each admitted
    candidate's rollout raises the object by more than :data:`LIFT_RISE_FRACTION` of the run's
    lift threshold (``meta``'s ``config.arm.rollout.lift_threshold_m``).

    Returns:
        ``(problems, notes)``.
    """
    notes: list[str] = []
    problems = _rigid_problems(e) + _joint_problems(e, notes)
    problems += _lift_problems(e, _lift_threshold(meta or {}))
    return problems, notes


def _exception_problem(where: str, exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return (
        text if isinstance(exc, DatasetError) else f"{where}: cannot be read ({type(exc).__name__}: {text})"
    )


def _object_problems(
    ds: Dataset, name: str, funnels: dict[str, dict[str, int]]
) -> tuple[list[str], list[str]]:
    """``(problems, notes)`` of one committed object (never raises); a sound object's funnel
    goes into ``funnels``."""
    problems: list[str] = []
    notes: list[str] = []
    try:
        sealed = ds.seal_problems(name)
    except Exception as exc:
        sealed = [_exception_problem(name, exc)]
    if sealed is None:
        notes.append(
            f"{name}: written before checksums; a deleted or edited chunk file is found only where "
            "the values show it"
        )
    else:
        problems += sealed
    try:
        e = ds.entry(name, check=False, verify=False)
        summary = ds.summary(name) if not problems else None
    except Exception as exc:
        problems.append(_exception_problem(name, exc))
        return problems, notes
    try:
        found, value_notes = _entry_checks(ds, name, e, summary)
    except Exception as exc:  # values no check foresaw: still a listed problem, not a traceback
        found, value_notes = [_exception_problem(name, exc)], []
    problems += found
    notes += value_notes
    if not problems:
        funnels[name] = funnel_counts(e.first_failed)
    return problems, notes


def _entry_checks(
    ds: Dataset, name: str, e: ObjectEntry, summary: dict[str, Any] | None
) -> tuple[list[str], list[str]]:
    """``(problems, notes)`` of an entry read from object ``name``: structure, then values and
    the commit ``summary`` (when not ``None``) if the structure is sound."""
    found = entry_problems(e)
    notes: list[str] = []
    if e.name != name:
        found.append(f"{name}: the group holds an entry named {e.name!r}")
    hands = ds.meta.get("hands")
    if hands is not None and list(e.hands) != list(hands):
        found.append(f"{name}: hands {list(e.hands)}, the run's are {hands}")
    if not found:
        found, notes = value_problems(e, ds.meta)
        if summary is not None and summary != commit_summary(e):
            found.append(f"{name}: recorded summary {summary} does not match its arrays {commit_summary(e)}")
    return found, notes


def check_dataset(run_dir: str | Path, report: bool = True) -> Validation:
    """Every problem found in ``RUN_DIR``'s dataset, and notes (module docstring).

    Args:
        run_dir: the run folder.
        report: also compare ``report.json`` (when present and the objects are sound).

    Raises:
        AssetNotFoundError: ``run_dir`` does not exist (everything else is a listed problem).
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise AssetNotFoundError(f"run folder not found: {run}")
    try:
        ds = open_dataset(run)
    except Exception as exc:
        return Validation((_exception_problem(str(run), exc),))
    problems: list[str] = []
    notes: list[str] = []
    try:
        problems += ds.root_problems()
    except Exception as exc:
        problems.append(_exception_problem(str(ds.path), exc))
    if not ds.sealed:
        notes.append(f"{ds.path}: the root was written before checksums (its meta is not sealed)")
    funnels: dict[str, dict[str, int]] = {}
    for name in ds.objects:
        found, found_notes = _object_problems(ds, name, funnels)
        problems += found
        notes += found_notes
    if report and not problems:
        try:
            problems += _report_problems(run, funnels)
        except Exception as exc:
            problems.append(_exception_problem(str(run / "report.json"), exc))
    return Validation(tuple(problems), tuple(dict.fromkeys(notes)))


def validate_dataset(run_dir: str | Path) -> list[str]:
    """The problems of :func:`check_dataset` (an empty list means valid)."""
    return list(check_dataset(run_dir).problems)


def require_valid_objects(run_dir: str | Path) -> Validation:
    """:func:`check_dataset` without ``report.json``; raise when anything is wrong.

    Raises:
        DatasetCorruptError: the problems, each naming its object and array.
    """
    v = check_dataset(run_dir, report=False)
    if v.problems:
        raise corrupt_error(f"{Path(run_dir)}: the dataset is damaged, refused", v.problems)
    return v


def _report_problems(run_dir: Path, funnels: dict[str, dict[str, int]]) -> list[str]:
    path = run_dir / "report.json"
    if not path.is_file():
        return []
    try:
        report = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        return [f"{path}: not JSON ({exc})"]
    if not isinstance(report, dict):
        return [f"{path}: not a JSON object"]
    out = []
    total = {s: sum(f[s] for f in funnels.values()) for s in FUNNEL_STAGES}
    if report.get("funnel") != total:
        out.append(f"{path}: funnel {report.get('funnel')} != the stored entries' {total}")
    per_object = report.get("per_object", {})
    if not isinstance(per_object, dict):
        return [*out, f"{path}: per_object is not a JSON object"]
    if set(per_object) != set(funnels):
        out.append(f"{path}: per_object names {sorted(per_object)} != the stored objects {sorted(funnels)}")
    for name in sorted(set(per_object) & set(funnels)):
        row = per_object[name]
        got = row.get("funnel") if isinstance(row, dict) else row
        if got != funnels[name]:
            out.append(f"{path}: per_object[{name!r}].funnel {got} != the stored entry's {funnels[name]}")
    return out


def dataset_info(ds: Dataset) -> dict[str, Any]:
    """Per object ``n``, ``admitted``, ``funnel``, ``failures`` (from the commit summaries) and
    ``admission`` (:meth:`~synmandex.dataset.rates.FunnelRates.to_dict`, from the labels and
    ``g1``), the total ``funnel`` and ``admission``, the ``cost`` (from the entries'
    provenance; no run or CPU seconds: report.json has the job's) and the run's meta.

    Checked first, without reading a chunk: the root (:meth:`Dataset.root_problems`) and every
    object's metadata (:meth:`Dataset.metadata_problems`); the chunks it reads
    (``first_failed``, ``metrics/g1``) against their seals as they are read.

    Raises:
        DatasetCorruptError: damaged root or object metadata (a garbled or edited
            ``zarr.json``, a deleted group), or a damaged chunk of the arrays it reads.
        DatasetError: an object that cannot be read.
    """
    problems = ds.root_problems()
    for name in ds.objects:
        problems += ds.metadata_problems(name)
    if problems:
        raise corrupt_error(f"{ds.path}: the dataset is damaged", problems)
    per_object: dict[str, dict[str, Any]] = {}
    rates: list[FunnelRates] = []
    provenances: list[dict[str, Any]] = []
    for name in ds.objects:
        r = ds.rates(name)
        rates.append(r)
        provenances.append(ds.provenance(name))
        seconds = object_seconds(provenances[-1])
        per_object[name] = {
            **ds.summary(name),
            "admission": r.to_dict(),
            "seconds": seconds,
            "seconds_per_admitted": per_admitted(seconds, r.lift_admitted),
        }
    total = {s: sum(int(o["funnel"][s]) for o in per_object.values()) for s in FUNNEL_STAGES}
    overall = FunnelRates.total(rates)
    cost = RunCost.of_entries(provenances, overall.lift_admitted, ds.meta.get("mode"), ds.meta.get("prior"))
    return {
        "run_dir": str(ds.run_dir),
        "schema_version": ds.schema_version,
        "package_version": ds.package_version,
        "meta_hash": ds.meta_hash,
        "meta": ds.meta,
        "objects": len(per_object),
        "candidates": sum(int(o["n"]) for o in per_object.values()),
        "admitted": sum(int(o["admitted"]) for o in per_object.values()),
        "funnel": total,
        "admission": overall.to_dict(),
        "cost": cost.to_dict(),
        "stale": list(ds.stale),
        "per_object": per_object,
    }
