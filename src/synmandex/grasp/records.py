"""Grasp result records on disk: ``DIR/grasps.npz`` + ``DIR/summary.json`` + ``DIR/config.yaml``.

``grasps.npz`` holds, for B candidates and H hands (hand ``h`` keys end in ``_h{h}``):

| key | shape | meaning |
|---|---|---|
| ``T_object_wrist_h{h}`` | (B, 4, 4) | optimised wrist pose in the object frame |
| ``q_h{h}`` | (B, J) | optimised joints (within limits) |
| ``T_object_wrist_init_h{h}``, ``q_init_h{h}`` | | the seeds |
| ``contact_links``, ``contact_points``, ``contact_normals`` | (B, H, R[, 3]) | contact regions |
| ``g1``, ``fc``, ``n_contact_links``, ``pen_*_mm``, ``gate_*``, ``valid`` | (B,) | metrics, gates |
| ``energy_<term>`` | (B,) | final unweighted energy terms |

The JSON file names the object, the hands and their joint names, and the summary figures.
Every file is written to a temporary name and renamed, so a crash never leaves half a record.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from synmandex._io import atomic_write_bytes
from synmandex.errors import AssetNotFoundError, DatasetError
from synmandex.grasp.evaluate import GraspEvaluation
from synmandex.grasp.optimize import OptimizeResult
from synmandex.grasp.problem import GraspProblem

RECORD_VERSION = 1


def grasp_arrays(problem: GraspProblem, result: OptimizeResult, ev: GraspEvaluation) -> dict[str, np.ndarray]:
    """The arrays of ``grasps.npz`` (see the module docstring)."""
    out: dict[str, np.ndarray] = {}
    for h in range(problem.num_hands):
        fin, ini = result.state.hands[h], result.init.hands[h]
        out[f"T_object_wrist_h{h}"] = fin.T_object_wrist.cpu().numpy().astype(np.float64)
        out[f"q_h{h}"] = fin.q.cpu().numpy().astype(np.float64)
        out[f"T_object_wrist_init_h{h}"] = ini.T_object_wrist.cpu().numpy().astype(np.float64)
        out[f"q_init_h{h}"] = ini.q.cpu().numpy().astype(np.float64)
        out[f"active_regions_h{h}"] = fin.active_regions.cpu().numpy()
    for f in dataclasses.fields(ev):
        out[f.name] = np.asarray(getattr(ev, f.name))
    for f in dataclasses.fields(result.energy):
        out[f"energy_{f.name}"] = getattr(result.energy, f.name).detach().cpu().numpy().astype(np.float64)
    return out


def save_grasps(
    out_dir: str | Path,
    problem: GraspProblem,
    result: OptimizeResult,
    ev: GraspEvaluation,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write a record to ``out_dir`` (created); returns the JSON summary written."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **grasp_arrays(problem, result, ev))  # type: ignore[arg-type]
    atomic_write_bytes(d / "grasps.npz", buf.getvalue())
    summary: dict[str, Any] = {
        "version": RECORD_VERSION,
        "object": problem.object_name,
        "hands": [h.name for h in problem.hands],
        "joint_names": {h.name: list(h.joint_names) for h in problem.hands},
        "region_names": {h.name: list(r.names) for h, r in zip(problem.hands, problem.regions, strict=True)},
        "characteristic_length_m": problem.radius,
        **ev.summary(),
        "optimize_seconds": result.seconds,
        **(extra or {}),
    }
    atomic_write_bytes(d / "config.yaml", problem.config.to_yaml().encode())
    atomic_write_bytes(d / "summary.json", json.dumps(summary, indent=2).encode())
    return summary


def load_grasps(out_dir: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a record written by :func:`save_grasps`: (summary, arrays)."""
    d = Path(out_dir)
    if not (d / "grasps.npz").is_file() or not (d / "summary.json").is_file():
        raise AssetNotFoundError(f"{d} holds no grasp record (expected grasps.npz and summary.json)")
    summary = json.loads((d / "summary.json").read_text())
    if summary.get("version") != RECORD_VERSION:
        raise DatasetError(f"{d}: grasp record version {summary.get('version')!r}, expected {RECORD_VERSION}")
    with np.load(d / "grasps.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return summary, arrays
