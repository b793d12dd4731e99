"""Stable resting poses of a rigid object on a horizontal table.

Quasi-static model: the object can rest on a facet of its convex hull if the centre of mass
projects strictly inside that facet (by ``margin``). Each resting facet's probability is the
solid angle it subtends at the centre of mass over 4 pi, renormalised over the stable facets
(an object dropped in a uniformly random orientation lands on the facet below its centre of
mass; toppling between facets is not modelled).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

from synmandex.errors import MeshError


@dataclasses.dataclass(frozen=True)
class StablePose:
    """One resting pose.

    Attributes:
        T_table_object: (4, 4) pose of the object on the table (table top z = 0, z up), the
            centre of mass above the table origin.
        probability: share among the stable poses (they sum to 1 over all stable facets).
        normal_object: (3,) outward normal of the supporting facet in the object frame.
    """

    T_table_object: np.ndarray
    probability: float
    normal_object: np.ndarray


def _rotation_to(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (3, 3)."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:
        # antiparallel: rotate by pi about any axis orthogonal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.asarray(2.0 * np.outer(axis, axis) - np.eye(3), dtype=np.float64)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.asarray(np.eye(3) + K + K @ K / (1.0 + c), dtype=np.float64)


def _solid_angle(tri: np.ndarray) -> np.ndarray:
    """Solid angle of triangles seen from the origin, (T, 3, 3) -> (T,) (Van Oosterom-Strackee)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
    den += np.einsum("ij,ij->i", b, c) * la
    return np.asarray(2.0 * np.arctan2(num, den), dtype=np.float64)


def stable_poses(
    mesh: trimesh.Trimesh, com_object: np.ndarray, margin: float = 0.001, max_poses: int = 8
) -> list[StablePose]:
    """Resting poses sorted by decreasing probability (at most ``max_poses``).

    Args:
        mesh: the object (object frame).
        com_object: (3,) centre of mass.
        margin: the centre of mass must project at least this far inside the support facet.
        max_poses: keep the most probable poses.

    Raises:
        MeshError: if no facet can support the object (a sphere-like hull with margin too big);
            the message gives the largest margin any facet has.
    """
    com = np.asarray(com_object, dtype=np.float64)
    facets = _facets(mesh, com)
    candidates = [(prob, n, h) for prob, n, h, m in facets if m >= margin]
    if not candidates:
        best = max((m for *_, m in facets), default=float("-inf"))
        raise MeshError(
            f"no stable resting facet: the centre of mass must lie {margin * 1e3:.3g} mm inside one "
            f"(stable_margin_m={margin}), the best facet holds it {best * 1e3:.3g} mm inside"
        )
    candidates.sort(key=lambda c: -c[0])
    psum = sum(c[0] for c in candidates)
    out = []
    z = np.array([0.0, 0.0, -1.0])
    for prob, n, height in candidates[:max_poses]:
        R = _rotation_to(n, z)  # facet normal -> table down
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ com + np.array([0.0, 0.0, height])  # COM above the origin, facet at z = 0
        out.append(StablePose(T_table_object=T, probability=prob / psum, normal_object=n.copy()))
    return out


def support_margin(mesh: trimesh.Trimesh, com_object: np.ndarray) -> float:
    """The largest in-plane distance (m) of the centre of mass's foot inside any hull facet
    (negative when it projects outside every facet)."""
    facets = _facets(mesh, np.asarray(com_object, dtype=np.float64))
    return max((m for *_, m in facets), default=float("-inf"))


def _facets(mesh: trimesh.Trimesh, com: np.ndarray) -> list[tuple[float, np.ndarray, float, float]]:
    """Every facet of the convex hull as (solid-angle share, outward normal (3,), distance of
    the COM to its plane, in-plane margin of the COM's foot inside it)."""
    hull = mesh.convex_hull
    tri = hull.triangles - com  # (F, 3, 3)
    omega = _solid_angle(tri)  # (F,)
    # group coplanar hull triangles into facets
    groups: list[np.ndarray] = [np.asarray(f) for f in hull.facets]
    in_facet = np.zeros(len(hull.faces), dtype=bool)
    for g in groups:
        in_facet[g] = True
    out: list[tuple[float, np.ndarray, float, float]] = []
    total = float(omega.sum())
    # single triangles, vectorised: in-plane distance of the COM's foot to each edge
    single = np.flatnonzero(~in_facet)  # (S,)
    if len(single):
        n = hull.face_normals[single]  # (S, 3)
        tri_s = hull.triangles[single]  # (S, 3, 3)
        height = np.einsum("ij,ij->i", tri_s[:, 0] - com, n)  # (S,)
        foot = com + height[:, None] * n  # (S, 3)
        margin_s = np.full(len(single), np.inf)
        for k in range(3):
            a, b = tri_s[:, k], tri_s[:, (k + 1) % 3]
            inward = np.cross(n, b - a)  # (S, 3) in-plane, pointing into a counter-clockwise triangle
            inward /= np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-15)
            margin_s = np.minimum(margin_s, np.einsum("ij,ij->i", foot - a, inward))
        for i in range(len(single)):
            out.append((float(omega[single[i]]) / total, n[i], float(height[i]), float(margin_s[i])))
    normals = hull.face_normals  # (F, 3) read once: trimesh re-verifies its cache per access
    V, F = hull.vertices, hull.faces
    for g in groups:
        n1 = normals[g[0]]
        h1 = float((V[F[g[0], 0]] - com) @ n1)  # distance from the COM to the facet plane
        out.append((float(omega[g].sum()) / total, n1, h1, _facet_margin(F[g], V, n1, com + h1 * n1)))
    return out


def _facet_margin(faces: np.ndarray, V: np.ndarray, n: np.ndarray, foot: np.ndarray) -> float:
    """In-plane distance of ``foot`` inside a convex facet made of triangles ``faces`` (k, 3).

    The facet's boundary is the set of directed triangle edges whose reverse is not in the
    facet; for counter-clockwise triangles (seen along ``n``) ``n x edge`` points inwards.
    """
    directed = {(int(f[i]), int(f[(i + 1) % 3])) for f in faces for i in range(3)}
    margin = float("inf")
    for a, b in directed:
        if (b, a) in directed:
            continue
        inward = np.cross(n, V[b] - V[a])
        norm = float(np.linalg.norm(inward))
        if norm > 1e-15:
            margin = min(margin, float((foot - V[a]) @ inward) / norm)
    return margin
