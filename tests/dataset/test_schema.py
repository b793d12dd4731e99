"""The dataset schema: funnel counts from first-failed labels, entry shape checks."""

from __future__ import annotations

import numpy as np
import pytest

from synmandex.dataset.schema import FAILURE_LABELS, FUNNEL_STAGES, funnel_counts


def test_funnel_counts_follow_gate_order() -> None:
    labels = np.array(
        ["", "retarget", "fc", "contact", "stable", "wrist_unreachable", "slip_or_object_loss", ""]
    )
    f = funnel_counts(labels)
    assert list(f) == list(FUNNEL_STAGES)
    want = {"proposals": 8, "retargeted": 7, "grounded": 5, "stable": 4, "ik_valid": 3, "lift_admitted": 2}
    assert f == want


@pytest.mark.parametrize("label", FAILURE_LABELS)
def test_every_label_stops_exactly_one_stage(label: str) -> None:
    f = funnel_counts(np.array([label]))
    drops = [a - b for a, b in zip(list(f.values())[:-1], list(f.values())[1:], strict=True)]
    assert sum(drops) == 1
    assert f["lift_admitted"] == 0


def test_funnel_of_nothing() -> None:
    assert set(funnel_counts(np.array([], dtype=str)).values()) == {0}
