"""``synmandex dataset info``: the admission rates against the paper's denominators, as JSON
and as rich tables."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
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


# ------------------------------------------- issue 22, item 7: damaged metadata, one error line


def _garble(path: Path) -> None:
    path.write_text(path.read_text()[:-30])  # cut inside the JSON


def _retype(path: Path) -> None:
    doc = json.loads(path.read_text())
    assert doc["data_type"] == "float64"
    doc["data_type"] = "int32"
    path.write_text(json.dumps(doc))


def _drop_seals(store: Path) -> None:
    """Make ``store`` one written before checksums (no seal on the root or the objects)."""
    for node in (store, *sorted(p for p in (store / "objects").iterdir() if p.is_dir())):
        doc = json.loads((node / "zarr.json").read_text())
        del doc["attributes"]["checksums"]
        (node / "zarr.json").write_text(json.dumps(doc))


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The single ``error: ...`` line the command printed to stderr (no traceback)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: "), err
    return err[0]


_CHANGED = "metadata zarr.json changed since commit"
#: (store-relative file, damage, what the error line names)
DAMAGED_METADATA = [
    pytest.param(
        "objects/box/zarr.json", _garble, "box: object group zarr.json cannot be read (JSON", id="object"
    ),
    pytest.param("objects/box/q_grasp/zarr.json", _retype, f"box: array 'q_grasp' {_CHANGED}", id="dtype"),
    pytest.param("objects/box/metrics/zarr.json", _garble, f"box: group 'metrics' {_CHANGED}", id="metrics"),
    pytest.param("objects/zarr.json", _garble, f"group 'objects' {_CHANGED}", id="objects-garbled"),
    pytest.param("objects/zarr.json", Path.unlink, "group 'objects' is missing", id="objects-deleted"),
]


@pytest.mark.parametrize(("rel", "damage", "expected"), DAMAGED_METADATA)
def test_info_refuses_damaged_metadata_with_one_error_line(
    rel: str,
    damage: Callable[[Path], None],
    expected: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``dataset info`` reads only attributes and two arrays: an edited dtype or a garbled
    group elsewhere used to pass unnoticed."""
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry("box", hands=("xhand_right",)))
    damage(tmp_path / "dataset.zarr" / rel)
    assert main(["dataset", "info", str(tmp_path)]) == 2
    line = _one_error_line(capsys)
    assert "the dataset is damaged" in line
    assert expected in line
    assert main(["dataset", "validate", str(tmp_path), "--json"]) == 1
    got = json.loads(capsys.readouterr().out)
    assert any(expected in p for p in got["problems"]), got["problems"]


def test_unsealed_store_with_a_garbled_objects_group_is_invalid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A store written before checksums: its objects/zarr.json was never read, so garbling it
    passed ``validate`` and ``info``."""
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry("box", hands=("xhand_right",)))
    store = tmp_path / "dataset.zarr"
    _drop_seals(store)
    assert main(["dataset", "validate", str(tmp_path)]) == 0
    capsys.readouterr()
    _garble(store / "objects" / "zarr.json")
    expected = "group 'objects' zarr.json cannot be read (JSONDecodeError"
    assert main(["dataset", "validate", str(tmp_path), "--json"]) == 1
    assert any(expected in p for p in json.loads(capsys.readouterr().out)["problems"])
    assert main(["dataset", "info", str(tmp_path)]) == 2
    assert expected in _one_error_line(capsys)


def test_unsealed_store_with_a_garbled_array_metadata_fails_info(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry("box", hands=("xhand_right",)))
    _drop_seals(tmp_path / "dataset.zarr")
    _garble(tmp_path / "dataset.zarr" / "objects" / "box" / "q_grasp" / "zarr.json")
    assert main(["dataset", "info", str(tmp_path)]) == 2
    assert "box: node 'q_grasp' zarr.json cannot be read" in _one_error_line(capsys)
