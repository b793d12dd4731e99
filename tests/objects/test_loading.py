"""Loading: formats, units, validation, reported repairs and typed errors (incl. a property test)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synmandex.errors import AssetNotFoundError, MeshError
from synmandex.objects import LoadConfig, load_mesh, validate_mesh


@pytest.mark.parametrize("fmt", ["obj", "stl", "ply", "glb", "off"])
def test_every_format_loads_a_box(tmp_path: Path, fmt: str) -> None:
    box = trimesh.creation.box((0.1, 0.05, 0.02))
    path = tmp_path / f"box.{fmt}"
    box.export(path)
    loaded = load_mesh(path)
    assert loaded.mesh.is_watertight
    assert loaded.mesh.volume == pytest.approx(0.1 * 0.05 * 0.02, rel=1e-6)
    assert loaded.report.repairs == () or all("cleaned" in r for r in loaded.report.repairs)


def test_gltf_with_a_scene_is_flattened(tmp_path: Path) -> None:
    a = trimesh.creation.box((0.05, 0.05, 0.05))
    b = trimesh.creation.box((0.05, 0.05, 0.05))
    b.apply_translation((0.2, 0, 0))
    path = tmp_path / "scene.gltf"
    trimesh.Scene([a, b]).export(path)
    loaded = load_mesh(path)
    assert loaded.mesh.volume == pytest.approx(2 * 0.05**3, rel=1e-6)


def test_units_convert_to_metres(tmp_path: Path) -> None:
    path = tmp_path / "box_mm.stl"
    trimesh.creation.box((100.0, 50.0, 20.0)).export(path)
    loaded = load_mesh(path, LoadConfig(units="mm"))
    np.testing.assert_allclose(loaded.mesh.extents, [0.1, 0.05, 0.02])
    with pytest.raises(MeshError, match=r"100 m across.*check the units.*mm: 0\.1 m"):
        load_mesh(path)  # read as metres it is 100 m


def test_a_50m_object_is_rejected_with_a_units_hint(tmp_path: Path) -> None:
    path = tmp_path / "big.obj"
    trimesh.creation.box((50.0, 1.0, 1.0)).export(path)
    with pytest.raises(MeshError, match="check the units"):
        load_mesh(path)


def test_missing_empty_and_unsupported_files(tmp_path: Path) -> None:
    with pytest.raises(AssetNotFoundError, match="not found"):
        load_mesh(tmp_path / "nope.obj")
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    with pytest.raises(MeshError, match="empty"):
        load_mesh(empty)
    odd = tmp_path / "mesh.fbx"
    odd.write_text("x")
    with pytest.raises(MeshError, match="supported: obj, stl, ply, glb, gltf, off"):
        load_mesh(odd)
    garbage = tmp_path / "garbage.glb"
    garbage.write_bytes(b"\x00\x01not a glb")
    with pytest.raises(MeshError):
        load_mesh(garbage)


def test_nan_vertices_are_rejected(tmp_path: Path) -> None:
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    with pytest.raises(MeshError, match="NaN or infinite"):
        load_mesh(path)


def test_a_single_triangle_has_no_volume(tmp_path: Path) -> None:
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="encloses no volume"):
        load_mesh(path)


def test_a_small_hole_is_filled_and_reported() -> None:
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    loaded = validate_mesh(box.vertices, box.faces[1:])
    assert loaded.mesh.is_watertight
    assert loaded.report.repairs == ("filled holes",)
    assert loaded.mesh.volume == pytest.approx(1e-3, rel=1e-6)
    with pytest.raises(MeshError, match=r"not watertight.*repair='never'"):
        validate_mesh(box.vertices, box.faces[1:], LoadConfig(repair="never"))


def test_an_open_scan_is_remeshed_and_reported() -> None:
    # a sphere scan with its top cap missing: too big for hole filling
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    keep = sphere.triangles_center[:, 2] < 0.035
    loaded = validate_mesh(sphere.vertices, sphere.faces[keep], LoadConfig(remesh_cells=48))
    assert loaded.report.remeshed
    assert loaded.mesh.is_watertight
    assert any("remeshed" in r for r in loaded.report.repairs)
    assert any("not watertight" in i for i in loaded.report.issues)
    np.testing.assert_allclose(loaded.mesh.extents[:2], 0.1, rtol=0.05)


def test_self_intersecting_boxes_are_remeshed_to_their_union() -> None:
    a = trimesh.creation.box((0.1, 0.1, 0.1))
    b = trimesh.creation.box((0.1, 0.1, 0.1))
    b.apply_translation((0.05, 0.0, 0.0))
    both = trimesh.util.concatenate([a, b])  # watertight but doubly covered where they overlap
    loaded = validate_mesh(both.vertices, both.faces, LoadConfig(remesh_cells=64))
    assert loaded.report.remeshed
    assert any("intersects itself" in i for i in loaded.report.issues)
    union_volume = 0.15 * 0.1 * 0.1
    assert loaded.mesh.volume == pytest.approx(union_volume, rel=0.08)


def test_a_flat_sheet_is_not_repaired_into_a_solid() -> None:
    plane = trimesh.creation.box((0.1, 0.1, 1e-9))
    with pytest.raises(MeshError):
        validate_mesh(plane.vertices, plane.faces)


_coords = st.one_of(
    st.floats(min_value=-1.0, max_value=1.0, width=32), st.sampled_from([float("nan"), float("inf"), 0.0])
)


@st.composite
def broken_meshes(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float]:
    """Random vertex soups, damaged closed meshes and odd scales."""
    kind = draw(st.sampled_from(["soup", "damaged_box", "damaged_sphere"]))
    scale = draw(st.sampled_from([1e-4, 0.05, 1.0, 40.0]))
    if kind == "soup":
        n = draw(st.integers(1, 12))
        V = np.array(
            draw(st.lists(st.tuples(_coords, _coords, _coords), min_size=n, max_size=n)), dtype=np.float64
        )
        m = draw(st.integers(1, 16))
        F = np.array(draw(st.lists(st.tuples(*[st.integers(0, n - 1)] * 3), min_size=m, max_size=m)))
        return V, F.astype(np.int64), scale
    base = trimesh.creation.box((1.0, 0.6, 0.4)) if kind == "damaged_box" else trimesh.creation.icosphere(2)
    V = np.array(base.vertices, dtype=np.float64)
    F = np.array(base.faces, dtype=np.int64)
    drop = draw(st.lists(st.integers(0, len(F) - 1), max_size=len(F) // 2, unique=True))
    F = np.delete(F, drop, axis=0) if len(drop) < len(F) else F
    if draw(st.booleans()):
        i = draw(st.integers(0, len(V) - 1))
        V[i] = draw(st.sampled_from([np.nan, np.inf, 3.0]))
    if draw(st.booleans()) and len(F):
        F = np.concatenate([F, F[: draw(st.integers(1, len(F)))]])  # duplicate faces
    return V, F, scale


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(broken_meshes())
def test_the_loader_never_crashes_on_broken_meshes(case: tuple[np.ndarray, np.ndarray, float]) -> None:
    V, F, scale = case
    try:
        loaded = validate_mesh(V, F, LoadConfig(scale=scale, remesh_cells=24))
    except MeshError:
        return
    assert loaded.mesh.is_watertight
    assert loaded.mesh.volume > 0
    assert np.isfinite(loaded.mesh.vertices).all()
    assert 0.005 <= float(np.max(loaded.mesh.extents)) <= 2.0 * 1.1


def test_a_directory_is_not_reported_as_missing(tmp_path: Path) -> None:
    """Issue 22, item 9: a folder passed as a mesh was reported as "not found"."""
    from synmandex.objects import prepare

    folder = tmp_path / "scan.obj"
    folder.mkdir()
    for load in (load_mesh, prepare):
        with pytest.raises(MeshError, match=r"scan\.obj is a directory, not a mesh file"):
            load(folder)


# ------------------------------------------------------------- issue 22, items 4 and 6


def _box() -> trimesh.Trimesh:
    return trimesh.creation.box((0.1, 0.06, 0.04))


@pytest.mark.parametrize("offset_m", [1e3, 5e3])
def test_a_box_kilometres_from_its_origin_is_recentred_not_remeshed(offset_m: float) -> None:
    """Item 4: at 1-10 km a clean box used to be remeshed (float32 manifold check)."""
    box = _box()
    loaded = validate_mesh(box.vertices + offset_m, box.faces)
    assert not loaded.report.remeshed
    assert loaded.report.issues == ()
    assert len(loaded.report.repairs) == 1
    assert loaded.report.repairs[0].startswith("recentred")
    assert loaded.mesh.volume == pytest.approx(box.volume, rel=1e-9)
    np.testing.assert_allclose(loaded.report.origin_shift_m, [offset_m] * 3, rtol=1e-12)
    np.testing.assert_allclose(loaded.mesh.bounds, box.bounds, atol=1e-9)


def test_a_box_a_thousand_km_out_is_refused_naming_the_limit() -> None:
    """Item 4: at 1000 km it used to become a hollow shell with 91 % of the volume missing."""
    box = _box()
    with pytest.raises(MeshError, match=r"1\.732e\+06 m from its origin.*max_origin_offset_m=10000 m"):
        validate_mesh(box.vertices + 1e6, box.faces)


def test_the_remesh_check_compares_volumes() -> None:
    """Item 4: with recentring off, the far box's remesh keeps the bounding box but loses the
    inside; the volume check refuses it instead of returning a shell."""
    box = _box()
    cfg = LoadConfig(recentre_beyond_m=None, max_origin_offset_m=1e7)
    with pytest.raises(MeshError, match=r"repair not safe: the remesh encloses .* but the input 240 cm\^3"):
        validate_mesh(box.vertices + 1e6, box.faces, cfg)


def test_a_mesh_near_its_origin_keeps_its_frame() -> None:
    box = _box()
    box.apply_translation((0.3, 0.0, 0.2))  # a mug authored off its origin: within recentre_beyond_m
    loaded = validate_mesh(box.vertices, box.faces)
    assert loaded.report.repairs == ()
    assert loaded.report.origin_shift_m == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(loaded.mesh.bounds, box.bounds)


def test_reversed_and_mixed_winding_are_reported() -> None:
    """Item 4: reversed winding used to be fixed silently."""
    box = _box()
    inside_out = validate_mesh(box.vertices, box.faces[:, ::-1])
    assert inside_out.report.repairs == (
        "turned outside out: the faces were wound inward (12 of 12 flipped)",
    )
    assert inside_out.mesh.volume == pytest.approx(box.volume)
    mixed = box.faces.copy()
    mixed[:3] = mixed[:3, ::-1]
    loaded = validate_mesh(box.vertices, mixed)
    assert loaded.report.repairs == ("winding made consistent and outward: 3 of 12 faces flipped",)
    assert not loaded.report.remeshed
    assert loaded.mesh.volume == pytest.approx(box.volume)


def test_separate_bodies_are_noted() -> None:
    """Item 4: two separate bodies used to be accepted as one object without a note."""
    a, b = _box(), trimesh.creation.icosphere(2, radius=0.02)
    b.apply_translation((0.2, 0.0, 0.0))
    both = trimesh.util.concatenate([a, b])
    loaded = validate_mesh(both.vertices, both.faces)
    assert len(loaded.report.notes) == 1
    assert loaded.report.notes[0].startswith("2 separate bodies (volumes 240, ")
    assert validate_mesh(a.vertices, a.faces).report.notes == ()


def test_a_large_mesh_is_decimated_or_refused() -> None:
    """Item 6: a mesh over max_faces is simplified (reported) or, with decimate=False, refused."""
    sphere = trimesh.creation.icosphere(5, radius=0.05)  # 20480 faces
    loaded = validate_mesh(sphere.vertices, sphere.faces, LoadConfig(max_faces=5000))
    assert len(loaded.mesh.faces) <= 5000
    assert loaded.mesh.is_watertight
    assert loaded.mesh.volume == pytest.approx(sphere.volume, rel=0.01)
    assert loaded.report.repairs[-1].startswith("decimated: 20480 -> ")
    with pytest.raises(MeshError, match=r"20480 triangles, more than max_faces=5000; pass decimate=True"):
        validate_mesh(sphere.vertices, sphere.faces, LoadConfig(max_faces=5000, decimate=False))
    with pytest.raises(MeshError, match=r"more than max_input_faces=10000.*--max-input-faces"):
        validate_mesh(sphere.vertices, sphere.faces, LoadConfig(max_faces=5000, max_input_faces=10000))


def test_fuzzed_obj_files_load_or_raise_a_mesh_error(tmp_path: Path) -> None:
    """Issue 22: seeded mutations of a box's OBJ text (cut, duplicated or garbled lines,
    hostile numbers); each loads to a watertight finite mesh or raises MeshError."""
    import random

    from fuzzing import mutate  # tests/fuzzing.py

    base = trimesh.creation.box((0.08, 0.05, 0.03)).export(file_type="obj")
    assert isinstance(base, str)
    rng = random.Random(22)
    loaded = 0
    for k in range(30):
        path = tmp_path / f"{k}.obj"
        path.write_text(mutate(base, rng), encoding="utf-8", errors="surrogatepass")
        try:
            m = load_mesh(path, LoadConfig(remesh_cells=24)).mesh
        except MeshError:
            continue
        assert m.is_watertight, k
        assert np.isfinite(m.vertices).all(), k
        loaded += 1
    assert 0 < loaded < 30
