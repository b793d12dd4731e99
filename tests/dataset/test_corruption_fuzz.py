"""Corruption fuzz: every file of a small store deleted, truncated and bit-flipped in turn.

Issue 22's acceptance: ``validate`` reports a problem in every case that changes any value
(here: every case, as the seals hash every byte) and never raises. Seeded and bounded: one
object, about 50 files, three damages each.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synmandex.cli import main
from synmandex.dataset import DatasetWriter, check_dataset

from .synthetic import make_entry

META = {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human", "config": {}}
DAMAGES = ("delete", "truncate", "flip")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("fuzz")
    with DatasetWriter(run, META, fsync=False) as w:
        w.write_object(make_entry("mug", seed=5))
    assert check_dataset(run).valid
    return run


def _damage(path: Path, how: str, rng: np.random.Generator) -> None:
    data = path.read_bytes()
    if how == "delete":
        path.unlink()
    elif how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    else:  # one bit of one byte, anywhere in the file
        i = int(rng.integers(len(data)))
        path.write_bytes(data[:i] + bytes([data[i] ^ (1 << int(rng.integers(8)))]) + data[i + 1 :])


def _values(store: Path, path: Path) -> object:
    """What ``path`` means: a zarr.json's parsed JSON, a chunk's decoded array (``None``:
    missing or unreadable), so that a damage that changes no value can be told apart."""
    import zarr

    try:
        if path.name == "zarr.json":
            return json.loads(path.read_bytes())
        folder = path.parent
        while not (folder / "zarr.json").is_file():  # up to the array
            folder = folder.parent
        return np.asarray(zarr.open_array(store=str(folder), mode="r", zarr_format=3)[...]).tolist()
    except Exception:
        return None


def test_every_damage_to_every_file_is_reported_without_a_traceback(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rng = np.random.default_rng(22)
    store = run / "dataset.zarr"
    files = sorted(p for p in store.rglob("*") if p.is_file())
    assert len(files) > 40  # root, objects, the object group, 22 arrays' metadata and chunks
    missed, changed = [], 0
    for path in files:
        original = path.read_bytes()
        before = _values(store, path)
        for how in DAMAGES:
            _damage(path, how, rng)
            try:
                changes_a_value = _values(store, path) != before
                result = check_dataset(run)  # must not raise, whatever the damage
            finally:
                path.write_bytes(original)
            changed += changes_a_value
            if changes_a_value and result.valid:
                missed.append(f"{how} {path.relative_to(store)}")
    assert changed > 2 * len(files)  # nearly every damage changes a value
    assert missed == []
    assert check_dataset(run).valid  # every file restored


def test_validate_json_lists_a_truncated_chunk(run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    chunk = run / "dataset.zarr" / "objects" / "mug" / "q_grasp" / "c" / "0" / "0" / "0"
    original = chunk.read_bytes()
    chunk.write_bytes(original[:20])
    try:
        assert main(["dataset", "validate", str(run), "--json"]) == 1
    finally:
        chunk.write_bytes(original)
    got = json.loads(capsys.readouterr().out)
    assert got["valid"] is False
    assert "mug: array 'q_grasp' chunk c/0/0/0 changed since commit (SHA-256 mismatch)" in got["problems"]
    # the read itself failed too, reported with the array named instead of a zstd traceback
    assert any("array 'q_grasp' cannot be read" in p for p in got["problems"])
