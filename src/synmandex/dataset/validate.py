"""Checks of a stored dataset (``synmandex dataset validate``) and its summary (``dataset info``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from synmandex.dataset.rates import FunnelRates, RunCost, object_seconds, per_admitted
from synmandex.dataset.schema import FUNNEL_STAGES, ObjectEntry, check_entry, funnel_counts
from synmandex.dataset.store import Dataset, open_dataset
from synmandex.errors import AssetNotFoundError, DatasetError

__all__ = ["dataset_info", "entry_problems", "validate_dataset"]

#: dtype kinds the schema asks for: f float, i signed integer, b bool.
_KINDS = {
    "T_world_object": "f", "object_yaw": "f", "seed_index": "i", "T_object_wrist_pregrasp": "f",
    "q_pregrasp": "f", "T_object_wrist_grasp": "f", "q_grasp": "f", "q_squeeze": "f", "contact_links": "b",
    "contact_points": "f", "contact_normals": "f", "traj_candidate": "i", "traj_offsets": "i",
    "traj_t": "f", "traj_q_arm": "f", "traj_q_hand": "f", "traj_object_pose7": "f", "traj_phases": "i",
}  # fmt: skip


def entry_problems(e: ObjectEntry) -> list[str]:
    """What is wrong with one entry (empty when nothing): shapes and labels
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


def _report_problems(run_dir: Path, funnels: dict[str, dict[str, int]]) -> list[str]:
    path = run_dir / "report.json"
    if not path.is_file():
        return []
    try:
        report = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        return [f"{path}: not JSON ({exc})"]
    out = []
    total = {s: sum(f[s] for f in funnels.values()) for s in FUNNEL_STAGES}
    if report.get("funnel") != total:
        out.append(f"{path}: funnel {report.get('funnel')} != the stored entries' {total}")
    per_object = report.get("per_object", {})
    if set(per_object) != set(funnels):
        out.append(f"{path}: per_object names {sorted(per_object)} != the stored objects {sorted(funnels)}")
    for name in sorted(set(per_object) & set(funnels)):
        got = per_object[name].get("funnel")
        if got != funnels[name]:
            out.append(f"{path}: per_object[{name!r}].funnel {got} != the stored entry's {funnels[name]}")
    return out


def validate_dataset(run_dir: str | Path) -> list[str]:
    """Every problem found in ``RUN_DIR``'s dataset; an empty list means it is valid.

    Checks: the store opens at this schema version; every committed object reads (no missing
    array or attribute) and passes :func:`entry_problems`; its hands are the run's; the counts
    recorded at commit match the arrays; ``report.json`` (when present) has the stored
    entries' funnel, overall and per object. Half-written (hidden) folders are not objects
    and are not problems.

    Raises:
        AssetNotFoundError: ``run_dir`` does not exist.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise AssetNotFoundError(f"run folder not found: {run}")
    try:
        ds = open_dataset(run)
    except DatasetError as exc:
        return [str(exc)]
    problems: list[str] = []
    funnels: dict[str, dict[str, int]] = {}
    hands = ds.meta.get("hands")
    for name in ds.objects:
        try:
            e = ds.entry(name, check=False)
            summary = ds.summary(name)
        except DatasetError as exc:
            problems.append(str(exc))
            continue
        found = entry_problems(e)
        problems += found
        if e.name != name:
            problems.append(f"{name}: the group holds an entry named {e.name!r}")
        if hands is not None and list(e.hands) != list(hands):
            problems.append(f"{name}: hands {list(e.hands)}, the run's are {hands}")
        if found:
            continue
        funnels[name] = funnel_counts(e.first_failed)
        if summary.get("funnel") != funnels[name] or summary.get("n") != e.n:
            problems.append(f"{name}: recorded summary {summary} does not match its arrays")
    if not problems:
        problems += _report_problems(run, funnels)
    return problems


def dataset_info(ds: Dataset) -> dict[str, Any]:
    """Per object ``n``, ``admitted``, ``funnel``, ``failures`` (from the commit summaries) and
    ``admission`` (:meth:`~synmandex.dataset.rates.FunnelRates.to_dict`, from the labels and
    ``g1``), the total ``funnel`` and ``admission``, the ``cost`` (from the entries'
    provenance; no run or CPU seconds: report.json has the job's) and the run's meta."""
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
