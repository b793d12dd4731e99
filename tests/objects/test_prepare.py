"""Preparation end to end, the cache (round trip, hit, atomic writes), metadata and manifests."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from identical import assert_identical  # tests/identical.py
from synmandex.errors import AssetNotFoundError, MeshError, UnknownNameError
from synmandex.objects import (
    FunctionalMetadata,
    ObjectPrepConfig,
    build_manifest,
    build_object,
    cache_root,
    prepare,
    prepare_mesh,
    stable_poses,
)
from synmandex.objects.cache import CACHE_ENV
from synmandex.objects.manifest import Manifest
from synmandex.objects.metadata import FunctionalPart


def test_prepare_round_trips_through_the_cache(tmp_path: Path, fast_config: ObjectPrepConfig) -> None:
    a = prepare("mug/3", fast_config, cache_dir=tmp_path)
    assert not a.cache_hit
    files = list(tmp_path.rglob("*"))
    assert [f.suffix for f in files if f.is_file()] == [".npz"]  # no temporary file left behind
    b = prepare("mug/3", fast_config, cache_dir=tmp_path)
    assert b.cache_hit
    assert b.key == a.key
    # the warm object is the cold one to the bit; so is one prepared without the cache
    assert_identical(a, b, skip={"cache_hit"})
    assert_identical(prepare("mug/3", fast_config, use_cache=False), b, skip={"cache_hit", "seconds"})
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    torch.testing.assert_close(a.sdf.values, b.sdf.values)
    torch.testing.assert_close(a.surface_normals, b.surface_normals)
    np.testing.assert_allclose(a.mass.inertia_com, b.mass.inertia_com)
    assert [p.probability for p in a.stable_poses] == [p.probability for p in b.stable_poses]
    assert a.metadata == b.metadata
    assert a.sdf_check == b.sdf_check
    p = torch.randn(4, 50, 3, generator=torch.Generator().manual_seed(0)) * 0.05
    torch.testing.assert_close(a.sdf.query(p).sdf, b.sdf.query(p).sdf)


def test_settings_change_the_key_and_a_corrupt_entry_is_recomputed(
    tmp_path: Path, fast_config: ObjectPrepConfig
) -> None:
    a = prepare("box", fast_config, cache_dir=tmp_path)
    other = ObjectPrepConfig.from_dict({**fast_config.to_dict(), "n_surface_samples": 128})
    assert prepare("box", other, cache_dir=tmp_path).key != a.key
    entry = next(f for f in tmp_path.rglob(f"{a.key}.npz"))
    entry.write_bytes(b"truncated")
    again = prepare("box", fast_config, cache_dir=tmp_path)
    assert not again.cache_hit
    assert prepare("box", fast_config, cache_dir=tmp_path).cache_hit


def test_cache_root_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert cache_root() == tmp_path / "objects"
    assert cache_root(tmp_path / "x") == tmp_path / "x"


def test_prepared_box_has_the_right_physics(tmp_path: Path, fast_config: ObjectPrepConfig) -> None:
    obj = prepare("box", fast_config, cache_dir=tmp_path)
    sx, sy, sz = (obj.frame.dims_m[i] for i in range(3))
    assert obj.mass.mass_kg == pytest.approx(400.0 * sx * sy * sz)
    assert obj.sdf_check is not None
    assert obj.sdf_check.rms_mm < 1.0
    assert len(obj.stable_poses) == 6
    assert obj.surface_points.shape == (256, 3)
    # samples lie on the surface: the SDF there is ~0 (up to interpolation at the edges)
    q = obj.sdf.query(obj.surface_points)
    assert q.sdf.abs().median() < 1e-6
    assert q.sdf.abs().max() < 0.5 * obj.sdf.spacing_m
    summary = obj.summary()
    for key in ("dims_m", "volume_m3", "mass_kg", "n_convex_parts", "sdf_rms_err_mm", "seconds"):
        assert key in summary


def test_prepare_a_mesh_file_and_bad_names(tmp_path: Path, fast_config: ObjectPrepConfig) -> None:
    path = tmp_path / "duck.stl"
    build_object("rubber_duck").mesh.export(path)
    obj = prepare(path, fast_config, cache_dir=tmp_path)
    assert obj.metadata is None
    assert obj.mass.density_kg_m3 == 500.0
    with pytest.raises(AssetNotFoundError):
        prepare(tmp_path / "missing.obj", fast_config, cache_dir=tmp_path)
    with pytest.raises(UnknownNameError, match="known:"):
        prepare("spaceship", fast_config, cache_dir=tmp_path)


def test_prepare_mesh_refuses_an_open_mesh(fast_config: ObjectPrepConfig) -> None:
    mesh = build_object("box").mesh
    mesh.update_faces(np.arange(len(mesh.faces) - 1))
    with pytest.raises(MeshError, match="watertight"):
        prepare_mesh(mesh, "open", fast_config, use_cache=False)


def test_mjcf_compiles_with_the_prepared_inertia(tmp_path: Path, fast_config: ObjectPrepConfig) -> None:
    import mujoco

    from synmandex.objects import object_scene_xml

    obj = prepare("camera", fast_config, cache_dir=tmp_path)
    model = mujoco.MjModel.from_xml_string(object_scene_xml(obj.mjcf("cam", visual=True)))
    body = model.body("cam")
    assert model.body_mass[body.id] == pytest.approx(obj.mass.mass_kg)
    assert model.ngeom == 1 + len(obj.convex_parts) + 1  # table, parts, visual


def test_metadata_round_trip_and_validation() -> None:
    meta = build_object("teapot").metadata
    assert FunctionalMetadata.from_dict(meta.to_dict()) == meta
    assert meta.part("spout").kind == "axis"
    with pytest.raises(KeyError, match="parts:"):
        meta.part("lid_handle")
    with pytest.raises(MeshError, match="unknown part role"):
        FunctionalPart("x", "wheel", "axis", (0, 0, 0))


def test_manifest_is_reproducible_and_balanced(tmp_path: Path) -> None:
    m = build_manifest(312, seed=0)
    counts = m.counts()
    assert len(m.entries) == 312
    assert len(counts) == 25
    assert set(counts.values()) == {12, 13}
    assert len({e.name for e in m.entries}) == 312
    assert build_manifest(312, seed=0) == m
    assert build_manifest(312, seed=1) != m
    m.save(tmp_path / "m.json")
    assert Manifest.load(tmp_path / "m.json") == m
    e = m.entries[0]
    assert build_object(e.name).params == pytest.approx(e.params)


def _banana_like(margin_m: float) -> trimesh.Trimesh:
    """A finely faceted ellipsoid scaled so that the best resting facet holds the centre of
    mass exactly ``margin_m`` inside (margins scale with the mesh)."""
    from synmandex.objects.stable import support_margin

    m = trimesh.creation.icosphere(3, radius=1.0)
    m.apply_scale((0.09, 0.03, 0.025))
    m.apply_scale(margin_m / support_margin(m, m.center_mass))
    return m


def test_a_mesh_whose_com_is_056mm_inside_its_facet_prepares(
    tmp_path: Path, fast_config: ObjectPrepConfig
) -> None:
    """Issue 22, item 8: a scanned banana's COM lies 0.56 mm inside its resting facet, under
    the 1 mm margin; it used to be refused (no stable resting facet). The relaxed margin is
    used and noted."""
    from synmandex.objects.stable import support_margin

    mesh = _banana_like(0.56e-3)
    assert support_margin(mesh, mesh.center_mass) == pytest.approx(0.56e-3, rel=1e-9)
    with pytest.raises(MeshError, match=r"must lie 1 mm inside one .*holds it 0\.56 mm inside"):
        stable_poses(mesh, mesh.center_mass, margin=0.001)
    obj = prepare_mesh(mesh, "banana", fast_config, cache_dir=tmp_path)
    assert obj.stable_poses
    assert obj.report.notes == (
        "resting poses: the centre of mass lies at most 0.56 mm inside a resting facet, less than "
        "stable_margin_m=0.001 m; facets holding it 0.1 mm inside are used",
    )
    again = prepare_mesh(mesh, "banana", fast_config, cache_dir=tmp_path)  # the note survives the cache
    assert again.cache_hit
    assert again.report.notes == obj.report.notes
    assert obj.summary()["notes"] == list(obj.report.notes)
    strict = dataclasses.replace(fast_config, stable_margin_m=0.02)  # relaxed to 2 mm: still refused
    with pytest.raises(MeshError, match=r"stable_margin_m=0\.02\)"):
        prepare_mesh(mesh, "banana", strict, cache_dir=tmp_path)
