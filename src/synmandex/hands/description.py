"""Kinematic descriptions: parse URDF and MJCF into one typed tree, write our own URDF.

A :class:`KinematicTree` is a list of links in topological order (every parent before its
children) and one joint per non-root link. Each joint maps its parent link's frame to the
child link's frame as::

    T_parent_child(q) = T_parent_origin @ M(axis, q) @ T_origin_child

where ``M`` is a rotation about ``axis`` by ``q`` (revolute), a translation along ``axis`` by
``q`` (prismatic) or the identity (fixed). URDF joints have ``T_origin_child = I``; MJCF
joints whose ``pos`` is not the body origin get ``T_origin_child = Trans(-pos)``.

Only the standard library and numpy are used for URDF (``xml.etree``); MJCF is compiled by
MuJoCo itself, so its defaults, ``childclass`` and angle conventions are honoured exactly.
The tree's records and frame helpers live in :mod:`synmandex.hands.tree` and are re-exported
here.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from synmandex.errors import AssetNotFoundError, DescriptionError
from synmandex.hands.tree import (
    Inertial,
    JointSpec,
    JointType,
    KinematicTree,
    LinkSpec,
    MeshRef,
    _topological,
    make_T,
    matrix_to_rpy,
    rpy_to_matrix,
)

__all__ = [
    "Inertial",
    "JointSpec",
    "JointType",
    "KinematicTree",
    "LinkSpec",
    "MeshRef",
    "check_mjcf_paths",
    "compile_mjcf",
    "make_T",
    "matrix_to_rpy",
    "parse_mjcf",
    "parse_urdf",
    "resolve_mesh_path",
    "rpy_to_matrix",
    "vendor_kinematics",
    "write_urdf",
]

_URDF_TYPES: dict[str, JointType] = {
    "revolute": "revolute",
    "continuous": "revolute",
    "prismatic": "prismatic",
    "fixed": "fixed",
}


def _floats(text: str | None, n: int, where: str, default: tuple[float, ...]) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError as exc:
        raise DescriptionError(f"{where}: expected {n} numbers, got {text!r}") from exc
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise DescriptionError(f"{where}: expected {n} finite numbers, got {text!r}")
    return vals


def _origin(elem: ET.Element | None, where: str) -> np.ndarray:
    if elem is None:
        return np.eye(4)
    xyz = _floats(elem.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0))
    rpy = _floats(elem.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0))
    return make_T(rpy_to_matrix(rpy), xyz)


# ---------------------------------------------------------------------------------------
# URDF


def resolve_mesh_path(filename: str, base_dir: Path, where: str, check_exists: bool = True) -> Path:
    """Resolve a URDF mesh ``filename`` against ``base_dir``, refusing paths that escape it.

    ``package://`` prefixes are stripped (the first path component names the package, which
    is taken to be ``base_dir``); absolute paths and ``..`` that leave ``base_dir`` raise
    :class:`DescriptionError`; a missing file raises :class:`AssetNotFoundError`.
    """
    name = filename
    if name.startswith("package://"):
        parts = name[len("package://") :].split("/", 1)
        name = parts[1] if len(parts) == 2 else parts[0]
    elif name.startswith("file://"):
        name = name[len("file://") :]
    path = _confined(name, base_dir, base_dir, where, "mesh path", shown=filename)
    if check_exists and not path.is_file():
        raise AssetNotFoundError(f"{where}: mesh file not found: {path} (from {filename!r})")
    return path


def _confined(name: str, base: Path, root: Path, where: str, what: str, shown: str | None = None) -> Path:
    """``base / name`` resolved, refused (:class:`DescriptionError`) when absolute or outside
    ``root``. The check looks at the path only, so the message is the same whether or not a
    file exists there."""
    root_r = root.resolve()
    path = (base / name).resolve()
    if Path(name).is_absolute() or not path.is_relative_to(root_r):
        raise DescriptionError(
            f"{where}: {what} {shown if shown is not None else name!r} escapes the description's folder "
            f"{root_r}; the files a description uses must lie inside it"
        )
    return path


def _parse_meshes(
    link_el: ET.Element, tag: str, base_dir: Path | None, lname: str, check_meshes: bool
) -> tuple[MeshRef, ...]:
    out: list[MeshRef] = []
    for el in link_el.findall(tag):
        geom = el.find("geometry")
        mesh = geom.find("mesh") if geom is not None else None
        if mesh is None or base_dir is None:
            continue
        filename = mesh.get("filename")
        if not filename:
            raise DescriptionError(f"link {lname!r}: <mesh> without a filename")
        where = f"link {lname!r} {tag}"
        path = resolve_mesh_path(filename, base_dir, where, check_exists=check_meshes)
        s = mesh.get("scale")
        scale = _floats(s, 3, f"{where} mesh scale", (1.0, 1.0, 1.0))
        out.append(MeshRef(path, _origin(el.find("origin"), where), (scale[0], scale[1], scale[2])))
    return tuple(out)


def _parse_inertial(link_el: ET.Element, lname: str) -> Inertial | None:
    el = link_el.find("inertial")
    if el is None:
        return None
    where = f"link {lname!r} inertial"
    T = _origin(el.find("origin"), where)
    mass_el = el.find("mass")
    mass = float(
        _floats(mass_el.get("value") if mass_el is not None else None, 1, f"{where} mass", (0.0,))[0]
    )
    I_el = el.find("inertia")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    vals = {n: float(_floats(I_el.get(n) if I_el is not None else None, 1, where, (0.0,))[0]) for n in names}
    I_origin = np.array(
        [
            [vals["ixx"], vals["ixy"], vals["ixz"]],
            [vals["ixy"], vals["iyy"], vals["iyz"]],
            [vals["ixz"], vals["iyz"], vals["izz"]],
        ]
    )
    R = T[:3, :3]
    I_link = R @ I_origin @ R.T  # inertia about the com, axes of the link frame
    rows = tuple(tuple(float(v) for v in row) for row in I_link)
    com = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
    return Inertial(mass, com, (rows[0], rows[1], rows[2]))  # type: ignore[arg-type]


def _parse_joint(el: ET.Element, links: dict[str, LinkSpec], where: str) -> JointSpec:
    jname = el.get("name")
    if not jname:
        raise DescriptionError(f"{where}: a <joint> has no name")
    jt = el.get("type", "")
    if jt not in _URDF_TYPES:
        raise DescriptionError(
            f"{where}: joint {jname!r} has type {jt!r}; supported: {', '.join(sorted(_URDF_TYPES))}"
        )
    p_el, c_el = el.find("parent"), el.find("child")
    parent = p_el.get("link") if p_el is not None else None
    child = c_el.get("link") if c_el is not None else None
    if parent is None or parent not in links:
        raise DescriptionError(
            f"{where}: joint {jname!r} names parent link {parent!r}, which is not a <link>"
        )
    if child is None or child not in links:
        raise DescriptionError(f"{where}: joint {jname!r} names child link {child!r}, which is not a <link>")
    jtype = _URDF_TYPES[jt]
    axis_el = el.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, f"joint {jname!r} axis", (1, 0, 0))
    n = math.sqrt(sum(a * a for a in axis))
    if jtype != "fixed":
        if n < 1e-9:
            raise DescriptionError(f"{where}: joint {jname!r} has a zero axis")
        axis = tuple(a / n for a in axis)
    lim = el.find("limit")
    if jt == "continuous":
        lower, upper = -math.pi, math.pi
    elif jtype == "fixed":
        lower = upper = 0.0
    else:
        if lim is None:
            raise DescriptionError(f"{where}: {jt} joint {jname!r} has no <limit>")
        lower = _floats(lim.get("lower"), 1, f"{jname} lower", (0.0,))[0]
        upper = _floats(lim.get("upper"), 1, f"{jname} upper", (0.0,))[0]
        if lower > upper:
            raise DescriptionError(f"{where}: joint {jname!r} has lower {lower} > upper {upper}")
    effort = _floats(lim.get("effort") if lim is not None else None, 1, f"{jname} effort", (0.0,))[0]
    return JointSpec(
        jname,
        jtype,
        parent,
        child,
        _origin(el.find("origin"), f"joint {jname!r}"),
        (float(axis[0]), float(axis[1]), float(axis[2])),
        float(lower),
        float(upper),
        float(effort),
    )


def parse_urdf(
    source: str | Path, *, text: str | None = None, mesh_dir: Path | None = None, check_meshes: bool = True
) -> KinematicTree:
    """Parse a URDF file (or ``text``) into a :class:`KinematicTree`.

    Args:
        source: path of the URDF file; with ``text`` given, only a name used in messages.
        text: the URDF XML itself (meshes are then ignored unless ``mesh_dir`` is given).
        mesh_dir: folder that mesh filenames are relative to (default: the file's folder).
        check_meshes: raise :class:`AssetNotFoundError` for mesh files that do not exist.

    Raises:
        AssetNotFoundError: the file or one of its meshes does not exist.
        DescriptionError: malformed XML, missing names, unknown joint types, a joint whose
            parent or child is not a link, a link with two parents, a cycle, several roots,
            or a mesh path that escapes the description's folder.
    """
    where = str(source)
    if text is None:
        path = Path(source)
        if not path.is_file():
            raise AssetNotFoundError(f"URDF file not found: {path}")
        data: str | bytes = path.read_bytes()  # the XML declaration names the encoding
        base_dir: Path | None = mesh_dir if mesh_dir is not None else path.parent
    else:
        data = text
        base_dir = mesh_dir
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise DescriptionError(f"{where}: not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise DescriptionError(f"{where}: expected a <robot> root element, got <{root.tag}>")
    links: dict[str, LinkSpec] = {}
    for el in root.findall("link"):
        lname = el.get("name")
        if not lname:
            raise DescriptionError(f"{where}: a <link> has no name")
        if lname in links:
            raise DescriptionError(f"{where}: link {lname!r} is defined twice")
        links[lname] = LinkSpec(
            lname,
            _parse_inertial(el, lname),
            _parse_meshes(el, "visual", base_dir, lname, check_meshes),
            _parse_meshes(el, "collision", base_dir, lname, check_meshes),
        )
    if not links:
        raise DescriptionError(f"{where}: no <link> elements")
    joints: dict[str, JointSpec] = {}
    for el in root.findall("joint"):
        j = _parse_joint(el, links, where)
        if j.child in {k.child for k in joints.values()}:
            raise DescriptionError(f"{where}: link {j.child!r} is the child of two joints")
        if j.name in joints:
            raise DescriptionError(f"{where}: joint {j.name!r} is defined twice")
        joints[j.name] = j
    return _topological(Path(where).stem, links, list(joints.values()), where)


# ---------------------------------------------------------------------------------------
# MJCF (through MuJoCo's compiler)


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
    as URDF mesh paths are refused (:func:`resolve_mesh_path`). Included files are checked
    the same way; paths are checked before MuJoCo opens anything, so the message does not
    depend on whether a file exists there.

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


# ---------------------------------------------------------------------------------------
# writing our own URDF (kinematics and inertials, no meshes)


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def write_urdf(tree: KinematicTree, comment: str = "") -> str:
    """Serialise ``tree`` as URDF text: joints, limits, inertials; meshes are left out.

    Only URDF-style joints (``T_origin_child = I``) can be written.
    """
    lines = ['<?xml version="1.0" encoding="utf-8"?>']
    if comment:
        lines.append(f"<!-- {comment} -->")
    lines.append(f'<robot name="{tree.name}">')
    for link in tree.links:
        if link.inertial is None:
            lines.append(f'  <link name="{link.name}"/>')
            continue
        ine = link.inertial
        Im = ine.inertia
        lines += [
            f'  <link name="{link.name}">',
            "    <inertial>",
            f'      <origin xyz="{" ".join(_fmt(c) for c in ine.com)}" rpy="0 0 0"/>',
            f'      <mass value="{_fmt(ine.mass)}"/>',
            f'      <inertia ixx="{_fmt(Im[0][0])}" ixy="{_fmt(Im[0][1])}" ixz="{_fmt(Im[0][2])}"'
            f' iyy="{_fmt(Im[1][1])}" iyz="{_fmt(Im[1][2])}" izz="{_fmt(Im[2][2])}"/>',
            "    </inertial>",
            "  </link>",
        ]
    for j in tree.joints:
        if not np.allclose(j.T_origin_child, np.eye(4)):
            raise DescriptionError(f"joint {j.name!r} has a child offset and cannot be written as URDF")
        xyz = " ".join(_fmt(v) for v in j.T_parent_origin[:3, 3])
        rpy = " ".join(_fmt(v) for v in matrix_to_rpy(j.T_parent_origin[:3, :3]))
        lines += [
            f'  <joint name="{j.name}" type="{j.type}">',
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>',
            f'    <parent link="{j.parent}"/>',
            f'    <child link="{j.child}"/>',
        ]
        if j.type != "fixed":
            lines += [
                f'    <axis xyz="{" ".join(_fmt(a) for a in j.axis)}"/>',
                f'    <limit lower="{_fmt(j.lower)}" upper="{_fmt(j.upper)}"'
                f' effort="{_fmt(j.effort)}" velocity="10"/>',
            ]
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def vendor_kinematics(
    vendor_urdf: str | Path, root: str, limits_from: str | Path | None = None
) -> tuple[KinematicTree, dict[str, tuple[tuple[float, float], tuple[float, float]]]]:
    """The hand below link ``root`` of a vendor URDF, optionally with another file's limits.

    Returns the tree (meshes dropped) and, for every joint whose limits were replaced,
    ``(old, new)``. Joints missing from ``limits_from`` keep their own limits.
    """
    tree = parse_urdf(vendor_urdf, check_meshes=False).subtree(root)
    tree = dataclasses.replace(tree, links=tuple(LinkSpec(lk.name, lk.inertial) for lk in tree.links))
    changed: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {}
    if limits_from is not None:
        other = {j.name: j for j in parse_urdf(limits_from, check_meshes=False).joints}
        new: dict[str, tuple[float, float]] = {}
        for j in tree.movable_joints:
            if j.name in other and (other[j.name].lower, other[j.name].upper) != (j.lower, j.upper):
                new[j.name] = (other[j.name].lower, other[j.name].upper)
                changed[j.name] = ((j.lower, j.upper), new[j.name])
        tree = tree.with_limits(new)
    return tree, changed
