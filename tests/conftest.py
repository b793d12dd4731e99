"""Shared test fixtures: the development assets folder and deterministic torch settings."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from synmandex.environment import find_assets_dir

# Offscreen renders in tests use EGL (as `make test` does); mujoco reads this when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

# Each xdist worker gets one thread: two workers on two cores, no oversubscription.
if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def assets_dir() -> Path:
    """The development assets (../shared/assets or $SYNMANDEX_ASSETS); skips when absent."""
    found = find_assets_dir()
    if found is None:
        pytest.skip("development assets not found: set $SYNMANDEX_ASSETS or place ../shared/assets")
    return found


@pytest.fixture
def gen() -> torch.Generator:
    """A seeded CPU generator."""
    return torch.Generator().manual_seed(1234)
