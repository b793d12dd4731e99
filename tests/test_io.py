"""Atomic writes: content, suffix of the temporary, nothing left behind on failure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from synmandex._io import atomic_write, atomic_write_bytes


def test_atomic_write_bytes_creates_folders_and_replaces(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "x.json"
    atomic_write_bytes(target, b"one")
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["x.json"]


def test_atomic_write_keeps_the_suffix_for_numpy(tmp_path: Path) -> None:
    target = tmp_path / "arrays.npz"
    atomic_write(target, lambda p: np.savez(p, a=np.arange(3)))  # savez appends .npz otherwise
    np.testing.assert_array_equal(np.load(target)["a"], np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["arrays.npz"]


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "x.txt"
    target.write_text("old")

    def boom(p: Path) -> None:
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_atomic_write_gives_the_umask_permissions(tmp_path: Path) -> None:
    import os
    import stat

    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "r.json", b"{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "r.json").stat().st_mode) == 0o644


# --- the restricted reader of pickled .npy files -------------------------------------------


class _Shell:
    """Pickles as a call of ``os.system(command)``: what a hostile .npy would hold."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self) -> tuple[object, tuple[str]]:
        import os

        return os.system, (self.command,)


class _Exec:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return exec, ("raise SystemExit('ran')",)


def write_hostile_npy(path: Path, payload: object) -> None:
    """An .npy file with an object-dtype header whose pickled payload is ``payload``."""
    import pickle

    from numpy.lib import format as npy_format

    with path.open("wb") as fh:
        npy_format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": ()})
        pickle.dump(payload, fh, protocol=3)


@pytest.mark.parametrize("wrap", [lambda x: x, lambda x: {"grasp_qpos": np.zeros(3), "evil": [x]}])
def test_load_pickled_npy_refuses_code(tmp_path: Path, wrap: object) -> None:
    from synmandex._io import load_pickled_npy
    from synmandex.errors import DatasetError

    marker = tmp_path / "pwned"
    f = tmp_path / "grasp.npy"
    write_hostile_npy(f, wrap(_Shell(f"touch {marker}")))  # type: ignore[operator]
    with pytest.raises(DatasetError, match=r"'posix\.system'.*refused"):
        load_pickled_npy(f)
    assert not marker.exists()
    write_hostile_npy(f, _Exec())
    with pytest.raises(DatasetError, match=r"'builtins\.exec'"):
        load_pickled_npy(f)


def test_load_pickled_npy_round_trips_numpy_pickles(tmp_path: Path) -> None:
    from synmandex._io import load_pickled_npy

    data = {
        "obj_pose": np.arange(7, dtype=np.float64),
        "q": np.ones((2, 3), np.float32),
        "fortran": np.asfortranarray(np.arange(6).reshape(2, 3)),
        "names": np.array(["thumb", "index"]),
        "record": np.array([(1, 2.5)], dtype=[("i", "<i4"), ("x", "<f8")]),
        "objects": np.array([1, "a", None], dtype=object),
        "scalars": (np.float64(2.0), np.int64(-3), np.bool_(True), np.complex128(1j), np.str_("s")),
        "plain": [1, 2.0, "s", b"b", None, True, 3j, {1, 2}, frozenset({3}), slice(1, 2), bytearray(b"x")],
        "obj_path": "objects/cyl",
    }
    f = tmp_path / "g.npy"
    np.save(f, np.asarray(data, dtype=object), allow_pickle=True)
    back = load_pickled_npy(f).item()
    assert set(back) == set(data)
    for k in ("obj_pose", "q", "fortran", "names", "record", "objects"):
        np.testing.assert_array_equal(back[k], data[k])
        assert back[k].dtype == data[k].dtype
    assert back["scalars"] == data["scalars"]
    assert [type(x) for x in back["scalars"]] == [type(x) for x in data["scalars"]]
    assert back["plain"] == data["plain"]
    plain = np.arange(5.0)  # no objects: read without unpickling
    np.save(f, plain)
    np.testing.assert_array_equal(load_pickled_npy(f), plain)


def test_load_pickled_npy_broken_files(tmp_path: Path) -> None:
    from synmandex._io import load_pickled_npy
    from synmandex.errors import DatasetError

    f = tmp_path / "g.npy"
    f.write_bytes(b"not an npy file at all")
    with pytest.raises(DatasetError, match=r"not a readable \.npy"):
        load_pickled_npy(f)
    np.save(f, np.asarray({"a": np.arange(100.0)}, dtype=object), allow_pickle=True)
    f.write_bytes(f.read_bytes()[:-40])
    with pytest.raises(DatasetError, match=r"not a readable \.npy"):
        load_pickled_npy(f)
    write_hostile_npy(f, {"a": 1})  # a dict where the header promises an array
    with pytest.raises(DatasetError, match="payload is dict"):
        load_pickled_npy(f)
