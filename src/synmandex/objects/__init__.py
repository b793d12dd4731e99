"""Objects: loading and repairing meshes, preparation (SDF, samples, convex parts, mass,
stable poses, canonical axes), functional metadata and the built-in procedural library.

Imports only :mod:`synmandex.geometry` and the foundations (errors, config). Typical use::

    from synmandex.objects import prepare
    obj = prepare("mug/7")                      # a library object (class/seed), or a mesh path
    sdf, grad = obj.sdf.query(p_object)         # (B, P) and (B, P, 3), differentiable
    xml = obj.mjcf()                            # MuJoCo assets + body with a free joint
"""

from __future__ import annotations

from pathlib import Path

from synmandex.errors import AssetNotFoundError
from synmandex.objects.cache import CACHE_ENV, cache_root
from synmandex.objects.config import ConvexConfig, LoadConfig, ObjectPrepConfig, SDFConfig
from synmandex.objects.convex import ConvexPart, convex_decomposition
from synmandex.objects.library import (
    ObjectClass,
    ObjectInstance,
    build_object,
    class_names,
    get_class,
    parse_name,
)
from synmandex.objects.loading import SUPPORTED_FORMATS, LoadedMesh, MeshReport, load_mesh, validate_mesh
from synmandex.objects.manifest import Manifest, ManifestEntry, build_manifest, demo_names
from synmandex.objects.mass import CanonicalFrame, MassProperties, canonical_frame, mass_properties
from synmandex.objects.metadata import FunctionalMetadata, FunctionalPart
from synmandex.objects.mjcf import MjcfObject, object_mjcf, object_scene_xml
from synmandex.objects.prepare import PreparedObject, prepare_mesh
from synmandex.objects.sdf import (
    SDFCheck,
    SDFGrid,
    SDFQuery,
    build_sdf_grid,
    check_sdf,
    fast_trilinear_sdf,
    trilinear_sdf,
)
from synmandex.objects.stable import StablePose, stable_poses


def is_mesh_path(name_or_path: str | Path) -> bool:
    """Whether ``name_or_path`` names a file (existing, or with a mesh-like suffix)."""
    p = Path(name_or_path)
    return (
        p.exists() or p.suffix.lower().lstrip(".") in SUPPORTED_FORMATS or ("/" in str(p) and p.suffix != "")
    )


def prepare(
    name_or_path: str | Path,
    config: ObjectPrepConfig | None = None,
    load_config: LoadConfig | None = None,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
) -> PreparedObject:
    """Prepare a library object (``"mug"``, ``"mug/7"``) or a mesh file.

    Raises:
        AssetNotFoundError: a path that does not exist.
        UnknownNameError: a name that is neither a file nor a library class.
        MeshError: a mesh that cannot be loaded or repaired safely.
    """
    text = str(name_or_path)
    if is_mesh_path(name_or_path):
        p = Path(name_or_path)
        if not p.exists():
            raise AssetNotFoundError(f"mesh file not found: {p}")
        loaded = load_mesh(p, load_config)
        return prepare_mesh(
            loaded.mesh, text, config, report=loaded.report, cache_dir=cache_dir, use_cache=use_cache
        )
    inst = build_object(text)
    return prepare_mesh(
        inst.mesh,
        inst.name,
        config,
        metadata=inst.metadata,
        density_kg_m3=inst.density_kg_m3,
        cache_dir=cache_dir,
        use_cache=use_cache,
    )


__all__ = [
    "CACHE_ENV",
    "SUPPORTED_FORMATS",
    "CanonicalFrame",
    "ConvexConfig",
    "ConvexPart",
    "FunctionalMetadata",
    "FunctionalPart",
    "LoadConfig",
    "LoadedMesh",
    "Manifest",
    "ManifestEntry",
    "MassProperties",
    "MeshReport",
    "MjcfObject",
    "ObjectClass",
    "ObjectInstance",
    "ObjectPrepConfig",
    "PreparedObject",
    "SDFCheck",
    "SDFConfig",
    "SDFGrid",
    "SDFQuery",
    "StablePose",
    "build_manifest",
    "build_object",
    "build_sdf_grid",
    "cache_root",
    "canonical_frame",
    "check_sdf",
    "class_names",
    "convex_decomposition",
    "demo_names",
    "fast_trilinear_sdf",
    "get_class",
    "is_mesh_path",
    "load_mesh",
    "mass_properties",
    "object_mjcf",
    "object_scene_xml",
    "parse_name",
    "prepare",
    "prepare_mesh",
    "stable_poses",
    "trilinear_sdf",
    "validate_mesh",
]
