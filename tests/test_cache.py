"""The shared disk cache: stable keys, atomic writes, corrupt entries and the version salt."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import synmandex.cache as cache
from synmandex.cache import (
    CACHE_ENV,
    cache_key,
    cache_root,
    entry_path,
    load_or_compute,
    load_or_compute_array,
    read_json,
    read_npz,
    write_json,
    write_npz,
)
from synmandex.errors import CacheEntryError, ShapeError

# Inputs of every kind a key takes, built from the same source here and in a child process.
PARTS_SOURCE = """
from pathlib import PurePosixPath
import numpy as np
from synmandex.environment import TorchDevice

PARTS = (
    None, True, 3, -0.25, float("inf"), "mug/7", b"\\x00\\x01", PurePosixPath("a/b"),
    np.arange(6, dtype=np.float32).reshape(2, 3), np.float64(0.5), np.zeros((0, 3), np.int64),
    [1, (2, None)], {"b": 1, "a": [np.int32(2)]}, TorchDevice("cpu", False, 0, 1),
)
"""
#: The key of PARTS at version "v1": a change of the encoding changes it (bump KEY_FORMAT then).
PINNED = "3b72cc2a44222c2cf84abf57e1eeea915dc181e93f845cdd89a2796ca640e4cb"


def _parts() -> tuple[object, ...]:
    scope: dict[str, object] = {}
    exec(PARTS_SOURCE, scope)
    parts = scope["PARTS"]
    assert isinstance(parts, tuple)
    return parts


def test_key_is_the_same_in_another_process_and_pinned() -> None:
    code = PARTS_SOURCE + "from synmandex.cache import cache_key\nprint(cache_key(*PARTS, version='v1'))\n"
    child = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=120
    )
    here = cache_key(*_parts(), version="v1")
    assert child.stdout.strip() == here == PINNED
    assert cache_key(*_parts(), version="v1") == here  # and again in this process


@dataclasses.dataclass(frozen=True)
class _Inner:
    margin: float = 0.01
    names: tuple[str, ...] = ("a", "b")


@dataclasses.dataclass(frozen=True)
class _Settings:
    seed: int = 0
    inner: _Inner = _Inner()


@dataclasses.dataclass(frozen=True)
class _OtherSettings:
    seed: int = 0
    inner: _Inner = _Inner()


A = np.arange(6, dtype=np.float64).reshape(2, 3)


@pytest.mark.parametrize(
    ("x", "y"),
    [
        (A, A.astype(np.float32)),  # dtype
        (A, A.astype(">f8")),  # byte order
        (A, A.reshape(3, 2)),  # shape, same bytes
        (A, A.ravel()),
        (A, A + np.array([0, 0, 1e-12])),  # value
        (np.float64(0.5), 0.5),  # a NumPy scalar is an array of its dtype
        (np.zeros(0), np.zeros((0, 3))),
        (None, "None"),
        (None, 0),
        (0, False),
        (1, 1.0),
        (0.0, -0.0),
        ("1", 1),
        ("ab", b"ab"),
        (("a", "bc"), ("ab", "c")),  # lengths are part of the encoding
        ((1, 2), (2, 1)),
        ((1, (2, 3)), (1, 2, 3)),
        ({"a": 1}, {"a": 2}),
        ({"a": 1}, {"b": 1}),
        (_Settings(), _Settings(seed=1)),
        (_Settings(), _Settings(inner=_Inner(margin=0.02))),
        (_Settings(), _OtherSettings()),  # the class is part of the key
    ],
)
def test_different_inputs_give_different_keys(x: object, y: object) -> None:
    assert cache_key(x, version="v") != cache_key(y, version="v")


def test_equal_inputs_give_equal_keys() -> None:
    assert cache_key({"b": 1, "a": 2}, version="v") == cache_key({"a": 2, "b": 1}, version="v")
    assert cache_key([1, 2], version="v") == cache_key((1, 2), version="v")
    assert cache_key(_Settings(), version="v") == cache_key(_Settings(), version="v")
    # the bytes, not the layout in memory; a tensor keys as its array
    assert cache_key(np.asfortranarray(A), version="v") == cache_key(A, version="v")
    assert cache_key(A[:, ::2], version="v") == cache_key(A[:, ::2].copy(), version="v")
    assert cache_key(torch.from_numpy(A), version="v") == cache_key(A, version="v")


def test_the_version_and_the_key_format_salt_the_key(monkeypatch: pytest.MonkeyPatch) -> None:
    key = cache_key(A, version="v1")
    assert cache_key(A, version="v2") != key
    monkeypatch.setattr(cache, "KEY_FORMAT", "synmandex-cache-next")
    assert cache_key(A, version="v1") != key


def test_unkeyable_inputs_are_refused() -> None:
    with pytest.raises(ShapeError, match="dtype object"):
        cache_key(np.array([None, 1], dtype=object), version="v")
    with pytest.raises(ShapeError, match=r"cannot key a builtins\.set"):
        cache_key({1, 2}, version="v")
    with pytest.raises(ShapeError, match=r"cannot key a builtins\.object"):
        cache_key([1, object()], version="v")


def test_cache_root_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert cache_root() == tmp_path
    monkeypatch.setenv(CACHE_ENV, "")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "synmandex"
    monkeypatch.delenv(CACHE_ENV)
    assert cache_root() == tmp_path / "home" / ".cache" / "synmandex"
    assert entry_path(tmp_path, "abcdef") == tmp_path / "ab" / "abcdef.npz"


def test_the_test_session_caches_in_a_fresh_temporary_folder() -> None:
    root = cache_root()
    assert root.name.startswith("synmandex-cache-")
    assert not root.is_relative_to(Path.home() / ".cache")


def _arrays() -> dict[str, np.ndarray]:
    g = np.random.default_rng(0)
    return {
        "f64": g.standard_normal((5, 3)),
        "f32": g.standard_normal(7).astype(np.float32),
        "i64": np.arange(4, dtype=np.int64),
        "mask": g.random(9) > 0.5,
        "scalar": np.array(3.5),
        "empty": np.zeros((0, 3)),
        "text": np.array('{"a": 1}'),
    }


def _assert_bitwise_equal(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        assert a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def _load(path: Path, calls: list[int]) -> cache.Cached[dict[str, np.ndarray]]:
    def compute() -> dict[str, np.ndarray]:
        calls.append(1)
        return _arrays()

    return load_or_compute(path, compute, encode=lambda v: v, decode=lambda a: a)


def test_cold_and_warm_values_are_bitwise_equal(tmp_path: Path) -> None:
    path = entry_path(tmp_path, cache_key("x", version="v"))
    calls: list[int] = []
    cold = _load(path, calls)
    warm = _load(path, calls)
    assert (cold.hit, warm.hit, len(calls)) == (False, True, 1)
    _assert_bitwise_equal(cold.value, warm.value)
    _assert_bitwise_equal(warm.value, _arrays())
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary left


@pytest.mark.parametrize(
    "corrupt",
    [
        lambda p: p.write_bytes(b""),
        lambda p: p.write_bytes(b"truncated"),
        lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
        lambda p: np.save(p.with_suffix(".npy"), np.arange(3)) or p.with_suffix(".npy").replace(p),
    ],
    ids=["empty", "garbage", "half", "npy"],
)
def test_a_corrupt_entry_raises_and_is_recomputed(tmp_path: Path, corrupt: object) -> None:
    path = entry_path(tmp_path, cache_key("x", version="v"))
    calls: list[int] = []
    _load(path, calls)
    corrupt(path)  # type: ignore[operator]
    with pytest.raises(CacheEntryError, match=re.escape(str(path))):
        read_npz(path)
    again = _load(path, calls)
    assert (again.hit, len(calls)) == (False, 2)
    _assert_bitwise_equal(again.value, _arrays())
    assert _load(path, calls).hit  # written again
    assert len(calls) == 2


def test_an_entry_of_another_layout_is_a_miss(tmp_path: Path) -> None:
    path = tmp_path / "e.npz"
    write_npz(path, {"old_name": np.arange(3)})

    def decode(a: dict[str, np.ndarray]) -> np.ndarray:
        if set(a) != {"mask"}:
            raise CacheEntryError(f"expected arrays ['mask'], got {sorted(a)}")
        return a["mask"]

    got = load_or_compute(path, lambda: np.ones(3, bool), lambda m: {"mask": m}, decode)
    assert not got.hit
    assert load_or_compute(path, lambda: np.zeros(3, bool), lambda m: {"mask": m}, decode).hit
    np.testing.assert_array_equal(read_npz(path)["mask"], np.ones(3, bool))  # type: ignore[index]


def test_a_missing_entry_reads_as_none(tmp_path: Path) -> None:
    assert read_npz(tmp_path / "none.npz") is None
    assert read_json(tmp_path / "none.json") is None


def test_a_failed_write_leaves_no_partial_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = entry_path(tmp_path, cache_key("x", version="v"))
    write_npz(path, {"a": np.arange(3)})
    before = path.read_bytes()

    def boom(fd: int) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)  # after the bytes went into the temporary file
    with pytest.raises(OSError, match="disk full"):
        write_npz(path, {"a": np.arange(1000)})
    with pytest.raises(OSError, match="disk full"):
        write_json(path.with_suffix(".json"), {"a": 1})
    assert path.read_bytes() == before
    assert [p.name for p in path.parent.iterdir()] == [path.name]
    # load_or_compute: "raise" propagates the failed write, "ignore" returns the value unwritten
    other = entry_path(tmp_path, cache_key("y", version="v"))
    with pytest.raises(OSError, match="disk full"):
        load_or_compute(other, lambda: {"a": np.arange(2)}, lambda v: v, lambda a: a)
    got = load_or_compute(other, lambda: {"a": np.arange(2)}, lambda v: v, lambda a: a, write_errors="ignore")
    assert not got.hit
    np.testing.assert_array_equal(got.value["a"], np.arange(2))
    assert not other.parent.exists() or list(other.parent.iterdir()) == []


def test_a_raising_computation_or_encoding_writes_nothing(tmp_path: Path) -> None:
    path = entry_path(tmp_path, cache_key("x", version="v"))

    def fail() -> dict[str, np.ndarray]:
        raise RuntimeError("no")

    with pytest.raises(RuntimeError, match="no"):
        load_or_compute(path, fail, lambda v: v, lambda a: a)
    with pytest.raises(ShapeError, match="dtype object"):
        load_or_compute(path, lambda: 1, lambda v: {"a": np.array([None], object)}, lambda a: 1)
    assert list(tmp_path.rglob("*.npz")) == []


def test_json_entries_round_trip_and_corrupt_ones_raise(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "e.json"
    write_json(path, {"b": [1, 2.5, None], "a": "x"})
    assert read_json(path) == {"a": "x", "b": [1, 2.5, None]}
    for text in (b"", b"{not json", b"[1, 2]", b"\xff\xfe"):
        path.write_bytes(text)
        with pytest.raises(CacheEntryError, match=re.escape(str(path))):
            read_json(path)


def test_one_array_entries_of_another_shape_or_dtype_are_misses(tmp_path: Path) -> None:
    path = tmp_path / "mask.npz"
    mask = np.array([True, False, True])
    got = load_or_compute_array(path, lambda: mask, (3,), np.bool_)
    assert not got.hit
    assert load_or_compute_array(path, lambda: mask, (3,), np.bool_).hit
    again = load_or_compute_array(path, lambda: mask[:2], (2,), np.bool_)  # another shape
    assert not again.hit
    write_npz(path, {"value": np.ones(2)})
    assert not load_or_compute_array(path, lambda: mask[:2], (2,), np.bool_).hit  # another dtype
    warm = load_or_compute_array(path, lambda: mask[:2], (2,), np.bool_)
    assert warm.hit
    assert warm.value.tobytes() == mask[:2].tobytes()
