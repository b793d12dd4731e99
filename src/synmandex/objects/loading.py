"""Loading user meshes: formats, units, validation and safe, reported repair.

Rules (also in ``docs/objects.md``):

1. The file must exist (:class:`AssetNotFoundError`) and have a supported suffix
   (:data:`SUPPORTED_FORMATS`, else :class:`MeshError` listing them). Scenes are flattened.
2. Rejected with :class:`MeshError`: unparsable files, no faces, non-finite vertices, objects
   larger than ``max_extent_m`` or smaller than ``min_extent_m`` after unit conversion (the
   message suggests the likely unit), and meshes with (near) zero volume, e.g. one triangle.
3. Cleaned and reported: duplicate vertices merged, degenerate and duplicate faces removed,
   unreferenced vertices dropped, normals made consistent and outward.
4. Repaired and reported (``repair="auto"``), else rejected: a mesh that is not watertight
   gets its small holes filled; if it is still not a closed 2-manifold, or its surface
   intersects itself, it is rebuilt from the generalised winding number on a grid
   (libigl) by marching cubes; the rebuilt mesh must be watertight and keep the bounding box
   within ``max_remesh_bbox_change``, else :class:`MeshError` (repair not safe).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import igl
import manifold3d
import numpy as np
import trimesh

from synmandex.errors import AssetNotFoundError, MeshError
from synmandex.objects.config import UNIT_SCALE, LoadConfig

SUPPORTED_FORMATS: tuple[str, ...] = ("obj", "stl", "ply", "glb", "gltf", "off")


@dataclasses.dataclass(frozen=True)
class MeshReport:
    """What the loader found and did.

    Attributes:
        source: file path or library name.
        n_vertices, n_faces: of the returned mesh.
        issues: problems found in the input (human-readable).
        repairs: what was changed, in order (empty if the input was used as is).
        remeshed: whether the winding-number remesh replaced the surface.
    """

    source: str
    n_vertices: int
    n_faces: int
    issues: tuple[str, ...] = ()
    repairs: tuple[str, ...] = ()
    remeshed: bool = False


@dataclasses.dataclass(frozen=True)
class LoadedMesh:
    """A validated, watertight mesh in metres and the loader's report."""

    mesh: trimesh.Trimesh
    report: MeshReport


def load_mesh(path: str | Path, config: LoadConfig | None = None) -> LoadedMesh:
    """Read ``path`` (OBJ, STL, PLY, GLB/GLTF, OFF), convert to metres, validate and repair.

    Raises:
        AssetNotFoundError: the file does not exist.
        MeshError: a directory, unsupported format, unparsable, empty, non-finite, implausible size,
            no volume, or broken in a way that cannot be repaired safely.
    """
    config = config or LoadConfig()
    p = Path(path)
    if p.is_dir():
        raise MeshError(
            f"{p} is a directory, not a mesh file; supported formats: {', '.join(SUPPORTED_FORMATS)}"
        )
    if not p.is_file():
        raise AssetNotFoundError(f"mesh file not found: {p}")
    suffix = p.suffix.lower().lstrip(".")
    if suffix not in SUPPORTED_FORMATS:
        raise MeshError(
            f"unsupported mesh format {p.suffix or '(none)'!r} for {p}; "
            f"supported: {', '.join(SUPPORTED_FORMATS)}"
        )
    if p.stat().st_size == 0:
        raise MeshError(f"mesh file is empty: {p}")
    try:
        loaded = trimesh.load(str(p), file_type=suffix, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise MeshError(f"could not parse {p} as {suffix.upper()}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{p} holds no triangle mesh (got {type(loaded).__name__})")
    return validate_mesh(loaded.vertices, loaded.faces, config, source=str(p))


def validate_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    config: LoadConfig | None = None,
    source: str = "<arrays>",
) -> LoadedMesh:
    """Validate, scale and repair a mesh given as arrays (see the module rules).

    Args:
        vertices: (V, 3) coordinates in ``config.units``.
        faces: (F, 3) vertex indices.
    """
    config = config or LoadConfig()
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.size == 0 or F.size == 0:
        raise MeshError(f"{source}: mesh is empty ({len(V)} vertices, {len(F)} faces)")
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(
            f"{source}: expected (V, 3) vertices and (F, 3) triangles, got {V.shape} and {F.shape}"
        )
    if not np.issubdtype(F.dtype, np.integer):
        raise MeshError(f"{source}: face indices must be integers, got dtype {F.dtype}")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"{source}: face indices must lie in [0, {len(V) - 1}], got [{F.min()}, {F.max()}]")
    V = V.astype(np.float64)
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise MeshError(f"{source}: {int(bad.sum())} of {len(V)} vertices are NaN or infinite")
    V = V * (UNIT_SCALE[config.units] * config.scale)
    used = np.unique(F)
    extent = float(np.max(V[used].max(axis=0) - V[used].min(axis=0)))
    _check_extent(extent, config, source)
    centred = V[used] - V[used].mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)  # (3,) spread along the principal axes
    if len(spread) < 3 or spread[2] < 1e-3 * spread[0]:
        raise MeshError(f"{source}: mesh is flat (a sheet or a line); it encloses no volume")

    issues: list[str] = []
    repairs: list[str] = []
    mesh = trimesh.Trimesh(V, F.astype(np.int64), process=False, validate=False)
    nv, nf = len(mesh.vertices), len(mesh.faces)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if (len(mesh.vertices), len(mesh.faces)) != (nv, nf):
        repairs.append(
            f"cleaned: {nv - len(mesh.vertices)} duplicate/unused vertices and "
            f"{nf - len(mesh.faces)} degenerate/duplicate faces removed"
        )
    if len(mesh.faces) < 4:
        raise MeshError(f"{source}: {len(mesh.faces)} usable triangle(s) cannot enclose a volume")

    remeshed = False
    if not _is_closed_manifold(mesh):
        issues.append(_describe_open(mesh))
        _require_repair(config, source, issues)
        trimesh.repair.fill_holes(mesh)
        if _is_closed_manifold(mesh):
            repairs.append("filled holes")
    if _is_closed_manifold(mesh):
        trimesh.repair.fix_normals(mesh)  # type: ignore[no-untyped-call]
        if _self_intersects(mesh):
            issues.append("surface intersects itself (winding number != 1 inside)")
            _require_repair(config, source, issues)
            mesh = _winding_remesh(mesh, config, source)
            repairs.append(f"remeshed from the winding number ({config.remesh_cells} cells)")
            remeshed = True
    else:
        mesh = _winding_remesh(mesh, config, source)
        repairs.append(f"remeshed from the winding number ({config.remesh_cells} cells)")
        remeshed = True

    volume = float(mesh.volume)
    if not volume > 1e-5 * extent**3:  # e.g. a 0.1 m plate thinner than 10 micrometres
        raise MeshError(f"{source}: mesh encloses (almost) no volume ({volume:.3g} m^3); is it a flat sheet?")
    report = MeshReport(
        source=source,
        n_vertices=len(mesh.vertices),
        n_faces=len(mesh.faces),
        issues=tuple(issues),
        repairs=tuple(repairs),
        remeshed=remeshed,
    )
    return LoadedMesh(mesh=mesh, report=report)


def _check_extent(extent: float, config: LoadConfig, source: str) -> None:
    if extent > config.max_extent_m:
        hint = ", ".join(
            f"{u}: {extent / UNIT_SCALE[config.units] * UNIT_SCALE[u]:.3g} m"
            for u in ("mm", "cm")
            if u != config.units
        )
        raise MeshError(
            f"{source}: object is {extent:.3g} m across, more than max_extent_m={config.max_extent_m} m; "
            f"check the units (units={config.units!r}; read as {hint})"
        )
    if extent < config.min_extent_m:
        raise MeshError(
            f"{source}: object is {extent:.3g} m across, less than min_extent_m={config.min_extent_m} m; "
            f"check the units (units={config.units!r})"
        )


def _require_repair(config: LoadConfig, source: str, issues: list[str]) -> None:
    if config.repair == "never":
        raise MeshError(f"{source}: {'; '.join(issues)} (repair='never')")


def _is_closed_manifold(mesh: trimesh.Trimesh) -> bool:
    """Watertight and an oriented 2-manifold (as manifold3d accepts it)."""
    if not mesh.is_watertight:
        return False
    m = manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32),
        )
    )
    return bool(m.status() == manifold3d.Error.NoError and not m.is_empty())


def _describe_open(mesh: trimesh.Trimesh) -> str:
    edges = mesh.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = int((counts == 1).sum())
    nonmanifold = int((counts > 2).sum())
    return f"not watertight: {boundary} boundary edges, {nonmanifold} non-manifold edges"


def _self_intersects(mesh: trimesh.Trimesh, n: int = 512) -> bool:
    """Cheap check: just inside the surface the winding number of a clean solid is 1.

    Points are placed a small step inside at face centroids; a doubly covered region shows
    a winding number near 2 (or 0 where a sheet pokes out of the solid).
    """
    rng = np.random.default_rng(0)
    idx = rng.choice(len(mesh.faces), size=min(n, len(mesh.faces)), replace=False)
    step = 1e-4 * float(np.max(mesh.extents))
    p = mesh.triangles_center[idx] - step * mesh.face_normals[idx]  # (n, 3)
    w = igl.fast_winding_number(
        np.ascontiguousarray(mesh.vertices, dtype=np.float64),
        np.ascontiguousarray(mesh.faces, dtype=np.int64),
        p,
    )
    off = np.abs(np.asarray(w) - 1.0) > 0.4
    return bool(off.mean() > 0.02)


def _winding_remesh(mesh: trimesh.Trimesh, config: LoadConfig, source: str) -> trimesh.Trimesh:
    """Rebuild a watertight surface: inside = winding number > 1/2, grown by half a cell.

    The growth keeps open sheets (scans with large holes) as thin solids one cell thick.
    Raises :class:`MeshError` when the result is not watertight or changes the bounding box.
    """
    V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    h = float(np.max(mesh.extents)) / config.remesh_cells
    lo = mesh.bounds[0] - 2 * h
    n = np.ceil((mesh.bounds[1] + 2 * h - lo) / h).astype(int) + 1
    axes = [lo[i] + h * np.arange(n[i]) for i in range(3)]
    # igl.marching_cubes wants x fastest: S(x + y*nx + z*nx*ny)
    gz, gy, gx = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    GV = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)  # (N, 3)
    unsigned = np.sqrt(igl.point_mesh_squared_distance(GV, V, F)[0])  # (N,)
    w = np.asarray(igl.fast_winding_number(V, F, GV))  # (N,)
    # inside by winding number, grown by half a cell so open sheets become one-cell-thick solids
    S = np.where(w > 0.5, -unsigned, unsigned) - 0.5 * h  # (N,)
    MV, MF, _ = igl.marching_cubes(S, GV, int(n[0]), int(n[1]), int(n[2]), 0.0)
    out = trimesh.Trimesh(MV, MF, process=True)
    if len(out.faces) == 0 or not out.is_watertight:
        raise MeshError(f"{source}: repair not safe: the winding-number remesh is not watertight")
    trimesh.repair.fix_normals(out)  # type: ignore[no-untyped-call]
    change = np.abs(out.extents - mesh.extents) / max(float(np.max(mesh.extents)), 1e-12)
    if float(change.max()) > config.max_remesh_bbox_change:
        raise MeshError(
            f"{source}: repair not safe: the remesh changes the bounding box by {100 * change.max():.1f}% "
            f"(limit {100 * config.max_remesh_bbox_change:.0f}%)"
        )
    return out
