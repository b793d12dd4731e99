"""Preparing an object for the pipeline: SDF, samples, convex parts, mass, poses, axes.

:func:`prepare_mesh` turns a watertight mesh (object frame, metres) into a
:class:`PreparedObject`, cached on disk (:mod:`synmandex.objects.cache`).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import trimesh

from synmandex.cache import entry_path, load_or_compute
from synmandex.errors import CacheEntryError, MeshError
from synmandex.objects.cache import cache_root, content_key
from synmandex.objects.config import ObjectPrepConfig
from synmandex.objects.convex import ConvexPart, convex_decomposition
from synmandex.objects.loading import MeshReport
from synmandex.objects.mass import CanonicalFrame, MassProperties, canonical_frame, mass_properties
from synmandex.objects.metadata import FunctionalMetadata
from synmandex.objects.mjcf import MjcfObject, object_mjcf
from synmandex.objects.sdf import SDFCheck, SDFGrid, build_sdf_grid, check_sdf
from synmandex.objects.stable import StablePose, stable_poses, support_margin

#: Density used for user meshes when neither the config nor a library class gives one.
DEFAULT_DENSITY_KG_M3 = 500.0

#: When no facet holds the centre of mass ``stable_margin_m`` inside, the facets that hold it
#: this fraction of the margin inside are used (and the report notes it).
RELAXED_MARGIN_FRACTION = 0.1


@dataclasses.dataclass(frozen=True)
class PreparedObject:
    """Everything later stages need about one object (object frame, metres, kilograms).

    Attributes:
        name: library name (``"mug/7"``) or the mesh path.
        mesh: the watertight surface.
        sdf: signed-distance grid, ``sdf.query(p_object) -> (sdf, grad)``.
        surface_points: (P, 3) float32 surface samples; ``surface_normals`` (P, 3) outward.
        convex_parts: convex pieces for collision.
        mass: mass, volume, centre of mass, inertia.
        stable_poses: resting poses on a table, most probable first.
        frame: principal axes and bounding dimensions.
        metadata: functional metadata (``None`` for a user mesh without any).
        report: what the loader found and repaired.
        sdf_check: SDF error against exact distances (``None`` if not measured).
        key: the cache key; ``cache_hit`` whether it came from the cache; ``seconds`` the
            preparation time (of the original computation for a cache hit).
    """

    name: str
    mesh: trimesh.Trimesh
    sdf: SDFGrid
    surface_points: torch.Tensor
    surface_normals: torch.Tensor
    convex_parts: tuple[ConvexPart, ...]
    mass: MassProperties
    stable_poses: tuple[StablePose, ...]
    frame: CanonicalFrame
    metadata: FunctionalMetadata | None
    report: MeshReport
    sdf_check: SDFCheck | None
    key: str
    cache_hit: bool
    seconds: float

    def mjcf(
        self, name: str | None = None, pose7: tuple[float, ...] | None = None, visual: bool = False
    ) -> MjcfObject:
        """MuJoCo assets and body (free joint, convex collision parts, explicit inertia).

        ``pose7`` defaults to the most stable resting pose on a table at z = 0; ``visual``
        adds the full surface as a render-only geom.
        """
        if pose7 is None:
            pose7 = tuple(pose7_from_matrix(self.stable_poses[0].T_table_object))
        surface = ConvexPart(np.asarray(self.mesh.vertices), np.asarray(self.mesh.faces)) if visual else None
        return object_mjcf(name or self.name, self.convex_parts, self.mass, pose7=pose7, visual=surface)

    def summary(self) -> dict[str, Any]:
        """The figures ``synmandex objects prepare --json`` prints."""
        return {
            "name": self.name,
            "dims_m": [round(float(x), 6) for x in self.frame.dims_m],
            "volume_m3": float(self.mass.volume_m3),
            "mass_kg": float(self.mass.mass_kg),
            "n_faces": len(self.mesh.faces),
            "n_convex_parts": len(self.convex_parts),
            "n_stable_poses": len(self.stable_poses),
            "sdf_shape": list(self.sdf.shape),
            "sdf_spacing_mm": round(self.sdf.spacing_m * 1e3, 4),
            "sdf_rms_err_mm": None if self.sdf_check is None else round(self.sdf_check.rms_mm, 4),
            "sdf_grad_cos_median": None
            if self.sdf_check is None
            else round(self.sdf_check.grad_cos_median, 5),
            "repairs": list(self.report.repairs),
            "notes": list(self.report.notes),
            "cache_hit": self.cache_hit,
            "key": self.key,
            "seconds": round(self.seconds, 3),
        }


def pose7_from_matrix(T: np.ndarray) -> np.ndarray:
    """(4, 4) transform -> (7,) ``(x, y, z, qw, qx, qy, qz)`` with ``qw >= 0``."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    q = np.array([w, x, y, z])
    if q[0] < 0:
        q = -q
    return np.concatenate([T[:3, 3], q])


def prepare_mesh(
    mesh: trimesh.Trimesh,
    name: str,
    config: ObjectPrepConfig | None = None,
    metadata: FunctionalMetadata | None = None,
    report: MeshReport | None = None,
    density_kg_m3: float | None = None,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
) -> PreparedObject:
    """Prepare a watertight mesh, reading or writing the cache.

    Args:
        mesh: watertight, object frame, metres (e.g. from :func:`load_mesh`).
        name: a display name (library name or path).
        config: what to compute.
        metadata: functional metadata to attach (library objects).
        report: the loader's report, kept with the object.
        density_kg_m3: the class's density; ``config.density_kg_m3`` overrides it; the
            fallback is :data:`DEFAULT_DENSITY_KG_M3`.
        cache_dir: the cache root (see :func:`~synmandex.objects.cache.cache_root`).
        use_cache: read and write the cache.

    Raises:
        MeshError: if the mesh is not watertight or has no volume.
    """
    config = config or ObjectPrepConfig()
    if not mesh.is_watertight:
        raise MeshError(f"{name}: preparation needs a watertight mesh; load it with load_mesh() to repair it")
    density = config.density_kg_m3 or density_kg_m3 or DEFAULT_DENSITY_KG_M3
    report = report or MeshReport(source=name, n_vertices=len(mesh.vertices), n_faces=len(mesh.faces))
    key = content_key(mesh.vertices, mesh.faces, config, density)

    def compute() -> PreparedObject:
        return _compute(mesh, name, config, metadata, report, density, key)

    if not use_cache:
        return compute()

    def decode(arrays: dict[str, np.ndarray]) -> PreparedObject:
        try:
            return _from_arrays(arrays, name, metadata, report, key)
        except (KeyError, ValueError, IndexError) as exc:
            raise CacheEntryError(f"prepared object {name}: a cache entry of another layout: {exc}") from exc

    return load_or_compute(entry_path(cache_root(cache_dir), key), compute, _to_arrays, decode).value


def _compute(
    mesh: trimesh.Trimesh,
    name: str,
    config: ObjectPrepConfig,
    metadata: FunctionalMetadata | None,
    report: MeshReport,
    density: float,
    key: str,
) -> PreparedObject:
    """What :func:`prepare_mesh` caches: every part of the object, computed."""
    t0 = time.perf_counter()
    mesh = mesh.copy()
    mass = mass_properties(mesh, density)
    frame = canonical_frame(mesh, mass)
    grid = build_sdf_grid(mesh, config.sdf)
    pts, face_idx = trimesh.sample.sample_surface(mesh, config.n_surface_samples, seed=config.seed)
    normals = mesh.face_normals[face_idx]
    decomposition = convex_decomposition(mesh, config.convex)
    parts = decomposition.parts
    poses, pose_note = resting_poses(mesh, mass.com_object, config.stable_margin_m, config.max_stable_poses)
    check = check_sdf(mesh, grid, config.n_check_points, seed=config.seed) if config.n_check_points else None
    seconds = time.perf_counter() - t0
    if decomposition.notes:
        report = dataclasses.replace(report, repairs=report.repairs + decomposition.notes)
    if pose_note:
        report = dataclasses.replace(report, notes=(*report.notes, pose_note))
    return PreparedObject(
        name=name,
        mesh=mesh,
        sdf=grid,
        surface_points=torch.from_numpy(np.asarray(pts, dtype=np.float32)),
        surface_normals=torch.from_numpy(np.asarray(normals, dtype=np.float32)),
        convex_parts=parts,
        mass=mass,
        stable_poses=poses,
        frame=frame,
        metadata=metadata,
        report=report,
        sdf_check=check,
        key=key,
        cache_hit=False,
        seconds=seconds,
    )


def resting_poses(
    mesh: trimesh.Trimesh, com_object: np.ndarray, margin: float, max_poses: int
) -> tuple[tuple[StablePose, ...], str | None]:
    """:func:`~synmandex.objects.stable.stable_poses` with ``margin``; when no facet holds the
    centre of mass that far inside, those holding it ``RELAXED_MARGIN_FRACTION * margin``
    inside, with a note saying so (``None`` when the margin held).

    Raises:
        MeshError: not even the relaxed margin holds (the message names ``stable_margin_m``).
    """
    try:
        return tuple(stable_poses(mesh, com_object, margin, max_poses)), None
    except MeshError:
        best = support_margin(mesh, com_object)
        relaxed = RELAXED_MARGIN_FRACTION * margin
        if best < relaxed:
            raise
    note = (
        f"resting poses: the centre of mass lies at most {best * 1e3:.3g} mm inside a resting facet, "
        f"less than stable_margin_m={margin} m; facets holding it {relaxed * 1e3:.3g} mm inside are used"
    )
    return tuple(stable_poses(mesh, com_object, relaxed, max_poses)), note


def _to_arrays(obj: PreparedObject) -> dict[str, np.ndarray]:
    parts = obj.convex_parts
    info = {
        "mass_kg": obj.mass.mass_kg,
        "volume_m3": obj.mass.volume_m3,
        "density_kg_m3": obj.mass.density_kg_m3,
        "spacing_m": obj.sdf.spacing_m,
        "sdf_check": None if obj.sdf_check is None else dataclasses.asdict(obj.sdf_check),
        "probabilities": [p.probability for p in obj.stable_poses],
        "repairs": list(obj.report.repairs),
        "notes": list(obj.report.notes),
        "seconds": obj.seconds,
    }
    return {
        "vertices": np.asarray(obj.mesh.vertices, dtype=np.float64),
        "faces": np.asarray(obj.mesh.faces, dtype=np.int64),
        "sdf_values": obj.sdf.values.numpy(),
        "sdf_origin": obj.sdf.origin_object.numpy(),
        "surface_points": obj.surface_points.numpy(),
        "surface_normals": obj.surface_normals.numpy(),
        "part_vertices": np.concatenate([p.vertices for p in parts]),
        "part_vcount": np.array([len(p.vertices) for p in parts], dtype=np.int64),
        "part_faces": np.concatenate([p.faces for p in parts]),
        "part_fcount": np.array([len(p.faces) for p in parts], dtype=np.int64),
        "com": obj.mass.com_object,
        "inertia": obj.mass.inertia_com,
        "pose_T": np.stack([p.T_table_object for p in obj.stable_poses]),
        "pose_normal": np.stack([p.normal_object for p in obj.stable_poses]),
        "frame_R": obj.frame.R_object_canonical,
        "frame_dims": obj.frame.canonical_dims_m,
        "info_json": np.array(json.dumps(info)),
    }


def _from_arrays(
    a: dict[str, np.ndarray], name: str, metadata: FunctionalMetadata | None, report: MeshReport, key: str
) -> PreparedObject:
    info = json.loads(str(a["info_json"]))
    mesh = trimesh.Trimesh(a["vertices"], a["faces"], process=False)
    vsplit = np.cumsum(a["part_vcount"])[:-1]
    fsplit = np.cumsum(a["part_fcount"])[:-1]
    parts = tuple(
        ConvexPart(v, f)
        for v, f in zip(np.split(a["part_vertices"], vsplit), np.split(a["part_faces"], fsplit), strict=True)
    )
    mass = MassProperties(
        mass_kg=float(info["mass_kg"]),
        volume_m3=float(info["volume_m3"]),
        density_kg_m3=float(info["density_kg_m3"]),
        com_object=a["com"],
        inertia_com=a["inertia"],
    )
    poses = tuple(
        StablePose(T, float(p), n)
        for T, p, n in zip(a["pose_T"], info["probabilities"], a["pose_normal"], strict=True)
    )
    frame = CanonicalFrame(
        R_object_canonical=a["frame_R"],
        center_object=a["com"],
        dims_m=np.asarray(mesh.extents, dtype=np.float64),
        canonical_dims_m=a["frame_dims"],
    )
    check = None if info["sdf_check"] is None else SDFCheck(**info["sdf_check"])
    extra = tuple(r for r in info["repairs"] if r not in report.repairs)  # e.g. CoACD retries
    notes = tuple(r for r in info.get("notes", ()) if r not in report.notes)  # e.g. a relaxed margin
    report = dataclasses.replace(report, repairs=report.repairs + extra, notes=report.notes + notes)
    return PreparedObject(
        name=name,
        mesh=mesh,
        sdf=SDFGrid(
            torch.from_numpy(a["sdf_values"]), torch.from_numpy(a["sdf_origin"]), float(info["spacing_m"])
        ),
        surface_points=torch.from_numpy(a["surface_points"]),
        surface_normals=torch.from_numpy(a["surface_normals"]),
        convex_parts=parts,
        mass=mass,
        stable_poses=poses,
        frame=frame,
        metadata=metadata,
        report=report,
        sdf_check=check,
        key=key,
        cache_hit=True,
        seconds=float(info["seconds"]),
    )
