"""Open robot pre-grasps in the object frame from a human grasp set, and their record format.

:func:`retarget_grasp_set` takes a :class:`~synmandex.human.synthesis.HumanGraspSet` (rows of
either side, single-hand or paired), retargets each row's **pre-grasp** keypoints
(``keypoints_pre``, object frame) with the robot hand of that row's side and returns
:class:`RobotPregrasps`: wrist poses ``T_object_wrist`` and open joints ``q`` (relaxed toward
the open hand), the pairing of bimanual rows kept. :func:`to_grasp_state` turns them into
the grasp stage's initial state (``grasp.state.GraspState``) for a one- or two-hand problem.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from synmandex._io import atomic_write
from synmandex.errors import ConfigError, DatasetError, ShapeError
from synmandex.hands.model import HandModel
from synmandex.human.synthesis import HumanGraspSet
from synmandex.retarget.geort import GeoRTMap
from synmandex.retarget.solve import RetargetConfig, retarget_keypoints

if TYPE_CHECKING:
    from synmandex.grasp.problem import GraspProblem
    from synmandex.grasp.state import GraspState

FORMAT_VERSION = 2  # 2: ``opened`` added
_ARRAYS = (
    "T_object_wrist",
    "q",
    "q_retarget",
    "q_geort",
    "source_row",
    "pair",
    "scale",
    "fingertip_err_m",
    "self_distance_m",
    "self_distance_open_m",
    "opened",
)
_LABELS = ("hand_name", "side", "grasp_type", "pattern")


@dataclasses.dataclass(frozen=True)
class RobotPregrasps:
    """Retargeted open robot pre-grasps of one object (object frame, metres, radians). N rows.

    Attributes:
        object_name: the object's name (from the human grasp set).
        hand_name, side: N robot hand names and sides.
        T_object_wrist: (N, 4, 4) robot wrist poses.
        q: (N, J) open pre-grasp joints (relaxed; the grasp optimiser's seed).
        q_retarget: (N, J) joints of eq. ``retarget`` before relaxing.
        q_geort: (N, J) the GeoRT seeds.
        source_row: (N,) the human grasp set row of each robot row.
        pair: (N,) the robot row of the other hand of a bimanual grasp, -1 otherwise.
        scale: (N,) human-to-robot scale.
        fingertip_err_m: (N,) mean fingertip error of eq. ``retarget``.
        self_distance_m, self_distance_open_m: (N,) smallest capsule-pair distance of
            ``q_retarget`` and of ``q`` (negative: self-collision).
        opened: (N,) bool, rows that still self-collided after the retargeting's
            self-collision passes and were opened toward the open hand until free
            (``RetargetResult.opened``).
        grasp_type, pattern: N labels copied from the human rows.
    """

    object_name: str
    hand_name: tuple[str, ...]
    side: tuple[str, ...]
    T_object_wrist: np.ndarray
    q: np.ndarray
    q_retarget: np.ndarray
    q_geort: np.ndarray
    source_row: np.ndarray
    pair: np.ndarray
    scale: np.ndarray
    fingertip_err_m: np.ndarray
    self_distance_m: np.ndarray
    self_distance_open_m: np.ndarray
    opened: np.ndarray
    grasp_type: tuple[str, ...]
    pattern: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def rows_of(self, hand_name: str) -> np.ndarray:
        """(k,) indices of the rows of hand ``hand_name``."""
        return np.array([i for i, h in enumerate(self.hand_name) if h == hand_name], dtype=np.int64)


def retarget_grasp_set(
    grasps: HumanGraspSet,
    hands: Mapping[str, tuple[HandModel, GeoRTMap]],
    config: RetargetConfig | None = None,
) -> RobotPregrasps:
    """Retarget every pre-grasp row of ``grasps`` whose side has a hand in ``hands``.

    Args:
        grasps: human grasp set (``human synthesize`` output).
        hands: side (``"right"``/``"left"``) -> (robot hand, its GeoRT map). Rows of a side
            without a hand are left out; a bimanual row whose partner is left out keeps
            ``pair = -1``.
        config: per-sample retargeting settings.

    Raises:
        ConfigError: a hand's side does not match its key, or no row has a hand.
    """
    for side, (hand, gmap) in hands.items():
        if hand.side != side or gmap.side != side:
            raise ConfigError(f"hands[{side!r}] is {hand.name} ({hand.side}) with a {gmap.side} map")
    keep = [i for i, s in enumerate(grasps.side) if s in hands]
    if not keep:
        raise ConfigError(
            f"no row of {grasps.object_name} has a hand: rows are {sorted(set(grasps.side))}, "
            f"hands given for {sorted(hands)}"
        )
    n = len(keep)
    J = next(iter(hands.values()))[0].num_joints
    out: dict[str, np.ndarray] = {
        "T_object_wrist": np.zeros((n, 4, 4)),
        "q": np.zeros((n, J)),
        "q_retarget": np.zeros((n, J)),
        "q_geort": np.zeros((n, J)),
        "scale": np.zeros(n),
        "fingertip_err_m": np.zeros(n),
        "self_distance_m": np.zeros(n),
        "self_distance_open_m": np.zeros(n),
        "opened": np.zeros(n, dtype=bool),
    }
    new_index = {old: k for k, old in enumerate(keep)}
    for side, (hand, gmap) in hands.items():
        if hand.num_joints != J:
            raise ConfigError("all hands of one pre-grasp set need the same number of joints")
        rows = [i for i in keep if grasps.side[i] == side]
        if not rows:
            continue
        kp = torch.as_tensor(grasps.keypoints_pre[rows], dtype=torch.float32)
        res = retarget_keypoints(hand, gmap, kp, config)
        at = [new_index[i] for i in rows]
        out["T_object_wrist"][at] = res.T_input_wrist.double().numpy()
        out["q"][at] = res.q_open.double().numpy()
        out["q_retarget"][at] = res.q.double().numpy()
        out["q_geort"][at] = res.q_geort.double().numpy()
        out["scale"][at] = res.scale.double().numpy()
        out["fingertip_err_m"][at] = res.fingertip_err_m.double().numpy()
        out["self_distance_m"][at] = res.self_distance_m.double().numpy()
        out["self_distance_open_m"][at] = res.self_distance_open_m.double().numpy()
        out["opened"][at] = res.opened.cpu().numpy()
    pair = np.array([new_index.get(int(grasps.pair[i]), -1) for i in keep], dtype=np.int64)
    return RobotPregrasps(
        object_name=grasps.object_name,
        hand_name=tuple(hands[grasps.side[i]][0].name for i in keep),
        side=tuple(grasps.side[i] for i in keep),
        source_row=np.array(keep, dtype=np.int64),
        pair=pair,
        grasp_type=tuple(grasps.grasp_type[i] for i in keep),
        pattern=tuple(grasps.pattern[i] for i in keep),
        **out,
    )


def save_pregrasps(pre: RobotPregrasps, stem: str | Path) -> tuple[Path, Path]:
    """Write ``stem.npz`` (arrays) and ``stem.json`` (labels), each atomically."""
    stem = Path(stem)
    stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
    npz, js = stem.with_suffix(".npz"), stem.with_suffix(".json")
    arrays = {k: getattr(pre, k) for k in _ARRAYS}
    atomic_write(npz, lambda p: np.savez(p, **arrays))
    meta: dict[str, Any] = {k: list(getattr(pre, k)) for k in _LABELS}
    meta |= {"version": FORMAT_VERSION, "object_name": pre.object_name, "n": len(pre)}
    atomic_write(js, lambda p: p.write_text(json.dumps(meta, indent=1) + "\n"))
    return npz, js


def load_pregrasps(stem: str | Path) -> RobotPregrasps:
    """Read pre-grasps written by :func:`save_pregrasps` (``stem`` with or without a suffix)."""
    stem = Path(stem)
    stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
    try:
        meta = json.loads(stem.with_suffix(".json").read_text())
        if meta.get("version") != FORMAT_VERSION:
            raise DatasetError(
                f"{stem}: format version {meta.get('version')!r}, expected {FORMAT_VERSION}"
                " (version 1 files lack 'opened': run `synmandex retarget` again)"
            )
        with np.load(stem.with_suffix(".npz")) as z:
            arrays = {k: z[k] for k in _ARRAYS}
        labels: dict[str, Any] = {k: tuple(meta[k]) for k in _LABELS}
        return RobotPregrasps(object_name=str(meta["object_name"]), **arrays, **labels)
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read robot pre-grasps {stem}: {exc}") from exc


def seed_rows(pre: RobotPregrasps, hand_names: tuple[str, ...]) -> np.ndarray:
    """Rows (B, H) of ``pre`` that seed a problem over ``hand_names`` (1 or 2 hands).

    One hand: every row of that hand. Two hands: every row of the first hand whose pair is
    a row of the second.
    """
    if len(hand_names) == 1:
        return pre.rows_of(hand_names[0])[:, None]
    if len(hand_names) != 2:
        raise ConfigError(f"a grasp problem has one or two hands, got {len(hand_names)}")
    out = [
        (i, int(pre.pair[i]))
        for i in pre.rows_of(hand_names[0])
        if pre.pair[i] >= 0 and pre.hand_name[int(pre.pair[i])] == hand_names[1]
    ]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def to_grasp_state(pre: RobotPregrasps, problem: GraspProblem) -> GraspState:
    """The grasp optimiser's initial state (``init`` of ``grasp.optimize.optimize``).

    Rows are chosen by :func:`seed_rows` for ``problem``'s hands; every contact region is
    active (``grasp.state.state_from_poses``).

    Raises:
        ShapeError: no row of ``pre`` fits the problem's hands.
    """
    from synmandex.grasp.state import state_from_poses

    names = tuple(h.name for h in problem.hands)
    rows = seed_rows(pre, names)
    if rows.shape[0] == 0:
        raise ShapeError(
            f"no pre-grasp of {pre.object_name} fits the problem's hands {list(names)} "
            f"(rows: {sorted(set(pre.hand_name))}, pairs: {int((pre.pair >= 0).sum())})"
        )
    T = [torch.as_tensor(pre.T_object_wrist[rows[:, h]]) for h in range(len(names))]
    q = [torch.as_tensor(pre.q[rows[:, h]]) for h in range(len(names))]
    return state_from_poses(problem, T, q)
