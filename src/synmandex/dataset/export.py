"""Export of a dataset's admitted grasps to other layouts (DexGraspBench)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from synmandex._io import atomic_write_bytes
from synmandex.dataset.schema import ObjectEntry
from synmandex.dataset.store import open_dataset
from synmandex.dataset.validate import require_valid_objects

if TYPE_CHECKING:
    from synmandex.sim.record import GraspRecord, SimObject

__all__ = ["EXPORT_MANIFEST", "entry_records", "export_dexgraspbench"]

EXPORT_MANIFEST = "synmandex_export.json"


def entry_records(e: ObjectEntry, admitted_only: bool = True) -> list[tuple[int, GraspRecord]]:
    """World-frame one-hand :class:`GraspRecord` s of an entry's candidates, with their index.

    A bimanual candidate gives one record per hand, in ``e.hands`` order. The squeeze keeps the
    grasp's wrist pose (as :func:`synmandex.sim.record.derive_hand_grasp` does).
    """
    from synmandex.sim.record import GraspRecord, HandGrasp

    rows = np.flatnonzero(e.admitted) if admitted_only else np.arange(e.n)
    out = []
    for i in rows.tolist():
        for h, hand in enumerate(e.hands):
            T_pre = e.T_world_object @ e.T_object_wrist_pregrasp[i, h]  # (4, 4)
            T_grasp = e.T_world_object @ e.T_object_wrist_grasp[i, h]
            hg = HandGrasp(
                hand, T_pre, T_grasp, T_grasp.copy(),
                e.q_pregrasp[i, h].astype(np.float64), e.q_grasp[i, h].astype(np.float64),
                e.q_squeeze[i, h].astype(np.float64),
            )  # fmt: skip
            out.append((i, GraspRecord(e.name, e.T_world_object, (hg,), source=f"{e.name}#{i}")))
    return out


def export_dexgraspbench(
    run_dir: str | Path, out_dir: str | Path, objects: Mapping[str, SimObject] | None = None
) -> list[Path]:
    """Write every admitted grasp of ``RUN_DIR``'s dataset in DexGraspBench's layout.

    The layout (:mod:`synmandex.sim.dexgraspbench`) holds one hand per file, so a bimanual
    grasp becomes one file per hand. ``OUT/synmandex_export.json`` lists, per written file,
    its object, candidate index, seed index and hand, so two-hand grasps can be paired again.

    Args:
        run_dir: the run folder.
        out_dir: the export root (``objects/``, ``graspdata/``).
        objects: SimObjects by entry name; by default each entry's ``source`` is prepared
            (:func:`synmandex.sim.evaluate.resolve_object`).

    Returns:
        the ``.npy`` paths written, in object then candidate then hand order.

    Raises:
        DatasetCorruptError: the dataset fails :func:`~synmandex.dataset.validate.check_dataset`
            (a file changed since commit, impossible values, ...); nothing is written, so
            rejected candidates are never exported as admitted.
    """
    from synmandex.sim.dexgraspbench import export_dexgraspbench as write_layout
    from synmandex.sim.evaluate import resolve_object

    require_valid_objects(run_dir)  # every file hashed and every entry checked before anything is written
    ds = open_dataset(run_dir)
    out = Path(out_dir)
    records: list[GraspRecord] = []
    rows: list[dict[str, object]] = []
    sims: dict[str, SimObject] = {}
    for name in ds.objects:
        e = ds.entry(name, verify=False)  # verified just above
        pairs = entry_records(e)
        if not pairs:
            continue
        sims[name] = objects[name] if objects is not None and name in objects else resolve_object(e.source)
        for i, r in pairs:
            records.append(r)
            rows.append(
                {"object": name, "candidate": i, "seed_index": int(e.seed_index[i]), "hand": r.hands[0].hand}
            )
    paths = write_layout(records, out, sims)
    for row, p in zip(rows, paths, strict=True):
        row["file"] = str(p.relative_to(out))
    manifest = {"run_dir": str(Path(run_dir)), "meta_hash": ds.meta_hash, "grasps": rows}
    atomic_write_bytes(out / EXPORT_MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode())
    return paths
