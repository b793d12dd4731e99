"""Admission rates against the paper's denominators, and what the job cost per admitted grasp.

:class:`FunnelRates` holds the counts of one object (or of a whole run) at every funnel stage
(:data:`~synmandex.dataset.schema.FUNNEL_STAGES`) plus two more:

- ``optimised``: candidates that reached grounding (force-closure optimisation, or for the
  ``retarget-only`` prior the closing of the fingers), that is every candidate whose
  ``first_failed`` is not ``retarget``; equal to ``retargeted``;
- ``fc``: optimised candidates with force closure, ``g1 > 0`` (the FC gate's test), whatever
  the penetration and contact gates said. The paper's "FC success" is "the percentage of
  optimized grasp candidates with positive discretized force-closure margin", a per-gate
  share, and the pipeline measures ``g1`` for every optimised candidate, so ``fc`` does not
  depend on the gate order (penetration, contact, FC). The chained share (all three gates
  passed) is ``grounded_of_optimised``.

Each rate (:data:`RATE_DEFINITIONS`) is one count over another; ``None`` when the denominator
is 0. The paper's table ``admission`` reads: FC among optimised = ``fc_of_optimised``,
IK-valid among grounded = ``ik_of_grounded``, lift-admitted among grounded =
``lift_of_grounded``. Our six-direction floating-hand check sits between grounding and IK, so
``ik_valid`` and ``lift_admitted`` candidates also passed ``stable``; ``ik_of_stable`` and
``lift_of_stable`` give the rates against the floating-hand-validated keyframes.

:class:`RunCost` is the job's cost per admitted demonstration (an admitted candidate; a
bimanual pair counts once).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from synmandex.dataset.schema import FUNNEL_STAGES, funnel_counts
from synmandex.errors import DatasetError, ShapeError

__all__ = [
    "COUNT_KEYS",
    "RATE_DEFINITIONS",
    "FunnelRates",
    "RunCost",
    "funnel_rates",
    "object_seconds",
    "per_admitted",
]

#: The counts a :class:`FunnelRates` holds, in funnel order.
COUNT_KEYS = ("proposals", "retargeted", "optimised", "fc", "grounded", "stable", "ik_valid", "lift_admitted")

#: Every rate as ``(numerator, denominator)``, both :data:`COUNT_KEYS`.
RATE_DEFINITIONS: dict[str, tuple[str, str]] = {
    "retargeted_of_proposals": ("retargeted", "proposals"),
    "fc_of_optimised": ("fc", "optimised"),  # paper: 86.4 % FC among optimised
    "grounded_of_optimised": ("grounded", "optimised"),  # penetration, contact and FC gates all passed
    "stable_of_grounded": ("stable", "grounded"),
    "ik_of_grounded": ("ik_valid", "grounded"),  # paper: 82.3 % IK-valid among grounded
    "lift_of_grounded": ("lift_admitted", "grounded"),  # paper: 65.8 % lift-admitted among grounded
    "ik_of_stable": ("ik_valid", "stable"),
    "lift_of_stable": ("lift_admitted", "stable"),
    "lift_of_ik": ("lift_admitted", "ik_valid"),
    "admitted_of_proposals": ("lift_admitted", "proposals"),
}


def per_admitted(seconds: float | None, admitted: int) -> float | None:
    """``seconds / admitted``; ``None`` when either is unknown or nothing was admitted."""
    if seconds is None or admitted <= 0:
        return None
    return float(seconds) / admitted


@dataclasses.dataclass(frozen=True)
class FunnelRates:
    """Candidate counts at each stage (:data:`COUNT_KEYS`, module docstring); rates derived.

    Raises:
        DatasetError: a negative count, or counts that do not shrink along the funnel
            (``fc <= optimised == retargeted``). ``fc >= grounded`` holds while the FC gate
            tests the stored ``g1``, but is not required of the counts.
    """

    proposals: int
    retargeted: int
    optimised: int
    fc: int
    grounded: int
    stable: int
    ik_valid: int
    lift_admitted: int

    def __post_init__(self) -> None:
        c = self.counts()
        if any(v < 0 for v in c.values()):
            raise DatasetError(f"funnel counts must be >= 0, got {c}")
        if self.optimised != self.retargeted:
            raise DatasetError(f"optimised ({self.optimised}) must equal retargeted ({self.retargeted})")
        chain = ("proposals", "retargeted", "grounded", "stable", "ik_valid", "lift_admitted")
        for a, b in (*itertools.pairwise(chain), ("optimised", "fc")):
            if c[b] > c[a]:
                raise DatasetError(f"funnel counts must not grow: {b} = {c[b]} > {a} = {c[a]}")

    def counts(self) -> dict[str, int]:
        """:data:`COUNT_KEYS` to counts."""
        return {k: int(getattr(self, k)) for k in COUNT_KEYS}

    def rate(self, name: str) -> float | None:
        """Rate ``name`` of :data:`RATE_DEFINITIONS`; ``None`` when its denominator is 0."""
        num, den = RATE_DEFINITIONS[name]
        d = int(getattr(self, den))
        return int(getattr(self, num)) / d if d else None

    def rates(self) -> dict[str, float | None]:
        """Every rate of :data:`RATE_DEFINITIONS`, in that order."""
        return {name: self.rate(name) for name in RATE_DEFINITIONS}

    @property
    def fc_of_optimised(self) -> float | None:
        """Optimised candidates with ``g1 > 0`` / optimised (paper: FC among optimised)."""
        return self.rate("fc_of_optimised")

    @property
    def ik_of_grounded(self) -> float | None:
        """``ik_valid / grounded`` (paper: IK-valid among grounded)."""
        return self.rate("ik_of_grounded")

    @property
    def lift_of_grounded(self) -> float | None:
        """``lift_admitted / grounded`` (paper: lift-admitted among grounded)."""
        return self.rate("lift_of_grounded")

    def to_dict(self) -> dict[str, Any]:
        """``{"counts": ..., "rates": ..., "denominators": {rate: [numerator, denominator]}}``."""
        return {
            "counts": self.counts(),
            "rates": self.rates(),
            "denominators": {k: list(v) for k, v in RATE_DEFINITIONS.items()},
        }

    @classmethod
    def from_counts(cls, counts: Mapping[str, int]) -> FunnelRates:
        """From a :data:`COUNT_KEYS` mapping (``to_dict()["counts"]``); unknown keys are refused.

        Raises:
            DatasetError: missing or unknown keys, or inconsistent counts.
        """
        if set(counts) != set(COUNT_KEYS):
            raise DatasetError(f"funnel counts need exactly the keys {COUNT_KEYS}, got {sorted(counts)}")
        return cls(**{k: int(counts[k]) for k in COUNT_KEYS})

    @classmethod
    def total(cls, parts: Iterable[FunnelRates]) -> FunnelRates:
        """The counts of several objects added up (the run's rates); zeros for none."""
        sums = dict.fromkeys(COUNT_KEYS, 0)
        for p in parts:
            for k, v in p.counts().items():
                sums[k] += v
        return cls.from_counts(sums)


def funnel_rates(first_failed: np.ndarray, g1: np.ndarray) -> FunnelRates:
    """The :class:`FunnelRates` of one object's candidates.

    Args:
        first_failed: (N,) str first-failed labels (``""`` for admitted).
        g1: (N,) float64 force-closure margin ``Q_FC``, NaN where not measured (a NaN of an
            optimised candidate counts as no force closure).

    Raises:
        ShapeError: the arrays are not both (N,).
    """
    labels = np.asarray(first_failed)
    q = np.asarray(g1, dtype=np.float64)
    if labels.ndim != 1 or q.shape != labels.shape:
        raise ShapeError(f"first_failed and g1 must both be (N,), got {labels.shape} and {q.shape}")
    funnel = funnel_counts(labels)
    optimised = labels != "retarget"  # (N,) reached grounding
    with np.errstate(invalid="ignore"):
        fc = int(np.sum(optimised & (q > 0)))
    return FunnelRates(**{s: funnel[s] for s in FUNNEL_STAGES}, optimised=int(optimised.sum()), fc=fc)


def object_seconds(provenance: Mapping[str, Any]) -> float | None:
    """An entry's wall seconds from ``provenance["seconds"]``: a number, or a dict of per-stage
    seconds whose ``total`` is used when present (it covers every stage), else their sum;
    ``None`` when absent."""
    s = provenance.get("seconds")
    if isinstance(s, Mapping):
        if isinstance(s.get("total"), int | float):
            return float(s["total"])
        return float(sum(float(v) for v in s.values()))
    return float(s) if isinstance(s, int | float) and not isinstance(s, bool) else None


@dataclasses.dataclass(frozen=True)
class RunCost:
    """What a run spent per admitted demonstration.

    Attributes:
        mode, prior: the run's (``bimanual``/``right``/``left``; ``human``/``random``/...).
        objects, admitted: committed objects and their admitted candidates.
        object_seconds: wall seconds of every object's funnel (:func:`object_seconds`),
            summed; with one process per object and one torch thread each (the pool's layout)
            this is the CPU time the funnels took. ``None`` when no entry records seconds.
        stage_seconds: per-stage wall seconds summed over the objects (``prepare``, ``grasp``,
            ``stable``, ``ik``, ``rollout``, ...; ``total`` left out).
        run_seconds: the job's wall time (``None`` when unknown); after a ``--resume`` only
            that invocation's.
        cpu_seconds: user + system CPU seconds of the job's processes (the driver and its
            workers, :func:`synmandex.cputime.process_tree_cpu_seconds`); ``None`` when
            unknown: Ray tasks, a ``--resume`` that skipped committed objects, a report made
            without the job.
    """

    mode: str | None
    prior: str | None
    objects: int
    admitted: int
    object_seconds: float | None
    stage_seconds: dict[str, float]
    run_seconds: float | None
    cpu_seconds: float | None

    def to_dict(self) -> dict[str, Any]:
        """The fields plus ``*_per_admitted`` of each seconds figure (``None`` when none admitted)."""
        out = dataclasses.asdict(self)
        for key in ("object_seconds", "run_seconds", "cpu_seconds"):
            out[f"{key}_per_admitted"] = per_admitted(getattr(self, key), self.admitted)
        return out

    @classmethod
    def of_entries(
        cls,
        provenances: Iterable[Mapping[str, Any]],
        admitted: int,
        mode: str | None,
        prior: str | None,
        run_seconds: float | None = None,
        cpu_seconds: float | None = None,
    ) -> RunCost:
        """Sum the entries' ``provenance["seconds"]`` (one provenance per object)."""
        n, total, known = 0, 0.0, False
        stages: dict[str, float] = {}
        for p in provenances:
            n += 1
            s = object_seconds(p)
            if s is not None:
                total, known = total + s, True
            per_stage = p.get("seconds")
            if isinstance(per_stage, Mapping):
                for k, v in per_stage.items():
                    if k != "total" and isinstance(v, int | float):
                        stages[k] = stages.get(k, 0.0) + float(v)
        return cls(
            mode=mode,
            prior=prior,
            objects=n,
            admitted=int(admitted),
            object_seconds=total if known else None,
            stage_seconds=stages,
            run_seconds=run_seconds,
            cpu_seconds=cpu_seconds,
        )
