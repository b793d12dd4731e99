"""Shared test fixtures: the development assets folder, deterministic torch settings and a
fresh cache root per test session."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
import torch

from synmandex.cache import CACHE_ENV
from synmandex.environment import find_assets_dir

# Offscreen renders in tests use EGL (as `make test` does); mujoco reads this when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

# Each xdist worker gets one thread: two workers on two cores, no oversubscription.
if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(1)

_CACHE = pytest.StashKey[tuple[Path, str | None]]()


def pytest_configure(config: pytest.Config) -> None:
    """Point ``$SYNMANDEX_CACHE`` at an empty folder for this session (each xdist worker its
    own), before collection, so a warm laptop computes what CI computes; child processes
    inherit it. The folder is removed and the variable restored at the end."""
    root = Path(tempfile.mkdtemp(prefix="synmandex-cache-"))
    config.stash[_CACHE] = (root, os.environ.get(CACHE_ENV))
    os.environ[CACHE_ENV] = str(root)


def pytest_unconfigure(config: pytest.Config) -> None:
    root, before = config.stash[_CACHE]
    if before is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = before
    shutil.rmtree(root, ignore_errors=True)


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
