"""Synthetic but consistent ObjectEntry values for the dataset tests (no pipeline needed)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from synmandex.dataset.schema import PHASES, ObjectEntry

LABELS = ("", "fc", "slip_or_object_loss", "", "stable")


def _transforms(rng: np.random.Generator, shape: tuple[int, ...], scale: float) -> np.ndarray:
    n = int(np.prod(shape))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    T[:, :3, 3] = rng.normal(0.0, scale, (n, 3))
    return T.reshape(*shape, 4, 4)


def make_entry(
    name: str = "mug",
    hands: Sequence[str] = ("xhand_right", "xhand_left"),
    labels: Sequence[str] = LABELS,
    joints: int = 12,
    regions: int = 11,
    lengths: Sequence[int] | None = None,
    seed: int = 0,
    source: str | None = None,
) -> ObjectEntry:
    """An entry with N = len(labels) candidates; one rollout per admitted candidate, of
    ``lengths`` steps (default 7, 4, 9, ...), so the trajectories are ragged."""
    rng = np.random.default_rng(seed)
    n, h, j, r = len(labels), len(hands), joints, regions
    first_failed = np.array(labels, dtype=f"<U{max(1, *(len(x) for x in labels))}")
    admitted = np.flatnonzero(first_failed == "")
    k = admitted.size
    lengths = list(lengths) if lengths is not None else [(7, 4, 9)[i % 3] for i in range(k)]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    steps = int(offsets[-1])
    T_world_object = np.eye(4)
    T_world_object[:3, 3] = [0.6, 0.0, 0.05]
    contact = rng.random((n, h, r)) < 0.4
    points = np.where(contact[..., None], rng.normal(0, 0.03, (n, h, r, 3)), 0.0)
    normals = rng.normal(size=(n, h, r, 3))
    normals = np.where(contact[..., None], normals / np.linalg.norm(normals, axis=-1, keepdims=True), 0.0)
    g1 = rng.random(n)
    g1[first_failed == "fc"] = -0.01
    pen = rng.random(n) * 2.0
    lift = np.where(first_failed == "", rng.random(n), np.nan)
    phases = np.zeros((k, len(PHASES), 2), np.int64)
    for q, length in enumerate(lengths):
        cuts = np.linspace(0, length, len(PHASES) + 1).astype(np.int64)
        phases[q, :, 0], phases[q, :, 1] = cuts[:-1], cuts[1:]
    pose7 = np.zeros((steps, 7))
    pose7[:, :3] = T_world_object[:3, 3] + rng.normal(0, 0.01, (steps, 3))
    pose7[:, 3] = 1.0
    p_lift = PHASES.index("lift")
    for q in range(k):  # the object rises 15 cm over the lift phase and stays up through the hold
        a, b = int(offsets[q]), int(offsets[q + 1])
        up = np.clip(
            (np.arange(b - a) - phases[q, p_lift, 0] + 1)
            / max(1, phases[q, p_lift, 1] - phases[q, p_lift, 0]),
            0,
            1,
        )
        pose7[a:b, 2] += 0.15 * up
    reasons = {"": "", "fc": "Q_FC = -0.01 <= 0", "stable": "dropped in direction -z"}
    return ObjectEntry(
        name=name,
        source=source if source is not None else name,
        hands=tuple(hands),
        joint_names=tuple(tuple(f"{hand}_j{i}" for i in range(j)) for hand in hands),
        region_names=tuple(tuple(f"{hand}_r{i}" for i in range(r)) for hand in hands),
        T_world_object=T_world_object,
        object_yaw=rng.uniform(0, 2 * np.pi, n),
        seed_index=np.arange(n, dtype=np.int64) * 3 + 1,
        T_object_wrist_pregrasp=_transforms(rng, (n, h), 0.1),
        q_pregrasp=rng.uniform(0, 1, (n, h, j)),
        T_object_wrist_grasp=_transforms(rng, (n, h), 0.08),
        q_grasp=rng.uniform(0, 1, (n, h, j)),
        q_squeeze=rng.uniform(0, 1, (n, h, j)),
        contact_links=contact,
        contact_points=points,
        contact_normals=normals,
        metrics={
            "g1": g1,
            "pen_mm": pen,
            "n_contact_links": contact.any(1).sum(-1).astype(np.float64),
            "lift_height_m": lift,
        },
        first_failed=first_failed,
        reason=np.array([reasons.get(x, f"failed {x}") for x in labels]),
        traj_candidate=admitted.astype(np.int64),
        traj_offsets=offsets,
        traj_t=np.concatenate([np.arange(m) * 0.02 for m in lengths]) if k else np.zeros(0),
        traj_q_arm=rng.normal(size=(steps, h, 6)),
        traj_q_hand=rng.normal(size=(steps, h, j)),
        traj_object_pose7=pose7,
        traj_phases=phases,
        provenance={
            "prior": "human",
            "package_version": "0.1.0",
            "config_hash": "abc",
            "seed": seed,
            "seconds": {"grasp": 1.5, "sim": 0.25},
            "nested": [1, [2, 3]],
        },
    )


def assert_entries_equal(a: ObjectEntry, b: ObjectEntry) -> None:
    """Bit-for-bit equality of every array (NaN where NaN), dtypes included, and of the rest."""
    import dataclasses

    for f in dataclasses.fields(ObjectEntry):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "metrics":
            assert list(x) == list(y)
            for key in x:
                assert x[key].dtype == y[key].dtype, key
                assert np.array_equal(x[key], y[key], equal_nan=True), key
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype, (f.name, x.dtype, y.dtype)
            assert x.shape == y.shape, f.name
            if x.dtype == object:
                assert x.tolist() == y.tolist(), f.name
            else:
                assert x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


def make_posed_entry(
    hands: Sequence[str] = ("xhand_right", "xhand_left"), labels: Sequence[str] = LABELS, name: str = "mug"
) -> ObjectEntry:
    """An entry of the mug (named ``name``) resting on the table with each palm facing it from
    9 cm (the right hand from -y, the left from +y; XHand palm normals are +y / -y of the
    wrist), half-closed fingers."""
    import dataclasses

    from synmandex.sim.evaluate import table_placement

    e = make_entry(name, hands=hands, labels=labels, source="mug")
    Tw = np.tile(np.eye(4), (e.n, len(hands), 1, 1))
    for h, hand in enumerate(hands):
        Tw[:, h, :3, 3] = [0.0, 0.09 if hand.endswith("left") else -0.09, 0.05]
    return dataclasses.replace(
        e,
        T_world_object=table_placement("mug"),
        T_object_wrist_grasp=Tw,
        q_grasp=np.full_like(e.q_grasp, 0.3),
    )


def strip_seals(run: Path) -> None:
    """Make ``run``'s store look written before seals existed (no ``checksums`` attribute)."""
    for doc in (run / "dataset.zarr").rglob("zarr.json"):
        body = json.loads(doc.read_text())
        if body.get("attributes", {}).pop("checksums", None) is not None:
            doc.write_text(json.dumps(body))
