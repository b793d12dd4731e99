"""Vendor meshes on a hand model: posed for rendering, mesh-accurate penetration checks.

The capsule primitives are what the optimiser differentiates through; the vendor's own
meshes (never shipped, loaded from a vendor URDF the user points at) give the exact shape
for checks and pictures. :func:`load_vendor_meshes` reads them per rigid body (fixed children
merged into their parent, frame markers left out, see :mod:`synmandex.hands.vendor`) and
keeps every vertex plus area-uniform surface samples per link; :func:`mesh_penetration`
poses those points with the hand's FK and measures penetration against an object.

Mesh paths are resolved by the URDF parser: a path that escapes the URDF's folder raises
:class:`~synmandex.errors.DescriptionError`, a missing file
:class:`~synmandex.errors.AssetNotFoundError`, an unreadable one
:class:`~synmandex.errors.MeshError`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch

from synmandex.errors import DescriptionError, ShapeError
from synmandex.hands.fitting import mesh_surface_samples
from synmandex.hands.kinematics import points_on_links

if TYPE_CHECKING:
    from synmandex.hands.model import HandFK, HandModel

ObjectSDF = Callable[[torch.Tensor], torch.Tensor]  # world points (B, S, 3) -> signed distance (B, S)


@dataclasses.dataclass(frozen=True)
class VendorMeshes:
    """Vendor meshes of a hand's links, in the link frames.

    Attributes:
        source: the vendor URDF (or MJCF) they were read from.
        links: names of the hand links that carry a mesh (M of them).
        mesh_link: their link indices in the hand's ``link_names``.
        vertices, faces: per link, ``(V_m, 3)`` float64 (m) and ``(F_m, 3)`` int64.
        p_link: (S, 3) float64 points fixed to the links: every vertex, then the surface samples.
        link_index: (S,) long, the hand link index of each point.
    """

    source: Path
    links: tuple[str, ...]
    mesh_link: tuple[int, ...]
    vertices: tuple[np.ndarray, ...]
    faces: tuple[np.ndarray, ...]
    p_link: torch.Tensor
    link_index: torch.Tensor


class MeshPenetration(NamedTuple):
    """Mesh-accurate penetration depths (mm, >= 0) of a batch, (B,) each.

    ``hand_into_object_mm``: deepest vendor-mesh point inside the object;
    ``object_into_hand_mm``: deepest object point inside a vendor mesh (0 when no object
    points were given); ``max_mm``: the larger of the two.
    """

    hand_into_object_mm: torch.Tensor
    object_into_hand_mm: torch.Tensor
    max_mm: torch.Tensor


def load_vendor_meshes(
    model: HandModel, vendor_urdf: str | Path, samples_per_link: int = 2000, seed: int = 0
) -> VendorMeshes:
    """Read the vendor meshes of ``model``'s links from a vendor URDF (``.xml``: MJCF).

    Steps: parse the vendor file below the model's root link (mesh files must exist and lie
    inside the file's folder), check that it moves the model's joints, merge meshes per
    rigid body, and keep each body's vertices plus ``samples_per_link`` area-uniform
    surface samples (seeded).

    Raises:
        DescriptionError: the vendor file lacks the model's root link or joints, a mesh path
            escapes its folder, or a mesh body is not a link of the model.
        AssetNotFoundError: the vendor file or a mesh file is missing.
        MeshError: a mesh file cannot be read.
    """
    from synmandex.hands.mjcf import parse_mjcf
    from synmandex.hands.vendor import (
        _joint_map,
        body_meshes,
        load_vendor_tree,
        mjcf_body_meshes,
        trusted_root,
    )

    if not (isinstance(samples_per_link, int) and samples_per_link >= 0):
        raise ShapeError(f"samples_per_link must be an integer >= 0, got {samples_per_link!r}")
    path = Path(vendor_urdf)
    if path.suffix.lower() == ".xml":
        root_dir = trusted_root(model, path)
        vendor = parse_mjcf(path, model.tree.root, model.spec.drop_root_joints, root_dir)
        meshes = mjcf_body_meshes(path, model.tree.root, root_dir)
    else:
        vendor = load_vendor_tree(path, model.tree.root)
        meshes = body_meshes(vendor)
    _joint_map(model, vendor)  # raises when the vendor file does not move our joints
    unknown = sorted(set(meshes) - set(model.link_names))
    if unknown:
        raise DescriptionError(
            f"{path}: mesh bodies {unknown} are not links of {model.name}; "
            f"links: {', '.join(model.link_names)}"
        )
    if not meshes:
        raise DescriptionError(f"{path}: no meshes below {model.tree.root!r}")
    rng = np.random.default_rng(seed)
    links = tuple(n for n in model.link_names if n in meshes)
    pts, idx = [], []
    for name in links:
        v, f = meshes[name]
        p = np.concatenate([v, mesh_surface_samples(v, f, samples_per_link, rng)]) if samples_per_link else v
        pts.append(p)
        idx.append(np.full(len(p), model.link_names.index(name)))
    return VendorMeshes(
        source=path,
        links=links,
        mesh_link=tuple(model.link_names.index(n) for n in links),
        vertices=tuple(meshes[n][0] for n in links),
        faces=tuple(meshes[n][1] for n in links),
        p_link=torch.as_tensor(np.concatenate(pts), dtype=torch.float64),
        link_index=torch.as_tensor(np.concatenate(idx), dtype=torch.long),
    )


def vendor_mesh_points(meshes: VendorMeshes, fk: HandFK) -> torch.Tensor:
    """The vendor mesh points (vertices and samples) posed by ``fk``: (B, S, 3), differentiable."""
    T = fk.T_world_link  # (B, L, 4, 4)
    p = meshes.p_link.to(device=T.device, dtype=T.dtype)
    return points_on_links(T, meshes.link_index.to(T.device), p)  # (B, S, 3)


def posed_vendor_meshes(
    meshes: VendorMeshes, fk: HandFK, index: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Meshes of batch element ``index`` in ``fk``'s frame, for rendering: ``[(V, 3), (F, 3)]`` per link."""
    T = fk.T_world_link[index].detach().to("cpu", torch.float64).numpy()  # (L, 4, 4)
    out = []
    for li, v, f in zip(meshes.mesh_link, meshes.vertices, meshes.faces, strict=True):
        out.append((v @ T[li, :3, :3].T + T[li, :3, 3], f))
    return out


def exact_mesh_signed_distance(x: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed distance (P,) of points (P, 3) to a triangle mesh, negative inside, to rounding.

    The distance is libigl's exact point-to-triangle distance (AABB tree); the sign is
    libigl's fast winding number (> 0.5 inside), so open or slightly broken meshes work.
    (libigl's ``signed_distance`` with winding-number signs returns distances up to ~15 um
    off on the XHand meshes; this check needs the exact value.)
    """
    import igl

    x = np.ascontiguousarray(x, dtype=np.float64)
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    sq, _, _ = igl.point_mesh_squared_distance(x, v, f)
    inside = igl.fast_winding_number(v, f, x) > 0.5
    d: np.ndarray = np.sqrt(np.maximum(sq, 0.0)) * np.where(inside, -1.0, 1.0)
    return d


def mesh_penetration(
    meshes: VendorMeshes,
    fk: HandFK,
    object_sdf: ObjectSDF | Any,
    object_points: torch.Tensor | None = None,
) -> MeshPenetration:
    """Mesh-accurate penetration depths between the posed vendor meshes and an object.

    Args:
        meshes: from :func:`load_vendor_meshes`.
        fk: the hand's forward kinematics (B configurations), in the object's world frame.
        object_sdf: the object's signed distance (negative inside), either a callable on
            world points ``(B, S, 3) -> (B, S)`` (e.g. ``lambda p: grid.query(p).sdf``, or a
            plane) or a ``trimesh.Trimesh`` in the world frame (exact distance, libigl).
        object_points: optional (B, Q, 3) or (Q, 3) points on the object surface, tested
            against the vendor meshes (each moved into every link's frame, libigl
            winding-number signed distance).

    Steps: pose every vendor vertex and surface sample with ``fk``; the hand-into-object
    depth is ``max(0, -sdf)`` over them (the deepest point of a mesh below a plane is one of
    its vertices, so planes and boxes are measured exactly); the object-into-hand depth is
    ``max(0, -d_mesh)`` over the object points. Returns depths in mm.
    """
    x = vendor_mesh_points(meshes, fk)  # (B, S, 3)
    B = x.shape[0]
    if callable(object_sdf):
        sd = object_sdf(x)
        if not isinstance(sd, torch.Tensor) or sd.shape != x.shape[:2]:
            got = tuple(sd.shape) if isinstance(sd, torch.Tensor) else type(sd).__name__
            raise ShapeError(f"object_sdf must map (B, S, 3) points to (B, S) distances, got {got}")
    elif hasattr(object_sdf, "vertices") and hasattr(object_sdf, "faces"):
        flat = x.detach().reshape(-1, 3).to("cpu", torch.float64).numpy()
        v_obj, f_obj = np.asarray(object_sdf.vertices), np.asarray(object_sdf.faces)
        sd_np = exact_mesh_signed_distance(flat, v_obj, f_obj)
        sd = torch.as_tensor(sd_np, dtype=x.dtype, device=x.device).reshape(B, -1)
    else:
        raise ShapeError(
            "object_sdf must be a callable (B, S, 3) -> (B, S) or a trimesh.Trimesh, "
            f"got {type(object_sdf).__name__}"
        )
    hand_in = torch.relu(-sd).amax(dim=1) * 1e3  # (B,) mm
    obj_in = torch.zeros_like(hand_in)
    if object_points is not None:
        obj_in = _object_into_hand_mm(meshes, fk, object_points).to(hand_in)
    return MeshPenetration(hand_in, obj_in, torch.maximum(hand_in, obj_in))


def _object_into_hand_mm(meshes: VendorMeshes, fk: HandFK, object_points: torch.Tensor) -> torch.Tensor:
    """(B,) deepest object point inside any vendor mesh, mm (not differentiable)."""
    T = fk.T_world_link.detach().to("cpu", torch.float64)  # (B, L, 4, 4)
    B = T.shape[0]
    pts = object_points.detach().to("cpu", torch.float64)
    if pts.ndim == 2:
        pts = pts.expand(B, *pts.shape)
    if pts.ndim != 3 or pts.shape[0] != B or pts.shape[2] != 3:
        got = tuple(object_points.shape)
        raise ShapeError(f"object_points must have shape (Q, 3) or ({B}, Q, 3), got {got}")
    depth = torch.zeros(B, dtype=torch.float64)
    for li, v, f in zip(meshes.mesh_link, meshes.vertices, meshes.faces, strict=True):
        R, t = T[:, li, :3, :3], T[:, li, :3, 3]  # (B, 3, 3), (B, 3)
        p_link = torch.einsum("bji,bqj->bqi", R, pts - t[:, None])  # (B, Q, 3) in the link frame
        sd = exact_mesh_signed_distance(p_link.reshape(-1, 3).numpy(), v, f).reshape(B, -1)  # (B, Q)
        depth = torch.maximum(depth, torch.relu(-torch.as_tensor(sd)).amax(dim=1))
    return depth * 1e3
