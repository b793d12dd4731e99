"""Arms: the built-in UR5e carrying XHands, tabletop layouts, GeoRT-IK and grasp-and-lift rollouts.

``ArmHand`` is one UR5e with a hand on its flange; :func:`default_layout` names the built-in
scenes; :func:`build_ik_problem` / :func:`solve_ik` solve batched arm-hand IK;
:func:`plan_rollouts` / :func:`execute_rollouts` plan and simulate grasp-and-lift rollouts;
see ``docs/arm.md``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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
    from synmandex.arm.rollout import (
        LABELS,
        PHASES,
        PendingRollouts,
        RolloutPlan,
        RolloutResult,
        execute_rollout,
        execute_rollouts,
        plan_rollouts,
        submit_rollouts,
    )
    from synmandex.arm.ur5e import AnalyticIK, ArmFK, ArmSpec, load_arm_spec, ur5e_analytic_ik, ur5e_spec

# Names are imported on first use (PEP 562), so that ``import synmandex.arm.simulate`` in a
# rollout worker does not pull in torch through the IK and the robot model.
_WHERE = {
    "LAYOUT_NAMES": "config",
    "ArmConfig": "config",
    "ArmPlacement": "config",
    "IKConfig": "config",
    "LayoutConfig": "config",
    "RolloutConfig": "config",
    "default_layout": "config",
    "ArmIKResult": "ik",
    "IKProblem": "ik",
    "IKResult": "ik",
    "SceneGeometry": "ik",
    "build_ik_problem": "ik",
    "solve_ik": "ik",
    "ArmHand": "robot",
    "ArmHandFK": "robot",
    "base_transform": "robot",
    "build_arms": "robot",
    "LABELS": "rollout",
    "PHASES": "rollout",
    "RolloutPlan": "rollout",
    "RolloutResult": "rollout",
    "execute_rollout": "rollout",
    "execute_rollouts": "rollout",
    "plan_rollouts": "rollout",
    "PendingRollouts": "rollout",
    "submit_rollouts": "rollout",
    "AnalyticIK": "ur5e",
    "ArmFK": "ur5e",
    "ArmSpec": "ur5e",
    "load_arm_spec": "ur5e",
    "ur5e_analytic_ik": "ur5e",
    "ur5e_spec": "ur5e",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


__all__ = [
    "LABELS",
    "LAYOUT_NAMES",
    "PHASES",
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
    "PendingRollouts",
    "RolloutConfig",
    "RolloutPlan",
    "RolloutResult",
    "SceneGeometry",
    "base_transform",
    "build_arms",
    "build_ik_problem",
    "default_layout",
    "execute_rollout",
    "execute_rollouts",
    "load_arm_spec",
    "plan_rollouts",
    "solve_ik",
    "submit_rollouts",
    "ur5e_analytic_ik",
    "ur5e_spec",
]
