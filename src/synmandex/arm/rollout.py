"""Grasp-and-lift rollouts of the arms in MuJoCo: plan (batched IK and path checks), execute, label.

:func:`plan_rollouts` turns B grasp tasks (a wrist pose and grasp joints per arm, the object's
pose) into joint-space keyframes for every arm: pre-grasp (wrist backed off
``pregrasp_backoff_m`` against the palm normal, fingers open), grasp, lift (wrist raised
``lift_height_m``, fingers squeezed). GeoRT-IK solves the grasp with all its seeds, then the
pre-grasp and lift starting from the grasp's solution so the arm keeps its branch. Straight
joint-space paths pre-grasp -> grasp -> lift are checked at ``path_checks`` points against
the table, the object and the other arm. Kinematic failures are labelled here:

- ``wrist_unreachable``: a keyframe's IK is rejected (wrist, keypoint or limit thresholds);
- ``approach_collision``: the pre-grasp or the approach path hits the table or the object,
  the arms meet, or (two arms) the hands, with their approach joints, overlap on the way more
  than at its end;
- ``arm_collision``: the grasp or the lift path does.

:func:`execute_rollout` runs the rest in MuJoCo from the pre-grasp: approach, close,
squeeze, lift, hold, every joint under a position servo, recording the arm and hand joints
and the object's pose at every control step (``control_every`` physics steps). An arm link
touching the table, the object or the other robot labels ``arm_collision``, any robot geom
touching the table during the approach ``approach_collision``; otherwise the lift test of
paper eq. lift decides between ``success`` and ``slip_or_object_loss``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from synmandex._io import atomic_write_bytes
from synmandex.arm.config import ArmConfig, IKConfig, LayoutConfig
from synmandex.arm.ik import (
    ArmIKResult,
    ArmTargets,
    IKResult,
    SceneGeometry,
    build_ik_problem,
    solve_ik,
    tg_object_pose,
)
from synmandex.arm.ik_pairs import _arm_arm_capsules, _pair_clearance
from synmandex.arm.ik_records import _expand, _rows
from synmandex.arm.ik_residuals import _evaluate
from synmandex.arm.robot import ArmHand
from synmandex.arm.scene import arm_scene_xml
from synmandex.arm.simulate import (
    PHASES,
    ArmNames,
    ArmScene,
    Keyframes,
    RolloutResult,
    empty_result,
    execute_keyframes,
    run_chunk,
)
from synmandex.errors import ShapeError
from synmandex.kernels.capsules import Capsules, capsule_capsule_distance
from synmandex.objects.convex import ConvexPart
from synmandex.objects.mass import MassProperties
from synmandex.objects.sdf import SDFGrid
from synmandex.sim.record import squeeze_direction
from synmandex.sim.scene import pose7

__all__ = [
    "LABELS",
    "PHASES",
    "PendingRollouts",
    "RolloutPlan",
    "RolloutResult",
    "concat_plans",
    "execute_rollout",
    "execute_rollouts",
    "keyframes",
    "load_rollouts",
    "plan_rollouts",
    "save_rollouts",
    "submit_rollouts",
]

LABELS = ("success", "wrist_unreachable", "approach_collision", "arm_collision", "slip_or_object_loss")


@dataclasses.dataclass(frozen=True)
class RolloutPlan:
    """Keyframes of B rollouts; per arm h, ``q_arm_<key>[h]`` (B, 6), ``q_hand_<key>[h]`` (B, J)."""

    q_arm_pre: tuple[np.ndarray, ...]
    q_arm_grasp: tuple[np.ndarray, ...]
    q_arm_lift: tuple[np.ndarray, ...]
    q_hand_open: tuple[np.ndarray, ...]
    q_hand_grasp: tuple[np.ndarray, ...]
    q_hand_squeeze: tuple[np.ndarray, ...]
    T_world_object: np.ndarray  # (B, 4, 4)
    label: tuple[str | None, ...]  # kinematic failure label, None when it goes to simulation
    ik_grasp: IKResult
    seconds: float
    #: per candidate, why a ``wrist_unreachable`` one is (which keyframe, arm and threshold:
    #: :func:`unreachable_reasons`); ``""`` for the others
    unreachable: tuple[str, ...] = ()
    #: per arm (B, J): where the hands start the approach (``RolloutConfig.approach_preshape``:
    #: open); empty: at ``q_hand_open``
    q_hand_start: tuple[np.ndarray, ...] = ()

    @property
    def n(self) -> int:
        """B."""
        return len(self.label)


def _tensor(x: np.ndarray | torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def _path_points(q0: torch.Tensor, q1: torch.Tensor, n: int) -> torch.Tensor:
    """(B, D) x 2 -> (B, n, D) points on the joint-space line (arm or hand joints)."""
    s = torch.linspace(0, 1, n, dtype=q0.dtype)[None, :, None]
    return q0[:, None] + s * (q1 - q0)[:, None]


def plan_rollouts(
    arms: Sequence[ArmHand],
    T_world_wrist: Sequence[np.ndarray],
    q_hand: Sequence[np.ndarray],
    T_world_object: np.ndarray,
    sdf: SDFGrid | None,
    config: ArmConfig | None = None,
    generator: torch.Generator | None = None,
    q_hand_pre: Sequence[np.ndarray] | None = None,
    q_hand_squeeze: Sequence[np.ndarray] | None = None,
    q_hand_pre_fallback: Sequence[np.ndarray] | None = None,
) -> RolloutPlan:
    """Keyframes and kinematic labels of B grasp tasks (module docstring).

    Args:
        arms: the layout's arms; ``T_world_wrist[h] (B, 4, 4)`` and ``q_hand[h] (B, J)`` the
            grasp of arm h.
        T_world_object: (B, 4, 4) or (4, 4) object poses; ``sdf`` its SDF (arm-object checks).
        config: the arm stage settings; generator: IK's random seeds.
        q_hand_pre: optional ``(B, J)`` per arm: the hand joints of the pre-grasp and the
            approach (default the hand's open pose ``q_open``), e.g. a contact-derived
            pre-grasp (:mod:`synmandex.sim.derive`).
        q_hand_squeeze: optional ``(B, J)`` per arm: the hand joints of the squeeze, lift and
            hold (default ``q + RolloutConfig.squeeze_rad`` along the hand's closing
            direction), e.g. a balanced squeeze (:func:`synmandex.sim.derive.torque_squeeze`).
        q_hand_pre_fallback: optional ``(B, J)`` per arm: approach hand joints tried where no
            approach with ``q_hand_pre`` (or the open hand) is clear, e.g. an open hand whose
            fingers would brush the table falls back to a contact-derived pre-grasp.
    """
    t0 = time.perf_counter()
    cfg = config or ArmConfig()
    rc = cfg.rollout
    B = int(np.asarray(T_world_wrist[0]).shape[0])
    Two = np.asarray(T_world_object, dtype=np.float64)
    Two = np.broadcast_to(Two, (B, 4, 4)).copy() if Two.shape == (4, 4) else Two
    if Two.shape != (B, 4, 4):
        raise ShapeError(f"T_world_object must be (4, 4) or ({B}, 4, 4), got {Two.shape}")
    h_table = cfg.layout.table_height
    T_g = [_tensor(T) for T in T_world_wrist]
    q_g = [_tensor(q) for q in q_hand]
    scene = SceneGeometry(h_table, sdf, _tensor(Two))
    ik_g = solve_ik(build_ik_problem(arms, T_g, q_g, scene, cfg.ik), generator)
    q_open, q_sq, T_lift = [], [], []
    q_fall: list[torch.Tensor] = []
    for h, (arm, T, q) in enumerate(zip(arms, T_g, q_g, strict=True)):
        Tl = T.clone()
        Tl[:, 2, 3] += rc.lift_height_m
        T_lift.append(Tl)
        if q_hand_pre is None:
            q_open.append(arm.hand.q_open[None].expand(B, -1).clone())
        else:
            q_open.append(_joints("q_hand_pre", h, q_hand_pre[h], B, arm))
        if q_hand_pre_fallback is not None:
            q_fall.append(_joints("q_hand_pre_fallback", h, q_hand_pre_fallback[h], B, arm))
        if q_hand_squeeze is None:
            sq = q + rc.squeeze_rad * torch.as_tensor(squeeze_direction(arm.hand))
        else:
            sq = _tensor(q_hand_squeeze[h])
            if sq.shape != (B, arm.hand.num_joints):
                raise ShapeError(
                    f"q_hand_squeeze[{h}] must be ({B}, {arm.hand.num_joints}), got {tuple(sq.shape)}"
                )
        q_sq.append(torch.maximum(torch.minimum(sq, arm.hand.upper), arm.hand.lower))
    init = [r.q_arm[:, None] for r in ik_g.arms]
    # lift: a local solve from the grasp's branch for reachability alone; its path is checked
    # against the table afterwards
    local = dataclasses.replace(cfg.ik, analytic_seeds=False, random_seeds=0, lambda_coll=0.0)
    scene_lift = SceneGeometry(h_table, None, None)
    ik_l = solve_ik(build_ik_problem(arms, T_lift, q_sq, scene_lift, local), generator, init)
    wrist = dataclasses.replace(cfg.ik, mode="wrist")
    n = rc.path_checks
    tol = -cfg.ik.max_penetration_m
    tgs = [build_ik_problem([arm], [T_g[h]], [q_g[h]], scene, wrist).targets[0] for h, arm in enumerate(arms)]
    hand_options = _hand_options(arms, [q_open, q_fall] if q_fall else [q_open], B, rc.approach_preshape)
    ik_p, pre_reach, pre_free, approach_ok, q_start, q_open = _choose_approaches(
        arms, T_g, hand_options, init, ik_g, scene, cfg, generator
    )
    # lift path against the table and, with two arms, the other arm
    lift_ok = torch.ones(B, dtype=torch.bool)
    paths_l = []
    for h, arm in enumerate(arms):
        pl = _path_points(ik_g.arms[h].q_arm, ik_l.arms[h].q_arm, n)
        paths_l.append(pl)
        ev_l = _evaluate(arm, _expand(tgs[h], n), scene_lift, wrist, pl.reshape(B * n, 6))
        lift_ok &= (ev_l.table.reshape(B, n) >= tol).all(1)
    if len(arms) == 2:
        same = torch.arange(n)[None].expand(B, -1)
        c0, c1 = (_arm_arm_capsules(arm, tg, p) for arm, tg, p in zip(arms, tgs, paths_l, strict=True))
        arm_tol = tol if rc.arm_clearance_m is None else rc.arm_clearance_m
        lift_ok &= (_pair_clearance(c0, c1, same, same, cfg.ik.kernels) >= arm_tol).all(1)
        if rc.arm_clearance_m is not None:
            lift_ok &= (_arm_hand_clearance(arms, paths_l, q_sq, q_sq) >= arm_tol).all(1)
    labels: list[str | None] = []
    keyframes = {"grasp": ik_g, "lift": ik_l, "pre-grasp": ik_p}
    why = [""] * B
    for b in range(B):
        if not (all(bool(r.reachable[b]) for ik in (ik_g, ik_l) for r in ik.arms) and bool(pre_reach[b])):
            labels.append("wrist_unreachable")
            why[b] = unreachable_reasons(arms, keyframes, b, cfg.ik)
        elif not (bool(pre_free[b]) and bool(approach_ok[b])):
            labels.append("approach_collision")
        elif not (bool(ik_g.valid[b]) and bool(lift_ok[b])):
            labels.append("arm_collision")
        else:
            labels.append(None)

    def np_(ts: Sequence[torch.Tensor]) -> tuple[np.ndarray, ...]:
        return tuple(t.detach().cpu().numpy().astype(np.float64) for t in ts)

    return RolloutPlan(
        np_([r.q_arm for r in ik_p.arms]),
        np_([r.q_arm for r in ik_g.arms]),
        np_([r.q_arm for r in ik_l.arms]),
        np_(q_open),
        np_([r.q_hand for r in ik_g.arms]),
        np_(q_sq),
        Two,
        tuple(labels),
        ik_g,
        time.perf_counter() - t0,
        tuple(why),
        np_(q_start) if rc.approach_preshape else (),
    )


def _joints(what: str, h: int, q: np.ndarray | torch.Tensor, B: int, arm: ArmHand) -> torch.Tensor:
    """``q`` as a (B, J) tensor of arm ``h``'s hand joints, else :class:`ShapeError`."""
    t = _tensor(q)
    if t.shape != (B, arm.hand.num_joints):
        raise ShapeError(f"{what}[{h}] must be ({B}, {arm.hand.num_joints}), got {tuple(t.shape)}")
    return t


def unreachable_reasons(
    arms: Sequence[ArmHand], keyframes: Mapping[str, IKResult], b: int, cfg: IKConfig
) -> str:
    """Why candidate ``b`` is ``wrist_unreachable``: per keyframe (``{"grasp": ik, ...}``)
    and arm that misses a threshold, ``"<keyframe> of <arm>: <ArmIKResult.rejection>"``,
    joined by ``"; "``."""
    out = []
    for key, ik in keyframes.items():
        for arm, r in zip(arms, ik.arms, strict=True):
            if not bool(r.reachable[b]):
                out.append(f"{key} of {arm.name}: {r.rejection(b, cfg) or 'unreachable'}")
    return "; ".join(out) or "unreachable"


def _hand_options(
    arms: Sequence[ArmHand], joints: Sequence[list[torch.Tensor]], B: int, preshape: bool
) -> list[tuple[list[torch.Tensor], list[torch.Tensor]]]:
    """The ``(start, approach)`` hand joints (per arm (B, J)) the approaches try, in order: per
    entry of ``joints``, with ``preshape`` first starting open and closing to them on the way
    (``RolloutConfig.approach_preshape``), then keeping them throughout."""
    opened = [arm.hand.q_open[None].expand(B, -1).clone() for arm in arms]
    out: list[tuple[list[torch.Tensor], list[torch.Tensor]]] = []
    for q in joints:
        if preshape:
            out.append((opened, q))
        out.append((q, q))
    return out


def _choose_approaches(
    arms: Sequence[ArmHand],
    T_g: Sequence[torch.Tensor],
    hand_options: Sequence[tuple[Sequence[torch.Tensor], Sequence[torch.Tensor]]],
    init: Sequence[torch.Tensor],
    ik_g: IKResult,
    scene: SceneGeometry,
    cfg: ArmConfig,
    generator: torch.Generator | None,
) -> tuple[IKResult, torch.Tensor, torch.Tensor, torch.Tensor, list[torch.Tensor], list[torch.Tensor]]:
    """Pre-grasp IK per candidate from the first ``(start, approach)`` hand joints of
    ``hand_options`` (each per arm (B, J); the hand moves from ``start`` at the pre-grasp to
    ``approach`` at the grasp) and the first of ``cfg.rollout.approaches`` whose pre-grasp is
    reachable and clear and whose approach path is clear, with those hand joints (every
    candidate tries the first pair; the others only where the ones before failed; a candidate
    that none suits keeps the first's result). Returns the pre-grasp IK, (B,) bools:
    reachable, collision free, path clear, and the chosen start and approach hand joints per
    arm."""
    rc = cfg.rollout
    B = T_g[0].shape[0]
    local = dataclasses.replace(cfg.ik, analytic_seeds=False, random_seeds=0, lambda_coll=0.0)
    wrist = dataclasses.replace(cfg.ik, mode="wrist")
    tol = -cfg.ik.max_penetration_m
    ik_p: IKResult | None = None
    reach = torch.zeros(B, dtype=torch.bool)
    free = torch.zeros(B, dtype=torch.bool)
    clear = torch.zeros(B, dtype=torch.bool)
    chosen = [q.clone() for q in hand_options[0][1]]
    starts = [q.clone() for q in hand_options[0][0]]
    todo = torch.arange(B)
    if not rc.approaches:
        raise ShapeError("RolloutConfig.approaches must name at least one approach")
    for q_start, q_open in hand_options:
        moving = q_start is not q_open
        if todo.numel() == 0:
            break
        # the approach's table check with the hand joints it approaches with
        tgs_open = [
            build_ik_problem([arm], [T_g[h]], [q_open[h]], scene, wrist).targets[0]
            for h, arm in enumerate(arms)
        ]
        for direction, fraction in rc.approaches:
            if todo.numel() == 0:
                break
            T_pre = [
                T[todo] - _approach_offset(arm, T[todo], direction, fraction * rc.pregrasp_backoff_m)
                for arm, T in zip(arms, T_g, strict=True)
            ]
            sub = _rows_scene(scene, todo)
            ik_k = solve_ik(
                build_ik_problem(arms, T_pre, [q[todo] for q in q_open], sub, local),
                generator,
                [x[todo] for x in init],
            )
            tg_k = [_rows(tg, todo) for tg in tgs_open]
            clear_k = _approach_clear(
                arms, tg_k, sub, wrist, ik_k, ik_g, todo, rc.path_checks, tol, cfg.ik.kernels,
                [q[todo] for q in q_open], rc.approach_clearance_m, rc.approach_object_clearance_m,
                [q[todo] for q in q_start] if moving else None, rc.arm_clearance_m,
            )  # fmt: skip
            reach_k = ik_k.reachable
            free_k = torch.ones_like(reach_k)
            for r in ik_k.arms:
                free_k &= r.collision_free
            good = reach_k & free_k & clear_k
            if ik_p is None:  # the first approach fills every row
                ik_p, reach, free, clear = ik_k, reach_k, free_k, clear_k
            else:
                ik_p = _replace_rows(ik_p, ik_k, todo, good)
                for v in (reach, free, clear):
                    v[todo[good]] = True
            for h in range(len(arms)):
                chosen[h][todo[good]] = q_open[h][todo[good]]
                starts[h][todo[good]] = q_start[h][todo[good]]
            todo = todo[~good]
    assert ik_p is not None
    return ik_p, reach, free, clear, starts, chosen


def _approach_offset(arm: ArmHand, T: torch.Tensor, direction: str, distance: float) -> torch.Tensor:
    """(P, 4, 4) to subtract from wrist poses ``T (P, 4, 4)``: the translation ``distance``
    along the approach ``direction`` (``"palm"``: the palm normal; ``"up"``: world -z, so the
    pre-grasp is above; ``"palm+up"``: their normalised sum)."""
    n_palm = torch.as_tensor(arm.hand.palm_normal_wrist, dtype=T.dtype)
    palm = T[:, :3, :3] @ n_palm  # (P, 3) world palm normal: the approach moves along it
    down = torch.tensor([0.0, 0.0, -1.0], dtype=T.dtype).expand_as(palm)
    if direction == "palm":
        d = palm
    elif direction == "up":
        d = down
    else:  # their sum; straight up where the palm faces up (the sum vanishes)
        d = palm + down
        norm = d.norm(dim=1, keepdim=True)
        d = torch.where(norm > 1e-6, d / norm.clamp_min(1e-12), down)
    out = torch.zeros_like(T)
    out[:, :3, 3] = distance * d
    return out


def _rows_scene(scene: SceneGeometry, idx: torch.Tensor) -> SceneGeometry:
    if scene.T_world_object is None or scene.T_world_object.ndim != 3:
        return scene
    return dataclasses.replace(scene, T_world_object=scene.T_world_object[idx])


def _rows_ik(ik: IKResult, idx: torch.Tensor) -> IKResult:
    arms = tuple(
        ArmIKResult(**{f.name: getattr(r, f.name)[idx] for f in dataclasses.fields(r)}) for r in ik.arms
    )
    return IKResult(arms, ik.arm_arm_clearance_m[idx], ik.valid[idx], ik.seconds)


def _replace_rows(ik: IKResult, new: IKResult, rows: torch.Tensor, use: torch.Tensor) -> IKResult:
    """``ik`` with rows ``rows[use]`` taken from ``new`` (whose rows are ``rows``)."""
    dst, src = rows[use], torch.nonzero(use)[:, 0]
    arms = []
    for r, q in zip(ik.arms, new.arms, strict=True):
        fields = {}
        for f in dataclasses.fields(r):
            v = getattr(r, f.name).clone()
            v[dst] = getattr(q, f.name)[src]
            fields[f.name] = v
        arms.append(ArmIKResult(**fields))
    clr, valid = ik.arm_arm_clearance_m.clone(), ik.valid.clone()
    clr[dst], valid[dst] = new.arm_arm_clearance_m[src], new.valid[src]
    return IKResult(tuple(arms), clr, valid, ik.seconds + new.seconds)


def _approach_clear(
    arms: Sequence[ArmHand],
    tgs: Sequence[ArmTargets],
    scene: SceneGeometry,
    wrist: Any,
    ik_p: IKResult,
    ik_g: IKResult,
    rows: torch.Tensor,
    n: int,
    tol: float,
    kernels: str,
    q_open: Sequence[torch.Tensor],
    table_clearance: float,
    object_clearance: float | None = None,
    q_start: Sequence[torch.Tensor] | None = None,
    arm_clearance: float | None = None,
) -> torch.Tensor:
    """(P,) bool: the joint-space approach paths of rows ``rows`` (pre-grasp ``ik_p``, whose
    rows are ``rows``, to the grasp ``ik_g``) clear the object and the other arm by at least
    ``tol`` (negative: an allowed overlap) at ``n`` points, and the table by
    ``table_clearance`` or by the grasp's own clearance (grasp joints, judged by the grasp IK)
    where that is less; with ``q_start`` (per arm (P, J)) the hand's capsules are checked
    against the table with the joints moving from ``q_start`` to ``q_open`` along the path,
    as the rollout moves them, and (``object_clearance`` set) against the object: no closer
    than that or than the path's own clearance at its end (the grasp wrist pose with the
    approach joints), whichever is less; without ``q_start`` only the arm's capsules are
    checked against the object (by ``tol``); with two arms and the
    approach's hand joints ``q_open`` (per arm (P, J)), the two hands do not overlap anywhere
    on the path more than where it ends by ``-tol``; with ``arm_clearance`` set the arms keep
    at least that from each other and from the other hand (:func:`_arm_hand_clearance`)
    instead of ``tol``."""
    P = rows.shape[0]
    ok = torch.ones(P, dtype=torch.bool)
    paths = []
    g = _rows_ik(ik_g, rows)
    for h, arm in enumerate(arms):
        pa = _path_points(ik_p.arms[h].q_arm, g.arms[h].q_arm, n)  # (P, n, 6)
        paths.append(pa)
        ev = _evaluate(arm, _expand(tgs[h], n), _repeat_scene(scene, n), wrist, pa.reshape(P * n, 6))
        floor = torch.clamp(g.arms[h].table_clearance_m.to(pa.dtype), max=table_clearance)  # (P,)
        ok &= (ev.table.reshape(P, n) >= floor[:, None]).all(1) & (ev.obj.reshape(P, n) >= tol).all(1)
        if q_start is None:
            continue
        caps = _path_hand_capsules(arm, pa, q_start[h], q_open[h])
        ok &= (_hand_table_clearance(caps, P, n, scene.table_height) >= floor[:, None]).all(1)
        if object_clearance is not None and scene.sdf is not None:
            d = _hand_object_clearance(caps, P, n, scene)  # (P, n)
            # never closer to the object than where the approach ends (the palm arrives there)
            ok &= (d >= torch.clamp(d[:, -1], max=object_clearance)[:, None]).all(1)
    if len(arms) == 2:
        same = torch.arange(n)[None].expand(P, -1)
        c0, c1 = (_arm_arm_capsules(arm, tg, p) for arm, tg, p in zip(arms, tgs, paths, strict=True))
        arm_tol = tol if arm_clearance is None else arm_clearance
        ok &= (_pair_clearance(c0, c1, same, same, kernels) >= arm_tol).all(1)
        ok &= _hands_apart(arms, paths, q_open, tol, q_start)
        if arm_clearance is not None:
            starts = q_start if q_start is not None else q_open
            ok &= (_arm_hand_clearance(arms, paths, starts, q_open) >= arm_clearance).all(1)
    return ok


def _arm_hand_clearance(
    arms: Sequence[ArmHand],
    paths: Sequence[torch.Tensor],
    q_from: Sequence[torch.Tensor],
    q_to: Sequence[torch.Tensor],
) -> torch.Tensor:
    """(P, n) smallest distance (metres; negative: overlap) between each of two arms' links
    (the table-checked ones, beyond the shoulder) and the *other* arm's hand capsules, the arms
    along ``paths[h] (P, n, 6)`` and the hands' joints moving linearly from ``q_from[h]`` to
    ``q_to[h]`` (each (P, J)): the arm-arm check of the IK sees only the palms, and the
    simulation labels an arm touching the other hand's fingers ``arm_collision``."""
    P, n, _ = paths[0].shape
    hands = [
        _path_hand_capsules(arm, p, q0, q1) for arm, p, q0, q1 in zip(arms, paths, q_from, q_to, strict=True)
    ]
    out = torch.full((P, n), math.inf, dtype=paths[0].dtype)
    for h, arm in enumerate(arms):
        caps = arm.arm_capsules(arm.forward_kinematics(paths[h].reshape(P * n, 6)).arm)
        sel = arm.table_capsules
        a, b, r = caps.a[:, sel], caps.b[:, sel], caps.radius.to(caps.a.dtype)[sel]  # (P n, Ca, 3), (Ca,)
        o = hands[1 - h]
        d = capsule_capsule_distance(
            a[:, :, None], b[:, :, None], r[:, None], o.a[:, None], o.b[:, None], o.radius.to(a.dtype)[None]
        )  # (P n, Ca, Ch)
        out = torch.minimum(out, d.amin((-1, -2)).reshape(P, n))
    return out


def _path_hand_capsules(
    arm: ArmHand, path: torch.Tensor, q_from: torch.Tensor, q_to: torch.Tensor
) -> Capsules:
    """The hand's capsules (P n, C, 3) at the arm path points ``path (P, n, 6)``, its joints
    moving linearly from ``q_from`` to ``q_to`` (each (P, J)) along the path."""
    P, n, _ = path.shape
    q = _path_points(q_from.to(path.dtype), q_to.to(path.dtype), n).reshape(P * n, -1)
    fk = arm.forward_kinematics(path.reshape(P * n, 6), q).hand
    assert fk is not None
    return arm.hand.capsules(fk)


def _hand_table_clearance(caps: Capsules, P: int, n: int, table_height: float) -> torch.Tensor:
    """(P, n) smallest height above the table plane (metres) of the hand capsules ``caps``
    (P n, C, 3) posed along a path (:func:`_path_hand_capsules`)."""
    low = torch.minimum(caps.a[..., 2], caps.b[..., 2]) - caps.radius.to(caps.a.dtype)[None]  # (P n, C)
    return (low.amin(-1) - table_height).reshape(P, n)


def _hand_object_clearance(
    caps: Capsules, P: int, n: int, scene: SceneGeometry, samples: int = 5
) -> torch.Tensor:
    """(P, n) smallest clearance (metres; negative: overlap) to the object of the hand capsules
    ``caps`` (P n, C, 3) posed along a path (:func:`_path_hand_capsules`): ``sdf - radius`` at
    ``samples`` points along every capsule axis (the IK's object term covers the arm's
    capsules only)."""
    assert scene.sdf is not None
    t = torch.linspace(0.0, 1.0, samples, dtype=caps.a.dtype)[None, None, :, None]
    pts = caps.a[:, :, None] + t * (caps.b - caps.a)[:, :, None]  # (P n, C, S, 3)
    Two = tg_object_pose(scene, P, caps.a).repeat_interleave(n, 0)  # (P n, 4, 4)
    p_obj = torch.einsum("bji,bmj->bmi", Two[:, :3, :3], pts.reshape(P * n, -1, 3) - Two[:, None, :3, 3])
    sdf = scene.sdf.query(p_obj).sdf.reshape(P * n, -1, samples)  # (P n, C, S)
    gap = sdf.amin(-1) - caps.radius.to(sdf)[None]  # (P n, C)
    return gap.amin(-1).reshape(P, n)


def _hands_apart(
    arms: Sequence[ArmHand],
    paths: Sequence[torch.Tensor],
    q_hand: Sequence[torch.Tensor],
    tol: float,
    q_from: Sequence[torch.Tensor] | None = None,
) -> torch.Tensor:
    """(P,) bool: two hands with joints ``q_hand[h] (P, J)`` (moving there linearly from
    ``q_from[h]`` along the path when given) carried along the arm paths ``paths[h] (P, n, 6)``
    never overlap by more than ``-tol`` beyond their overlap at the paths' last point (hand
    capsules, the simulator's hand geometry)."""
    P, n, _ = paths[0].shape
    starts = q_from if q_from is not None else q_hand
    fks = [
        arm.forward_kinematics(
            p.reshape(P * n, 6), _path_points(q0.to(p.dtype), q.to(p.dtype), n).reshape(P * n, -1)
        ).hand
        for arm, p, q, q0 in zip(arms, paths, q_hand, starts, strict=True)
    ]
    assert fks[0] is not None
    assert fks[1] is not None
    d = arms[0].hand.hand_hand_distance(fks[0], arms[1].hand, fks[1]).reshape(P, n, -1)  # (P, n, C * C')
    need = torch.clamp(d[:, -1], max=0.0) + tol  # (P, C * C'); tol <= 0
    return (d >= need[:, None]).all(dim=2).all(dim=1)


def concat_plans(plans: Sequence[RolloutPlan]) -> RolloutPlan:
    """One plan of the rollouts of ``plans``, in order (e.g. of chunks planned one by one)."""
    if not plans:
        raise ShapeError("concat_plans needs at least one plan")

    def cat(key: str) -> tuple[np.ndarray, ...]:
        per = [getattr(p, key) for p in plans]
        return tuple(np.concatenate(arrs) for arrs in zip(*per, strict=True))

    iks = [p.ik_grasp for p in plans]
    arms = tuple(
        ArmIKResult(
            **{
                f.name: torch.cat([getattr(ik.arms[h], f.name) for ik in iks])
                for f in dataclasses.fields(ArmIKResult)
            }
        )
        for h in range(len(iks[0].arms))
    )
    ik = IKResult(
        arms,
        torch.cat([i.arm_arm_clearance_m for i in iks]),
        torch.cat([i.valid for i in iks]),
        sum(i.seconds for i in iks),
    )
    return RolloutPlan(
        cat("q_arm_pre"),
        cat("q_arm_grasp"),
        cat("q_arm_lift"),
        cat("q_hand_open"),
        cat("q_hand_grasp"),
        cat("q_hand_squeeze"),
        np.concatenate([p.T_world_object for p in plans]),
        tuple(lab for p in plans for lab in p.label),
        ik,
        sum(p.seconds for p in plans),
        tuple(w for p in plans for w in (p.unreachable or ("",) * p.n)),
        cat("q_hand_start") if all(p.q_hand_start for p in plans) else (),
    )


def take_plan(plan: RolloutPlan, idx: np.ndarray | Sequence[int]) -> RolloutPlan:
    """The rollouts ``idx`` (K,) of ``plan``, in that order (e.g. to merge re-planned rows with
    :func:`concat_plans`)."""
    ix = np.asarray(idx, dtype=np.int64)
    if ix.ndim != 1 or (ix.size and (ix.min() < 0 or ix.max() >= plan.n)):
        raise ShapeError(f"take_plan needs indices in [0, {plan.n}), got {ix.tolist()}")

    def take(key: str) -> tuple[np.ndarray, ...]:
        return tuple(a[ix] for a in getattr(plan, key))

    unreachable = plan.unreachable or ("",) * plan.n
    return RolloutPlan(
        take("q_arm_pre"),
        take("q_arm_grasp"),
        take("q_arm_lift"),
        take("q_hand_open"),
        take("q_hand_grasp"),
        take("q_hand_squeeze"),
        plan.T_world_object[ix],
        tuple(plan.label[i] for i in ix),
        _rows_ik(plan.ik_grasp, torch.as_tensor(ix)),
        plan.seconds,
        tuple(unreachable[i] for i in ix),
        take("q_hand_start") if plan.q_hand_start else (),
    )


def _repeat_scene(scene: SceneGeometry, n: int) -> SceneGeometry:
    if scene.T_world_object is None or scene.T_world_object.ndim != 3:
        return scene
    return dataclasses.replace(scene, T_world_object=scene.T_world_object.repeat_interleave(n, 0))


def keyframes(plan: RolloutPlan, b: int) -> Keyframes:
    """The keyframes of rollout ``b`` (numpy, what a worker process receives)."""
    return Keyframes(
        tuple(q[b] for q in plan.q_arm_pre),
        tuple(q[b] for q in plan.q_arm_grasp),
        tuple(q[b] for q in plan.q_arm_lift),
        tuple(q[b] for q in plan.q_hand_open),
        tuple(q[b] for q in plan.q_hand_grasp),
        tuple(q[b] for q in plan.q_hand_squeeze),
        pose7(plan.T_world_object[b]),
        tuple(q[b] for q in plan.q_hand_start),
    )


def execute_rollout(
    scene: ArmScene, plan: RolloutPlan, b: int, config: ArmConfig | None = None
) -> RolloutResult:
    """Run rollout ``b`` of ``plan`` in ``scene`` (module docstring); kinematic failures return
    their label without simulating."""
    cfg = (config or ArmConfig()).rollout
    pre_label = plan.label[b]
    if pre_label is not None:
        return empty_result(pre_label, len(scene.index), scene.names[0].num_hand_joints)
    return execute_keyframes(scene, keyframes(plan, b), cfg)


class _SceneObject(Protocol):
    """What :func:`execute_rollouts` needs of an object (e.g. a ``PreparedObject``)."""

    @property
    def convex_parts(self) -> Sequence[ConvexPart]: ...

    @property
    def mass(self) -> MassProperties: ...


class PendingRollouts:
    """Rollouts submitted by :func:`submit_rollouts`; :meth:`result` waits for them."""

    def __init__(
        self,
        out: list[RolloutResult | None],
        todo: list[int],
        futures: list[Future[list[RolloutResult]]] | None,
        done: list[RolloutResult] | None,
    ) -> None:
        self._out, self._todo, self._futures, self._done = out, todo, futures, done

    def result(self) -> list[RolloutResult]:
        """The results in plan order (waits for the workers)."""
        from synmandex.sim.evaluate import shutdown_pool

        if self._done is None:
            assert self._futures is not None
            try:
                self._done = [r for f in self._futures for r in f.result()]
            except BaseException:
                shutdown_pool()  # a broken or interrupted pool is not reused
                raise
        for b, r in zip(self._todo, self._done, strict=True):
            self._out[b] = r
        return [r for r in self._out if r is not None]


def submit_rollouts(
    plan: RolloutPlan,
    arms: Sequence[ArmHand],
    layout: LayoutConfig,
    obj: _SceneObject,
    config: ArmConfig | None = None,
    workers: int | None = 2,
    chunks_per_worker: int = 4,
) -> PendingRollouts:
    """:func:`execute_rollouts` without waiting: the rollouts run in the pool while the caller
    goes on (e.g. plans the next object); ``.result()`` returns them. With one worker they run
    here, before this returns."""
    from synmandex.sim.evaluate import default_workers, shutdown_pool, worker_pool

    cfg = config or ArmConfig()
    n_workers = default_workers() if workers is None else max(1, int(workers))
    names = [ArmNames.of(a) for a in arms]
    H, J = len(names), names[0].num_hand_joints
    out: list[RolloutResult | None] = [None if lab is None else empty_result(lab, H, J) for lab in plan.label]
    todo = [b for b in range(plan.n) if plan.label[b] is None]
    if not todo:
        return PendingRollouts(out, todo, None, [])
    xml = arm_scene_xml(arms, layout, obj.convex_parts, obj.mass, cfg.rollout)
    kfs = [keyframes(plan, b) for b in todo]
    if n_workers == 1:
        return PendingRollouts(out, todo, None, run_chunk(xml, names, kfs, cfg.rollout))
    size = max(1, math.ceil(len(todo) / (n_workers * chunks_per_worker)))
    pool = worker_pool(n_workers)
    try:
        futures = [
            pool.submit(run_chunk, xml, names, kfs[k : k + size], cfg.rollout)
            for k in range(0, len(kfs), size)
        ]
    except BaseException:
        shutdown_pool()
        raise
    return PendingRollouts(out, todo, futures, None)


def execute_rollouts(
    plan: RolloutPlan,
    arms: Sequence[ArmHand],
    layout: LayoutConfig,
    obj: _SceneObject,
    config: ArmConfig | None = None,
    workers: int | None = 2,
    chunks_per_worker: int = 4,
) -> list[RolloutResult]:
    """Execute every rollout of ``plan`` (all of one object); results in plan order.

    The scene's MJCF is built once here; with ``workers`` > 1 the rollouts that reach
    simulation go in about ``workers * chunks_per_worker`` chunks to the persistent spawn pool
    of :mod:`synmandex.sim.evaluate`, whose workers compile the scene once each
    (:func:`~synmandex.arm.simulate.run_chunk`, torch-free). Every rollout starts from a reset
    scene, so the results depend only on the plan, the object and the config: identical for
    any number of workers and any chunking. ``workers`` None uses one per usable core, 1 runs
    in this process. :func:`submit_rollouts` is the same without waiting.
    """
    return submit_rollouts(plan, arms, layout, obj, config, workers, chunks_per_worker).result()


def save_rollouts(out_dir: str | Path, results: Sequence[RolloutResult], meta: dict[str, Any]) -> None:
    """Write ``rollouts.npz`` (``r{i}_<field>`` arrays) and ``rollouts.json`` (labels, phases,
    lift figures, ``meta``) atomically into ``out_dir``."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    rows = []
    for i, r in enumerate(results):
        for key in ("t", "q_arm", "q_hand", "object_pose7"):
            arrays[f"r{i}_{key}"] = getattr(r, key)
        rows.append(
            {
                "label": r.label,
                "lift_m": None if math.isnan(r.lift_m) else r.lift_m,
                "final_rise_m": None if math.isnan(r.final_rise_m) else r.final_rise_m,
                "held": r.held,
                "phases": {k: list(v) for k, v in r.phases.items()},
            }
        )
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(d / "rollouts.npz", buf.getvalue())
    atomic_write_bytes(
        d / "rollouts.json", (json.dumps({"meta": meta, "rollouts": rows}, indent=1) + "\n").encode()
    )


def load_rollouts(out_dir: str | Path) -> tuple[dict[str, Any], list[RolloutResult]]:
    """Read what :func:`save_rollouts` wrote."""
    d = Path(out_dir)
    info = json.loads((d / "rollouts.json").read_text())
    with np.load(d / "rollouts.npz") as z:
        out = []
        for i, row in enumerate(info["rollouts"]):
            out.append(
                RolloutResult(
                    row["label"],
                    math.nan if row["lift_m"] is None else row["lift_m"],
                    math.nan if row["final_rise_m"] is None else row["final_rise_m"],
                    bool(row["held"]),
                    z[f"r{i}_t"],
                    z[f"r{i}_q_arm"],
                    z[f"r{i}_q_hand"],
                    z[f"r{i}_object_pose7"],
                    {k: (int(v[0]), int(v[1])) for k, v in row["phases"].items()},
                )
            )
    return info["meta"], out
