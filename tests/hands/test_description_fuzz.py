"""Fuzzed hand descriptions (issue 22): seeded mutations of a small URDF and MJCF (cut,
duplicated or garbled text, hostile numbers and paths); each parses to a tree or raises a
:class:`~synmandex.errors.SynmandexError`, never another exception. Bounded: 80 cases each."""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fuzzing import mutate  # tests/fuzzing.py (pytest puts tests/ on sys.path)
from synmandex.errors import SynmandexError
from synmandex.hands.description import JointSpec, KinematicTree, parse_mjcf, parse_urdf

from .conftest import TOY_URDF
from .test_mjcf import TOY_MJCF

N_CASES = 80


def _finite(j: JointSpec) -> bool:
    """A joint whose frames, axis and limits are numbers (a parsed tree must not hold NaN)."""
    arrays = (j.T_parent_origin, j.T_origin_child, np.asarray(j.axis))
    return all(np.isfinite(a).all() for a in arrays) and not (math.isnan(j.lower) or math.isnan(j.upper))


def _fuzz(tmp_path: Path, base: str, name: str, parse: Callable[[Path], KinematicTree], seed: int) -> int:
    """Parse ``N_CASES`` mutations of ``base``; return how many parsed."""
    rng = random.Random(seed)
    parsed = 0
    for k in range(N_CASES):
        path = tmp_path / f"{k}_{name}"
        path.write_text(mutate(base, rng), encoding="utf-8", errors="surrogatepass")
        try:
            tree = parse(path)
        except SynmandexError:
            continue
        except Exception as exc:  # pragma: no cover - the failure this test exists to catch
            pytest.fail(f"case {k}: {type(exc).__name__}: {exc}\n{path.read_text()}")
        assert isinstance(tree, KinematicTree)
        bad = [j.name for j in tree.joints if not _finite(j)]
        assert not bad, f"case {k}: joints {bad} with non-finite frames\n{path.read_text()}"
        parsed += 1
    return parsed


def test_fuzzed_urdf_parses_or_raises_a_typed_error(tmp_path: Path) -> None:
    parsed = _fuzz(tmp_path, TOY_URDF, "toy.urdf", lambda p: parse_urdf(p), seed=22)
    assert 0 < parsed < N_CASES  # some mutations are harmless, most are not


def test_fuzzed_mjcf_parses_or_raises_a_typed_error(tmp_path: Path) -> None:
    parsed = _fuzz(tmp_path, TOY_MJCF, "toy.xml", lambda p: parse_mjcf(p, "base"), seed=23)
    assert 0 < parsed < N_CASES
