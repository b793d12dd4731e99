"""The self-collision pair search is kept on disk: a second build reads it back unchanged."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from synmandex.hands.model import HandConfig, HandModel
from synmandex.hands.registry import hand_yaml


def test_pair_mask_is_cached_and_reused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SYNMANDEX_CACHE", str(tmp_path))
    cfg = HandConfig(num_surface_points=64, pair_samples=256)
    first = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    files = list((tmp_path / "hands").glob("*.npy"))
    assert len(files) == 1

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the pair search ran again instead of reading the cache")

    monkeypatch.setattr(HandModel, "_pairs_that_come_close", boom)
    again = HandModel.from_yaml(hand_yaml("xhand_right"), cfg)
    assert torch.equal(first._buffers64.pair_i, again._buffers64.pair_i)
    assert torch.equal(first._buffers64.pair_j, again._buffers64.pair_j)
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
    assert len(list((tmp_path / "hands").glob("*.npy"))) == 1

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("the pair search ran again instead of reading the other process's cache")

    monkeypatch.setattr(HandModel, "_pairs_that_come_close", boom)
    HandModel.from_yaml(hand_yaml("xhand_left"), HandConfig(num_surface_points=64, pair_samples=256))
