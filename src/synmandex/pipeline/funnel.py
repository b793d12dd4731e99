"""The admission funnel of one object (paper Algorithm 1, eq. admission).

:func:`generate_object` runs every stage on ``seeds`` candidates of one object and returns an
:class:`~synmandex.dataset.schema.ObjectEntry` holding all of them, admitted or not:

1. **proposals**: human pre-grasps from the diffusion prior (``prior sample``), or the random
   initialiser (optimisation only);
2. **retargeted**: GeoRT retargeting to open robot pre-grasps (object frame); a pre-grasp
   whose open hand collides with itself, or a side the prior did not draw, fails ``retarget``;
3. **grounded**: force-closure optimisation with the layout's table plane (or, for
   ``retarget-only``, closing the fingers to contact), then the gates in the order
   penetration, contact, FC;
4. **stable**: the floating-hand MuJoCo six-direction validation;
5. **ik_valid**: the object's heading on the table chosen per candidate for the arms
   (:func:`ranked_yaws`; the next best where the plan fails), GeoRT-IK of the arms and
   collision-checked approach and lift paths;
6. **lift_admitted**: the 36-DoF grasp-and-lift rollout lifts the object 0.1 m and holds it.

A candidate stops at the first gate it fails; ``first_failed`` and ``reason`` say which and
why, metrics of later stages are NaN. Every random draw comes from
:func:`~synmandex.pipeline.config.object_seed`, so an object's entry depends only on the
config and the object.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from synmandex.dataset.schema import PHASES, ObjectEntry, check_entry, yaw_about_object
from synmandex.pipeline import scene
from synmandex.pipeline.config import GenerateConfig, object_seed

if TYPE_CHECKING:
    from synmandex.arm.rollout import RolloutPlan, RolloutResult
    from synmandex.grasp.problem import GraspProblem, MountCapsules, TablePlane
    from synmandex.grasp.state import GraspState
    from synmandex.hands.model import HandModel
    from synmandex.human.prior.model import PriorModel
    from synmandex.human.synthesis import HumanGraspSet
    from synmandex.objects import PreparedObject
    from synmandex.retarget.geort import GeoRTMap
    from synmandex.sim.config import DeriveConfig

#: ``progress(stage, done, total)``: called as stages start and advance.
Progress = Callable[[str, int, int], None]


def entry_name(source: str) -> str:
    """The store key of an object source: ``mug/7`` -> ``mug-7``, ``dir/teapot.obj`` -> ``teapot``."""
    p = Path(source)
    base = p.stem if p.suffix else source
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", base).strip("-.") or "object"


@functools.lru_cache(maxsize=4)
def _hands(names: tuple[str, ...]) -> tuple[HandModel, ...]:
    from synmandex.hands import get_hand

    return tuple(get_hand(n) for n in names)


@functools.lru_cache(maxsize=4)
def _mounts(cfg: GenerateConfig, hands: Sequence[HandModel]) -> list[MountCapsules | None]:
    """Per hand, the capsules of its arm that move with the wrist (``cfg.arm_mounts``)."""
    from synmandex.arm.robot import build_arms

    by_hand = {a.hand.name: a for a in build_arms(cfg.arm_config.layout)}
    return [by_hand[h.name].mount_capsules() if h.name in by_hand else None for h in hands]


def _geort(names: tuple[str, ...]) -> tuple[GeoRTMap, ...]:
    from synmandex.retarget.geort import load_shipped_geort

    return tuple(load_shipped_geort(h) for h in _hands(names))


@functools.lru_cache(maxsize=2)
def _prior(checkpoint: str | None) -> PriorModel:
    from synmandex.human.prior.dataset import default_checkpoint
    from synmandex.human.prior.model import load_checkpoint

    return load_checkpoint(checkpoint if checkpoint is not None else default_checkpoint(), device="cpu")


def table_plane(T_world_object: np.ndarray, table_height: float) -> TablePlane:
    """The table top ``z = table_height`` (world) as a plane in the object frame."""
    from synmandex.grasp.problem import TablePlane

    R, t = T_world_object[:3, :3], T_world_object[:3, 3]
    n = R.T @ np.array([0.0, 0.0, 1.0])
    p = R.T @ (np.array([0.0, 0.0, table_height]) - t)
    return TablePlane(normal=(float(n[0]), float(n[1]), float(n[2])), offset=float(n @ p))


@dataclasses.dataclass
class _Candidates:
    """Mutable per-candidate arrays while the funnel runs (N candidates, H hands)."""

    T_pre: np.ndarray  # (N, H, 4, 4)
    q_pre: np.ndarray  # (N, H, J)
    first_failed: list[str]
    reason: list[str]
    metrics: dict[str, np.ndarray]
    yaw: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.yaw.shape != (len(self.first_failed),):
            self.yaw = np.zeros(len(self.first_failed))

    def alive(self) -> np.ndarray:
        return np.array([f == "" for f in self.first_failed], dtype=bool)

    def fail(self, i: int, label: str, why: str) -> None:
        if self.first_failed[i] == "":
            self.first_failed[i], self.reason[i] = label, why

    def metric(self, key: str) -> np.ndarray:
        n = len(self.first_failed)
        return self.metrics.setdefault(key, np.full(n, np.nan))


def _human_proposals(
    obj: PreparedObject,
    cfg: GenerateConfig,
    hands: Sequence[HandModel],
    gen: torch.Generator,
    T_world_object: np.ndarray,
) -> tuple[_Candidates, dict[str, float]]:
    """Sample the prior, keep ``cfg.seeds`` rows (or pairs) of the run's hands, retarget them.

    With ``proposals.oversample`` M > 1 the prior draws M times as many and the ``seeds``
    best in the scene are kept (:func:`~synmandex.pipeline.scene.scene_scores`); the score
    is the metric ``scene_score``. A kept proposal with a keypoint below the table margin
    (too few others) fails ``retarget``. Two hands with ``proposals.pairs = "composed"``:
    pairs of single-hand samples (:func:`~synmandex.pipeline.pairs.composed_proposals`),
    scored and rejected the same way (and for overlapping hands).
    """
    from synmandex.retarget.pregrasps import retarget_grasp_set, seed_rows

    N, H = cfg.seeds, len(hands)
    names = tuple(h.name for h in hands)
    sides = tuple(h.side for h in hands)
    maps = _geort(names)
    model = _prior(cfg.proposals.checkpoint)
    pc = cfg.proposals
    M = N * pc.oversample
    seconds = {"prior": 0.0, "retarget": 0.0, "scene": 0.0}
    composed = H == 2 and pc.pairs == "composed"
    if composed:
        from synmandex.pipeline.pairs import composed_proposals

        comp = composed_proposals(
            model, obj, N, pc, hands, gen, T_world_object, cfg.arm_config.layout, cfg.placement_yaws,
            use_mounts=cfg.arm_mounts,
        )  # fmt: skip
        draws = [(comp.grasps, scene.human_seed_rows(comp.grasps, sides))]  # (sample, its rows (k, H))
        score, why, keep = comp.score, comp.why, np.arange(len(comp.score))
        seconds.update(comp.seconds)
    else:
        draws, score, why = _draw_prior(model, obj, cfg, hands, gen, T_world_object, seconds)
        keep = np.arange(min(N, len(score)))
        if pc.oversample > 1:
            keep = scene.select_proposals(score, N, gen)
    T_rows: list[np.ndarray] = []
    q_rows: list[np.ndarray] = []
    self_d: list[np.ndarray] = []
    tip_err: list[np.ndarray] = []
    start = 0
    for grasps, rows in draws:
        mine = keep[(keep >= start) & (keep < start + len(rows))] - start
        start += len(rows)
        if mine.size == 0:
            continue
        t1 = time.perf_counter()
        # M = 1 retargets every row of the draw as before (the solver's batch decides when
        # it stops); M > 1 only the kept ones
        sel = np.arange(len(rows)) if pc.oversample == 1 else mine
        taken = scene.take_rows(grasps, np.unique(rows[sel].ravel()))
        by_side: dict[str, tuple[HandModel, GeoRTMap]] = {
            h.side: (h, m) for h, m in zip(hands, maps, strict=True)
        }
        pre = retarget_grasp_set(taken, by_side, cfg.retarget)
        r = seed_rows(pre, names)[np.searchsorted(sel, mine)]  # (k, H)
        T_rows.append(pre.T_object_wrist[r])
        q_rows.append(pre.q[r])
        self_d.append(pre.self_distance_open_m[r].min(axis=1))
        tip_err.append(pre.fingertip_err_m[r].mean(axis=1))
        seconds["retarget"] += time.perf_counter() - t1
    got = keep.size
    T_pre = np.tile(np.eye(4), (N, H, 1, 1))
    q_pre = np.tile(np.stack([h.q_open.double().numpy() for h in hands]), (N, 1, 1))
    sd, te = np.full(N, np.nan), np.full(N, np.nan)
    if got:
        T_pre[:got] = np.concatenate(T_rows)
        q_pre[:got] = np.concatenate(q_rows)
        sd[:got] = np.concatenate(self_d)
        te[:got] = np.concatenate(tip_err)
    c = _Candidates(T_pre, q_pre, [""] * N, [""] * N, {})
    c.metric("retarget_fingertip_err_mm")[:] = te * 1000.0
    c.metric("retarget_self_distance_mm")[:] = sd * 1000.0
    c.metric("scene_score")[:got] = score[keep]
    what = "pairs" if H == 2 else f"{hands[0].side}-hand grasps"
    for i in range(N):
        if i >= got:
            c.fail(i, "retarget", f"the prior drew {got} {what} in {pc.max_draws} draws of {M}")
        elif (pc.oversample > 1 or composed) and why[keep[i]]:
            c.fail(i, "retarget", why[keep[i]])
        elif not (np.isfinite(T_pre[i]).all() and np.isfinite(q_pre[i]).all()):
            c.fail(i, "retarget", "the retargeted pre-grasp is not finite")
        elif sd[i] < 0:
            c.fail(i, "retarget", f"the open pre-grasp collides with itself ({sd[i] * 1000:.1f} mm)")
    return c, seconds


def _draw_prior(
    model: PriorModel,
    obj: PreparedObject,
    cfg: GenerateConfig,
    hands: Sequence[HandModel],
    gen: torch.Generator,
    T_world_object: np.ndarray,
    seconds: dict[str, float],
) -> tuple[list[tuple[HumanGraspSet, np.ndarray]], np.ndarray, list[str]]:
    """Prior samples until there are ``oversample x seeds`` rows of the run's hands and, with
    ``oversample > 1``, ``seeds`` of them clear the table margin, or ``max_draws`` draws.

    Returns the draws (each a sample and its rows (k, H)), the scene score (B,) of all B rows
    and why a row is rejected (``""``: kept); adds to ``seconds["prior"]`` and
    ``seconds["scene"]``. Most of the prior's grasps of an object lying flat (a hammer)
    wrap under it; drawing again finds the few that do not.
    """
    from synmandex.human.prior.pregrasp import ProjectConfig, sample_pregrasps

    pc, N = cfg.proposals, cfg.seeds
    M = N * pc.oversample
    sides = tuple(h.side for h in hands)
    draws: list[tuple[HumanGraspSet, np.ndarray]] = []
    why: list[str] = []
    score, scored = np.zeros(0), 0
    for _ in range(pc.max_draws):
        t0 = time.perf_counter()
        sample = sample_pregrasps(
            model, obj, M, gen, bimanual=len(hands) == 2, num_steps=pc.ddim_steps,
            project=ProjectConfig(steps=pc.project_steps),
        )  # fmt: skip
        seconds["prior"] += time.perf_counter() - t0
        draws.append((sample.grasps, scene.human_seed_rows(sample.grasps, sides)))
        if sum(len(r) for _, r in draws) < M:
            continue
        if pc.oversample == 1:
            break
        t0 = time.perf_counter()
        score, why = _scene_scores(draws, cfg, hands, T_world_object)  # (B,), B rows
        scored = len(draws)
        seconds["scene"] += time.perf_counter() - t0
        if sum(w == "" for w in why) >= N:
            break
    if scored != len(draws):
        t0 = time.perf_counter()
        score, why = _scene_scores(draws, cfg, hands, T_world_object)
        seconds["scene"] += time.perf_counter() - t0
    return draws, score, why


def _scene_scores(
    draws: Sequence[tuple[HumanGraspSet, np.ndarray]],
    cfg: GenerateConfig,
    hands: Sequence[HandModel],
    T_world_object: np.ndarray,
) -> tuple[np.ndarray, list[str]]:
    """:func:`~synmandex.pipeline.scene.scene_scores` of every drawn row (B,), and why a row is rejected."""
    from synmandex.arm.robot import build_arms

    rows = [(g, r) for g, r in draws if len(r)]
    if not rows:
        return np.zeros(0), []
    kp = np.concatenate([g.keypoints_pre[r] for g, r in rows])  # (B, H, 21, 3)
    T_ow = np.stack(
        [scene.robot_wrist_from_keypoints(kp[:, k], hand) for k, hand in enumerate(hands)], axis=1
    )  # (B, H, 4, 4)
    lay = cfg.arm_config.layout
    arms = build_arms(lay)
    order = [[h.name for h in hands].index(a.hand.name) for a in arms]
    margin = cfg.proposals.table_margin_m
    table_h, n_yaws = lay.table_height, cfg.placement_yaws
    s = scene.scene_scores(kp, T_ow, T_world_object, table_h, arms, order, n_yaws, margin)
    why = [
        f"scene: a keypoint {h * 1000:.0f} mm above the table (need {margin * 1000:.0f} mm)" if rej else ""
        for rej, h in zip(s.rejected, s.min_height_m, strict=True)
    ]
    return s.score, why


def _random_proposals(problem: GraspProblem, N: int, gen: torch.Generator) -> _Candidates:
    from synmandex.grasp.state import random_init

    s = random_init(problem, N, gen)
    T = np.stack([h.T_object_wrist.detach().double().cpu().numpy() for h in s.hands], axis=1)
    q = np.stack([h.q.detach().double().cpu().numpy() for h in s.hands], axis=1)
    return _Candidates(T, q, [""] * N, [""] * N, {})


def _state(problem: GraspProblem, T: np.ndarray, q: np.ndarray) -> GraspState:
    from synmandex.grasp.state import state_from_poses

    H = T.shape[1]
    return state_from_poses(
        problem, [torch.as_tensor(T[:, h]) for h in range(H)], [torch.as_tensor(q[:, h]) for h in range(H)]
    )


def _ground(
    problem: GraspProblem, c: _Candidates, cfg: GenerateConfig, progress: Progress | None
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], float]:
    """Optimise (or close) the live candidates and apply the grasp gates.

    Returns the grasp poses (N, H, 4, 4), joints (N, H, J), contact arrays and seconds.
    """
    from synmandex.grasp.evaluate import evaluate_grasps
    from synmandex.grasp.optimize import optimize

    t0 = time.perf_counter()
    N, H, _ = c.q_pre.shape
    R = problem.regions[0].table.shape[0]
    T_g, q_g = c.T_pre.copy(), c.q_pre.copy()
    contacts = {
        "contact_links": np.zeros((N, H, R), dtype=bool),
        "contact_points": np.zeros((N, H, R, 3)),
        "contact_normals": np.zeros((N, H, R, 3)),
    }
    live = np.flatnonzero(c.alive())
    if live.size == 0:
        return T_g, q_g, contacts, time.perf_counter() - t0
    init = _state(problem, c.T_pre[live], c.q_pre[live])
    pc = cfg.proposals
    if cfg.prior == "human" and pc.approach_max_m > 0:
        from synmandex.grasp.state import approach_until_near

        init = approach_until_near(problem, init, pc.approach_gap_m, pc.approach_max_m)
    if cfg.prior == "retarget-only":
        from synmandex.retarget.baselines import close_to_contact

        state = close_to_contact(problem, init)
        energy: dict[str, np.ndarray] = {}
    else:
        n_it = problem.config.optimizer.iterations
        res = optimize(
            problem, init, progress=None if progress is None else lambda i, _n: progress("grasp", i, n_it)
        )
        state = res.state
        energy = {
            f"energy_{f.name}": getattr(res.energy, f.name).detach().double().cpu().numpy()
            for f in dataclasses.fields(res.energy)
        }
    ev = evaluate_grasps(problem, state)
    for h, hs in enumerate(state.hands):
        T_g[live, h] = hs.T_object_wrist.detach().double().cpu().numpy()
        q_g[live, h] = hs.q.detach().double().cpu().numpy()
    Rk = ev.contact_links.shape[2]
    contacts["contact_links"][live, :, :Rk] = ev.contact_links
    contacts["contact_points"][live, :, :Rk] = ev.contact_points
    contacts["contact_normals"][live, :, :Rk] = ev.contact_normals
    for key in (
        "g1",
        "pen_mm",
        "pen_hand_in_object_mm",
        "pen_object_in_hand_mm",
        "pen_self_mm",
        "pen_hand_hand_mm",
        "pen_table_mm",
    ):
        c.metric(key)[live] = np.asarray(getattr(ev, key), dtype=np.float64)
    c.metric("n_contact_links")[live] = ev.n_contact_links
    for key, v in energy.items():
        c.metric(key)[live] = v
    gates = problem.config.gates
    for k, i in enumerate(live):
        if not ev.gate_pen[k]:
            into = " (the hand into the table)" if ev.pen_table_mm[k] >= ev.pen_mm[k] else ""
            c.fail(
                int(i),
                "penetration",
                f"penetration {ev.pen_mm[k]:.2f} mm > {gates.max_penetration_mm} mm{into}",
            )
        elif not ev.gate_contact[k]:
            c.fail(
                int(i),
                "contact",
                f"{int(ev.n_contact_links[k])} links in contact < {gates.min_contact_links}",
            )
        elif not ev.gate_fc[k]:
            c.fail(int(i), "fc", f"force-closure margin Q_FC {ev.g1[k]:.2e} <= {gates.min_q_fc:g}")
    return T_g, q_g, contacts, time.perf_counter() - t0


def _hand_contacts(
    problem: GraspProblem, contacts: dict[str, np.ndarray], rows: np.ndarray, h: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hand ``h``'s grounded contacts of candidates ``rows``: in-contact flags (k, R), their link
    (-1 where none), points and outward normals (k, R, 3), object frame, float64."""
    R = problem.regions[h].link_index.shape[0]
    on = contacts["contact_links"][rows, h, :R]
    link = np.where(on, problem.regions[h].link_index.cpu().numpy()[None], -1)
    p_o = contacts["contact_points"][rows, h, :R].astype(np.float64)
    n_o = contacts["contact_normals"][rows, h, :R].astype(np.float64)
    return on, link, p_o, n_o


def derived_hand_grasps(
    problem: GraspProblem,
    T_world_object: np.ndarray,
    T_g: np.ndarray,
    q_g: np.ndarray,
    contacts: dict[str, np.ndarray],
    rows: np.ndarray,
    cfg: GenerateConfig,
) -> list[tuple[Any, ...]]:
    """Pre-grasp and squeeze of candidates ``rows``: one ``HandGrasp`` per hand per row.

    ``cfg.sim.derive.method`` ``"contact"`` moves each grounded contact along its normal
    (:func:`~synmandex.sim.derive.derive_contact_grasps`); ``"palm"`` is the palm rule.
    """
    from synmandex.sim.derive import derive_contact_grasps
    from synmandex.sim.record import HandGrasp, derive_hand_grasp

    dc = cfg.sim.derive
    out: list[list[Any]] = [[] for _ in rows]
    for h, hand in enumerate(problem.hands):
        T_w = np.einsum("ij,bjk->bik", T_world_object, T_g[rows, h])  # (k, 4, 4)
        if dc.method == "palm":
            for k, i in enumerate(rows):
                out[k].append(derive_hand_grasp(hand, T_w[k], q_g[i, h], dc))
            continue
        _, link, p_o, n_o = _hand_contacts(problem, contacts, rows, h)
        R_wo, t_wo = T_world_object[:3, :3], T_world_object[:3, 3]
        p_w = p_o @ R_wo.T + t_wo  # (k, R, 3)
        n_w = n_o @ R_wo.T
        d = derive_contact_grasps(hand, T_w, q_g[rows, h], link, p_w, n_w, dc)
        for k, i in enumerate(rows):
            out[k].append(
                HandGrasp(
                    hand.name, d.T_world_wrist_pregrasp[k], T_w[k].copy(), T_w[k].copy(),
                    d.q_pregrasp[k], q_g[i, h].copy(), d.q_squeeze[k],
                )
            )  # fmt: skip
    if dc.method == "contact" and dc.squeeze_rule == "balanced" and len(rows):
        q_sq, ok = balanced_squeezes(problem, T_g[rows], q_g[rows], contacts, rows, dc)
        for j in np.flatnonzero(ok).tolist():
            out[j] = [dataclasses.replace(g, q_squeeze=q_sq[h][j]) for h, g in enumerate(out[j])]
    return [tuple(o) for o in out]


def arm_pregrasps(
    hands: Sequence[HandModel],
    T_object_wrist: np.ndarray,
    q_grasp: np.ndarray,
    q_pre: np.ndarray,
    table: TablePlane | None,
    dc: DeriveConfig,
) -> np.ndarray:
    """The arms' approach joints from the floating check's pre-grasp joints: (k, H, J).

    The floating check collides the hands with the object only, so its contact-derived
    pre-grasp may swing a finger into a neighbour, into the other hand or into the table; the
    arm scene collides all of them, and a rollout that starts with links inside each other is
    shoved out of its joint limits. With ``dc.pregrasp_overlap_tol_m`` set the joints are
    pulled back towards the grasp until no pair overlaps more than at the grasp
    (:func:`~synmandex.sim.derive.clear_pregrasps`); ``None`` returns ``q_pre`` unchanged.

    Args:
        hands: the H hands; ``T_object_wrist`` (k, H, 4, 4) their grasp wrist poses, object
            frame; ``q_grasp``, ``q_pre`` (k, H, J) grasp and pre-grasp joints.
        table: the table plane in the object frame (heights do not change with the object's
            heading on the table), or ``None``.
    """
    from synmandex.sim.derive import clear_pregrasps

    if dc.pregrasp_overlap_tol_m is None or q_pre.shape[0] == 0:
        return q_pre.copy()
    H = len(hands)
    plane = (table.normal, table.offset) if table is not None else None
    out, _ = clear_pregrasps(
        tuple(hands),
        tuple(T_object_wrist[:, h] for h in range(H)),
        tuple(q_grasp[:, h] for h in range(H)),
        tuple(q_pre[:, h] for h in range(H)),
        dc.pregrasp_overlap_tol_m,
        table=plane,
    )
    return np.stack(out, axis=1)


def balanced_squeezes(
    problem: GraspProblem,
    T_object_wrist: np.ndarray,
    q: np.ndarray,
    contacts: dict[str, np.ndarray],
    rows: np.ndarray,
    dc: DeriveConfig,
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Squeeze joints whose servos press balanced contact forces (``squeeze_rule = "balanced"``).

    The grounded contacts of every hand of a candidate together (points and outward normals
    in the object frame) get friction-cone forces of ``dc.balanced_mu`` with zero net wrench
    about the object's centre of mass, each contact on a moving link pressing with about the
    same normal force and palm contacts taking the reaction
    (:func:`~synmandex.grasp.wrench.balanced_contact_forces`); each hand's joint torques
    ``sum_k J_k^T f_k`` become targets ``q + s tau`` (:func:`~synmandex.sim.derive.torque_squeeze`).

    Args:
        problem: the grasp problem (hands, regions, centre of mass, characteristic length).
        T_object_wrist: (k, H, 4, 4) grasp wrist poses of the candidates ``rows``.
        q: (k, H, J) their grasp joints.
        contacts: the grounding's contact arrays (N, H, R, ...), indexed by ``rows``.
        rows: (k,) candidate indices into ``contacts``.
        dc: the derivation settings (``balanced_mu``, ``balanced_peak_rad``).

    Returns:
        per hand (k, J) squeeze joints, and (k,) bool: False where no contact moves with the
        joints (keep the other rule there).
    """
    from synmandex.grasp.wrench import balanced_contact_forces
    from synmandex.sim.derive import contact_jacobians, torque_squeeze

    com = problem.com.double().cpu().numpy()  # (3,) object frame
    pts, nrm, act, jacs, sizes = [], [], [], [], []
    for h, hand in enumerate(problem.hands):
        on, link, p_o, n_o = _hand_contacts(problem, contacts, rows, h)
        R = on.shape[1]
        R_ow, t_ow = T_object_wrist[:, h, :3, :3], T_object_wrist[:, h, :3, 3]
        p_w = np.einsum("bji,bkj->bki", R_ow, p_o - t_ow[:, None])  # (k, R, 3) wrist frame
        jac = (
            contact_jacobians(
                hand,
                torch.as_tensor(q[:, h], dtype=torch.float64),
                torch.as_tensor(np.where(on, link, 0)),
                torch.as_tensor(p_w),
            ).numpy()
            * on[..., None, None]
        )  # (k, R, 3, J)
        moving = np.abs(jac).sum(axis=(-2, -1)) > 1e-9  # (k, R)
        pts.append(p_o - com)
        nrm.append(-n_o)
        act.append(np.where(on, moving.astype(np.int64), -1))
        jacs.append(jac)
        sizes.append(R)
    bal = balanced_contact_forces(
        np.concatenate(pts, axis=1), np.concatenate(nrm, axis=1), np.concatenate(act, axis=1),
        problem.radius, mu=dc.balanced_mu,
    )  # fmt: skip
    taus, start = [], 0
    for h, R in enumerate(sizes):
        f_w = np.einsum("bji,bkj->bki", T_object_wrist[:, h, :3, :3], bal.forces[:, start : start + R])
        taus.append(np.einsum("bkij,bki->bj", jacs[h], f_w))  # (k, J)
        start += R
    return torque_squeeze(
        problem.hands, tuple(q[:, h] for h in range(len(sizes))), tuple(taus), dc.balanced_peak_rad
    )


def _stable(
    source: str,
    obj: PreparedObject,
    problem: GraspProblem,
    T_world_object: np.ndarray,
    T_g: np.ndarray,
    q_g: np.ndarray,
    contacts: dict[str, np.ndarray],
    c: _Candidates,
    cfg: GenerateConfig,
    workers: int,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Six-direction floating-hand validation of the grounded candidates; the derived
    pre-grasp and squeeze joints (N, H, J) (the grasp joints where a candidate did not get
    this far) and seconds."""
    from synmandex.sim.evaluate import validate_records
    from synmandex.sim.protocol import failure_reason
    from synmandex.sim.record import GraspRecord, SimObject

    t0 = time.perf_counter()
    q_pre, q_sq = q_g.copy(), q_g.copy()
    live = np.flatnonzero(c.alive())
    records = []
    for i, hg in zip(
        live, derived_hand_grasps(problem, T_world_object, T_g, q_g, contacts, live, cfg), strict=True
    ):
        for h, g in enumerate(hg):
            q_pre[i, h], q_sq[i, h] = g.q_pregrasp, g.q_squeeze
        records.append(GraspRecord(source, T_world_object, hg, source=f"{source}#{i}"))
    if records:
        verdicts = validate_records(
            records, "six-dir", cfg.sim, workers=workers, objects={source: SimObject.from_prepared(obj)}
        )
        disp, rot = c.metric("six_dir_displacement_mm"), c.metric("six_dir_rotation_deg")
        for i, v in zip(live, verdicts, strict=True):
            disp[i], rot[i] = v.displacement_m * 1000.0, v.rotation_deg
            if not v.passed:
                c.fail(int(i), "stable", failure_reason(v, cfg.sim))
    return q_pre, q_sq, time.perf_counter() - t0


def ranked_yaws(
    arms: Sequence[Any],
    order: Sequence[int],
    T_world_object: np.ndarray,
    T_object_wrist: np.ndarray,
    n_yaws: int,
) -> np.ndarray:
    """Every candidate's ``n_yaws`` object headings, best for the arms first: (N, n_yaws) yaws
    in [0, 2 pi).

    Each heading about the table normal is scored per candidate: 10 for every arm whose
    wrist pose has a closed-form UR5e solution inside the joint limits, plus the cosine
    between the wrist's +z axis (from the fingers back to the wrist, along the forearm) and
    the direction to that arm's shoulder (ties: the smaller yaw first). Column 0 is the
    heading the arms plan at first; a candidate whose plan fails there tries the next
    (``GenerateConfig.heading_retries``). Only the object's heading on the table changes; the
    grasp relative to the object does not.

    Args:
        arms: the layout's :class:`~synmandex.arm.robot.ArmHand` list; ``order[k]`` is the
            hand index of arm k in ``T_object_wrist (N, H, 4, 4)``.
    """
    yaws = 2 * np.pi * np.arange(n_yaws) / n_yaws
    score = scene.heading_scores(arms, order, T_world_object, T_object_wrist, yaws)  # (N, K)
    rank = np.argsort(-score, axis=1, kind="stable")  # (N, K) best first, ties: smaller yaw
    return np.asarray(yaws[rank], dtype=np.float64)


def _arm(
    obj: PreparedObject,
    hands: Sequence[HandModel],
    T_world_object: np.ndarray,
    T_g: np.ndarray,
    q_g: np.ndarray,
    q_pre: np.ndarray,
    q_sq: np.ndarray,
    c: _Candidates,
    cfg: GenerateConfig,
    gen: torch.Generator,
    workers: int,
) -> tuple[list[tuple[int, RolloutResult]], float, float]:
    """IK and lift rollouts of the stable candidates; (candidate, result) of every simulated one.

    With ``cfg.arm_pregrasp`` ``"contact"`` (``"auto"`` with two hands) the hands approach
    with the floating check's contact-derived pre-grasp joints ``q_pre`` (N, H, J), cleared
    of the hands and the table (:func:`arm_pregrasps`); else open (``"auto"`` with one hand:
    open where that approach is clear, else the cleared joints).
    With ``cfg.arm_squeeze`` ``"derived"`` they squeeze with the floating check's squeeze
    joints ``q_sq`` (N, H, J), else by ``RolloutConfig.squeeze_rad`` along the closing
    direction (docs/generate.md).
    """
    from synmandex.arm.robot import build_arms
    from synmandex.arm.rollout import concat_plans, plan_rollouts, take_plan

    acfg = cfg.arm_config
    arms = build_arms(acfg.layout)
    names = [h.name for h in hands]
    order = [names.index(a.hand.name) for a in arms]
    live = np.flatnonzero(c.alive())
    if live.size == 0:
        return [], 0.0, 0.0
    t0 = time.perf_counter()
    yaws = np.zeros((live.size, 1))
    if cfg.placement_yaws > 1:
        yaws = ranked_yaws(arms, order, T_world_object, T_g[live], cfg.placement_yaws)
    contact = cfg.arm_pregrasp == "contact" or (cfg.arm_pregrasp == "auto" and len(hands) == 2)
    table = table_plane(T_world_object, acfg.layout.table_height) if cfg.table else None
    q_clear = arm_pregrasps(hands, T_g[live], q_g[live], q_pre[live], table, cfg.sim.derive)

    def plan_at(rows: np.ndarray, yaw: np.ndarray) -> RolloutPlan:
        """The plan of candidates ``live[rows]`` with the object turned to ``yaw`` (k,)."""
        T_wo = yaw_about_object(T_world_object, yaw)  # (k, 4, 4)
        T_w = [np.einsum("bij,bjk->bik", T_wo, T_g[live[rows], k]) for k in order]
        q_derived = [q_clear[rows, k] for k in order]
        # one hand, "auto": open, else (an open finger would brush the table) the derived joints
        q_fall = q_derived if cfg.arm_pregrasp == "auto" and not contact else None
        q_press = [q_sq[live[rows], k] for k in order] if cfg.arm_squeeze == "derived" else None
        return plan_rollouts(
            arms, T_w, [q_g[live[rows], k] for k in order], T_wo, obj.sdf, acfg, gen,
            q_hand_pre=q_derived if contact else None, q_hand_squeeze=q_press, q_hand_pre_fallback=q_fall,
        )  # fmt: skip

    everyone = np.arange(live.size)
    plan, chosen = plan_at(everyone, yaws[:, 0]), yaws[:, 0].copy()
    # a kinematic failure at the best heading tries the next ones (cfg.heading_retries)
    for rank in range(1, min(cfg.heading_retries + 1, yaws.shape[1])):
        again = np.flatnonzero(np.array([lab is not None for lab in plan.label]))
        if again.size == 0:
            break
        retry = plan_at(again, yaws[again, rank])
        won = np.array([lab is None for lab in retry.label])
        if not won.any():
            continue
        pick = everyone.copy()
        pick[again[won]] = plan.n + np.flatnonzero(won)
        plan = take_plan(concat_plans([plan, retry]), pick)
        chosen[again[won]] = yaws[again[won], rank]
    c.yaw[live] = chosen
    ik = plan.ik_grasp
    pos = torch.stack([a.wrist_pos_err_m for a in ik.arms]).amax(0).double().numpy()
    rot = torch.stack([a.wrist_rot_err_deg for a in ik.arms]).amax(0).double().numpy()
    c.metric("ik_wrist_err_mm")[live] = pos * 1000.0
    c.metric("ik_wrist_err_deg")[live] = rot
    t1 = time.perf_counter()
    results = _execute(plan, arms, obj, acfg, workers)
    t2 = time.perf_counter()
    out = []
    lift, rise = c.metric("lift_m"), c.metric("final_rise_m")
    for k, (i, r) in enumerate(zip(live, results, strict=True)):
        if r.t.shape[0]:
            out.append((int(i), _reorder(r, order)))
            lift[i], rise[i] = r.lift_m, r.final_rise_m
        if not r.success:
            unreachable = plan.unreachable[k] if plan.unreachable else ""
            c.fail(int(i), r.label, _why(r, unreachable, acfg.rollout.lift_threshold_m))
    return out, t1 - t0, t2 - t1


def _execute(
    plan: RolloutPlan, arms: Sequence[Any], obj: PreparedObject, acfg: Any, workers: int
) -> list[RolloutResult]:
    """Every rollout of ``plan``, in plan order (the same for any number of workers)."""
    from synmandex.arm.rollout import execute_rollouts

    return execute_rollouts(plan, arms, acfg.layout, obj, acfg, workers=workers)


def _reorder(r: RolloutResult, order: list[int]) -> RolloutResult:
    """A result with its (T, H, ..) axes in the run's hand order instead of the layout's."""
    inv = np.argsort(order)
    return dataclasses.replace(r, q_arm=r.q_arm[:, inv], q_hand=r.q_hand[:, inv])


def _why(r: RolloutResult, unreachable: str, threshold_m: float) -> str:
    """The stored reason of a failed rollout; ``unreachable``: the plan's words for a
    ``wrist_unreachable`` one (:func:`~synmandex.arm.rollout.unreachable_reasons`)."""
    if r.label == "wrist_unreachable":
        return f"IK rejected: {unreachable or 'unreachable'}"
    if r.label == "approach_collision":
        return "the pre-grasp or the approach path hits the table or the object"
    if r.label == "arm_collision":
        return "an arm hits the table, the object or the other arm at the grasp or during the lift"
    need = f"(need more than {threshold_m * 100:.0f} cm)"
    if not r.lift_m > threshold_m:
        return f"rose only {r.lift_m * 100:.1f} cm at most {need}"
    if not r.final_rise_m > threshold_m:
        end = f"{r.final_rise_m * 100:.1f} cm by the end of the hold"
        return f"rose {r.lift_m * 100:.1f} cm, then slipped to {end} {need}"
    return f"rose {r.lift_m * 100:.1f} cm, but no hand held the object at the end of the hold"


def generate_object(
    source: str,
    cfg: GenerateConfig,
    workers: int = 1,
    progress: Progress | None = None,
    torch_threads: int = 1,
) -> ObjectEntry:
    """Run the funnel on ``cfg.seeds`` candidates of one object (module docstring).

    Args:
        source: a library name (``mug``, ``mug/7``) or a mesh path.
        cfg: the run's settings.
        workers: processes for the simulation stages (1: in this process).
        progress: optional ``progress(stage, done, total)`` callback.
        torch_threads: torch intra-op threads while this object runs (1 keeps results
            independent of the machine's core count).
    """
    from synmandex import __version__
    from synmandex.arm.handmade import table_pose
    from synmandex.grasp.problem import build_grasp_problem
    from synmandex.objects import prepare

    threads = torch.get_num_threads()
    torch.set_num_threads(torch_threads)
    try:
        t_start = time.perf_counter()
        name = entry_name(source)
        seed = object_seed(cfg.seed, name)
        gen = torch.Generator().manual_seed(seed)
        if progress:
            progress("prepare", 0, 1)
        obj = prepare(source)
        hands = _hands(cfg.hand_names)
        lay = cfg.arm_config.layout
        T_wo = table_pose(obj.stable_poses[0].T_table_object, lay.table_height, lay.object_xy)
        table = table_plane(T_wo, lay.table_height) if cfg.table else None
        mounts = _mounts(cfg, hands) if cfg.arm_mounts else None
        problem = build_grasp_problem(list(hands), obj, cfg.grasp, table=table, mounts=mounts)
        seconds: dict[str, float] = {"prepare": time.perf_counter() - t_start}
        if progress:
            progress("proposals", 0, 1)
        if cfg.prior == "random":
            t0 = time.perf_counter()
            c = _random_proposals(problem, cfg.seeds, gen)
            seconds["proposals"] = time.perf_counter() - t0
        else:
            c, s = _human_proposals(obj, cfg, hands, gen, T_wo)
            seconds |= s
        T_g, q_g, contacts, seconds["grasp"] = _ground(problem, c, cfg, progress)
        if progress:
            progress("stable", 0, 1)
        q_pre, q_sq, seconds["stable"] = _stable(
            source, obj, problem, T_wo, T_g, q_g, contacts, c, cfg, workers
        )
        if progress:
            progress("arm", 0, 1)
        rolled, seconds["ik"], seconds["rollout"] = _arm(
            obj, hands, T_wo, T_g, q_g, q_pre, q_sq, c, cfg, gen, workers
        )
        seconds["total"] = time.perf_counter() - t_start
        entry = _entry(
            name, source, hands, problem, T_wo, c, T_g, q_g, q_sq, contacts, rolled, cfg, seed, seconds
        )
        entry = dataclasses.replace(entry, provenance={**entry.provenance, "package_version": __version__})
        check_entry(entry)
        return entry
    finally:
        torch.set_num_threads(threads)


def _entry(
    name: str,
    source: str,
    hands: Sequence[HandModel],
    problem: GraspProblem,
    T_wo: np.ndarray,
    c: _Candidates,
    T_g: np.ndarray,
    q_g: np.ndarray,
    q_sq: np.ndarray,
    contacts: dict[str, np.ndarray],
    rolled: list[tuple[int, RolloutResult]],
    cfg: GenerateConfig,
    seed: int,
    seconds: dict[str, float],
) -> ObjectEntry:
    N, H, J = c.q_pre.shape
    steps = [r.t.shape[0] for _, r in rolled]
    offsets = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)

    def cat(key: str, shape: tuple[int, ...]) -> np.ndarray:
        if not rolled:
            return np.zeros((0, *shape))
        return np.concatenate([np.asarray(getattr(r, key), dtype=np.float64) for _, r in rolled])

    phases = np.zeros((len(rolled), len(PHASES), 2), dtype=np.int64)
    for k, (_, r) in enumerate(rolled):
        for p, ph in enumerate(PHASES):
            if ph in r.phases:
                phases[k, p] = r.phases[ph]
    return ObjectEntry(
        name=name,
        source=source,
        hands=tuple(h.name for h in hands),
        joint_names=tuple(tuple(h.joint_names) for h in hands),
        region_names=tuple(tuple(r.names) for r in problem.regions),
        T_world_object=np.asarray(T_wo, dtype=np.float64),
        object_yaw=c.yaw,
        seed_index=np.arange(N, dtype=np.int64),
        T_object_wrist_pregrasp=c.T_pre,
        q_pregrasp=c.q_pre,
        T_object_wrist_grasp=T_g,
        q_grasp=q_g,
        q_squeeze=q_sq,
        metrics={k: np.asarray(v, dtype=np.float64) for k, v in sorted(c.metrics.items())}
        | {k: c.metric(k) for k in ("g1", "pen_mm", "n_contact_links")},
        first_failed=np.array(c.first_failed, dtype=str),
        reason=np.array(c.reason, dtype=str),
        traj_candidate=np.array([i for i, _ in rolled], dtype=np.int64),
        traj_offsets=offsets,
        traj_t=cat("t", ()),
        traj_q_arm=cat("q_arm", (H, 6)),
        traj_q_hand=cat("q_hand", (H, J)),
        traj_object_pose7=cat("object_pose7", (7,)),
        traj_phases=phases,
        provenance={
            "prior": cfg.prior,
            "mode": cfg.mode,
            "config_hash": cfg.config_hash(),
            "seed": cfg.seed,
            "object_seed": seed,
            "seconds": {k: round(v, 3) for k, v in seconds.items()},
        },
        **contacts,
    )
