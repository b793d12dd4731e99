"""The human grasp set: its record, its files and its pre-grasp features for the diffusion prior.

:class:`HumanGraspSet` holds the grasps and pre-grasps of one object, N hand rows in the
object frame. :func:`save_grasp_set` writes it as ``stem.npz`` (arrays) beside ``stem.json``
(labels, names, counts; :data:`FORMAT_VERSION`); :func:`load_grasp_set` reads it back.
:func:`to_prior_data` turns sets into the prior's training data (features named by
:func:`prior_feature_names`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from synmandex._io import atomic_write
from synmandex.errors import DatasetError, ShapeError
from synmandex.geometry import matrix_to_rot6d
from synmandex.objects import PreparedObject

__all__ = [
    "FORMAT_VERSION",
    "HumanGraspSet",
    "load_grasp_set",
    "prior_feature_names",
    "save_grasp_set",
    "to_prior_data",
]

#: Version of the ``stem.json`` written by :func:`save_grasp_set`.
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class HumanGraspSet:
    """Synthesised grasps of one object (object frame, metres, radians). N hand rows.

    Attributes:
        object_name: the prepared object's name.
        T_object_wrist: (N, 4, 4) grasp wrist poses; ``T_object_wrist_pre`` the pre-grasps.
        pose: (N, D) joint angles in ``dof_names`` order; ``pose_pre`` the pre-grasps.
        shape: (N, S) shape vectors.
        keypoints: (N, 21, 3) MediaPipe keypoints; ``keypoints_pre`` the pre-grasps.
        grasp_type: N type names (a bimanual row: its hand's type).
        pattern: N pattern names: ``"single"`` or one of ``BIMANUAL_PATTERNS``.
        side: N ``"right"`` / ``"left"``.
        role: N bimanual roles: ``"none"``, ``"wrap"``, ``"support"``, ``"hold"``, ``"stabilise"``.
        pair: (N,) int, the row of the other hand of a bimanual grasp, -1 for single-hand.
        part: N names of the targeted part.
        penetration_m: (N,) deepest penetration of the grasp's skin into the object (the
            capsule-axis bound of :func:`~synmandex.human.contact.skin_wrist`; the table is
            checked but not stored).
        contacts: (N, 6) bool, ``CONTACT_NAMES`` (thumb, index, middle, ring, pinky, palm).
        dof_names, shape_names: column names.
    """

    object_name: str
    T_object_wrist: np.ndarray
    pose: np.ndarray
    shape: np.ndarray
    keypoints: np.ndarray
    T_object_wrist_pre: np.ndarray
    pose_pre: np.ndarray
    keypoints_pre: np.ndarray
    grasp_type: tuple[str, ...]
    pattern: tuple[str, ...]
    side: tuple[str, ...]
    role: tuple[str, ...]
    pair: np.ndarray
    part: tuple[str, ...]
    penetration_m: np.ndarray
    contacts: np.ndarray
    dof_names: tuple[str, ...]
    shape_names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.pose.shape[0])

    def type_counts(self) -> dict[str, int]:
        """Grasps per type; a bimanual grasp counts once, under its pattern name."""
        out: dict[str, int] = {}
        for i, (t, pat) in enumerate(zip(self.grasp_type, self.pattern, strict=True)):
            if pat != "single" and self.pair[i] < i:
                continue
            key = t if pat == "single" else pat
            out[key] = out.get(key, 0) + 1
        return out


_ARRAYS = (
    "T_object_wrist", "pose", "shape", "keypoints", "T_object_wrist_pre", "pose_pre",
    "keypoints_pre", "pair", "penetration_m", "contacts",
)  # fmt: skip
_LABELS = ("grasp_type", "pattern", "side", "role", "part", "dof_names", "shape_names")


def save_grasp_set(grasps: HumanGraspSet, stem: str | Path) -> tuple[Path, Path]:
    """Write ``stem.npz`` (arrays) and ``stem.json`` (labels, names, counts), each atomically."""
    stem = Path(stem)
    npz, js = stem.with_suffix(".npz"), stem.with_suffix(".json")
    arrays = {k: getattr(grasps, k) for k in _ARRAYS}
    atomic_write(npz, lambda p: np.savez(p, **arrays))
    meta: dict[str, Any] = {k: list(getattr(grasps, k)) for k in _LABELS}
    meta |= {"version": FORMAT_VERSION, "object_name": grasps.object_name, "n": len(grasps)}
    meta["type_counts"] = grasps.type_counts()
    atomic_write(js, lambda p: Path(p).write_text(json.dumps(meta, indent=1) + "\n"))
    return npz, js


def load_grasp_set(stem: str | Path) -> HumanGraspSet:
    """Read a set written by :func:`save_grasp_set` (``stem`` with or without a suffix)."""
    stem = Path(stem)
    stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
    try:
        meta = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz")) as z:
            arrays = {k: z[k] for k in _ARRAYS}
        if meta.get("version") != FORMAT_VERSION:
            raise DatasetError(f"{stem}: format version {meta.get('version')!r}, expected {FORMAT_VERSION}")
        labels: dict[str, Any] = {k: tuple(meta[k]) for k in _LABELS}
        return HumanGraspSet(object_name=str(meta["object_name"]), **arrays, **labels)
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read grasp set {stem}: {exc}") from exc


def prior_feature_names(grasps: HumanGraspSet) -> tuple[str, ...]:
    """Feature columns of :func:`to_prior_data`: translation, rot6d, joints, shape."""
    return (
        "wrist_x",
        "wrist_y",
        "wrist_z",
        *tuple(f"wrist_rot6d_{i}" for i in range(6)),
        *grasps.dof_names,
        *grasps.shape_names,
    )


def to_prior_data(sets: list[HumanGraspSet], objects: list[PreparedObject], n_points: int = 1024) -> Any:
    """Pre-grasp training data for the diffusion prior.

    Args:
        sets: grasp sets; ``sets[i]`` belongs to ``objects[i]``.
        objects: the prepared objects (their surface samples become ``object_points``).
        n_points: surface points per object (the first ``n_points`` samples).

    Returns:
        :class:`~synmandex.human.prior.model.PriorData` with features (N, 3 + 6 + D + S) of the
        pre-grasps: wrist translation, wrist rot6d (``matrix_to_rot6d``), joints, shape.
    """
    from synmandex.human.prior.model import PriorData

    if len(sets) != len(objects) or not sets:
        raise ShapeError(f"need one object per grasp set, got {len(sets)} sets and {len(objects)} objects")
    feats, index = [], []
    for i, g in enumerate(sets):
        T = torch.as_tensor(g.T_object_wrist_pre, dtype=torch.float64)
        r6 = matrix_to_rot6d(T[:, :3, :3]).numpy()  # (N, 6)
        feats.append(np.concatenate([g.T_object_wrist_pre[:, :3, 3], r6, g.pose_pre, g.shape], axis=1))
        index.append(np.full(len(g), i, dtype=np.int64))
    points = np.stack([o.surface_points[:n_points].numpy() for o in objects]).astype(np.float32)
    return PriorData(
        features=np.concatenate(feats).astype(np.float32),
        object_index=np.concatenate(index),
        object_points=points,
        feature_names=prior_feature_names(sets[0]),
        object_names=tuple(o.name for o in objects),
    )
