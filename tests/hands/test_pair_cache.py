"""The self-collision pair search is kept on disk: a second build reads it back unchanged,
to the bit."""

from __future__ import annotations

from pathlib import Path

import pytest

from identical import assert_identical  # tests/identical.py
from synmandex.hands import pairs
from synmandex.hands.model import HandConfig, HandModel
from synmandex.hands.registry import hand_yaml


def test_pair_mask_is_cached_and_reused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SYNMANDEX_CACHE", str(tmp_path))
    cfg = HandConfig(num_surface_points=64, pair_samples=256)
    first = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    files = list((tmp_path / "hands").rglob("*.npz"))
    assert len(files) == 1
    assert [p.name for p in files[0].parent.iterdir()] == [files[0].name]  # no temporary left

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the pair search ran again instead of reading the cache")

    monkeypatch.setattr(pairs, "pairs_that_come_close", boom)
    again = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    assert_identical(first._buffers64, again._buffers64)  # every buffer, the kept pairs among them
    assert first.self_collision_pairs == again.self_collision_pairs
    # Other search settings are another key, so they search again.
    with pytest.raises(AssertionError, match="ran again"):
        HandModel.from_yaml(hand_yaml("xhand_right"), HandConfig(num_surface_points=64, pair_samples=128))


def test_pair_cache_key_is_stable_across_processes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A mask searched in another process is found here (the key holds no object addresses)."""
    import subprocess
    import sys

    monkeypatch.setenv("SYNMANDEX_CACHE", str(tmp_path))
    code = (
        "from synmandex.hands.model import HandConfig, HandModel\n"
        "from synmandex.hands.registry import hand_yaml\n"
        "HandModel.from_yaml(hand_yaml('xhand_left'), HandConfig(num_surface_points=64, pair_samples=256))\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600)
    assert len(list((tmp_path / "hands").rglob("*.npz"))) == 1

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the pair search ran again instead of reading the other process's cache")

    monkeypatch.setattr(pairs, "pairs_that_come_close", boom)
    HandModel.from_yaml(hand_yaml("xhand_left"), HandConfig(num_surface_points=64, pair_samples=256))


def test_a_corrupt_or_unwritable_pair_cache_only_costs_the_search(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SYNMANDEX_CACHE", str(tmp_path))
    cfg = HandConfig(num_surface_points=64, pair_samples=256)
    first = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    (entry,) = (tmp_path / "hands").rglob("*.npz")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated: searched again and rewritten
    again = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    assert_identical(first._buffers64, again._buffers64)
    assert entry.stat().st_size > 100
    monkeypatch.setenv("SYNMANDEX_CACHE", str(entry))  # a file: nothing can be written under it
    assert_identical(first._buffers64, HandModel.from_yaml(hand_yaml("xhand_right"), cfg)._buffers64)
