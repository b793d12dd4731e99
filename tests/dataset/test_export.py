"""DexGraspBench export of admitted grasps, read back with the sim stage's importer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synmandex.cli import main
from synmandex.dataset import DatasetWriter, export_dexgraspbench
from synmandex.sim.dexgraspbench import import_dexgraspbench

from .synthetic import make_entry


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("run")
    with DatasetWriter(run, {"hands": ["xhand_right", "xhand_left"]}, fsync=False) as w:
        w.write_object(make_entry("mug"))  # admitted: candidates 0 and 3
        w.write_object(make_entry("box_a", labels=("fc", "contact"), source="box/2", seed=2))  # none admitted
    return run


def test_export_round_trips_through_the_importer(run: Path, tmp_path: Path) -> None:
    paths = export_dexgraspbench(run, tmp_path)
    assert len(paths) == 4  # 2 admitted grasps x 2 hands, nothing for box_a
    manifest = json.loads((tmp_path / "synmandex_export.json").read_text())
    rows = manifest["grasps"]
    assert [(r["candidate"], r["hand"]) for r in rows] == [
        (0, "xhand_right"), (0, "xhand_left"), (3, "xhand_right"), (3, "xhand_left"),
    ]  # fmt: skip
    assert [r["seed_index"] for r in rows] == [1, 1, 10, 10]
    assert not (tmp_path / "objects" / "box_a").exists()
    e = make_entry("mug")
    for row in rows:
        records, objects = import_dexgraspbench(tmp_path / row["file"])
        (r,) = records
        h = ["xhand_right", "xhand_left"].index(row["hand"])
        i = row["candidate"]
        assert r.object == "mug"
        assert r.hands[0].hand == row["hand"]
        np.testing.assert_allclose(r.T_world_object, e.T_world_object, atol=1e-12)
        want = e.T_world_object @ e.T_object_wrist_grasp[i, h]
        np.testing.assert_allclose(r.hands[0].T_world_wrist_grasp, want, atol=1e-9)
        want_pre = e.T_world_object @ e.T_object_wrist_pregrasp[i, h]
        np.testing.assert_allclose(r.hands[0].T_world_wrist_pregrasp, want_pre, atol=1e-9)
        np.testing.assert_array_equal(r.hands[0].q_grasp, e.q_grasp[i, h])
        np.testing.assert_array_equal(r.hands[0].q_squeeze, e.q_squeeze[i, h])
        assert objects["mug"].mass.mass_kg > 0


def test_cli_export(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dataset", "export", str(run), "--format", "dexgraspbench", "--out", str(tmp_path)]) == 0
    assert "wrote 4 grasp files" in capsys.readouterr().out
    assert len(list((tmp_path / "graspdata" / "mug").glob("*.npy"))) == 4
