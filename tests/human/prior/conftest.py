"""Fixtures of the prior tests: a small box object (a mesh file, own cache) and grasps on it."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import pytest
import trimesh

from synmandex.human.synthesis import HumanGraspSet, SynthConfig, save_grasp_set, synthesize_grasps
from synmandex.objects import PreparedObject, prepare


class BoxData(NamedTuple):
    """A prepared box, its mesh file and cache, and a data folder with 30 synthesised grasps."""

    mesh: Path
    cache: Path
    obj: PreparedObject
    grasps: HumanGraspSet
    data_dir: Path


@pytest.fixture(scope="session")
def box_data(tmp_path_factory: pytest.TempPathFactory) -> BoxData:
    root = tmp_path_factory.mktemp("prior-box")
    mesh = root / "box.obj"
    trimesh.creation.box((0.06, 0.05, 0.09)).export(mesh)
    cache = root / "cache"
    obj = prepare(str(mesh), cache_dir=cache)
    grasps = synthesize_grasps(obj, 30, SynthConfig(seed=0))
    data = root / "data"
    save_grasp_set(grasps, data / "box")
    return BoxData(mesh, cache, obj, grasps, data)
