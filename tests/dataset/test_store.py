"""The zarr dataset store: exact round trips, atomic commits, reopen rules, typed errors."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from synmandex.dataset import DatasetWriter, check_entry, meta_hash, open_dataset, validate_dataset
from synmandex.errors import (
    AssetNotFoundError,
    ConfigError,
    DatasetCorruptError,
    DatasetError,
    DatasetMismatchError,
    ShapeError,
)

from .synthetic import LABELS, assert_entries_equal, make_entry

META = {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human", "config": {"seeds": 5}}


def test_round_trip_is_exact(tmp_path: Path) -> None:
    e = make_entry()
    assert e.traj_candidate.tolist() == [0, 3]
    assert np.diff(e.traj_offsets).tolist() == [7, 4]  # ragged
    with DatasetWriter(tmp_path, META) as w:
        w.write_object(e)
        assert w.finished() == {"mug"}
    ds = open_dataset(tmp_path)
    assert ds.objects == ("mug",)
    assert ds.meta == META
    assert ds.meta_hash == meta_hash(META)
    got = ds.entry("mug")
    assert_entries_equal(e, got)
    assert got.trajectory(1)["q_hand"].shape == (4, 2, 12)
    np.testing.assert_array_equal(ds.admitted("mug"), [True, False, False, True, False])
    assert ds.summary("mug")["funnel"]["lift_admitted"] == 2
    assert [x.name for x in ds] == ["mug"]


def test_round_trip_keeps_other_dtypes_and_empty_arrays(tmp_path: Path) -> None:
    e = make_entry(name="box_2", hands=("xhand_right",), labels=("fc", "retarget"))  # K = 0, T = 0
    e = type(e)(
        **{**e.__dict__, "first_failed": e.first_failed.astype(object), "reason": e.reason.astype("<U40")}
    )
    with DatasetWriter(tmp_path, {"hands": ["xhand_right"]}, fsync=False) as w:
        w.write_object(e)
    got = open_dataset(tmp_path).entry("box_2")
    assert got.first_failed.dtype == object
    assert got.reason.dtype == np.dtype("<U40")
    assert got.traj_q_arm.shape == (0, 1, 6)
    assert_entries_equal(e, got)


def test_write_validates_and_refuses_duplicates(tmp_path: Path) -> None:
    e = make_entry()
    bad = type(e)(**{**e.__dict__, "q_grasp": e.q_grasp[:, :, :5]})
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        with pytest.raises(ShapeError, match="q_grasp"):
            w.write_object(bad)
        assert w.finished() == set()
        w.write_object(e)
        with pytest.raises(DatasetError, match="already committed"):
            w.write_object(e)
        e2 = make_entry(seed=7)
        w.write_object(e2, replace=True)
        assert_entries_equal(open_dataset(tmp_path).entry("mug"), e2)
        assert sorted(p.name for p in (tmp_path / "dataset.zarr" / "objects").iterdir()) == [
            "mug",
            "zarr.json",
        ]
        with pytest.raises(ConfigError, match="cannot name a dataset group"):
            w.write_object(make_entry(name=".hidden"))
        with pytest.raises(DatasetError, match="hands"):
            w.write_object(make_entry(name="cup", hands=("xhand_right",)))


def test_reopen_rules(tmp_path: Path) -> None:
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry())
        with pytest.raises(DatasetError, match="another DatasetWriter"):
            DatasetWriter(tmp_path, META)
    reordered = dict(reversed(list(META.items())))
    with DatasetWriter(tmp_path, reordered) as w:  # same meta, other key order: resumes
        assert w.finished() == {"mug"}
    other = {**META, "config": {"seeds": 6}}
    with pytest.raises(DatasetMismatchError, match="config"):
        DatasetWriter(tmp_path, other)
    with DatasetWriter(tmp_path, other, overwrite=True) as w:
        assert w.finished() == set()
    assert open_dataset(tmp_path).meta == other
    with pytest.raises(ConfigError, match="JSON"):
        DatasetWriter(tmp_path / "x", {"a": object()})


def test_stale_tmp_is_not_finished_and_is_cleaned(tmp_path: Path) -> None:
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry())
    objects = tmp_path / "dataset.zarr" / "objects"
    # a crashed writer's half-written group: a real group missing arrays
    with DatasetWriter(tmp_path / "other", META, fsync=False) as w:
        w.write_object(make_entry(name="cup"))
    (tmp_path / "other" / "dataset.zarr" / "objects" / "cup").rename(objects / ".tmp-cup-99999")
    for p in list((objects / ".tmp-cup-99999").iterdir())[:3]:
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    ds = open_dataset(tmp_path)
    assert ds.objects == ("mug",)
    assert ds.stale == (".tmp-cup-99999",)
    with DatasetWriter(tmp_path, META) as w:
        assert w.finished() == {"mug"}
        assert not (objects / ".tmp-cup-99999").exists()


_KILL_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from dataset.synthetic import make_entry
    from synmandex.dataset import DatasetWriter
    w = DatasetWriter({run!r}, {meta!r})
    print("ready", flush=True)
    for i in range(1000):
        if f"obj{{i:04d}}" not in w.finished():
            w.write_object(make_entry(name=f"obj{{i:04d}}", lengths=[3000, 2000], seed=i))
    """
)


def _kill_mid_write(run: Path) -> None:
    """Start a writer, SIGKILL it while a temporary group exists after one more commit."""
    script = _KILL_SCRIPT.format(tests=str(Path(__file__).parents[1]), run=str(run), meta=META)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    objects = run / "dataset.zarr" / "objects"
    before = len([p for p in objects.iterdir() if not p.name.startswith(".")])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        names = [p.name for p in objects.iterdir()]
        done = [n for n in names if not n.startswith(".")]
        if len(done) > before + 1 and any(n.startswith(".tmp-") for n in names):
            break
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_sigkill_mid_write_leaves_whole_objects_or_none(tmp_path: Path) -> None:
    run = tmp_path / "run"
    seen_partial = 0
    for _ in range(4):
        _kill_mid_write(run)
        ds = open_dataset(run)
        seen_partial += bool(ds.stale)
        for name in ds.objects:  # every visible object is whole and exactly what was written
            got = ds.entry(name)
            assert_entries_equal(got, make_entry(name=name, lengths=[3000, 2000], seed=int(name[3:])))
        if seen_partial:
            break
    assert seen_partial >= 1  # at least one kill landed mid-write
    with DatasetWriter(run, META) as w:
        assert w.finished() == set(ds.objects)
    assert not [p for p in (run / "dataset.zarr" / "objects").iterdir() if p.name.startswith(".")]
    assert not validate_dataset(run)


def test_typed_errors_for_bad_stores(tmp_path: Path) -> None:
    with pytest.raises(AssetNotFoundError, match="not found"):
        open_dataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="no dataset"):
        open_dataset(tmp_path)
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry())
    root = tmp_path / "dataset.zarr" / "zarr.json"
    meta = json.loads(root.read_text())
    meta["attributes"]["schema_version"] = 99
    root.write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match="schema version 99"):
        open_dataset(tmp_path)
    with pytest.raises(DatasetError, match="schema version"):
        DatasetWriter(tmp_path, META)
    meta["attributes"]["schema_version"] = 1
    root.write_text(json.dumps(meta))
    shutil.rmtree(tmp_path / "dataset.zarr" / "objects" / "mug" / "q_grasp")
    ds = open_dataset(tmp_path)
    with pytest.raises(DatasetCorruptError, match="mug: array 'q_grasp' is missing"):
        ds.entry("mug")
    with pytest.raises(DatasetError, match="missing array 'q_grasp'"):
        ds.entry("mug", verify=False)
    with pytest.raises(DatasetError, match="no object 'cup'; objects: mug"):
        ds.entry("cup")


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for folders): a snapshot to compare."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes() for p in sorted(root.rglob("*"))}


def test_lost_root_zarr_json_is_refused_not_wiped(tmp_path: Path) -> None:
    """Issue 22, item 2a: a run whose root zarr.json is gone is refused; its objects stay."""
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry())
    (tmp_path / "dataset.zarr" / "zarr.json").unlink()
    before = _tree(tmp_path)
    for overwrite in (False, True):
        with pytest.raises(DatasetError, match=r"no root zarr\.json but holds 1 object folder.*\(mug\)"):
            DatasetWriter(tmp_path, META, overwrite=overwrite)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize(
    "make",
    [
        lambda d: (d.mkdir(), (d / "notes.txt").write_text("mine")),
        lambda d: (
            d.mkdir(),
            (d / "zarr.json").write_text('{"zarr_format": 3, "node_type": "group", "attributes": {}}'),
        ),
        lambda d: (d.mkdir(), (d / "zarr.json").write_bytes(b"\x00\xff binary")),
        lambda d: d.write_text("a file, not a folder"),
    ],
    ids=["user-files", "foreign-zarr-group", "garbled-root", "a-file"],
)
def test_foreign_dataset_folder_is_refused_not_emptied(
    tmp_path: Path, make: Callable[[Path], object]
) -> None:
    """Issue 22, item 2b: a dataset.zarr synmandex did not write is never emptied."""
    make(tmp_path / "dataset.zarr")
    before = _tree(tmp_path)
    for overwrite in (False, True):
        with pytest.raises(
            DatasetError, match="not recognisably a synmandex dataset; refused, nothing was touched"
        ):
            DatasetWriter(tmp_path, META, overwrite=overwrite)
    assert _tree(tmp_path) == before  # the lock file it created is gone again


def test_empty_dataset_folder_is_used(tmp_path: Path) -> None:
    (tmp_path / "dataset.zarr").mkdir()
    with DatasetWriter(tmp_path, META, fsync=False) as w:
        w.write_object(make_entry())
    assert open_dataset(tmp_path).objects == ("mug",)


def test_synthetic_entry_is_valid() -> None:
    check_entry(make_entry())
    assert len(LABELS) == 5
