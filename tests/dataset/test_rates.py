"""FunnelRates and RunCost on candidates with known labels; their place in report.json,
report.html and dataset_info."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from synmandex.dataset import DatasetWriter, dataset_info, open_dataset
from synmandex.dataset.rates import (
    COUNT_KEYS,
    RATE_DEFINITIONS,
    FunnelRates,
    RunCost,
    funnel_rates,
    object_seconds,
    per_admitted,
)
from synmandex.dataset.report import report_json, write_report_html
from synmandex.dataset.schema import ObjectEntry
from synmandex.errors import DatasetError, ShapeError

from .synthetic import make_entry

NAN = float("nan")
#: One candidate per label; the penetration failure has force closure, the contact one not.
LABELS = (
    "retarget", "penetration", "contact", "fc", "stable", "wrist_unreachable", "slip_or_object_loss", "", "",
)  # fmt: skip
G1 = (NAN, 0.2, -1.0, -0.01, 0.1, 0.1, 0.1, 0.3, 0.4)
COUNTS = {
    "proposals": 9, "retargeted": 8, "optimised": 8, "fc": 6, "grounded": 5, "stable": 4, "ik_valid": 3,
    "lift_admitted": 2,
}  # fmt: skip
RATES = {
    "retargeted_of_proposals": 8 / 9, "fc_of_optimised": 6 / 8, "grounded_of_optimised": 5 / 8,
    "stable_of_grounded": 4 / 5, "ik_of_grounded": 3 / 5, "lift_of_grounded": 2 / 5, "ik_of_stable": 3 / 4,
    "lift_of_stable": 2 / 4, "lift_of_ik": 2 / 3, "admitted_of_proposals": 2 / 9,
}  # fmt: skip
META = {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human", "config": {}}


def _entry(name: str, labels: tuple[str, ...], g1: tuple[float, ...], seconds: object = None) -> ObjectEntry:
    e = make_entry(name, labels=labels)
    prov = dict(e.provenance)
    if seconds is not None:
        prov["seconds"] = seconds
    return dataclasses.replace(e, metrics={**e.metrics, "g1": np.array(g1)}, provenance=prov)


def test_counts_and_every_rate_exact() -> None:
    r = funnel_rates(np.array(LABELS), np.array(G1))
    assert r.counts() == COUNTS
    assert list(r.counts()) == list(COUNT_KEYS)
    assert r.rates() == pytest.approx(RATES)
    assert list(r.rates()) == list(RATE_DEFINITIONS)
    assert r.fc_of_optimised == pytest.approx(0.75)
    assert r.ik_of_grounded == pytest.approx(0.6)
    assert r.lift_of_grounded == pytest.approx(0.4)


def test_fc_counts_g1_of_every_optimised_candidate_not_the_gate_chain() -> None:
    # the penetration failure with g1 > 0 has force closure; the retarget failure's g1 is not looked at
    r = funnel_rates(np.array(["penetration", "retarget"]), np.array([0.5, 0.5]))
    assert (r.optimised, r.fc, r.grounded) == (1, 1, 0)
    assert r.fc_of_optimised == 1.0
    assert r.rate("grounded_of_optimised") == 0.0
    # an optimised candidate whose g1 was not measured counts as no force closure
    assert funnel_rates(np.array(["contact", "contact"]), np.array([NAN, 0.1])).fc == 1


def test_zero_denominators_give_none() -> None:
    r = funnel_rates(np.array(["retarget", "retarget"]), np.array([NAN, NAN]))
    rates = r.rates()
    assert rates["retargeted_of_proposals"] == 0.0
    assert rates["admitted_of_proposals"] == 0.0
    assert all(
        v is None for k, v in rates.items() if k not in ("retargeted_of_proposals", "admitted_of_proposals")
    )
    empty = funnel_rates(np.zeros(0, dtype="<U1"), np.zeros(0))
    assert empty.counts() == dict.fromkeys(COUNT_KEYS, 0)
    assert set(empty.rates().values()) == {None}
    assert set(FunnelRates.total([]).rates().values()) == {None}
    json.dumps(r.to_dict(), allow_nan=False)  # None is null


def test_total_equals_the_rates_of_all_candidates() -> None:
    a = funnel_rates(np.array(LABELS[:4]), np.array(G1[:4]))
    b = funnel_rates(np.array(LABELS[4:]), np.array(G1[4:]))
    assert FunnelRates.total([a, b]) == funnel_rates(np.array(LABELS), np.array(G1))
    assert FunnelRates.from_counts(a.to_dict()["counts"]) == a
    assert a.to_dict()["denominators"]["fc_of_optimised"] == ["fc", "optimised"]


def test_bad_counts_and_shapes_are_refused() -> None:
    with pytest.raises(DatasetError, match=r"must not grow: ik_valid = 5 > stable = 4"):
        FunnelRates.from_counts({**COUNTS, "ik_valid": 5})
    with pytest.raises(DatasetError, match="fc = 9 > optimised = 8"):
        FunnelRates.from_counts({**COUNTS, "fc": 9})
    with pytest.raises(DatasetError, match=r"optimised \(7\) must equal retargeted \(8\)"):
        FunnelRates.from_counts({**COUNTS, "optimised": 7})
    with pytest.raises(DatasetError, match="exactly the keys"):
        FunnelRates.from_counts({**COUNTS, "admitted": 2})
    with pytest.raises(DatasetError, match=">= 0"):
        FunnelRates(**{**dict.fromkeys(COUNT_KEYS, 0), "lift_admitted": -1})
    with pytest.raises(ShapeError, match=r"both be \(N,\), got \(2,\) and \(3,\)"):
        funnel_rates(np.array(["", ""]), np.zeros(3))


def test_object_seconds_and_cost_per_admitted() -> None:
    assert object_seconds({"seconds": {"grasp": 1.5, "stable": 0.5, "total": 2.25}}) == 2.25  # total wins
    assert object_seconds({"seconds": {"grasp": 1.5, "sim": 0.25}}) == 1.75
    assert object_seconds({"seconds": 3}) == 3.0
    assert object_seconds({}) is None
    assert per_admitted(6.0, 4) == 1.5
    assert per_admitted(6.0, 0) is None
    assert per_admitted(None, 3) is None
    provs = [{"seconds": {"grasp": 2.0, "ik": 1.0, "total": 4.0}}, {"seconds": {"grasp": 1.0, "total": 2.0}}]
    cost = RunCost.of_entries(provs, 3, "right", "random", run_seconds=5.0, cpu_seconds=9.0).to_dict()
    assert cost["object_seconds"] == 6.0
    assert cost["stage_seconds"] == {"grasp": 3.0, "ik": 1.0}
    assert cost["object_seconds_per_admitted"] == 2.0
    assert cost["run_seconds_per_admitted"] == pytest.approx(5 / 3)
    assert cost["cpu_seconds_per_admitted"] == 3.0
    assert (cost["mode"], cost["prior"], cost["objects"], cost["admitted"]) == ("right", "random", 2, 3)
    none = RunCost.of_entries([{}], 0, None, None).to_dict()
    assert none["object_seconds"] is None
    assert none["object_seconds_per_admitted"] is None
    assert none["cpu_seconds_per_admitted"] is None


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("rates")
    with DatasetWriter(run, META, fsync=False) as w:
        w.write_object(_entry("mug", LABELS, G1, seconds={"grasp": 3.0, "stable": 1.0, "total": 4.5}))
        w.write_object(_entry("cup", ("retarget", "fc", "stable"), (NAN, -0.2, 0.3), seconds=2.0))
    return run


def test_report_json_rates_per_object_and_overall(run: Path) -> None:
    rep = report_json(open_dataset(run), seconds=10.0, cpu_seconds=13.0)
    old_keys = {"funnel", "per_object", "overall", "mode", "prior", "hands", "seconds", "config"}
    assert set(rep) == old_keys | {"admission", "cost", "generator"}
    assert {"funnel", "failures", "metrics", "seconds"} <= set(rep["per_object"]["mug"])
    mug = rep["per_object"]["mug"]
    assert mug["admission"]["counts"] == COUNTS
    assert mug["admission"]["rates"] == pytest.approx(RATES)
    assert mug["seconds"] == 4.5
    assert mug["seconds_per_admitted"] == 2.25
    cup = rep["per_object"]["cup"]
    assert cup["admission"]["counts"] == {
        "proposals": 3, "retargeted": 2, "optimised": 2, "fc": 1, "grounded": 1, "stable": 0, "ik_valid": 0,
        "lift_admitted": 0,
    }  # fmt: skip
    assert cup["admission"]["rates"]["fc_of_optimised"] == 0.5
    assert cup["admission"]["rates"]["lift_of_ik"] is None
    assert cup["seconds_per_admitted"] is None  # nothing admitted
    overall = rep["admission"]
    assert overall["counts"]["optimised"] == 10
    assert overall["rates"]["fc_of_optimised"] == pytest.approx(7 / 10)
    assert overall["rates"]["ik_of_grounded"] == pytest.approx(3 / 6)
    assert overall["rates"]["lift_of_grounded"] == pytest.approx(2 / 6)
    assert overall["denominators"] == {k: list(v) for k, v in RATE_DEFINITIONS.items()}
    assert rep["funnel"] == {k: v for k, v in overall["counts"].items() if k not in ("optimised", "fc")}
    cost = rep["cost"]
    assert (cost["mode"], cost["prior"], cost["objects"], cost["admitted"]) == ("bimanual", "human", 2, 2)
    assert cost["object_seconds"] == 6.5
    assert cost["object_seconds_per_admitted"] == 3.25
    assert cost["run_seconds"] == 10.0
    assert cost["run_seconds_per_admitted"] == 5.0
    assert cost["cpu_seconds_per_admitted"] == 6.5
    assert cost["stage_seconds"] == {"grasp": 3.0, "stable": 1.0}
    json.dumps(rep, allow_nan=False)


def test_report_html_shows_the_rates_also_for_an_old_report_json(run: Path) -> None:
    rep = report_json(open_dataset(run))
    for key in ("admission", "cost"):  # report.json as written before the rates
        del rep[key]
    for o in rep["per_object"].values():
        del o["admission"]
    (run / "report.json").write_text(json.dumps(rep))
    try:
        page = write_report_html(run, renders=False).read_text()
    finally:
        (run / "report.json").unlink()
    assert "<h2>Admission rates (the paper's denominators)</h2>" in page
    assert '<td class="l">fc_of_optimised</td><td>fc 7</td><td>optimised 10</td><td>70.0%</td>' in page
    assert (
        '<td class="l">lift_of_grounded</td><td>lift_admitted 2</td><td>grounded 6</td><td>33.3%</td>' in page
    )
    assert "<h2>Cost</h2>" in page
    assert "<td>75.0%</td><td>60.0%</td><td>40.0%</td>" in page  # mug: FC/optimised, IK and lift/grounded


def test_dataset_info_has_the_same_rates(run: Path) -> None:
    info = dataset_info(open_dataset(run))
    rep = report_json(open_dataset(run))
    assert info["admission"] == rep["admission"]
    for name in ("mug", "cup"):
        assert info["per_object"][name]["admission"] == rep["per_object"][name]["admission"]
        assert (
            info["per_object"][name]["seconds_per_admitted"]
            == rep["per_object"][name]["seconds_per_admitted"]
        )
    assert info["cost"]["object_seconds_per_admitted"] == 3.25
    assert info["cost"]["cpu_seconds"] is None  # only the job measures it
