"""The failure reasons the funnel stores (issue 22, item 9): each says what failed."""

from __future__ import annotations

import math

import numpy as np
import torch

from synmandex.arm.config import IKConfig
from synmandex.arm.ik import ArmIKResult
from synmandex.arm.simulate import RolloutResult
from synmandex.pipeline.funnel import _why
from synmandex.sim.config import SimConfig
from synmandex.sim.protocol import PhaseResult, Verdict, failure_reason, verdict_from_phases


def _slip(lift_m: float, final_m: float, held: bool) -> RolloutResult:
    z = np.zeros(0)
    return RolloutResult("slip_or_object_loss", lift_m, final_m, held, z, z, z, z, {})


def test_lift_reason_says_which_part_failed() -> None:
    assert _why(_slip(0.05, 0.04, True), "", 0.08) == "rose only 5.0 cm at most (need more than 8 cm)"
    assert (
        _why(_slip(0.138, 0.03, False), "", 0.08)
        == "rose 13.8 cm, then slipped to 3.0 cm by the end of the hold (need more than 8 cm)"
    )
    assert (
        _why(_slip(0.138, 0.12, False), "", 0.08)
        == "rose 13.8 cm, but no hand held the object at the end of the hold"
    )


def _ik(pos_m: float, rot_deg: float, slack: float, kpt_m: float) -> ArmIKResult:
    one = lambda x: torch.tensor([x], dtype=torch.float64)  # noqa: E731
    z = torch.zeros(1, 6)
    return ArmIKResult(z, z, one(pos_m), one(rot_deg), one(kpt_m), one(0.0), one(0.0), one(slack),
                       torch.tensor([False]), torch.tensor([True]))  # fmt: skip


def test_wrist_unreachable_says_which_threshold() -> None:
    """It used to read "wrist error 3.0 mm / 1.0 deg, or keypoints or limits" without saying
    which of them failed."""
    cfg = IKConfig()
    assert _ik(0.012, 1.0, 0.0, 0.0).rejection(0, cfg) == "wrist position off by 12.0 mm (max 5)"
    assert _ik(0.001, 7.5, 0.0, 0.0).rejection(0, cfg) == "wrist rotation off by 7.5 deg (max 2)"
    assert _ik(0.001, 1.0, 0.02, 0.0).rejection(0, cfg) == "a joint 0.02 rad beyond its limit (max 1e-06)"
    assert _ik(0.001, 1.0, 0.0, 0.015).rejection(0, cfg) == "keypoints off by 15.0 mm on average (max 10)"
    assert _ik(0.001, 1.0, 0.0, 0.0).rejection(0, cfg) == ""
    r = RolloutResult("wrist_unreachable", math.nan, math.nan, False, *[np.zeros(0)] * 4, {})
    assert _why(r, "lift of ur5e_right: wrist position off by 12.0 mm (max 5)", 0.1) == (
        "IK rejected: lift of ur5e_right: wrist position off by 12.0 mm (max 5)"
    )


def test_penetrating_pregrasp_is_reported_as_a_penetration() -> None:
    """It used to read "the object moved 0.0 mm / 0.0 deg under pregrasp"."""
    sim = SimConfig()
    v = verdict_from_phases("six-dir", [PhaseResult("pregrasp", 0.0123, 0.0, False)], "mug#3")
    assert failure_reason(v, sim) == "six-dir: the pre-grasp penetrates the object by 12.3 mm (limit 10 mm)"
    self_pen = verdict_from_phases(
        "six-dir",
        [PhaseResult("pregrasp", 0.001, 0.0, True), PhaseResult("pregrasp_self", 0.015, 0.0, False)],
        "mug#4",
    )
    assert failure_reason(self_pen, SimConfig.preset("dexgraspbench")) == (
        "six-dir: the hands penetrate each other by 15.0 mm at the pre-grasp (limit 10 mm)"
    )
    moved = verdict_from_phases(
        "six-dir", [PhaseResult("pregrasp", 0.0, 0.0, True), PhaseResult("+x", 0.0612, 3.31, False)], "mug#5"
    )
    assert failure_reason(moved, sim) == "six-dir: the object moved 61.2 mm / 3.3 deg under +x"
    ok = Verdict(True, "six-dir", 0.0, 0.0, None, (), "mug#6")
    assert failure_reason(ok, sim) == ""
