"""Interchange with DexGraspBench's file layout (one ``.npy`` dict per grasp).

Layout written by :func:`export_dexgraspbench` under ``OUT``::

    OUT/objects/<object>/info/simplified.json         # mass, density, scale (+ synmandex_name)
    OUT/objects/<object>/urdf/meshes/convex_piece_<i>.obj
    OUT/graspdata/<object>/<k>.npy                     # np.save of a dict

Each grasp dict holds ``obj_path`` (the object folder, relative to ``OUT``), ``obj_scale``
(1.0: our meshes are in metres), ``obj_pose`` (7: xyz + wxyz, ``T_world_object``), and
``pregrasp_qpos``, ``grasp_qpos``, ``squeeze_qpos`` (7 + J each: the hand root's
``T_world_wrist`` as xyz + wxyz, then the joints in ``hand.joint_names`` order), plus
``hand`` (our hand name) and ``synmandex_object`` (the record's object name). The layout has
one hand per grasp; two-hand records are refused. docs/sim.md tabulates the mapping.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from synmandex._io import load_pickled_npy
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError, ShapeError
from synmandex.hands import get_hand, list_hands
from synmandex.objects import ConvexPart, MassProperties
from synmandex.sim.record import GraspRecord, HandGrasp, SimObject
from synmandex.sim.scene import matrix_from_pose7, pose7

GRASP_KEYS = ("obj_path", "obj_scale", "obj_pose", "pregrasp_qpos", "grasp_qpos", "squeeze_qpos")


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name)


def _write_obj(path: Path, part: ConvexPart) -> None:
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(part.vertices, np.float64)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(part.faces, np.int64)]
    path.write_text("\n".join(lines) + "\n")


def _read_obj(path: Path, scale: float) -> ConvexPart:
    verts, faces = [], []
    for line in path.read_text().splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "v":
            verts.append([float(t) for t in tok[1:4]])
        elif tok[0] == "f":
            idx = [int(t.split("/")[0]) for t in tok[1:]]
            faces += [[idx[0] - 1, idx[k] - 1, idx[k + 1] - 1] for k in range(1, len(idx) - 1)]
    if len(verts) < 4 or not faces:
        raise DatasetError(f"{path}: a convex piece needs at least 4 vertices and a face")
    return ConvexPart(np.asarray(verts, np.float64) * scale, np.asarray(faces, np.int64))


def write_object_folder(folder: Path, obj: SimObject) -> None:
    """Write ``info/simplified.json`` and ``urdf/meshes/convex_piece_<i>.obj`` for ``obj``."""
    (folder / "info").mkdir(parents=True, exist_ok=True)
    meshes = folder / "urdf" / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    for i, part in enumerate(obj.parts):
        _write_obj(meshes / f"convex_piece_{i}.obj", part)
    info = {
        "mass": obj.mass.mass_kg,
        "density": obj.mass.density_kg_m3,
        "scale": 1.0,
        "volume": obj.mass.volume_m3,
        "com": [float(x) for x in obj.mass.com_object],
        "inertia_com": np.asarray(obj.mass.inertia_com).tolist(),
        "synmandex_name": obj.name,
    }
    (folder / "info" / "simplified.json").write_text(json.dumps(info, indent=2) + "\n")


def load_object_folder(folder: str | Path, scale: float = 1.0) -> SimObject:
    """A :class:`SimObject` from a DexGraspBench object folder, meshes scaled by ``scale``.

    Mass properties: our own keys when present (``volume``, ``com``, ``inertia_com``), else
    computed from the convex pieces at the folder's ``density`` (overlaps counted twice).
    """
    f = Path(folder)
    info_path = f / "info" / "simplified.json"
    if not info_path.is_file():
        raise AssetNotFoundError(f"{f}: not a DexGraspBench object folder (missing info/simplified.json)")
    pieces = sorted(
        (f / "urdf" / "meshes").glob("convex_piece_*.obj"), key=lambda p: int(p.stem.rsplit("_", 1)[1])
    )
    if not pieces:
        raise AssetNotFoundError(f"{f}: no urdf/meshes/convex_piece_*.obj")
    info = json.loads(info_path.read_text())
    parts = tuple(_read_obj(p, scale) for p in pieces)
    density = float(info.get("density", 1000.0))
    if {"volume", "com", "inertia_com"} <= set(info) and scale == info.get("scale", 1.0):
        mass = MassProperties(
            float(info["mass"]), float(info["volume"]), density,
            np.asarray(info["com"], np.float64), np.asarray(info["inertia_com"], np.float64),
        )  # fmt: skip
    else:
        mass = _parts_mass(parts, density)
    return SimObject(str(info.get("synmandex_name", f.name)), parts, mass)


def _parts_mass(parts: Sequence[ConvexPart], density: float) -> MassProperties:
    import trimesh

    vol, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
    props = []
    for p in parts:
        m = trimesh.Trimesh(p.vertices, p.faces, process=False).convex_hull
        m.density = density
        props.append((m.volume, m.center_mass, m.moment_inertia))
        vol += m.volume
        com += m.volume * m.center_mass
    com /= vol
    for v, c, inertia_c in props:
        d = c - com
        inertia += inertia_c + density * v * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return MassProperties(density * vol, vol, density, com, inertia)


def _qpos(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.concatenate([pose7(T), np.asarray(q, np.float64)])


def export_dexgraspbench(
    records: Sequence[GraspRecord], out_dir: str | Path, objects: Mapping[str, SimObject]
) -> list[Path]:
    """Write ``records`` in DexGraspBench's layout (module docstring); returns the .npy paths.

    Raises:
        ShapeError: a record with two hands (the layout holds one). DatasetError: a record
        whose object is not in ``objects``.
    """
    out = Path(out_dir)
    written: list[Path] = []
    counters: dict[str, int] = {}
    done_objects: set[str] = set()
    for r in records:
        if len(r.hands) != 1:
            raise ShapeError(
                "DexGraspBench's layout holds one hand per grasp; "
                f"record {r.source or r.object!r} has {len(r.hands)}"
            )
        if r.object not in objects:
            raise DatasetError(
                f"no SimObject for record object {r.object!r}; objects given: {sorted(objects)}"
            )
        safe = _safe(r.object)
        folder = out / "objects" / safe
        if safe not in done_objects:
            write_object_folder(folder, objects[r.object])
            done_objects.add(safe)
        h = r.hands[0]
        data: dict[str, Any] = {
            "obj_path": str(Path("objects") / safe),
            "obj_scale": 1.0,
            "obj_pose": pose7(r.T_world_object),
            "pregrasp_qpos": _qpos(h.T_world_wrist_pregrasp, h.q_pregrasp),
            "grasp_qpos": _qpos(h.T_world_wrist_grasp, h.q_grasp),
            "squeeze_qpos": _qpos(h.T_world_wrist_squeeze, h.q_squeeze),
            "hand": h.hand,
            "synmandex_object": r.object,
        }
        k = counters.get(safe, 0)
        counters[safe] = k + 1
        path = out / "graspdata" / safe / f"{k}.npy"
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, np.asarray(data, dtype=object), allow_pickle=True)
        written.append(path)
    return written


def _resolve_obj_path(raw: str, npy: Path, root: Path) -> Path:
    p = Path(raw)
    candidates = [p] if p.is_absolute() else [root / p, *(a / p for a in npy.parents), Path.cwd() / p]
    for c in candidates:
        if (c / "info" / "simplified.json").is_file():
            return c.resolve()
    raise AssetNotFoundError(
        f"{npy}: obj_path {raw!r} not found (tried {', '.join(str(c) for c in candidates[:3])}, ...)"
    )


def import_dexgraspbench(
    path: str | Path, hand: str | None = None
) -> tuple[list[GraspRecord], dict[str, SimObject]]:
    """Read DexGraspBench grasps: one ``.npy`` file, or every ``.npy`` under a folder (sorted).

    Args:
        path: a grasp file or a folder (e.g. an export's root).
        hand: the hand of grasps that do not name one (DexGraspBench files have no hand key).

    Returns:
        the records (object = ``synmandex_object`` if present, else the resolved object
        folder) and the SimObjects by record object name.

    Raises:
        AssetNotFoundError: missing files or object folders. DatasetError: a file that is not
        a grasp dict or lacks keys, or whose pickle refers to anything but NumPy arrays,
        dtypes, scalars and plain containers (``synmandex._io.load_pickled_npy``; nothing in
        the file is run). ShapeError: qpos of the wrong length for the hand.
        ConfigError: no hand given and none in the file.
    """
    p = Path(path)
    if p.is_file():
        files, root = [p], p.parent
    elif p.is_dir():
        files, root = sorted(p.rglob("*.npy")), p
    else:
        raise AssetNotFoundError(f"DexGraspBench path not found: {p}")
    if not files:
        raise AssetNotFoundError(f"{p}: no .npy grasp files")
    records: list[GraspRecord] = []
    objects: dict[str, SimObject] = {}
    folders: dict[tuple[Path, float], SimObject] = {}
    for f in files:
        try:
            data = load_pickled_npy(f).item()
        except DatasetError:
            raise
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{f}: cannot read a grasp dict: {exc}") from exc
        if not isinstance(data, dict):
            raise DatasetError(f"{f}: expected a dict saved with np.save, got {type(data).__name__}")
        missing = [k for k in GRASP_KEYS if k not in data]
        if missing:
            raise DatasetError(
                f"{f}: missing key(s) {missing}; a DexGraspBench grasp holds {list(GRASP_KEYS)}"
            )
        hand_name = str(data.get("hand", hand or ""))
        if not hand_name:
            raise ConfigError(f"{f} names no hand; pass hand= one of {list_hands()}")
        model = get_hand(hand_name)
        J = model.num_joints
        arrs = {}
        for k in ("pregrasp_qpos", "grasp_qpos", "squeeze_qpos"):
            a = np.asarray(data[k], np.float64).reshape(-1)
            if a.shape != (7 + J,):
                raise ShapeError(
                    f"{f}: {k} must hold 7 root values + {J} joints of {hand_name}, got {a.shape}"
                )
            arrs[k] = a
        obj_pose = np.asarray(data["obj_pose"], np.float64).reshape(-1)
        if obj_pose.shape != (7,):
            raise ShapeError(f"{f}: obj_pose must hold 7 values (xyz + wxyz), got {obj_pose.shape}")
        scale = float(np.asarray(data["obj_scale"]).reshape(-1)[0])
        folder = _resolve_obj_path(str(data["obj_path"]), f, root)
        if (folder, scale) not in folders:
            folders[(folder, scale)] = load_object_folder(folder, scale)
        name = str(data.get("synmandex_object", folder))
        objects[name] = folders[(folder, scale)]
        hg = HandGrasp(
            hand_name,
            matrix_from_pose7(arrs["pregrasp_qpos"][:7]),
            matrix_from_pose7(arrs["grasp_qpos"][:7]),
            matrix_from_pose7(arrs["squeeze_qpos"][:7]),
            arrs["pregrasp_qpos"][7:],
            arrs["grasp_qpos"][7:],
            arrs["squeeze_qpos"][7:],
        )
        records.append(GraspRecord(name, matrix_from_pose7(obj_pose), (hg,), source=str(f)))
    return records, objects
