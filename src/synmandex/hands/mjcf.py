"""MJCF descriptions, compiled by MuJoCo itself, read into a :class:`~synmandex.hands.tree.KinematicTree`.

MuJoCo compiles the file, so its defaults, ``childclass`` and angle conventions are honoured
exactly. :func:`parse_mjcf` reads the subtree below a root body (bodies become links,
hinge/slide joints revolute/prismatic joints), :func:`compile_mjcf` compiles a file after
:func:`check_mjcf_paths` has refused files that lie outside its folder. The tree records are
in :mod:`synmandex.hands.tree`, URDF in :mod:`synmandex.hands.urdf`;
:mod:`synmandex.hands.description` re-exports the public names of all three.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from synmandex.errors import AssetNotFoundError, DescriptionError
from synmandex.hands.paths import _confined
from synmandex.hands.tree import Inertial, JointSpec, JointType, KinematicTree, LinkSpec, _topological, make_T


def parse_mjcf(
    path: str | Path, root_body: str, drop_root_joints: bool = False, root_dir: Path | None = None
) -> KinematicTree:
    """Read the subtree below body ``root_body`` of an MJCF file compiled by MuJoCo.

    ``drop_root_joints`` cuts a hand off an arm (or wrist) whose last joints move the root
    body itself: those joints are left out and the root body's frame becomes the wrist frame;
    otherwise a root body with joints is an error. The files the MJCF uses must lie inside
    ``root_dir`` (default: its folder; :func:`check_mjcf_paths`).

    Bodies become links, hinge/slide joints become revolute/prismatic joints; a body with
    several joints gets one intermediate link per extra joint (``<body>__<joint>``); a body
    without joints hangs on a fixed joint. Free and ball joints are rejected.

    Raises:
        AssetNotFoundError: the file does not exist.
        DescriptionError: a file it names lies outside its folder, MuJoCo cannot compile it,
            ``root_body`` is missing, or it has unsupported joints.
    """
    import mujoco

    p = Path(path)
    m, names = compile_mjcf(p, root_body, root_dir)
    rid = names.index(root_body)
    keep = {rid}
    for b in range(rid + 1, m.nbody):  # MuJoCo orders bodies parents first
        if int(m.body_parentid[b]) in keep:
            keep.add(b)
    _check_mjcf_finite(m, names, sorted(keep), p)
    links: dict[str, LinkSpec] = {}
    joints: list[JointSpec] = []
    link_of_body: dict[int, str] = {}
    for b in sorted(keep):
        bname = names[b] or f"body{b}"
        quat = m.body_quat[b]
        T_parent_body = make_T(_quat_wxyz_to_matrix(quat), m.body_pos[b])
        jids = [j for j in range(m.njnt) if int(m.jnt_bodyid[j]) == b]
        inertial = Inertial(
            float(m.body_mass[b]),
            (float(m.body_ipos[b][0]), float(m.body_ipos[b][1]), float(m.body_ipos[b][2])),
            _inertia_rows(_quat_wxyz_to_matrix(m.body_iquat[b]), m.body_inertia[b]),
        )
        if b == rid:
            links[bname] = LinkSpec(bname, inertial)
            link_of_body[b] = bname
            if jids and not drop_root_joints:
                jn = ", ".join(m.joint(j).name for j in jids)
                raise DescriptionError(
                    f"{p}: root body {root_body!r} carries joint(s) {jn}; choose a root body without "
                    "joints or set drop_root_joints to leave them out"
                )
            continue
        parent = link_of_body[int(m.body_parentid[b])]
        if not jids:
            joints.append(
                JointSpec(f"{bname}__fixed", "fixed", parent, bname, T_parent_body, (0, 0, 0), 0, 0)
            )
        for k, j in enumerate(jids):
            jt = int(m.jnt_type[j])
            if jt not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise DescriptionError(f"{p}: joint {m.joint(j).name!r} is free or ball; only hinge/slide")
            jtype: JointType = "revolute" if jt == int(mujoco.mjtJoint.mjJNT_HINGE) else "prismatic"
            child = bname if k == len(jids) - 1 else f"{bname}__{m.joint(j).name}"
            pos = np.asarray(m.jnt_pos[j], dtype=np.float64)
            T_origin = (T_parent_body if k == 0 else np.eye(4)) @ make_T(np.eye(3), pos)
            lo, hi = (
                (float(m.jnt_range[j][0]), float(m.jnt_range[j][1]))
                if m.jnt_limited[j]
                else (-math.pi, math.pi)
            )
            ax = m.jnt_axis[j]
            joints.append(
                JointSpec(
                    m.joint(j).name,
                    jtype,
                    parent,
                    child,
                    T_origin,
                    (float(ax[0]), float(ax[1]), float(ax[2])),
                    lo,
                    hi,
                    0.0,
                    make_T(np.eye(3), -pos),
                )
            )
            if child != bname:
                links[child] = LinkSpec(child)
            parent = child
        links[bname] = LinkSpec(bname, inertial)
        link_of_body[b] = bname
    return _topological(p.stem, links, joints, str(p))


def _check_mjcf_finite(m: Any, names: list[str], bodies: list[int], path: Path) -> None:
    """Raise :class:`DescriptionError` naming the first body or joint of ``bodies`` whose
    frame, axis, limits or inertia MuJoCo compiled to a non-finite number (it accepts
    ``pos="nan"``)."""
    for b in bodies:
        fields = {"pos": m.body_pos[b], "quat": m.body_quat[b], "mass": m.body_mass[b],
                  "inertia": m.body_inertia[b], "ipos": m.body_ipos[b]}  # fmt: skip
        for key, v in fields.items():
            if not np.isfinite(v).all():
                raise DescriptionError(
                    f"{path}: body {names[b]!r} has a non-finite {key} {np.asarray(v).tolist()}"
                )
    for j in range(m.njnt):
        if int(m.jnt_bodyid[j]) not in bodies:
            continue
        for key, v in {"pos": m.jnt_pos[j], "axis": m.jnt_axis[j], "range": m.jnt_range[j]}.items():
            if not np.isfinite(v).all():
                raise DescriptionError(
                    f"{path}: joint {m.joint(j).name!r} has a non-finite {key} {np.asarray(v).tolist()}"
                )


def compile_mjcf(path: str | Path, root_body: str, root_dir: Path | None = None) -> tuple[Any, list[str]]:
    """Compile an MJCF file with MuJoCo and check that ``root_body`` exists; the files it
    uses must lie inside ``root_dir`` (default: its folder).

    Returns:
        The ``MjModel`` and its body names.

    Raises:
        AssetNotFoundError: the file does not exist.
        DescriptionError: a file it names lies outside its folder (:func:`check_mjcf_paths`),
            MuJoCo cannot compile it, or ``root_body`` is missing.
    """
    import mujoco

    p = Path(path)
    if not p.is_file():
        raise AssetNotFoundError(f"MJCF file not found: {p}")
    check_mjcf_paths(p, root_dir)
    try:
        m = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        raise DescriptionError(f"{p}: MuJoCo cannot compile it: {exc}") from exc
    names = [m.body(i).name for i in range(m.nbody)]
    if root_body not in names:
        raise DescriptionError(f"{p}: no body {root_body!r}; bodies: {', '.join(n for n in names if n)}")
    return m, names


#: ``<compiler>`` attributes naming folders, and the asset elements each applies to.
_MJCF_DIRS = {"meshdir": ("mesh", "skin"), "texturedir": ("texture", "hfield")}


def check_mjcf_paths(path: Path, root_dir: Path | None = None) -> None:
    """Refuse an MJCF file whose ``<include>`` files, ``<compiler>`` folders or asset files
    (``file`` attributes of mesh, texture, hfield, skin, model, ...) lie outside ``root_dir``
    (default: its folder; relative paths are MuJoCo's, against the file's folder),
    as URDF mesh paths are refused (:func:`~synmandex.hands.urdf.resolve_mesh_path`).
    Included files are checked the same way; paths are checked before MuJoCo opens anything,
    so the message does not depend on whether a file exists there.

    Raises:
        DescriptionError: an escaping path (named), or XML that is not well formed.
    """
    base_dir = path.parent
    root = base_dir if root_dir is None else root_dir
    todo, seen = [path.resolve()], set()
    dirs: dict[str, Path] = {}
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        try:
            tree = ET.fromstring(f.read_bytes())
        except ET.ParseError as exc:
            raise DescriptionError(f"{f}: not well-formed XML: {exc}") from exc
        for comp in tree.iter("compiler"):
            for attr in ("assetdir", *_MJCF_DIRS):
                value = comp.get(attr)
                if value is not None:
                    dirs[attr] = _confined(value, base_dir, root, str(f), f"<compiler {attr}>")
        for el in tree.iter():
            name = el.get("file")
            if name is None:
                continue
            where = f"{f} <{el.tag}>"
            if el.tag == "include":
                target = _confined(name, base_dir, root, where, "include file")
                if target.is_file():
                    todo.append(target)
                continue
            base = dirs.get("assetdir", base_dir)
            for attr, tags in _MJCF_DIRS.items():
                if el.tag in tags and attr in dirs:
                    base = dirs[attr]
            _confined(name, base, root, where, "file")


def _quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(v) for v in np.asarray(q) / np.linalg.norm(q))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _inertia_rows(
    R: np.ndarray, diag: np.ndarray
) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
    I_link = R @ np.diag(np.asarray(diag, dtype=np.float64)) @ R.T
    r = [tuple(float(v) for v in row) for row in I_link]
    return (r[0], r[1], r[2])  # type: ignore[return-value]
