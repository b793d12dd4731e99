"""Fit capsule primitives to link meshes, and measure how well primitives match a mesh.

The fit is a small optimisation per link (in the link's frame, metres):

1. sample ``P`` area-uniform points on the mesh surface and tabulate the mesh's signed
   distance (libigl, fast winding number sign, so open meshes work) on a regular grid;
2. start ``K`` capsules from k-means clusters of the surface points, each along its
   cluster's principal axis with the cluster's median distance to that axis as radius
   (for ``K <= 4``), and, from ``K = 2`` on, from the best ``K - 1`` fit grown by one
   capsule over the worst-covered patch (:func:`_add_capsule`);
3. minimise with Adam (float32, cosine-decayed step) ``coverage + w * protrusion``:
   coverage penalises surface points farther than ``coverage_margin_mm`` outside the union
   of capsules, protrusion penalises capsule surface points (fixed capsule-local samples)
   that lie more than ``protrusion_margin_mm`` outside the mesh (trilinear interpolation
   of the grid), counting only samples on the union's outer surface;
4. try ``K = min_capsules, ...`` and keep the first fit meeting both targets, else the one
   that misses them least.

:func:`fit_statistics` gives the figures ``synmandex hands compare`` reports: the fraction
of mesh surface points within 2 mm of (or inside) the primitives, and the 95th percentile of
how far the primitives' outer surface sticks out of the mesh.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from synmandex.config import Config, require_in_range, require_positive
from synmandex.errors import ConfigError, MeshError
from synmandex.hands.collision import capsules_signed_distance_np, sample_capsule_surface
from synmandex.hands.tree import LinkSpec, MeshRef
from synmandex.kernels.capsules import Capsules, point_capsule_signed_distance, union_signed_distance_fast

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class FitConfig(Config):
    """Settings of :func:`fit_link_capsules`."""

    min_capsules: int = 1
    max_capsules: int = 12
    surface_samples: int = 3000
    iterations: int = 300
    learning_rate: float = 1e-3
    coverage_margin_mm: float = 0.8
    protrusion_margin_mm: float = 1.6
    protrusion_weight: float = 1.5
    grid_spacing_mm: float = 1.5
    target_coverage: float = 0.965
    target_protrusion_p95_mm: float = 2.6
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.max_capsules, int) and 1 <= self.max_capsules <= 32):
            raise ConfigError(
                f"max_capsules must be an integer in [1, 32], got max_capsules={self.max_capsules!r}"
            )
        if not (isinstance(self.min_capsules, int) and 1 <= self.min_capsules <= self.max_capsules):
            raise ConfigError(
                f"min_capsules must be an integer in [1, max_capsules={self.max_capsules}], "
                f"got min_capsules={self.min_capsules!r}"
            )
        for name in ("surface_samples", "iterations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {name}={v!r}")
        for name in (
            "learning_rate",
            "coverage_margin_mm",
            "protrusion_margin_mm",
            "protrusion_weight",
            "grid_spacing_mm",
            "target_protrusion_p95_mm",
        ):
            require_positive(name, getattr(self, name))
        require_in_range("target_coverage", self.target_coverage, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class CapsuleSpec:
    """One capsule in its link's frame (metres); a sphere has ``a == b``."""

    link: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclasses.dataclass(frozen=True)
class FitStats:
    """How well a link's primitives match its mesh."""

    coverage_frac_within_2mm: float
    protrusion_p95_mm: float
    protrusion_max_mm: float
    num_primitives: int


@dataclasses.dataclass(frozen=True)
class MeshSdf:
    """A mesh and its signed distance grid (negative inside), in the link frame."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    origin: np.ndarray  # (3,)
    spacing: float
    values: np.ndarray  # (X, Y, Z)

    def exact(self, x: np.ndarray) -> np.ndarray:
        """Exact signed distance of points (P, 3) to the mesh (libigl), negative inside."""
        return mesh_signed_distance(x, self.vertices, self.faces)


def mesh_signed_distance(x: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed distance (P,) of points (P, 3) to a triangle mesh, negative inside (winding number)."""
    import igl

    s, _, _, _ = igl.signed_distance(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int64),
        sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER,
    )
    return np.asarray(s)


def load_link_mesh(link: LinkSpec, which: str = "collision") -> tuple[np.ndarray, np.ndarray] | None:
    """The link's meshes merged into one ``(vertices (V, 3), faces (F, 3))`` in the link frame.

    Returns ``None`` when the link has no meshes of that kind.

    Raises:
        MeshError: a mesh file cannot be loaded.
    """
    refs: Sequence[MeshRef] = link.collision_meshes if which == "collision" else link.visual_meshes
    if not refs:
        return None
    import trimesh

    verts, faces, n = [], [], 0
    for ref in refs:
        try:
            mesh: Any = trimesh.load(str(ref.path), force="mesh")
        except Exception as exc:  # trimesh raises many types
            raise MeshError(f"link {link.name!r}: cannot load mesh {ref.path}: {exc}") from exc
        if not hasattr(mesh, "faces") or len(mesh.faces) == 0 or not np.isfinite(mesh.vertices).all():
            raise MeshError(
                f"link {link.name!r}: mesh {ref.path} holds no finite triangles "
                f"(read as {type(mesh).__name__}); is it a mesh file?"
            )
        v = np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(ref.scale)
        v = v @ ref.T_link_mesh[:3, :3].T + ref.T_link_mesh[:3, 3]
        verts.append(v)
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + n)
        n += v.shape[0]
    return np.concatenate(verts), np.concatenate(faces)


def mesh_surface_samples(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    """``n`` area-uniform random points (n, 3) on a triangle mesh."""
    tri = vertices[faces]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not np.isfinite(area).all() or area.sum() <= 0:
        raise MeshError("mesh has no area to sample")
    idx = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = tri[idx]
    out: np.ndarray = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return out


def build_mesh_sdf(vertices: np.ndarray, faces: np.ndarray, spacing: float, pad: float = 0.006) -> MeshSdf:
    """Tabulate the mesh's signed distance on a grid covering its bounds plus ``pad``."""
    lo = vertices.min(0) - pad
    hi = vertices.max(0) + pad
    shape = np.ceil((hi - lo) / spacing).astype(int) + 1
    axes = [lo[i] + spacing * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    values = mesh_signed_distance(grid, vertices, faces).reshape(tuple(shape))
    return MeshSdf(vertices, faces, lo, spacing, values)


def _grid_lookup(sdf: MeshSdf, values: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Trilinear interpolation of the grid at points (P, 3); outside the grid: clamp + distance."""
    shape = torch.tensor(values.shape, dtype=x.dtype)
    g = (x - torch.as_tensor(sdf.origin, dtype=x.dtype)) / sdf.spacing  # (P, 3) grid coords
    gc = torch.minimum(torch.maximum(g, torch.zeros(3, dtype=x.dtype)), shape - 1.0001)
    outside = torch.linalg.norm(g - gc, dim=-1) * sdf.spacing  # (P,)
    i0 = gc.floor().long()
    f = gc - i0
    out = torch.zeros(x.shape[0], dtype=x.dtype)
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (
                    (f[:, 0] if dx else 1 - f[:, 0])
                    * (f[:, 1] if dy else 1 - f[:, 1])
                    * (f[:, 2] if dz else 1 - f[:, 2])
                )
                out = out + w * values[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
    res: torch.Tensor = out + outside
    return res


def _kmeans(points: np.ndarray, k: int, rng: np.random.Generator, iters: int = 30) -> np.ndarray:
    centres = points[rng.choice(len(points), size=k, replace=False)]
    labels = np.zeros(len(points), dtype=np.int64)
    for _ in range(iters):
        labels = np.argmin(np.linalg.norm(points[:, None] - centres[None], axis=-1), axis=1)
        for j in range(k):
            sel = points[labels == j]
            if len(sel):
                centres[j] = sel.mean(0)
    return labels


def _init_capsules(points: np.ndarray, k: int, rng: np.random.Generator, planar: bool) -> np.ndarray:
    """(k, 7) rows ``(a, b, r)`` from k-means clusters along their principal axes.

    ``planar`` clusters in the plane of the two main axes, so that every cluster spans the
    whole thickness of the part (front and back faces) and its capsule sits in the middle;
    otherwise clusters are formed in 3D.
    """
    centre = points.mean(0)
    _, _, vt_all = np.linalg.svd(points - centre, full_matrices=False)
    feats = (points - centre) @ vt_all[:2].T if planar else points  # (P, 2) or (P, 3)
    labels = _kmeans(feats, k, rng) if k > 1 else np.zeros(len(points), dtype=np.int64)
    rows = []
    for j in range(k):
        sel = points[labels == j]
        if len(sel) < 4:
            sel = points
        c = sel.mean(0)
        _, _, vt = np.linalg.svd(sel - c, full_matrices=False)
        axis = vt[0]
        # centre the capsule in the cluster's box along the principal axes; the radius is
        # half the cluster's smallest extent (thin slabs get thin capsules)
        proj = (sel - c) @ vt.T  # (n, 3)
        lo, hi = np.quantile(proj, 0.02, axis=0), np.quantile(proj, 0.98, axis=0)
        mid = c + vt.T @ ((lo + hi) / 2)
        r = max(float(min(hi[1] - lo[1], hi[2] - lo[2])) / 2, 1e-3)
        half = max(0.0, (hi[0] - lo[0]) / 2 - r)
        rows.append(np.concatenate([mid - half * axis, mid + half * axis, [r]]))
    return np.array(rows)


def _capsule_surface_local(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Fixed samples to place on a capsule: (n,) axial fraction in [0, 1], (n, 3) unit direction.

    The sample point is ``a + s (b - a) + r u``; axial fractions are 0 or 1 for cap points
    (half the samples), whose direction is then pushed to the cap's side at run time.
    """
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    s = rng.random(n)
    s[: n // 2] = (s[: n // 2] > 0.5).astype(float)
    return s, u


def _capsule_points(params: torch.Tensor, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Points (K, n, 3) on capsules ``params (K, 7)`` from samples ``s (n,)``, ``u (n, 3)``."""
    a, b, r = params[:, None, 0:3], params[:, None, 3:6], params[:, 6:7, None].abs()
    axis = b - a  # (K, 1, 3)
    length = torch.linalg.norm(axis, dim=-1, keepdim=True).clamp_min(1e-9)
    d = axis / length
    side = s[None, :, None]  # (1, n, 1)
    ud = (u[None] * d).sum(-1, keepdim=True)  # (K, n, 1)
    radial = u[None] - ud * d
    radial = radial / torch.linalg.norm(radial, dim=-1, keepdim=True).clamp_min(1e-9)
    on_cap = ((s == 0) | (s == 1))[None, :, None]
    # cap points: direction flipped to face away from the segment at the chosen end
    sign = torch.where(s[None, :, None] > 0.5, 1.0, -1.0).to(params.dtype)
    cap_dir = torch.where(ud * sign >= 0, u[None], u[None] - 2 * ud * d)
    direction = torch.where(on_cap, cap_dir, radial)
    return a + side * axis + r * direction  # (K, n, 3)


def _capsules(params: torch.Tensor) -> Capsules:
    """``params (K, 7)`` rows ``[a, b, r]`` as one batch of K capsules (radius ``|r|``)."""
    return Capsules(params[None, :, 0:3], params[None, :, 3:6], params[:, 6].abs())


def _capsule_distances(points: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """Signed distance (P, K) of points (P, 3) to each capsule of ``params (K, 7)``."""
    return point_capsule_signed_distance(points[None], _capsules(params))[0]  # (P, K)


def _coverage_distance(points: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """Signed distance (P,) of points (P, 3) to the union of capsules ``params (K, 7)``.

    The nearest capsule is the argmin of the exact distances, chosen without autograd, and only
    its distance recomputed with it (:func:`~synmandex.kernels.capsules.union_signed_distance_fast`:
    the same value and gradient as the minimum, a (P, 3) backward pass instead of (P, K, 3)).
    """

    def nearest(x: torch.Tensor, a: torch.Tensor, b: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return point_capsule_signed_distance(x, Capsules(a, b, r)).argmin(dim=-1)  # (1, P)

    return union_signed_distance_fast(points[None], _capsules(params), nearest)[0]  # (P,)


def union_surface_points(
    a: np.ndarray,
    b: np.ndarray,
    r: np.ndarray,
    n_per_capsule: int,
    rng: np.random.Generator,
    tol: float = 1e-5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random points on the outer surface of a union of capsules (points inside another dropped).

    Returns:
        ``(points (P, 3), normals (P, 3), capsule index (P,))``.
    """
    pts, nrm, idx = [], [], []
    for k in range(len(r)):
        p, n = sample_capsule_surface(a[k], b[k], float(r[k]), n_per_capsule, rng)
        pts.append(p)
        nrm.append(n)
        idx.append(np.full(len(p), k))
    P, N, Ci = np.concatenate(pts), np.concatenate(nrm), np.concatenate(idx)
    d = capsules_signed_distance_np(P, a, b, r)  # (P, K)
    d[np.arange(len(P)), Ci] = np.inf
    keep = d.min(axis=1) > -tol if len(r) > 1 else np.ones(len(P), dtype=bool)
    return P[keep], N[keep], Ci[keep]


def fit_statistics(
    mesh_points: np.ndarray,
    sdf: MeshSdf,
    caps: Sequence[CapsuleSpec],
    rng: np.random.Generator,
    samples_per_capsule: int = 1500,
) -> FitStats:
    """Coverage of mesh surface points by ``caps`` and protrusion of ``caps`` out of the mesh.

    Coverage: fraction of ``mesh_points`` with signed distance to the capsules <= 2 mm.
    Protrusion: exact mesh signed distance (clamped at 0) of points on the capsules' union
    surface, 95th percentile and max, in mm.
    """
    if not caps:
        return FitStats(0.0, float("inf"), float("inf"), 0)
    a = np.array([c.a for c in caps])
    b = np.array([c.b for c in caps])
    r = np.array([c.radius for c in caps])
    cov = capsules_signed_distance_np(mesh_points, a, b, r).min(axis=1) <= 2e-3
    surf, _, _ = union_surface_points(a, b, r, samples_per_capsule, rng)
    out = np.clip(sdf.exact(surf), 0, None) * 1e3
    return FitStats(
        float(cov.mean()),
        float(np.percentile(out, 95)) if len(out) else 0.0,
        float(out.max()) if len(out) else 0.0,
        len(caps),
    )


def _optimise(
    params0: np.ndarray,
    surf: torch.Tensor,
    sdf: MeshSdf,
    values: torch.Tensor,
    cfg: FitConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Adam on ``coverage + w * protrusion`` from capsules ``params0 (K, 7)``; returns (K, 7).

    Protrusion counts only capsule samples on the union's outer surface (a sample inside
    another capsule is masked out, recomputed every step without autograd), so capsules may
    overlap freely, e.g. to fill a hollow part from inside. The learning rate decays
    (cosine) to a tenth of ``learning_rate``.
    """
    f32 = torch.float32  # float32 is plenty for mm-level fits and twice as fast
    params = torch.tensor(params0, dtype=f32, requires_grad=True)
    s_np, u_np = _capsule_surface_local(256, rng)
    s, u = torch.as_tensor(s_np, dtype=f32), torch.as_tensor(u_np, dtype=f32)
    surf, values = surf.to(f32), values.to(f32)
    opt = torch.optim.Adam([params], lr=cfg.learning_rate)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.iterations, eta_min=0.1 * cfg.learning_rate)
    cm, pm = cfg.coverage_margin_mm * 1e-3, cfg.protrusion_margin_mm * 1e-3
    K, n = params0.shape[0], s.shape[0]
    own = torch.arange(K).repeat_interleave(n)  # (K n,) the capsule each sample lies on
    for _ in range(cfg.iterations):
        opt.zero_grad()
        cov = torch.relu(_coverage_distance(surf, params) - cm)
        pts = _capsule_points(params, s, u).reshape(-1, 3)  # (K n, 3)
        with torch.no_grad():
            if K > 1:
                d = _capsule_distances(pts, params)  # (K n, K)
                d[torch.arange(K * n), own] = math.inf
                outer = (d.min(dim=1).values > -1e-4).to(pts.dtype)  # (K n,) on the union surface
            else:
                outer = torch.ones(K * n, dtype=pts.dtype)
        prot = torch.relu(_grid_lookup(sdf, values, pts) - pm) * outer
        loss = (cov**2).mean() * 1e6 + cfg.protrusion_weight * (prot**2).mean() * 1e6
        torch.autograd.backward(loss)
        opt.step()
        sched.step()
    out: np.ndarray = params.detach().double().numpy().copy()
    out[:, 6] = np.abs(out[:, 6])
    return out


def _add_capsule(
    params: np.ndarray, points: np.ndarray, sdf: MeshSdf, values: torch.Tensor, neighbourhood: float
) -> np.ndarray:
    """``params (K, 7)`` plus one capsule (K + 1, 7) over the worst-covered surface points.

    The new capsule is laid along the principal axis of the uncovered points (more than
    2 mm outside the capsules) within ``neighbourhood`` (m) of the farthest one, moved
    inwards along the mesh normal (the grid's gradient) by its radius: half the patch's
    smallest extent, 1.5 mm at least, at most the depth the mesh allows there.
    """
    d = capsules_signed_distance_np(points, params[:, 0:3], params[:, 3:6], params[:, 6]).min(axis=1)  # (P,)
    worst = points[int(np.argmax(d))]
    sel = points[(d > 2e-3) & (np.linalg.norm(points - worst, axis=1) < neighbourhood)]
    if len(sel) < 4:
        sel = points[np.argsort(np.linalg.norm(points - worst, axis=1))[:8]]
    x = torch.tensor(sel, dtype=torch.float64, requires_grad=True)
    torch.autograd.backward(_grid_lookup(sdf, values, x).sum())
    assert x.grad is not None
    normal = x.grad.mean(0).numpy()
    normal /= max(float(np.linalg.norm(normal)), 1e-12)
    c = sel.mean(0)
    _, _, vt = np.linalg.svd(sel - c, full_matrices=False)
    proj = (sel - c) @ vt.T  # (n, 3)
    lo, hi = proj.min(0), proj.max(0)
    mid = c + vt.T @ ((lo + hi) / 2)
    r = max(float(hi[1] - lo[1]) / 2, 1.5e-3)
    # no deeper than the mesh: probe the grid along the inward normal
    depth = np.linspace(0.0, 0.03, 31)
    probe = torch.as_tensor(mid[None] - depth[:, None] * normal[None])
    inside = (_grid_lookup(sdf, values, probe) < 0).numpy()
    if inside.any():
        first = int(np.argmax(inside))
        run = first + int(np.argmin(inside[first:])) if not inside[first:].all() else len(inside)
        r = min(r, max(1e-3, (depth[run - 1] - depth[first]) / 2 + 0.5e-3))
    centre = mid - r * normal
    half = max(0.0, float(hi[0] - lo[0]) / 2 - r)
    axis = vt[0]
    row = np.concatenate([centre - half * axis, centre + half * axis, [r]])
    return np.concatenate([params, row[None]])


def fit_link_capsules(
    link: str, vertices: np.ndarray, faces: np.ndarray, cfg: FitConfig
) -> tuple[list[CapsuleSpec], FitStats]:
    """Fit capsules to one link's mesh (link frame); see the module docstring for the steps."""
    rng = np.random.default_rng(cfg.seed)
    surf_np = mesh_surface_samples(vertices, faces, cfg.surface_samples, rng)
    eval_np = mesh_surface_samples(vertices, faces, cfg.surface_samples, rng)
    sdf = build_mesh_sdf(vertices, faces, cfg.grid_spacing_mm * 1e-3)
    values = torch.as_tensor(sdf.values)
    surf = torch.as_tensor(surf_np)
    size = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    best: tuple[tuple[float, float], list[CapsuleSpec], FitStats] | None = None
    grown: np.ndarray | None = None  # the best fit with k - 1 capsules, to grow by one
    for k in range(cfg.min_capsules, cfg.max_capsules + 1):
        # fresh k-means starts while few capsules are tried; then only grow the best fit
        fresh = ((False, True) if k > 1 else (False,)) if k <= 4 or grown is None else ()
        starts = [_init_capsules(surf_np, k, rng, planar) for planar in fresh]
        if grown is not None:
            starts.append(_add_capsule(grown, surf_np, sdf, values, 0.2 * size))
        best_k: tuple[tuple[float, float], np.ndarray] | None = None
        for start in starts:
            params = _optimise(start, surf, sdf, values, cfg, rng)
            caps = [
                CapsuleSpec(link, (p[0], p[1], p[2]), (p[3], p[4], p[5]), p[6])
                for p in (tuple(float(v) for v in row) for row in params)
            ]
            stats = fit_statistics(eval_np, sdf, caps, np.random.default_rng(cfg.seed + 1))
            # how far the fit misses the targets (0 when it meets both); ties: less protrusion
            miss = 100 * max(0.0, cfg.target_coverage - stats.coverage_frac_within_2mm) + max(
                0.0, stats.protrusion_p95_mm - cfg.target_protrusion_p95_mm
            )
            score = (miss, stats.protrusion_p95_mm)
            if best_k is None or score < best_k[0]:
                best_k = (score, params)
            if best is None or score < best[0]:
                best = (score, caps, stats)
            _log.info(
                "%s: %d capsules, coverage %.3f, protrusion p95 %.2f mm",
                link,
                k,
                stats.coverage_frac_within_2mm,
                stats.protrusion_p95_mm,
            )
        assert best_k is not None
        grown = best_k[1]
        if best is not None and best[0][0] == 0.0:
            return best[1], best[2]
    assert best is not None
    return best[1], best[2]


def primitives_to_yaml(
    fits: dict[str, tuple[list[CapsuleSpec], FitStats]],
    source: str,
    cfg: FitConfig,
    previous: dict[str, Any] | None = None,
) -> str:
    """Serialise fitted primitives (and their fit figures) as the YAML a hand description reads.

    With ``previous`` (a primitives YAML document read back), only the links in ``fits`` are
    replaced; the others are kept as they were, and every link records its own ``fit_config``.
    """
    import yaml

    def entry(caps: list[CapsuleSpec], st: FitStats) -> dict[str, Any]:
        return {
            "stats": {k: round(float(v), 4) for k, v in dataclasses.asdict(st).items()},
            "capsules": [
                {
                    "a": [round(v, 6) for v in c.a],
                    "b": [round(v, 6) for v in c.b],
                    "radius": round(c.radius, 6),
                }
                for c in caps
            ],
        }

    doc: dict[str, Any] = {
        "generated_by": f"synmandex hands fit-primitives {source}",
        "source": source,
        "units": "metres, link frames",
    }
    if previous is None:
        doc["fit_config"] = cfg.to_dict()
        doc["links"] = {name: entry(caps, st) for name, (caps, st) in fits.items()}
    else:
        links: dict[str, Any] = {}
        old_cfg = previous.get("fit_config")
        for name, old in previous["links"].items():
            if name in fits:
                links[name] = {"fit_config": cfg.to_dict(), **entry(*fits[name])}
            else:
                links[name] = {"fit_config": old.get("fit_config", old_cfg), **old}
        for name, fit in fits.items():
            if name not in links:
                links[name] = {"fit_config": cfg.to_dict(), **entry(*fit)}
        doc["generated_by"] += f" (links refitted: {', '.join(fits)})"
        doc["links"] = links
    return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110)
