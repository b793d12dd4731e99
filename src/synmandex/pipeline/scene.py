"""Scene costs of grasp proposals for an object resting on the table in front of the arms.

The human prior proposes grasps in the object frame, trained without a table. In
``generate`` the object rests in its stable pose on the table (``T_world_object``) and is
picked by UR5e arms whose heading on the table is free. :func:`scene_scores` rates proposals
in that scene, :func:`select_proposals` keeps the best ones:

* **table** (hard): every keypoint of every hand at least ``margin_m`` above the table top;
* **forearm**: the robot wrist's +z axis (from the fingers back to the wrist, along the
  forearm) in the world, +1 pointing straight up, -1 into the table; summed over hands;
* **reach**: the best over object headings of :func:`heading_scores` (10 per arm whose wrist
  pose has a closed-form UR5e solution within limits, plus the cosine between its forearm and
  the direction to its shoulder); a pair is scored with both arms at the same heading.

The human proposals are rated *before* retargeting, which is seven times costlier per row
than sampling: :func:`robot_wrist_from_keypoints` puts the robot wrist where the robot
hand's own open-hand keypoint frame (wrist, index, middle and little MCP) meets the human
one. Measured on 192 mug proposals against the retargeted wrists: 16 deg median rotation
error, forearm cosine 0.98, the same closed-form IK verdict on 95 % of (proposal, heading)
pairs (docs/generate.md).

Shapes: B proposals, H hands, K headings, N keypoints (21, MediaPipe order).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from synmandex.dataset.schema import yaw_about_object
from synmandex.errors import ShapeError

if TYPE_CHECKING:
    from synmandex.hands.model import HandModel
    from synmandex.human.synthesis import HumanGraspSet

#: MediaPipe indices of the keypoints that define a hand's keypoint frame.
WRIST, INDEX_MCP, MIDDLE_MCP, LITTLE_MCP = 0, 5, 9, 17

#: Points of one arm per feasible closed-form IK solution (:func:`heading_scores`).
FEASIBLE_POINTS = 10.0

#: Subtracted from the score of a proposal below the table margin: below every other one
#: (a score lies in [-2 H, 11 H] otherwise) and finite, so it can be stored and averaged.
REJECT_PENALTY = 100.0


class SceneScore(NamedTuple):
    """Scene costs of B proposals (higher ``score`` is better)."""

    score: np.ndarray  # (B,) forearm + reach, minus REJECT_PENALTY where ``rejected``
    rejected: np.ndarray  # (B,) bool: a keypoint lies below the table margin
    min_height_m: np.ndarray  # (B,) lowest keypoint of any hand above the table top
    forearm_z: np.ndarray  # (B, H) world z of each robot wrist's +z axis
    reach: np.ndarray  # (B,) best heading score of the arms
    yaw: np.ndarray  # (B,) the heading that gives ``reach``


def keypoint_frame(keypoints: np.ndarray, side: str) -> np.ndarray:
    """Hand frames (B, 4, 4) built from keypoints (B, 21, 3), the human wrist-frame rule.

    Origin at the wrist; +x toward the middle MCP; +y in the palm plane toward the little
    MCP (right hand) or the index MCP (left hand), orthogonalised against x; +z = x cross y,
    out of the palm (docs/human.md, "Frames").
    """
    if keypoints.ndim != 3 or keypoints.shape[1:] != (21, 3):
        raise ShapeError(f"keypoints must have shape (B, 21, 3), got {keypoints.shape}")
    w, i5, m9, l17 = (keypoints[:, k] for k in (WRIST, INDEX_MCP, MIDDLE_MCP, LITTLE_MCP))  # (B, 3)
    x = m9 - w
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = (l17 - i5) if side == "right" else (i5 - l17)
    y = y - np.einsum("bi,bi->b", y, x)[:, None] * x
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    F = np.tile(np.eye(4), (keypoints.shape[0], 1, 1))  # (B, 4, 4)
    F[:, :3, 0], F[:, :3, 1], F[:, :3, 2], F[:, :3, 3] = x, y, np.cross(x, y), w
    return F


def robot_keypoint_frame(hand: HandModel) -> np.ndarray:
    """``T_wrist_frame`` (4, 4): :func:`keypoint_frame` of the robot hand's open pose."""
    fk = hand.forward_kinematics(hand.q_open[None].double())
    kp = fk.keypoints[0].double().numpy()  # (N_robot, 3) wrist frame
    human = list(hand.keypoint_human_index)
    missing = [k for k in (WRIST, INDEX_MCP, MIDDLE_MCP, LITTLE_MCP) if k not in human]
    if missing:
        raise ShapeError(f"hand {hand.name} lacks MediaPipe keypoints {missing} (needs 0, 5, 9, 17)")
    kp21 = np.zeros((1, 21, 3))
    for j, k in enumerate(human):
        if k >= 0:
            kp21[0, k] = kp[j]
    return np.asarray(keypoint_frame(kp21, hand.side)[0])


def robot_wrist_from_keypoints(keypoints_object: np.ndarray, hand: HandModel) -> np.ndarray:
    """Approximate robot wrist poses ``T_object_wrist`` (B, 4, 4) for human keypoints (B, 21, 3).

    The robot wrist is placed so that the open robot hand's keypoint frame coincides with
    the human one: ``T_object_frame @ inv(T_wrist_frame)``. No scale, no joint matching: a
    cheap stand-in for :func:`~synmandex.retarget.pregrasps.retarget_grasp_set`'s wrist.
    """
    T_object_frame = keypoint_frame(keypoints_object, hand.side)  # (B, 4, 4)
    return np.asarray(T_object_frame @ np.linalg.inv(robot_keypoint_frame(hand)))


def heading_scores(
    arms: Sequence[Any],
    order: Sequence[int],
    T_world_object: np.ndarray,
    T_object_wrist: np.ndarray,
    yaws: np.ndarray,
) -> np.ndarray:
    """How well the arms reach each proposal at each object heading: (B, K).

    Per heading ``yaws (K,)`` about the table normal and arm: 10 if the wrist pose has a
    closed-form UR5e solution inside the joint limits, plus the cosine between the wrist's
    +z axis (along the forearm) and the direction from the wrist to the arm's shoulder;
    summed over the arms (both at the same heading).

    Args:
        arms: the layout's :class:`~synmandex.arm.robot.ArmHand` list; ``order[k]`` is the
            hand index of arm k in ``T_object_wrist (B, H, 4, 4)``.
        T_world_object: (4, 4) the resting object at heading 0.
    """
    B, K = T_object_wrist.shape[0], yaws.shape[0]
    T_wo = yaw_about_object(T_world_object, yaws)  # (K, 4, 4)
    score = np.zeros((B, K))
    for a, h in zip(arms, order, strict=True):
        W = np.einsum("kij,njl->nkil", T_wo, T_object_wrist[:, h]).reshape(-1, 4, 4)  # (B*K, 4, 4)
        ik = a.analytic_ik(torch.as_tensor(W))
        inside = ((ik.q >= a.lower) & (ik.q <= a.upper)).all(-1) & ik.valid  # (B*K, 8)
        shoulder = a.T_world_base[:3, 3] + np.array([0.0, 0.0, a.spec.d[0]])
        to_sh = shoulder - W[:, :3, 3]  # (B*K, 3)
        to_sh /= np.linalg.norm(to_sh, axis=-1, keepdims=True)
        cos = np.einsum("bi,bi->b", W[:, :3, 2], to_sh)  # (B*K,)
        score += (FEASIBLE_POINTS * inside.any(-1).numpy() + cos).reshape(B, K)
    return score


def hand_heights(keypoints_object: np.ndarray, T_world_object: np.ndarray, table_height: float) -> np.ndarray:
    """Lowest keypoint of each hand above the table top (B, H) for keypoints (B, H, N, 3).

    The object's heading turns about the table normal and does not change heights.
    """
    R, t = T_world_object[:3, :3], T_world_object[:3, 3]
    z = np.einsum("j,bhnj->bhn", R[2], keypoints_object) + t[2] - table_height  # (B, H, N)
    return np.asarray(z.min(axis=2))


def forearm_heights(T_object_wrist: np.ndarray, T_world_object: np.ndarray) -> np.ndarray:
    """World z (B, H) of each wrist's +z axis (the forearm) for wrists (B, H, 4, 4)."""
    return np.asarray(np.einsum("j,bhj->bh", T_world_object[2, :3], T_object_wrist[..., :3, 2]))


def scene_scores(
    keypoints_object: np.ndarray,
    T_object_wrist: np.ndarray,
    T_world_object: np.ndarray,
    table_height: float,
    arms: Sequence[Any],
    order: Sequence[int],
    n_yaws: int,
    margin_m: float,
) -> SceneScore:
    """Rate B proposals of H hands in the scene (module docstring).

    Args:
        keypoints_object: (B, H, 21, 3) hand keypoints, object frame.
        T_object_wrist: (B, H, 4, 4) robot wrist poses, object frame (exact or from
            :func:`robot_wrist_from_keypoints`).
        T_world_object: (4, 4) the resting object at heading 0.
        table_height: world z of the table top.
        arms, order: as :func:`heading_scores`.
        n_yaws: headings tried (the run's ``placement_yaws``).
        margin_m: the clearance every keypoint needs above the table.

    Steps: (1) world heights of every keypoint (the heading turns about the table normal and
    does not change them), reject below ``margin_m``; (2) world z of each wrist's +z axis;
    (3) :func:`heading_scores` at ``n_yaws`` headings, best heading; (4) score = sum of (2)
    over hands + (3), minus :data:`REJECT_PENALTY` where rejected.
    """
    B, H = T_object_wrist.shape[:2]
    if keypoints_object.shape[:2] != (B, H) or keypoints_object.shape[-1] != 3:
        raise ShapeError(f"keypoints_object must have shape ({B}, {H}, N, 3), got {keypoints_object.shape}")
    min_height = hand_heights(keypoints_object, T_world_object, table_height).min(axis=1)  # (B,)
    rejected = min_height < margin_m
    forearm_z = forearm_heights(T_object_wrist, T_world_object)  # (B, H)
    yaws = 2 * np.pi * np.arange(n_yaws) / n_yaws
    per_heading = heading_scores(arms, order, T_world_object, T_object_wrist, yaws)  # (B, K)
    best = np.argmax(per_heading, axis=1)  # (B,)
    reach = per_heading[np.arange(B), best]
    score = forearm_z.sum(axis=1) + reach - REJECT_PENALTY * rejected
    return SceneScore(score, rejected, min_height, forearm_z, reach, yaws[best])


def select_proposals(score: np.ndarray, n: int, generator: torch.Generator) -> np.ndarray:
    """Indices (n,) of the ``n`` best of ``score (B,)``, ascending (the proposals' order).

    Ties are broken by a random key drawn from ``generator`` (one draw of B numbers), so a
    seed gives one selection. ``n >= B`` keeps everything (and draws nothing).
    """
    B = score.shape[0]
    if n >= B:
        return np.arange(B)
    key = torch.rand(B, generator=generator, dtype=torch.float64).numpy()
    best = np.lexsort((key, -score))[:n]  # sort by -score, then by key
    return np.sort(best)


def human_seed_rows(grasps: HumanGraspSet, sides: Sequence[str]) -> np.ndarray:
    """Rows (B, H) of a human grasp set that seed the run's hands (``sides``: right first).

    One side: every row of that side. Two: every row of the first side whose ``pair`` is a
    row of the second (as :func:`~synmandex.retarget.pregrasps.seed_rows` after retargeting).
    """
    if len(sides) == 1:
        return np.array([i for i, s in enumerate(grasps.side) if s == sides[0]], dtype=np.int64)[:, None]
    out = [
        (i, int(grasps.pair[i]))
        for i, s in enumerate(grasps.side)
        if s == sides[0] and grasps.pair[i] >= 0 and grasps.side[int(grasps.pair[i])] == sides[1]
    ]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def concat_rows(sets: Sequence[HumanGraspSet]) -> HumanGraspSet:
    """The rows of ``sets`` one after the other (pair indices shifted; -1 stays -1)."""
    if len(sets) == 1:
        return sets[0]
    first, offsets = sets[0], np.cumsum([0] + [len(g) for g in sets[:-1]])
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(first):
        vals = [getattr(g, f.name) for g in sets]
        if f.name == "pair":
            fields[f.name] = np.concatenate(
                [np.where(v >= 0, v + o, -1) for v, o in zip(vals, offsets, strict=True)]
            )
        elif isinstance(vals[0], np.ndarray) and vals[0].shape[:1] == (len(first),):
            fields[f.name] = np.concatenate(vals)
        elif (
            isinstance(vals[0], tuple)
            and len(vals[0]) == len(first)
            and f.name not in ("dof_names", "shape_names")
        ):
            fields[f.name] = tuple(x for v in vals for x in v)
    return dataclasses.replace(first, **fields)


def take_rows(grasps: HumanGraspSet, rows: np.ndarray) -> HumanGraspSet:
    """The grasp set of ``rows (k,)`` (ascending, unique) of ``grasps``; pairs renumbered.

    A row whose partner is not kept gets ``pair = -1``.
    """
    n = len(grasps)
    new = {int(old): k for k, old in enumerate(rows)}
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(grasps):
        v = getattr(grasps, f.name)
        if f.name == "pair":
            fields[f.name] = np.array([new.get(int(v[i]), -1) for i in rows], dtype=v.dtype)
        elif isinstance(v, np.ndarray) and v.shape[:1] == (n,):
            fields[f.name] = v[rows]
        elif isinstance(v, tuple) and len(v) == n and f.name not in ("dof_names", "shape_names"):
            fields[f.name] = tuple(v[i] for i in rows)
    return dataclasses.replace(grasps, **fields)
