"""URDF descriptions: parse them into a :class:`~synmandex.hands.tree.KinematicTree`, write our own.

Only the standard library and numpy are used (``xml.etree``). :func:`parse_urdf` reads links
(inertials, visual and collision meshes, whose paths :func:`resolve_mesh_path` confines to the
description's folder), joints (revolute, continuous, prismatic, fixed) and orders them into a
tree; :func:`write_urdf` writes a tree's kinematics and inertials back as URDF (no meshes),
and :func:`vendor_kinematics` takes a hand out of a vendor URDF for it (``synmandex hands
export-kinematics``). The tree records are in :mod:`synmandex.hands.tree`, MJCF in
:mod:`synmandex.hands.mjcf`; :mod:`synmandex.hands.description` re-exports the public names
of all three.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from synmandex.errors import AssetNotFoundError, DescriptionError
from synmandex.hands.paths import _confined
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

# ---------------------------------------------------------------------------------------
# reading URDF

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
