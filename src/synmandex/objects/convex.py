"""Convex decomposition for collision geometry (CoACD, or the single convex hull)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from synmandex.errors import MeshError
from synmandex.objects.config import ConvexConfig
from synmandex.processes import CHILD_PRELUDE


@dataclasses.dataclass(frozen=True)
class ConvexPart:
    """One convex piece: (V, 3) float64 vertices and (F, 3) int64 faces, object frame."""

    vertices: np.ndarray
    faces: np.ndarray


@dataclasses.dataclass(frozen=True)
class ConvexDecomposition:
    """The parts, the method that made them and notes on retries."""

    parts: tuple[ConvexPart, ...]
    method: str
    notes: tuple[str, ...] = ()


def convex_decomposition(mesh: trimesh.Trimesh, config: ConvexConfig | None = None) -> ConvexDecomposition:
    """Split ``mesh`` into convex parts whose union approximates it.

    ``method="coacd"`` runs CoACD (collision-aware, concavity ``threshold`` relative to the
    bounding-box diagonal, at most ``max_parts``) in a child Python process, so a crash inside
    CoACD (it aborts on some inputs) cannot take the caller down. If the child dies, CoACD is
    retried once with its own manifold preprocessing on, and the retry is reported in
    ``notes``. ``"hull"`` returns the convex hull alone. Every part is re-hulled so it is
    exactly convex (MuJoCo hulls mesh geoms anyway).

    Raises:
        MeshError: CoACD failed twice, timed out, or produced no solid part.
    """
    config = config or ConvexConfig()
    if config.method == "hull":
        h = mesh.convex_hull
        part = ConvexPart(np.asarray(h.vertices, dtype=np.float64), np.asarray(h.faces, dtype=np.int64))
        return ConvexDecomposition(parts=(part,), method="hull")
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces, dtype=np.int64)
    notes: list[str] = []
    try:
        pieces = _run_isolated(V, F, config, preprocess="auto")
    except _CoacdCrashError as exc:
        notes.append(f"CoACD crashed on the raw mesh ({exc}); retried with its manifold preprocessing")
        try:
            pieces = _run_isolated(V, F, config, preprocess="on")
        except _CoacdCrashError as exc2:
            raise MeshError(f"CoACD convex decomposition crashed twice ({exc2}); try method='hull'") from exc2
    parts = []
    for v in pieces:
        if len(v) < 4:
            continue
        try:
            h = trimesh.Trimesh(v, process=False).convex_hull
        except Exception:
            continue
        if h.volume > 0:
            parts.append(
                ConvexPart(np.asarray(h.vertices, dtype=np.float64), np.asarray(h.faces, dtype=np.int64))
            )
    if not parts:
        raise MeshError("convex decomposition produced no solid part")
    return ConvexDecomposition(parts=tuple(parts), method="coacd", notes=tuple(notes))


class _CoacdCrashError(RuntimeError):
    pass


# Run in a fresh interpreter that imports only numpy and coacd: a forked child would inherit
# the parent's OpenMP thread pool (torch) and can deadlock inside CoACD. It dies with its
# parent (CHILD_PRELUDE), so a killed ``objects prepare`` leaves no CoACD behind.
_CHILD = (
    CHILD_PRELUDE
    + """
import json, sys
import numpy as np, coacd
coacd.set_log_level("error")
data = np.load(sys.argv[1])
kw = json.loads(sys.argv[3])
pieces = coacd.run_coacd(coacd.Mesh(data["V"], data["F"]), **kw)
out = {f"p{i}": np.asarray(v, dtype=np.float64) for i, (v, _) in enumerate(pieces)}
np.savez(sys.argv[2], n=np.array(len(pieces)), **out)
"""
)


def _run_isolated(V: np.ndarray, F: np.ndarray, config: ConvexConfig, preprocess: str) -> list[np.ndarray]:
    kw = {
        "threshold": config.threshold,
        "max_convex_hull": config.max_parts,
        "preprocess_mode": preprocess,
        "preprocess_resolution": config.preprocess_resolution,
        "resolution": config.resolution,
        "mcts_iterations": config.mcts_iterations,
        "mcts_max_depth": config.mcts_max_depth,
        "mcts_nodes": config.mcts_nodes,
        "decimate": True,
        "max_ch_vertex": config.max_hull_vertices,
        "seed": config.seed,
    }
    with tempfile.TemporaryDirectory(prefix="synmandex-coacd-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, V=V, F=F)
        env = {
            **os.environ,
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", str(os.cpu_count() or 1)),
            "SYNMANDEX_PARENT_PID": str(os.getpid()),
        }
        try:
            proc = subprocess.run(
                [sys.executable, "-c", _CHILD, str(src), str(dst), json.dumps(kw)],
                capture_output=True,
                text=True,
                timeout=config.timeout_s,
                env=env,
                check=False,
            )
        except subprocess.TimeoutExpired as exc:
            raise MeshError(f"CoACD took longer than timeout_s={config.timeout_s} s") from exc
        if proc.returncode < 0 or (proc.returncode != 0 and "Traceback" not in proc.stderr):
            tail = proc.stderr.strip().splitlines()[-1:] or ["no message"]
            raise _CoacdCrashError(f"exit status {proc.returncode}: {tail[0]}")
        if proc.returncode != 0:
            raise MeshError(f"CoACD convex decomposition failed: {proc.stderr.strip().splitlines()[-1]}")
        with np.load(dst) as out:
            return [out[f"p{i}"] for i in range(int(out["n"]))]
