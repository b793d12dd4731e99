"""Arms: the built-in UR5e carrying XHands, tabletop layouts, GeoRT-IK and grasp-and-lift rollouts.

``ArmHand`` is one UR5e with a hand on its flange; :func:`default_layout` names the built-in
scenes; :func:`build_ik_problem` / :func:`solve_ik` solve batched arm-hand IK; see ``docs/arm.md``.
"""

from synmandex.arm.config import (
    LAYOUT_NAMES,
    ArmConfig,
    ArmPlacement,
    IKConfig,
    LayoutConfig,
    RolloutConfig,
    default_layout,
)
from synmandex.arm.ik import ArmIKResult, IKProblem, IKResult, SceneGeometry, build_ik_problem, solve_ik
from synmandex.arm.robot import ArmHand, ArmHandFK, base_transform, build_arms
from synmandex.arm.ur5e import AnalyticIK, ArmFK, ArmSpec, load_arm_spec, ur5e_analytic_ik, ur5e_spec

__all__ = [
    "LAYOUT_NAMES",
    "AnalyticIK",
    "ArmConfig",
    "ArmFK",
    "ArmHand",
    "ArmHandFK",
    "ArmIKResult",
    "ArmPlacement",
    "ArmSpec",
    "IKConfig",
    "IKProblem",
    "IKResult",
    "LayoutConfig",
    "RolloutConfig",
    "SceneGeometry",
    "base_transform",
    "build_arms",
    "build_ik_problem",
    "default_layout",
    "load_arm_spec",
    "solve_ik",
    "ur5e_analytic_ik",
    "ur5e_spec",
]
