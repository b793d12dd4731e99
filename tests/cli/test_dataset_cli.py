"""``synmandex dataset info``: the admission rates against the paper's denominators, as JSON
and as rich tables."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from dataset.synthetic import make_entry  # tests/dataset (pytest puts tests/ on sys.path)
from synmandex.cli import main
from synmandex.dataset import DatasetWriter

META = {"hands": ["xhand_right"], "mode": "right", "prior": "random", "config": {}}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("info")
    # box: 4 optimised, 3 with g1 > 0 (the penetration failure too), 2 grounded, both lifted
    box = make_entry("box", hands=("xhand_right",), labels=("retarget", "penetration", "fc", "", ""))
    box = dataclasses.replace(
        box,
        metrics={**box.metrics, "g1": np.array([np.nan, 0.2, -0.1, 0.3, 0.4])},
        provenance={**box.provenance, "seconds": {"grasp": 2.0, "total": 3.0}},
    )
    # can: nothing reaches grounding
    can = make_entry("can", hands=("xhand_right",), labels=("retarget", "retarget"))
    with DatasetWriter(run, META, fsync=False) as w:
        w.write_object(box)
        w.write_object(can)
    return run


def test_info_json_has_rates_and_cost(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dataset", "info", str(run), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {"objects", "candidates", "admitted", "funnel", "per_object", "meta", "admission", "cost"} <= set(
        info
    )
    rates = info["admission"]["rates"]
    assert rates["fc_of_optimised"] == 0.75
    assert rates["ik_of_grounded"] == 1.0
    assert rates["lift_of_grounded"] == 1.0
    assert rates["admitted_of_proposals"] == pytest.approx(2 / 7)
    assert info["admission"]["denominators"]["ik_of_grounded"] == ["ik_valid", "grounded"]
    can = info["per_object"]["can"]["admission"]["rates"]
    assert can["fc_of_optimised"] is None
    assert can["lift_of_grounded"] is None
    assert info["per_object"]["box"]["seconds_per_admitted"] == 1.5
    assert info["cost"]["mode"] == "right"
    assert info["cost"]["prior"] == "random"
    assert info["cost"]["object_seconds"] == pytest.approx(3.0 + 1.75)  # can: grasp 1.5 + sim 0.25


def test_info_text_prints_the_rates_tables(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dataset", "info", str(run)]) == 0
    out = capsys.readouterr().out
    assert "2 objects, 7 candidates, 2 admitted" in out
    assert "admission rates (the paper's denominators)" in out
    rows = {}
    for line in out.splitlines():
        if line.startswith("│"):
            cells = [c.strip() for c in line.split("│")[1:-1]]
            rows[cells[0]] = cells
    assert rows["fc_of_optimised"] == ["fc_of_optimised", "fc 3", "optimised 4", "75.0%"]
    assert rows["ik_of_grounded"] == ["ik_of_grounded", "ik_valid 2", "grounded 2", "100.0%"]
    assert rows["lift_of_grounded"] == ["lift_of_grounded", "lift_admitted 2", "grounded 2", "100.0%"]
    # object, proposals, optimised, grounded, admitted, FC/optimised, IK/grounded, lift/grounded,
    # admitted/proposals, seconds per admitted
    assert rows["box"] == ["box", "5", "4", "2", "2", "75.0%", "100.0%", "100.0%", "40.0%", "1.50"]
    assert rows["can"] == ["can", "2", "0", "0", "0", "-", "-", "-", "0.0%", "-"]  # zero denominators
    assert rows["all"] == ["all", "7", "4", "2", "2", "75.0%", "100.0%", "100.0%", "28.6%", "2.38"]
    assert "cost (right, prior random): object seconds 4.75, 2.38 per admitted demonstration" in out
