"""Bimanual proposals composed from single-hand samples of the human prior.

The shipped prior learned two-hand grasps from 34 pairs and right-hand grasps from 3,451;
its pairs often put one hand far off or under the table. ``ProposalConfig.pairs =
"composed"`` builds each pair from single hands instead:

1. **right hands**: K single right-hand pre-grasps on the object
   (:func:`~synmandex.human.prior.pregrasp.sample_pregrasps`);
2. **left hands**: K right-hand pre-grasps on the mirrored object, mirrored back into left
   hands on the object and projected onto its skin
   (:func:`~synmandex.human.prior.pregrasp.sample_left_by_mirroring`);
3. **scores** of every (right i, left j) pair in the scene (:func:`pair_scores`): the table
   and forearm terms of :mod:`~synmandex.pipeline.scene` per hand, the reach of both arms at
   one common object heading (:func:`~synmandex.pipeline.scene.heading_scores` per arm,
   summed per heading, best heading), minus the cosine between the directions from the
   object's centre of mass to the two hands (opposite sides preferred); a pair with a
   keypoint below the table margin, two keypoints of the two hands closer than
   ``HAND_GAP_M``, or an arm's wrist links (:meth:`~synmandex.arm.robot.ArmHand.mount_capsules`)
   overlapping the other wrist's links or hand keypoints is rejected;
4. **pairing** (:func:`choose_pairs`): greedily by score, each sample at most once, ties by a
   seeded random key;
5. a :class:`~synmandex.human.synthesis.HumanGraspSet` of two rows per pair (right, then
   left), pattern ``"composed"``, role ``"none"`` (:func:`compose_grasp_set`).

Shapes: A right and C left samples, N keypoints (21), Y headings, n pairs.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.hands.collision import capsule_capsule_distance, point_segment_distance
from synmandex.pipeline import scene

if TYPE_CHECKING:
    from synmandex.arm.config import LayoutConfig
    from synmandex.grasp.problem import MountCapsules
    from synmandex.hands.model import HandModel
    from synmandex.human.prior.model import PriorModel
    from synmandex.human.synthesis import HumanGraspSet
    from synmandex.objects import PreparedObject
    from synmandex.pipeline.config import ProposalConfig

#: Two keypoints of the two hands of a pair closer than this reject the pair (metres).
HAND_GAP_M = 0.03
#: Keypoints stand for the hand's skin this far around them in :func:`mount_gaps` (metres).
KEYPOINT_RADIUS_M = 0.01
#: Weight of the opposite-sides term (minus the cosine between the hands' directions).
OPPOSITE_WEIGHT = 1.0
#: The ``pattern`` of a composed pair's rows.
PATTERN = "composed"


class PairScores(NamedTuple):
    """Scene scores of every (right i, left j) pair (A, C); higher ``score`` is better."""

    score: np.ndarray  # (A, C) forearms + reach + opposition, minus REJECT_PENALTY where rejected
    rejected: np.ndarray  # (A, C) bool: below the table margin or hands overlapping
    min_height_m: np.ndarray  # (A, C) lowest keypoint of either hand above the table top
    hand_gap_m: np.ndarray  # (A, C) closest keypoints of the two hands
    opposite_cos: np.ndarray  # (A, C) cosine between the hands' directions from the centre
    yaw: np.ndarray  # (A, C) the common heading of the best reach
    mount_gap_m: np.ndarray  # (A, C) clearance of the wrist links (inf without mounts)


def keypoint_gaps(kp_a: np.ndarray, kp_b: np.ndarray, chunk: int = 64) -> np.ndarray:
    """Closest distance (A, C) between any keypoint of ``kp_a (A, N, 3)`` and of ``kp_b (C, N, 3)``."""
    A, C = kp_a.shape[0], kp_b.shape[0]
    b = torch.as_tensor(kp_b, dtype=torch.float64).reshape(1, -1, 3)  # (1, C N, 3)
    out = np.empty((A, C))
    for s in range(0, A, chunk):
        a = torch.as_tensor(kp_a[s : s + chunk], dtype=torch.float64).reshape(1, -1, 3)  # (1, a N, 3)
        d = torch.cdist(a, b)[0].reshape(a.shape[1] // kp_a.shape[1], kp_a.shape[1], C, -1)  # (a, N, C, N)
        out[s : s + chunk] = d.amin(dim=(1, 3)).numpy()
    return out


def mount_gaps(
    T_right: np.ndarray,
    T_left: np.ndarray,
    kp_right: np.ndarray,
    kp_left: np.ndarray,
    mounts: Sequence[MountCapsules],
    chunk: int = 64,
) -> np.ndarray:
    """(A, C) clearance of the two arms' wrist links for every pairing: the smallest of
    mount-mount capsule distances and each mount's distance to the other hand's keypoints
    (less ``KEYPOINT_RADIUS_M``), all object frame.

    Args:
        T_right, T_left: (A, 4, 4), (C, 4, 4) robot wrist poses; kp_right, kp_left: (A, N, 3),
            (C, N, 3) keypoints; mounts: (right, left) :class:`MountCapsules`.
    """
    dt = torch.float64
    m_r = mounts[0].posed(torch.as_tensor(T_right, dtype=dt))  # (A, M, 3) x 2, (M,)
    m_l = mounts[1].posed(torch.as_tensor(T_left, dtype=dt))  # (C, M, 3) x 2, (M,)
    k_r, k_l = torch.as_tensor(kp_right, dtype=dt), torch.as_tensor(kp_left, dtype=dt)
    A, C = T_right.shape[0], T_left.shape[0]
    out = np.empty((A, C))
    for s in range(0, A, chunk):
        ar, br = m_r[0][s : s + chunk, None, :, None], m_r[1][s : s + chunk, None, :, None]  # (a, 1, M, 1, 3)
        al, bl = m_l[0][None, :, None], m_l[1][None, :, None]  # (1, C, 1, M, 3)
        d_mm = capsule_capsule_distance(ar, br, m_r[2][:, None], al, bl, m_l[2][None])  # (a, C, M, M)
        gap = d_mm.flatten(2).amin(2)  # (a, C)
        # right mount vs left keypoints, left mount vs right keypoints
        d_rk = point_segment_distance(
            k_l.reshape(1, -1, 3).expand(ar.shape[0], -1, -1), m_r[0][s : s + chunk], m_r[1][s : s + chunk]
        )  # (a, C N, M)
        d_rk = (d_rk - m_r[2]).reshape(ar.shape[0], C, -1).amin(2)
        d_lk = point_segment_distance(
            k_r[s : s + chunk].reshape(1, -1, 3).expand(C, -1, -1), m_l[0], m_l[1]
        )  # (C, a N, M)
        d_lk = (d_lk - m_l[2]).reshape(C, ar.shape[0], -1).amin(2).T
        gap = torch.minimum(gap, torch.minimum(d_rk, d_lk) - KEYPOINT_RADIUS_M)
        out[s : s + chunk] = gap.numpy()
    return out


def pair_scores(
    kp_right: np.ndarray,
    kp_left: np.ndarray,
    T_right: np.ndarray,
    T_left: np.ndarray,
    T_world_object: np.ndarray,
    table_height: float,
    arms: Sequence[Any],
    sides: Sequence[str],
    n_yaws: int,
    margin_m: float,
    centre: np.ndarray,
    hand_gap_m: float = HAND_GAP_M,
    mounts: Sequence[MountCapsules] | None = None,
) -> PairScores:
    """Rate every pairing of A right and C left hands in the scene (module docstring, step 3).

    Args:
        kp_right, kp_left: (A, N, 3), (C, N, 3) human keypoints, object frame.
        T_right, T_left: (A, 4, 4), (C, 4, 4) robot wrist poses, object frame.
        T_world_object: (4, 4) the resting object at heading 0.
        table_height: world z of the table top.
        arms: the layout's :class:`~synmandex.arm.robot.ArmHand` list; ``sides[k]`` the side
            (``"right"``/``"left"``) of arm k's hand.
        n_yaws: headings tried (the run's ``placement_yaws``).
        margin_m: the clearance every keypoint needs above the table.
        centre: (3,) the object's centre, object frame.
        hand_gap_m: two keypoints of the two hands closer than this reject the pair.
        mounts: optional (right, left) wrist links of the arms; an overlap (:func:`mount_gaps`
            below 0) rejects the pair.

    Steps: (1) per hand, the lowest keypoint above the table and the world z of its forearm
    (:func:`~synmandex.pipeline.scene.hand_heights`, ``forearm_heights``); (2) per arm and
    heading, :func:`~synmandex.pipeline.scene.heading_scores` of its own hands (A, Y), (C, Y);
    a pair's reach is the best heading of their sum; (3) the closest keypoints of the two
    hands; (4) the cosine between ``mean(kp) - centre`` of the two hands; (5) score = forearms
    + reach - ``OPPOSITE_WEIGHT`` cos, minus ``REJECT_PENALTY`` where a hand is below the
    margin or the hands are closer than ``hand_gap_m``.
    """
    A, C = kp_right.shape[0], kp_left.shape[0]
    if T_right.shape != (A, 4, 4) or T_left.shape != (C, 4, 4):
        raise ShapeError(f"wrists must be ({A}, 4, 4) and ({C}, 4, 4), got {T_right.shape}, {T_left.shape}")
    h_r = scene.hand_heights(kp_right[:, None], T_world_object, table_height)[:, 0]  # (A,)
    h_l = scene.hand_heights(kp_left[:, None], T_world_object, table_height)[:, 0]  # (C,)
    f_r = scene.forearm_heights(T_right[:, None], T_world_object)[:, 0]  # (A,)
    f_l = scene.forearm_heights(T_left[:, None], T_world_object)[:, 0]  # (C,)
    yaws = 2 * np.pi * np.arange(n_yaws) / n_yaws
    per_heading = np.zeros((A, C, n_yaws))
    for arm, side in zip(arms, sides, strict=True):
        T, shape = (T_right, (A, 1, n_yaws)) if side == "right" else (T_left, (1, C, n_yaws))
        own = scene.heading_scores([arm], [0], T_world_object, T[:, None], yaws)  # (A or C, Y)
        per_heading = per_heading + own.reshape(shape)  # (A, C, Y)
    best = np.argmax(per_heading, axis=2)  # (A, C)
    reach = np.take_along_axis(per_heading, best[..., None], axis=2)[..., 0]  # (A, C)
    gap = keypoint_gaps(kp_right, kp_left)  # (A, C)
    u = kp_right.mean(axis=1) - centre  # (A, 3)
    v = kp_left.mean(axis=1) - centre  # (C, 3)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True).clip(min=1e-9)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True).clip(min=1e-9)
    cos = u @ v.T  # (A, C)
    min_height = np.minimum(h_r[:, None], h_l[None, :])  # (A, C)
    m_gap = (
        np.full((A, C), np.inf) if mounts is None else mount_gaps(T_right, T_left, kp_right, kp_left, mounts)
    )
    rejected = (min_height < margin_m) | (gap < hand_gap_m) | (m_gap < 0.0)
    score = f_r[:, None] + f_l[None, :] + reach - OPPOSITE_WEIGHT * cos - scene.REJECT_PENALTY * rejected
    return PairScores(score, rejected, min_height, gap, cos, yaws[best], m_gap)


def choose_pairs(score: np.ndarray, n: int, generator: torch.Generator) -> np.ndarray:
    """Greedy pairs (k, 2) ``(right i, left j)`` from ``score (A, C)``, each row and column once.

    Pairs are taken in descending score (ties by a random key from ``generator``: one draw of
    A C numbers) while both their samples are free, until ``n`` = ``k`` (``k = min(n, A, C)``).
    The result is sorted by the right sample's index.
    """
    A, C = score.shape
    key = torch.rand(A * C, generator=generator, dtype=torch.float64).numpy()
    order = np.lexsort((key, -score.ravel()))  # by -score, then by key
    used_r, used_l = np.zeros(A, bool), np.zeros(C, bool)
    out: list[tuple[int, int]] = []
    want = min(n, A, C)
    for f in order:
        i, j = divmod(int(f), C)
        if used_r[i] or used_l[j]:
            continue
        used_r[i] = used_l[j] = True
        out.append((i, j))
        if len(out) == want:
            break
    return np.array(sorted(out), dtype=np.int64).reshape(-1, 2)


def compose_grasp_set(right: HumanGraspSet, left: HumanGraspSet, pairs: np.ndarray) -> HumanGraspSet:
    """Two rows per pair of ``pairs (n, 2)`` (row ``2k`` right ``pairs[k, 0]``, ``2k + 1`` left
    ``pairs[k, 1]``), ``pair`` set, pattern :data:`PATTERN`, role ``"none"``."""
    a = len(right)
    idx = np.stack([pairs[:, 0], a + pairs[:, 1]], axis=1).ravel()  # (2 n,) into right + left
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(right):
        r, lf = getattr(right, f.name), getattr(left, f.name)
        if isinstance(r, np.ndarray) and r.shape[:1] == (a,) and f.name != "pair":
            fields[f.name] = np.concatenate([r, lf])[idx]
        elif isinstance(r, tuple) and len(r) == a and f.name not in ("dof_names", "shape_names"):
            both = r + lf
            fields[f.name] = tuple(both[i] for i in idx)
    n = 2 * pairs.shape[0]
    fields["pair"] = np.arange(n, dtype=np.int64) ^ 1  # 0 <-> 1, 2 <-> 3, ...
    fields["pattern"] = (PATTERN,) * n
    fields["role"] = ("none",) * n
    return dataclasses.replace(right, **fields)


class ComposedProposals(NamedTuple):
    """Result of :func:`composed_proposals`: n pairs, their scores and rejections."""

    grasps: HumanGraspSet  # 2 n rows, right then left per pair
    score: np.ndarray  # (n,) :func:`pair_scores` of the chosen pairs
    why: list[str]  # n reasons a chosen pair is rejected ("" if not)
    seconds: dict[str, float]  # "prior" (both samplings) and "scene" (scoring, pairing)


def composed_proposals(
    model: PriorModel,
    obj: PreparedObject,
    n: int,
    cfg: ProposalConfig,
    hands: Sequence[HandModel],
    generator: torch.Generator,
    T_world_object: np.ndarray,
    layout: LayoutConfig,
    n_yaws: int,
    use_mounts: bool = True,
) -> ComposedProposals:
    """``n`` pairs composed from ``cfg.oversample x n`` right and as many mirrored left hands.

    The steps of the module docstring; every draw (right samples, left samples, the tie key)
    comes from ``generator`` in that order. Where fewer than ``n`` right and ``n`` left
    samples take part in a pair that is not rejected, both are drawn again and scored
    together (at most ``cfg.max_draws`` draws). ``hands`` are the run's robot hands (one right,
    one left) whose open keypoint frames place the robot wrists
    (:func:`~synmandex.pipeline.scene.robot_wrist_from_keypoints`); ``use_mounts`` rejects
    pairs whose arms' wrist links overlap (``GenerateConfig.arm_mounts``).
    """
    from synmandex.arm.robot import build_arms
    from synmandex.human.prior.pregrasp import ProjectConfig, sample_left_by_mirroring, sample_pregrasps

    K = n * cfg.oversample
    project = ProjectConfig(steps=cfg.project_steps)
    steps = cfg.ddim_steps
    by_side = {h.side: h for h in hands}
    arms = build_arms(layout)
    centre = np.asarray(obj.mass.com_object, dtype=np.float64)
    sides = [a.hand.side for a in arms]
    margin = cfg.table_margin_m
    arm_by_side = {a.hand.side: a for a in arms}
    mounts = (
        (arm_by_side["right"].mount_capsules(), arm_by_side["left"].mount_capsules()) if use_mounts else None
    )
    rights: list[HumanGraspSet] = []
    lefts: list[HumanGraspSet] = []
    t_prior = t_scene = 0.0
    for draw in range(cfg.max_draws):
        t0 = time.perf_counter()
        r = sample_pregrasps(model, obj, K, generator, num_steps=steps, project=project).grasps
        rights.append(
            scene.take_rows(r, np.array([i for i, s in enumerate(r.side) if s == "right"], np.int64))
        )
        lefts.append(
            sample_left_by_mirroring(model, obj, K, generator, num_steps=steps, project=project).grasps
        )
        t1 = time.perf_counter()
        t_prior += t1 - t0
        right, left = scene.concat_rows(rights), scene.concat_rows(lefts)
        kp_r = right.keypoints_pre.astype(np.float64)  # (A, N, 3)
        kp_l = left.keypoints_pre.astype(np.float64)  # (C, N, 3)
        T_r = scene.robot_wrist_from_keypoints(kp_r, by_side["right"])  # (A, 4, 4)
        T_l = scene.robot_wrist_from_keypoints(kp_l, by_side["left"])  # (C, 4, 4)
        s = pair_scores(
            kp_r, kp_l, T_r, T_l, T_world_object, layout.table_height, arms, sides, n_yaws, margin, centre,
            mounts=mounts,
        )  # fmt: skip
        t_scene += time.perf_counter() - t1
        clear = ~s.rejected  # (A, C)
        # enough clear pairs of distinct samples (an upper bound on the greedy pairing), or
        # draw again: most prior grasps of a low object reach under the table
        if min(int(clear.any(1).sum()), int(clear.any(0).sum())) >= n or draw == cfg.max_draws - 1:
            break
    chosen = choose_pairs(s.score, n, generator)  # (k, 2)
    i, j = chosen[:, 0], chosen[:, 1]
    why = []
    for h, gap, m_gap in zip(s.min_height_m[i, j], s.hand_gap_m[i, j], s.mount_gap_m[i, j], strict=True):
        if h < margin:
            why.append(f"scene: a keypoint {h * 1000:.0f} mm above the table (need {margin * 1000:.0f} mm)")
        elif gap < HAND_GAP_M:
            need = HAND_GAP_M * 1000
            why.append(f"pair: keypoints of the two hands {gap * 1000:.0f} mm apart (need {need:.0f} mm)")
        elif m_gap < 0.0:
            why.append(f"pair: the arms' wrist links overlap by {-m_gap * 1000:.0f} mm")
        else:
            why.append("")
    seconds = {"prior": t_prior, "scene": t_scene}
    return ComposedProposals(compose_grasp_set(right, left, chosen), s.score[i, j], why, seconds)
