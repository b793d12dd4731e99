"""Loading user meshes: formats, units, validation and safe, reported repair.

Rules (also in ``docs/objects.md``):

1. The file must exist (:class:`AssetNotFoundError`) and have a supported suffix
   (:data:`SUPPORTED_FORMATS`, else :class:`MeshError` listing them); a directory is a
   :class:`MeshError` that says so. Scenes are flattened.
2. Rejected with :class:`MeshError`, each message naming the limit and the setting that
   moves it: unparsable files, no faces, more than ``max_input_faces`` triangles, non-finite
   vertices, objects larger than ``max_extent_m`` or smaller than ``min_extent_m`` after unit
   conversion (the message suggests the likely unit), a bounding-box centre farther than
   ``max_origin_offset_m`` from the origin, and meshes with (near) zero volume.
3. Moved and reported: a mesh whose bounding-box centre lies farther than
   ``recentre_beyond_m`` from its origin is recentred (``MeshReport.origin_shift_m``), so
   the repairs below run on coordinates near zero.
4. Cleaned and reported: duplicate vertices merged, degenerate and duplicate faces removed,
   unreferenced vertices dropped, normals made consistent and outward (flipped faces and a
   mesh turned inside out are reported).
5. Repaired and reported (``repair="auto"``), else rejected: a mesh that is not watertight
   gets its small holes filled; if it is still not a closed 2-manifold, or its surface
   intersects itself, it is rebuilt from the generalised winding number on a grid
   (libigl) by marching cubes; the rebuilt mesh must be watertight, keep the bounding box
   within ``max_remesh_bbox_change`` and the volume inside the input within
   ``max_remesh_volume_change``, else :class:`MeshError` (repair not safe).
6. Simplified and reported: a mesh with more than ``max_faces`` triangles is decimated
   (manifold3d, the smallest tolerance that fits) or, with ``decimate=False``, refused.
7. Noted (``MeshReport.notes``): several separate bodies, which stay one rigid object.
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
        notes: observations that change nothing but a user should know (several bodies).
        origin_shift_m: (3,) subtracted from the file's coordinates (metres, after the unit
            conversion) when the mesh was recentred; zeros otherwise.
    """

    source: str
    n_vertices: int
    n_faces: int
    issues: tuple[str, ...] = ()
    repairs: tuple[str, ...] = ()
    remeshed: bool = False
    notes: tuple[str, ...] = ()
    origin_shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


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
    p = check_mesh_file(path)
    suffix = p.suffix.lower().lstrip(".")
    try:
        loaded = trimesh.load(str(p), file_type=suffix, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise MeshError(f"could not parse {p} as {suffix.upper()}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{p} holds no triangle mesh (got {type(loaded).__name__})")
    return validate_mesh(loaded.vertices, loaded.faces, config, source=str(p))


def check_mesh_file(path: str | Path) -> Path:
    """The checks :func:`load_mesh` makes before reading: a file (not a directory) that
    exists, has a supported suffix and is not empty. Returns the path.

    Raises:
        AssetNotFoundError: the file does not exist.
        MeshError: a directory, an unsupported format or an empty file.
    """
    p = Path(path)
    if p.is_dir():
        raise MeshError(
            f"{p} is a directory, not a mesh file; supported formats: {', '.join(SUPPORTED_FORMATS)}"
        )
    if not p.is_file():
        raise AssetNotFoundError(f"mesh file not found: {p}")
    if p.suffix.lower().lstrip(".") not in SUPPORTED_FORMATS:
        raise MeshError(
            f"unsupported mesh format {p.suffix or '(none)'!r} for {p}; "
            f"supported: {', '.join(SUPPORTED_FORMATS)}"
        )
    if p.stat().st_size == 0:
        raise MeshError(f"mesh file is empty: {p}")
    return p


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
    V, F = _checked_arrays(vertices, faces, config, source)
    V = V * (UNIT_SCALE[config.units] * config.scale)
    used = np.unique(F)
    extent = float(np.max(V[used].max(axis=0) - V[used].min(axis=0)))
    _check_extent(extent, config, source)
    issues: list[str] = []
    repairs: list[str] = []
    shift = _origin_shift(V[used], config, source)
    if shift is not None:
        V = V - shift
        repairs.append(
            f"recentred: the bounding-box centre was {float(np.linalg.norm(shift)):.4g} m from the origin "
            f"(more than recentre_beyond_m={config.recentre_beyond_m} m); moved by "
            f"{tuple(round(-float(x), 6) for x in shift)} m"
        )
    centred = V[used] - V[used].mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)  # (3,) spread along the principal axes
    if len(spread) < 3 or spread[2] < 1e-3 * spread[0]:
        raise MeshError(f"{source}: mesh is flat (a sheet or a line); it encloses no volume")

    mesh = _cleaned(trimesh.Trimesh(V, F.astype(np.int64), process=False, validate=False), repairs)
    if len(mesh.faces) < 4:
        raise MeshError(f"{source}: {len(mesh.faces)} usable triangle(s) cannot enclose a volume")
    mesh, remeshed = _repaired(mesh, config, source, issues, repairs)

    volume = float(mesh.volume)
    if not volume > 1e-5 * extent**3:  # e.g. a 0.1 m plate thinner than 10 micrometres
        raise MeshError(f"{source}: mesh encloses (almost) no volume ({volume:.3g} m^3); is it a flat sheet?")
    if len(mesh.faces) > config.max_faces:
        mesh, note = _decimate(mesh, config, source)
        repairs.append(note)
    notes = []
    bodies = _body_volumes(mesh)
    if len(bodies) > 1:
        listed = ", ".join(f"{v * 1e6:.3g}" for v in bodies[:5]) + (", ..." if len(bodies) > 5 else "")
        notes.append(f"{len(bodies)} separate bodies (volumes {listed} cm^3), treated as one rigid object")
    report = MeshReport(
        source=source,
        n_vertices=len(mesh.vertices),
        n_faces=len(mesh.faces),
        issues=tuple(issues),
        repairs=tuple(repairs),
        remeshed=remeshed,
        notes=tuple(notes),
        origin_shift_m=_xyz(shift),
    )
    return LoadedMesh(mesh=mesh, report=report)


def _checked_arrays(
    vertices: np.ndarray, faces: np.ndarray, config: LoadConfig, source: str
) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) integer faces, or :class:`MeshError` saying what is wrong."""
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
    if len(F) > config.max_input_faces:
        raise MeshError(
            f"{source}: {len(F)} triangles, more than max_input_faces={config.max_input_faces}; "
            "simplify it first, or raise LoadConfig.max_input_faces (objects prepare --max-input-faces)"
        )
    V = V.astype(np.float64)
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise MeshError(f"{source}: {int(bad.sum())} of {len(V)} vertices are NaN or infinite")
    return V, F


def _cleaned(mesh: trimesh.Trimesh, repairs: list[str]) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate and duplicate faces and unused vertices (in
    place); appends what changed to ``repairs``."""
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
    return mesh


def _repaired(
    mesh: trimesh.Trimesh, config: LoadConfig, source: str, issues: list[str], repairs: list[str]
) -> tuple[trimesh.Trimesh, bool]:
    """Rules 4-5 of the module: consistent outward winding, hole filling, the winding-number
    remesh; appends to ``issues`` and ``repairs``; returns the mesh and whether it was remeshed."""
    if mesh.is_watertight and not _is_closed_manifold(mesh):
        winding = _fix_winding(mesh)  # closed, but faces wound both ways: not an oriented manifold
        if winding:
            repairs.append(winding)
    if not _is_closed_manifold(mesh):
        issues.append(_describe_open(mesh))
        _require_repair(config, source, issues)
        trimesh.repair.fill_holes(mesh)
        if _is_closed_manifold(mesh):
            repairs.append("filled holes")
    if _is_closed_manifold(mesh):
        winding = _fix_winding(mesh)
        if winding:
            repairs.append(winding)
        if not _self_intersects(mesh):
            return mesh, False
        issues.append("surface intersects itself (winding number != 1 inside)")
        _require_repair(config, source, issues)
    mesh = _winding_remesh(mesh, config, source)
    repairs.append(f"remeshed from the winding number ({config.remesh_cells} cells)")
    return mesh, True


def _xyz(v: np.ndarray | None) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if v is None else (float(v[0]), float(v[1]), float(v[2]))


def _origin_shift(V: np.ndarray, config: LoadConfig, source: str) -> np.ndarray | None:
    """The bounding-box centre of ``V`` (V, 3) when the mesh is to be recentred, else None.

    Raises:
        MeshError: the centre lies farther than ``max_origin_offset_m`` from the origin.
    """
    centre = np.asarray(0.5 * (V.min(axis=0) + V.max(axis=0)), dtype=np.float64)  # (3,)
    dist = float(np.linalg.norm(centre))
    if dist > config.max_origin_offset_m:
        raise MeshError(
            f"{source}: the mesh lies {dist:.4g} m from its origin, more than "
            f"max_origin_offset_m={config.max_origin_offset_m:g} m; coordinates this far out have lost "
            "precision in the file; export it near its origin, or raise LoadConfig.max_origin_offset_m "
            "(objects prepare --max-origin-offset)"
        )
    if config.recentre_beyond_m is None or dist <= config.recentre_beyond_m:
        return None
    return centre


def _fix_winding(mesh: trimesh.Trimesh) -> str | None:
    """Make a closed mesh's faces consistent and outward (in place); say what changed."""
    before = np.array(mesh.faces, copy=True)  # (F, 3)
    inside_out = float(_tet_volumes(mesh).sum()) < 0
    trimesh.repair.fix_normals(mesh)  # type: ignore[no-untyped-call]
    if len(mesh.faces) != len(before):
        return "winding made consistent and outward"
    flipped = int(np.any(np.asarray(mesh.faces) != before, axis=1).sum())
    if inside_out and flipped:
        return f"turned outside out: the faces were wound inward ({flipped} of {len(before)} flipped)"
    if flipped:
        return f"winding made consistent and outward: {flipped} of {len(before)} faces flipped"
    return None


def _body_volumes(mesh: trimesh.Trimesh) -> list[float]:
    """Volumes of the mesh's face-connected bodies, largest first (one entry for one body)."""
    labels = trimesh.graph.connected_component_labels(  # type: ignore[no-untyped-call]
        mesh.face_adjacency, node_count=len(mesh.faces)
    )
    if int(labels.max(initial=0)) == 0:
        return [float(mesh.volume)]
    vols = np.bincount(labels, weights=_tet_volumes(mesh))  # signed volume of each body
    return sorted((float(v) for v in vols), reverse=True)


def _tet_volumes(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,) signed volumes of the tetrahedra (origin, triangle); their sum is the enclosed volume."""
    tri = np.asarray(mesh.triangles)  # (F, 3, 3)
    return np.asarray(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0)


def _decimate(mesh: trimesh.Trimesh, config: LoadConfig, source: str) -> tuple[trimesh.Trimesh, str]:
    """Simplify a closed manifold to at most ``max_faces`` triangles, or refuse (``decimate=False``).

    manifold3d's ``simplify(tolerance)`` keeps the surface within ``tolerance``; it starts at
    1e-5 of the longest side and doubles until the mesh fits.
    """
    n = len(mesh.faces)
    if not config.decimate:
        raise MeshError(
            f"{source}: {n} triangles, more than max_faces={config.max_faces}; pass decimate=True "
            "(objects prepare --decimate) to simplify it, or raise LoadConfig.max_faces (--max-faces)"
        )
    m = _manifold(mesh)
    tol = 1e-5 * float(np.max(mesh.extents))
    for _ in range(20):
        out = m.simplify(tol).to_mesh()
        if len(out.tri_verts) <= config.max_faces:
            break
        tol *= 2.0
    else:  # pragma: no cover - twenty doublings reach a millionth of the size squared
        raise MeshError(f"{source}: could not simplify {n} triangles to max_faces={config.max_faces}")
    simple = trimesh.Trimesh(
        np.asarray(out.vert_properties[:, :3], dtype=np.float64),
        np.asarray(out.tri_verts, dtype=np.int64),
        process=False,
    )
    if not simple.is_watertight:
        raise MeshError(
            f"{source}: simplifying {n} triangles to max_faces={config.max_faces} broke the surface"
        )
    trimesh.repair.fix_normals(simple)  # type: ignore[no-untyped-call]
    note = (
        f"decimated: {n} -> {len(simple.faces)} triangles (more than max_faces={config.max_faces}; "
        f"surface moved at most {tol * 1e3:.3g} mm)"
    )
    return simple, note


def _check_extent(extent: float, config: LoadConfig, source: str) -> None:
    if extent > config.max_extent_m:
        hint = ", ".join(
            f"{u}: {extent / UNIT_SCALE[config.units] * UNIT_SCALE[u]:.3g} m"
            for u in ("mm", "cm")
            if u != config.units
        )
        raise MeshError(
            f"{source}: object is {extent:.3g} m across, more than max_extent_m={config.max_extent_m} m; "
            f"check the units (units={config.units!r}; read as {hint}), or raise LoadConfig.max_extent_m"
        )
    if extent < config.min_extent_m:
        raise MeshError(
            f"{source}: object is {extent:.3g} m across, less than min_extent_m={config.min_extent_m} m; "
            f"check the units (units={config.units!r}), or lower LoadConfig.min_extent_m"
        )


def _require_repair(config: LoadConfig, source: str, issues: list[str]) -> None:
    if config.repair == "never":
        raise MeshError(f"{source}: {'; '.join(issues)} (repair='never')")


def _is_closed_manifold(mesh: trimesh.Trimesh) -> bool:
    """Watertight and an oriented 2-manifold (as manifold3d accepts it)."""
    if not mesh.is_watertight:
        return False
    m = _manifold(mesh)
    return bool(m.status() == manifold3d.Error.NoError and not m.is_empty())


def _manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    return manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float32),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32),
        )
    )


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
    Raises :class:`MeshError` when the result is not watertight, changes the bounding box or
    changes the volume inside the input (:func:`_inside_volume`).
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
    inside = _inside_volume(V, F, mesh.bounds)
    grown = float(mesh.area) * h  # an open sheet becomes a solid one cell thick
    volume = float(out.volume)
    tol = config.max_remesh_volume_change
    if not inside * (1 - tol) <= volume <= inside * (1 + tol) + grown:
        raise MeshError(
            f"{source}: repair not safe: the remesh encloses {volume * 1e6:.4g} cm^3 but the input "
            f"{inside * 1e6:.4g} cm^3 (limit {100 * tol:.0f}% apart, plus {grown * 1e6:.3g} cm^3 of growth)"
        )
    return out


def _inside_volume(V: np.ndarray, F: np.ndarray, bounds: np.ndarray, n: int = 12) -> float:
    """Volume where the exact generalised winding number of (V, F) exceeds 1/2, from the
    centres of an ``n``^3 grid over ``bounds`` (2, 3); exact (not the fast approximation) so
    coordinates far from the origin do not fool it."""
    lo, hi = bounds
    t = (np.arange(n) + 0.5) / n  # (n,)
    gx, gy, gz = np.meshgrid(*(lo[i] + (hi[i] - lo[i]) * t for i in range(3)), indexing="ij")
    P = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)  # (n^3, 3)
    w = np.asarray(igl.winding_number(V, F, P))  # (n^3,)
    return float(np.mean(w > 0.5) * np.prod(hi - lo))
