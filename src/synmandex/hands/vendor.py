"""Vendor descriptions: group their meshes per rigid body, load them, compare a hand to them.

Vendor meshes never ship with synmandex; a user points at the vendor URDF. Its links are
grouped into rigid *bodies* by collapsing fixed joints (a body is the root or a link moved by
a joint; fixed children join their parent's body). Meshes smaller than
:data:`MARKER_SIZE` (bounding-box diagonal) are frame markers (XHand's ``*_tip`` and
``*_ee_link`` boxes) and are left out of fitting and comparison.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from synmandex.errors import DescriptionError
from synmandex.hands.fitting import (
    CapsuleSpec,
    FitConfig,
    FitStats,
    build_mesh_sdf,
    fit_link_capsules,
    fit_statistics,
    load_link_mesh,
    mesh_surface_samples,
    union_surface_points,
)
from synmandex.hands.kinematics import build_kinematic_buffers, forward_kinematics
from synmandex.hands.mjcf import parse_mjcf
from synmandex.hands.model import HandModel
from synmandex.hands.tree import KinematicTree
from synmandex.hands.urdf import parse_urdf

MARKER_SIZE = 0.010  # m


def body_of(tree: KinematicTree) -> dict[str, str]:
    """Map every link to its rigid body (nearest ancestor-or-self not on a fixed joint)."""
    out = {tree.root: tree.root}
    for j in tree.joints:  # topological order
        out[j.child] = out[j.parent] if j.type == "fixed" else j.child
    return out


def zero_pose_transforms(tree: KinematicTree) -> dict[str, np.ndarray]:
    """``T_root_link`` (4, 4) of every link at q = 0."""
    T = {tree.root: np.eye(4)}
    for j in tree.joints:
        T[j.child] = T[j.parent] @ j.T_parent_origin @ j.T_origin_child
    return T


def body_meshes(tree: KinematicTree) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Collision meshes merged per rigid body, in the body's frame; markers left out."""
    bodies = body_of(tree)
    T0 = zero_pose_transforms(tree)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for link in tree.links:
        mesh = load_link_mesh(link)
        if mesh is None:
            continue
        v, f = mesh
        if float(np.linalg.norm(v.max(0) - v.min(0))) < MARKER_SIZE:
            continue
        body = bodies[link.name]
        T_body_link = np.linalg.inv(T0[body]) @ T0[link.name]
        parts.setdefault(body, []).append((v @ T_body_link[:3, :3].T + T_body_link[:3, 3], f))
    out = {}
    for body, meshes in parts.items():
        verts, faces, n = [], [], 0
        for v, f in meshes:
            verts.append(v)
            faces.append(f + n)
            n += len(v)
        out[body] = (np.concatenate(verts), np.concatenate(faces))
    return out


def load_vendor_tree(vendor_urdf: str | Path, root: str) -> KinematicTree:
    """The vendor URDF's subtree below ``root`` with its meshes (which must exist)."""
    tree = parse_urdf(vendor_urdf, check_meshes=True)
    if root not in tree.link_names:
        raise DescriptionError(
            f"{vendor_urdf}: has no link {root!r} (the hand's root); links: {', '.join(tree.link_names)}"
        )
    return tree.subtree(root)


@dataclasses.dataclass(frozen=True)
class LinkComparison:
    """Per-link figures of :func:`compare_to_vendor` (coverage only for collision bodies)."""

    fk_max_err_mm: float | None
    coverage_frac_within_2mm: float | None
    protrusion_p95_mm: float | None
    protrusion_max_mm: float | None


@dataclasses.dataclass(frozen=True)
class VendorComparison:
    """The figures ``synmandex hands compare`` prints."""

    hand: str
    vendor: str
    samples: int
    fk_max_err_mm: float
    fk_mean_err_mm: float
    coverage_frac_within_2mm: float
    protrusion_p95_mm: float
    joint_sign_flips: list[str]
    links: dict[str, LinkComparison]

    def to_json_dict(self) -> dict[str, object]:
        """JSON layout: the documented keys plus ``per_link``."""
        d = dataclasses.asdict(self)
        d["per_link"] = d.pop("links")
        return d


def _vec(t: torch.Tensor) -> tuple[float, float, float]:
    return (float(t[0]), float(t[1]), float(t[2]))


def _joint_map(model: HandModel, vendor: KinematicTree) -> tuple[list[str], list[float]]:
    """Vendor joint order and, per vendor joint, the sign mapping our q onto it (0: unused)."""
    ours = {j.name: j for j in model.tree.movable_joints}
    vend = vendor.movable_joints
    missing = sorted(set(ours) - {j.name for j in vend})
    if missing:
        raise DescriptionError(f"{model.name}: vendor description lacks joint(s) {missing}")
    signs = []
    for j in vend:
        if j.name not in ours:
            signs.append(0.0)
            continue
        o = ours[j.name]
        a_ours = o.T_parent_origin[:3, :3] @ np.asarray(o.axis)
        a_vend = j.T_parent_origin[:3, :3] @ np.asarray(j.axis)
        signs.append(-1.0 if float(a_ours @ a_vend) < -0.5 else 1.0)
    return [j.name for j in vend], signs


def compare_to_vendor(
    model: HandModel, vendor_urdf: str | Path, samples: int = 1000, seed: int = 0
) -> VendorComparison:
    """Compare ``model`` to a vendor URDF (or MJCF, ``.xml``): FK at every shared link,
    coverage and protrusion.

    Steps:
        1. draw ``samples`` configurations uniformly within the model's limits (seeded);
        2. map them onto the vendor's joints by name; a vendor joint whose axis is the
           negative of ours (in the parent frame) gets ``-q`` and is listed in
           ``joint_sign_flips``; vendor-only joints stay at 0;
        3. FK error: distance of every shared link origin (fingertip frames included)
           between the model and the vendor, in the root frame;
        4. per collision body: vendor mesh surface points within 2 mm of (or inside) the
           model's capsules, and the 95th percentile of how far the capsules' outer surface
           lies outside the vendor mesh.
    """
    if Path(vendor_urdf).suffix.lower() == ".xml":  # MJCF: meshes as MuJoCo compiles them
        root_dir = trusted_root(model, vendor_urdf)
        vendor = parse_mjcf(vendor_urdf, model.tree.root, model.spec.drop_root_joints, root_dir)
        meshes = mjcf_body_meshes(vendor_urdf, model.tree.root, root_dir)
    else:
        vendor = load_vendor_tree(vendor_urdf, model.tree.root)
        meshes = body_meshes(vendor)
    v_names, signs = _joint_map(model, vendor)
    gen = torch.Generator().manual_seed(seed)
    q = model.sample_q(samples, gen)  # (S, J)
    col = {n: i for i, n in enumerate(model.joint_names)}
    qv = torch.zeros(samples, len(v_names), dtype=torch.float64)
    for k, (n, s) in enumerate(zip(v_names, signs, strict=True)):
        if s != 0.0:
            qv[:, k] = s * q[:, col[n]]
    T_ours = model.forward_kinematics(q).T_world_link  # (S, L, 4, 4)
    T_vend = forward_kinematics(qv, build_kinematic_buffers(vendor, v_names))  # (S, Lv, 4, 4)
    shared = [n for n in model.link_names if n in vendor.link_names]
    io = torch.tensor([model.link_names.index(n) for n in shared])
    iv = torch.tensor([vendor.link_names.index(n) for n in shared])
    err = torch.linalg.norm(T_ours[:, io, :3, 3] - T_vend[:, iv, :3, 3], dim=-1) * 1e3  # (S, Ls) mm
    per_link_fk = dict(zip(shared, err.max(0).values.tolist(), strict=True))

    geom = model.capsule_geometry()
    links: dict[str, LinkComparison] = {}
    covered, total, prot_all = 0, 0, []
    for k_body, body in enumerate(model.collision_links):
        if body not in meshes:
            continue
        rng = np.random.default_rng([seed, k_body])  # a link's figures do not depend on the others
        v, f = meshes[body]
        sel = (geom.link == model.link_names.index(body)).nonzero().flatten().numpy()
        caps = [CapsuleSpec(body, _vec(geom.a[k]), _vec(geom.b[k]), float(geom.radius[k])) for k in sel]
        pts = mesh_surface_samples(v, f, 2000, rng)
        sdf = build_mesh_sdf(v, f, spacing=0.01)  # coarse grid; fit_statistics uses exact distances
        st = fit_statistics(pts, sdf, caps, rng, samples_per_capsule=2000)
        covered += round(st.coverage_frac_within_2mm * len(pts))
        total += len(pts)
        a = np.array([c.a for c in caps])
        b = np.array([c.b for c in caps])
        r = np.array([c.radius for c in caps])
        surf, _, _ = union_surface_points(a, b, r, 600, np.random.default_rng([seed + 1, k_body]))
        prot_all.append(np.clip(sdf.exact(surf), 0, None) * 1e3)
        links[body] = LinkComparison(
            per_link_fk.get(body), st.coverage_frac_within_2mm, st.protrusion_p95_mm, st.protrusion_max_mm
        )
    for n in shared:
        if n not in links:
            links[n] = LinkComparison(per_link_fk[n], None, None, None)
    prot = np.concatenate(prot_all) if prot_all else np.zeros(1)
    return VendorComparison(
        hand=model.name,
        vendor=str(vendor_urdf),
        samples=samples,
        fk_max_err_mm=float(err.max()),
        fk_mean_err_mm=float(err.mean()),
        coverage_frac_within_2mm=covered / max(total, 1),
        protrusion_p95_mm=float(np.percentile(prot, 95)),
        joint_sign_flips=[n for n, s in zip(v_names, signs, strict=True) if s < 0],
        links=links,
    )


def fit_vendor_primitives(
    vendor_urdf: str | Path,
    root: str | None = None,
    config: FitConfig | None = None,
    bodies: list[str] | None = None,
) -> dict[str, tuple[list[CapsuleSpec], FitStats]]:
    """Fit capsules to every rigid body of a vendor URDF (below ``root``), markers skipped,
    or only to ``bodies``.

    Raises:
        DescriptionError: ``root`` or a name in ``bodies`` is not there.
    """
    tree = parse_urdf(vendor_urdf, check_meshes=True)
    if root is not None:
        if root not in tree.link_names:
            raise DescriptionError(f"{vendor_urdf}: no link {root!r}; links: {', '.join(tree.link_names)}")
        tree = tree.subtree(root)
    cfg = config or FitConfig()
    meshes = body_meshes(tree)
    unknown = sorted(set(bodies or ()) - set(meshes))
    if unknown:
        raise DescriptionError(
            f"{vendor_urdf}: no collision body {unknown}; bodies with meshes: {', '.join(meshes)}"
        )
    return {
        body: fit_link_capsules(body, v, f, cfg)
        for body, (v, f) in meshes.items()
        if bodies is None or body in bodies
    }


def trusted_root(model: HandModel, description: str | Path) -> Path | None:
    """The folder a hand's own package:// MJCF may use files from (its package), when
    ``description`` is that file; ``None`` (the file's folder) for any other file."""
    same = Path(description).resolve() == Path(model.spec.description).resolve()
    return model.spec.description_root if same else None


def mjcf_body_meshes(
    mjcf: str | Path, root_body: str, root_dir: Path | None = None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Mesh geoms of every body below ``root_body`` of an MJCF file, merged per body.

    MuJoCo compiles the file (reading its meshes); each mesh geom's vertices are placed in
    its body's frame by the geom's pose. Bodies are named as :func:`parse_mjcf` names links.

    Returns:
        ``{body: (vertices (V, 3), faces (F, 3))}`` for bodies with mesh geoms.
    """
    import mujoco

    from synmandex.hands.mjcf import _quat_wxyz_to_matrix, compile_mjcf

    m, names = compile_mjcf(mjcf, root_body, root_dir)
    keep = {names.index(root_body)}
    for b in range(names.index(root_body) + 1, m.nbody):
        if int(m.body_parentid[b]) in keep:
            keep.add(b)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b not in keep or int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_MESH):
            continue
        k = int(m.geom_dataid[g])
        v = np.asarray(m.mesh_vert[m.mesh_vertadr[k] : m.mesh_vertadr[k] + m.mesh_vertnum[k]], np.float64)
        f = np.asarray(m.mesh_face[m.mesh_faceadr[k] : m.mesh_faceadr[k] + m.mesh_facenum[k]], np.int64)
        R = _quat_wxyz_to_matrix(np.asarray(m.geom_quat[g]))
        v = v @ R.T + np.asarray(m.geom_pos[g])
        if float(np.linalg.norm(v.max(0) - v.min(0))) < MARKER_SIZE:
            continue
        parts.setdefault(names[b] or f"body{b}", []).append((v, f))
    out = {}
    for body, meshes in parts.items():
        verts, faces, n = [], [], 0
        for v, f in meshes:
            verts.append(v)
            faces.append(f + n)
            n += len(v)
        out[body] = (np.concatenate(verts), np.concatenate(faces))
    return out


def fit_mjcf_primitives(
    mjcf: str | Path, root_body: str, config: FitConfig | None = None
) -> dict[str, tuple[list[CapsuleSpec], FitStats]]:
    """Fit capsules to the mesh geoms of every body below ``root_body`` of an MJCF file."""
    cfg = config or FitConfig()
    return {
        body: fit_link_capsules(body, v, f, cfg) for body, (v, f) in mjcf_body_meshes(mjcf, root_body).items()
    }
