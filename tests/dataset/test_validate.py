"""validate_dataset finds corruption; the dataset CLI (info, validate, export) on a small store."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from synmandex.cli import main
from synmandex.dataset import DatasetWriter, funnel_counts, open_dataset, validate_dataset
from synmandex.errors import AssetNotFoundError

from .synthetic import make_entry, strip_seals

META = {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human", "config": {}}


@pytest.fixture
def run(tmp_path: Path) -> Path:
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry("mug"))
        w.write_object(make_entry("cup", labels=("", "", "contact", "wrist_unreachable"), seed=3))
    return tmp_path


def _group(run: Path, name: str):  # type: ignore[no-untyped-def]
    import zarr

    return zarr.open_group(store=str(run / "dataset.zarr" / "objects" / name), mode="r+", zarr_format=3)


def _report(run: Path, funnel: dict[str, int], per_object: dict[str, dict[str, int]]) -> None:
    body = {"funnel": funnel, "per_object": {k: {"funnel": v} for k, v in per_object.items()}}
    (run / "report.json").write_text(json.dumps(body))


def test_a_good_dataset_is_valid(run: Path) -> None:
    assert validate_dataset(run) == []
    ds = open_dataset(run)
    per = {e.name: funnel_counts(e.first_failed) for e in ds}
    total = {k: per["mug"][k] + per["cup"][k] for k in per["mug"]}
    _report(run, total, per)
    assert validate_dataset(run) == []


def test_funnel_mismatch_in_report(run: Path) -> None:
    per = {e.name: funnel_counts(e.first_failed) for e in open_dataset(run)}
    total = {k: per["mug"][k] + per["cup"][k] for k in per["mug"]}
    _report(run, {**total, "stable": total["stable"] + 1}, per)
    (problem,) = validate_dataset(run)
    assert "funnel" in problem
    assert "stable" in problem
    _report(run, total, {**per, "cup": per["mug"]})
    (problem,) = validate_dataset(run)
    assert "per_object['cup']" in problem


def test_deleted_array(run: Path) -> None:
    shutil.rmtree(run / "dataset.zarr" / "objects" / "cup" / "traj_q_hand")
    seal, read = validate_dataset(run)
    assert seal == "cup: array 'traj_q_hand' is missing (all its files deleted since commit)"
    assert "missing array 'traj_q_hand'" in read
    assert "cup" in read


def test_wrong_shape(run: Path) -> None:
    g = _group(run, "mug")
    g.create_array("q_grasp", data=np.zeros((5, 2, 11)), overwrite=True)
    problems = validate_dataset(run)
    assert "mug: array 'q_grasp' metadata zarr.json changed since commit (SHA-256 mismatch)" in problems
    assert any("q_grasp" in p and "(5, 2, 11)" in p for p in problems)


def test_bad_label(run: Path) -> None:
    g = _group(run, "mug")
    g["first_failed"][1] = "exploded"
    problems = validate_dataset(run)
    assert "mug: array 'first_failed' chunk c/0 changed since commit (SHA-256 mismatch)" in problems
    assert any("unknown failure labels ['exploded']" in p for p in problems)


def test_admitted_needs_finite_metrics_and_a_trajectory(tmp_path: Path) -> None:
    e = make_entry()
    g1 = e.metrics["g1"].copy()
    g1[3] = np.nan
    no_traj = dataclasses.replace(
        e,
        metrics={**e.metrics, "g1": g1},
        traj_candidate=e.traj_candidate[:1],
        traj_offsets=e.traj_offsets[:2],
        traj_t=e.traj_t[:7], traj_q_arm=e.traj_q_arm[:7], traj_q_hand=e.traj_q_hand[:7],
        traj_object_pose7=e.traj_object_pose7[:7], traj_phases=e.traj_phases[:1],
    )  # fmt: skip
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(no_traj)  # consistent shapes: the writer accepts it
    problems = validate_dataset(tmp_path)
    assert any("[3] have non-finite metric 'g1'" in p for p in problems)
    assert any("[3] have no rollout trajectory" in p for p in problems)


def test_wrong_dtype_and_tampered_summary(run: Path) -> None:
    g = _group(run, "cup")
    g.create_array("seed_index", data=np.arange(4, dtype=np.float64), overwrite=True)
    g = _group(run, "mug")
    g.attrs["summary"] = {**g.attrs["summary"], "n": 6}
    problems = validate_dataset(run)
    assert any("seed_index has dtype float64" in p for p in problems)
    assert "mug: attributes or metadata in zarr.json changed since commit (SHA-256 mismatch)" in problems
    strip_seals(run)  # without seals the summary is still compared with the arrays
    problems = validate_dataset(run)
    assert any("seed_index has dtype float64" in p for p in problems)
    assert any("mug: recorded summary" in p for p in problems)


def test_not_a_dataset(tmp_path: Path) -> None:
    with pytest.raises(AssetNotFoundError):
        validate_dataset(tmp_path / "nope")
    (problem,) = validate_dataset(tmp_path)
    assert "no dataset" in problem


def test_cli_info_and_validate(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dataset", "info", str(run), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["objects"] == 2
    assert info["candidates"] == 9
    assert info["admitted"] == 4
    assert info["per_object"]["cup"]["failures"] == {"contact": 1, "wrist_unreachable": 1}
    assert info["funnel"] == {
        "proposals": 9, "retargeted": 9, "grounded": 7, "stable": 6, "ik_valid": 5, "lift_admitted": 4,
    }  # fmt: skip
    assert main(["dataset", "info", str(run)]) == 0
    assert "2 objects, 9 candidates, 4 admitted" in capsys.readouterr().out
    assert main(["dataset", "validate", str(run), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert (got["valid"], got["problems"]) == (True, [])
    assert all("joint names are not the built-in hand's" in n for n in got["notes"])  # synthetic joints
    shutil.rmtree(run / "dataset.zarr" / "objects" / "mug" / "reason")
    assert main(["dataset", "validate", str(run)]) == 1
    out = capsys.readouterr().out
    assert "2 problem(s)" in out
    assert "mug: array 'reason' is missing" in out
    assert "missing array 'reason'" in out
    assert main(["dataset", "info", str(run / "nope")]) == 2
    assert "run folder not found" in capsys.readouterr().err
    assert main(["dataset", "export", str(run), "--out", str(run / "x"), "--format", "npz"]) == 2
    assert "unknown export format 'npz'; known: dexgraspbench" in capsys.readouterr().err
