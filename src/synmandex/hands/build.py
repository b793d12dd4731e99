"""Building a hand's buffers from its description: capsules, surface points, contact candidates.

:func:`build_hand` turns a :class:`~synmandex.hands.spec.HandSpec` and its
:class:`~synmandex.hands.tree.KinematicTree` into :class:`HandBuffers` (float64 CPU
tensors, the FK buffers among them) and :class:`HandLayout` (the per-link slices and names
the queries of :class:`~synmandex.hands.model.HandModel` read):

- the capsules of the spec's primitives, their endpoints also laid out sorted by link for
  one GEMM per link (``cap_ends``);
- ``num_surface_points`` surface points, shared among the collision links by the area of
  each link's capsule union and spread by farthest-point sampling over a dense pool;
- the contact candidates of each contact region, drawn from the same pools;
- the self-collision pairs that can come close (:mod:`synmandex.hands.pairs`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import torch

from synmandex.errors import DescriptionError
from synmandex.hands import collision as col
from synmandex.hands.collision import farthest_point_indices as farthest_point_indices_np
from synmandex.hands.config import HandConfig
from synmandex.hands.fitting import union_surface_points
from synmandex.hands.kinematics import KinematicBuffers, build_kinematic_buffers
from synmandex.hands.pairs import PairSearch, link_parents, self_collision_pairs
from synmandex.hands.spec import HandSpec
from synmandex.hands.tree import KinematicTree

#: ``(link, start, stop)`` rows of an array sorted by link.
LinkSlices = tuple[tuple[int, int, int], ...]

#: Surface samples drawn on each link's capsule union before the farthest-point subsets.
POOL_SIZE = 1500


class HandBuffers(NamedTuple):
    """Every tensor a hand's queries read, in one device and dtype (float64 CPU as built)."""

    kin: KinematicBuffers
    kp_link: torch.Tensor  # (N,) long
    kp_offset: torch.Tensor  # (N, 3)
    cap_link: torch.Tensor  # (C,) long
    cap_a: torch.Tensor  # (C, 3)
    cap_b: torch.Tensor  # (C, 3)
    cap_r: torch.Tensor  # (C,)
    cap_ends: torch.Tensor  # (2C, 4) homogeneous [a, 1] and [b - a, 0] of every capsule, sorted by link
    cap_ends_inverse: torch.Tensor  # (2C,) long: cap_ends[cap_ends_inverse] = cat([a, b - a])
    surf_p: torch.Tensor  # (P, 3) sorted by link
    surf_n: torch.Tensor  # (P, 3)
    surf_link: torch.Tensor  # (P,) long
    cand_p: torch.Tensor  # (K, 3) sorted by link
    cand_n: torch.Tensor  # (K, 3)
    cand_link: torch.Tensor  # (K,) long
    pair_i: torch.Tensor  # (Pp,) long, capsule index
    pair_j: torch.Tensor  # (Pp,) long
    pair_gather: torch.Tensor  # (pairs, maxM) long into cat([d, inf])
    pair_r: torch.Tensor  # (Pp,) r_i + r_j
    pair_link: torch.Tensor  # (Pp,) long, row of pair_gather holding each capsule pair
    lower: torch.Tensor  # (J,)
    upper: torch.Tensor  # (J,)

    def to(self, device: torch.device | str, dtype: torch.dtype) -> HandBuffers:
        """A copy on ``device``: floating-point tensors cast to ``dtype``, index tensors moved."""

        def f(t: torch.Tensor) -> torch.Tensor:
            return t.to(device=device, dtype=dtype) if t.is_floating_point() else t.to(device)

        return HandBuffers(self.kin.to(device, dtype), *(f(t) for t in self[1:]))


class HandLayout(NamedTuple):
    """What the build decided besides the tensors: per-link slices and names."""

    surf_slices: LinkSlices  # of HandBuffers.surf_p
    cand_slices: LinkSlices  # of HandBuffers.cand_p
    cap_slices: LinkSlices  # of HandBuffers.cap_ends
    collision_links: list[str]  # links that carry capsules
    contact_region_names: list[str]  # (K,) region of each contact candidate
    self_collision_pairs: list[tuple[str, str]]  # (pairs,) link pairs of the self-collision query


class _Pools(NamedTuple):
    """Dense surface samples of each collision link's capsule union, in link order."""

    points: list[np.ndarray]  # (P_l, 3) per link: the union-surface samples of POOL_SIZE draws
    normals: list[np.ndarray]  # (P_l, 3) outward unit normals
    links: list[np.ndarray]  # (P_l,) the link index
    areas: list[float]  # the union's area, per link


def find_link(hand: str, link_index: Mapping[str, int], link: str, what: str) -> int:
    """Index of ``link`` in ``link_index`` (link names in order); unknown names raise
    :class:`DescriptionError` naming ``what`` and the links of ``hand``."""
    if link not in link_index:
        raise DescriptionError(f"{hand}: unknown {what} {link!r}; links: {', '.join(link_index)}")
    return link_index[link]


def sort_by_link(
    points: np.ndarray, normals: np.ndarray, link: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, LinkSlices, np.ndarray]:
    """Sort points by link (stable); returns points, normals, links, ``(link, start, stop)``
    slices and the sorting order."""
    order = np.argsort(link, kind="stable")
    points, normals, link = points[order], normals[order], link[order]
    slices = []
    for lk in np.unique(link):
        idx = np.nonzero(link == lk)[0]
        slices.append((int(lk), int(idx[0]), int(idx[-1]) + 1))
    return points, normals, link, tuple(slices), order


def _surface_pools(
    cap_link: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray, rng: np.random.Generator
) -> _Pools:
    """:data:`POOL_SIZE` samples on each collision link's union surface, with its area."""
    pools = _Pools([], [], [], [])
    for li in sorted(set(cap_link.tolist())):
        sel = np.nonzero(cap_link == li)[0]
        p, n, ci = union_surface_points(a[sel], b[sel], r[sel], POOL_SIZE, rng)
        pools.points.append(p)
        pools.normals.append(n)
        pools.links.append(np.full(len(p), li))
        # union area: each capsule's area times the fraction of its samples on the union surface
        pools.areas.append(
            float(
                sum(
                    col.capsule_area(a[k], b[k], r[k]) * np.sum(ci == m) / POOL_SIZE
                    for m, k in enumerate(sel)
                )
            )
        )
    return pools


def _surface_samples(pools: _Pools, total: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, LinkSlices]:
    """``total`` farthest-point samples of the pools, shared by area: points, normals (P, 3),
    links (P,) sorted by link, and their slices."""
    area_w = np.asarray(pools.areas)
    share = np.maximum(1, np.floor(total * area_w / area_w.sum()).astype(int))
    share[np.argmax(share)] += total - share.sum()
    sp, sn, sl = [], [], []
    for p, n, lk, k in zip(pools.points, pools.normals, pools.links, share, strict=True):
        idx = farthest_point_indices_np(p, int(k))
        sp.append(p[idx])
        sn.append(n[idx])
        sl.append(lk[idx])
    surf_p, surf_n, surf_link, slices, _ = sort_by_link(
        np.concatenate(sp), np.concatenate(sn), np.concatenate(sl)
    )
    return surf_p, surf_n, surf_link, slices


def _contact_candidates(
    spec: HandSpec, link_index: Mapping[str, int], pools: _Pools
) -> tuple[np.ndarray, np.ndarray, np.ndarray, LinkSlices, list[str]]:
    """Each contact region's ``count`` farthest-point samples of its link's pool within its
    normal cone and bounds: points, normals (K, 3), links (K,) sorted by link, slices and
    the region name of every candidate."""
    pool_by_link = {
        int(lk[0]): (p, n) for p, n, lk in zip(pools.points, pools.normals, pools.links, strict=True)
    }
    cp, cn, cl = [], [], []
    names: list[str] = []
    for rg in spec.contact_regions:
        li = find_link(spec.name, link_index, rg.link, "contact region link")
        if li not in pool_by_link:
            raise DescriptionError(
                f"{spec.name}: contact region {rg.name!r} on {rg.link!r}, which has no primitives"
            )
        p, n = pool_by_link[li]
        d = np.asarray(rg.normal) / np.linalg.norm(rg.normal)
        ok = n @ d >= math.cos(math.radians(rg.cone_deg))
        if rg.bounds_min is not None:
            ok &= (p >= np.asarray(rg.bounds_min)).all(1)
        if rg.bounds_max is not None:
            ok &= (p <= np.asarray(rg.bounds_max)).all(1)
        if ok.sum() < rg.count:
            raise DescriptionError(
                f"{spec.name}: contact region {rg.name!r} has {int(ok.sum())} surface points, "
                f"fewer than count={rg.count}"
            )
        idx = farthest_point_indices_np(p[ok], rg.count)
        cp.append(p[ok][idx])
        cn.append(n[ok][idx])
        cl.append(np.full(rg.count, li))
        names += [rg.name] * rg.count
    if not cp:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64), (), names
    cand_p, cand_n, cand_link, slices, order = sort_by_link(
        np.concatenate(cp), np.concatenate(cn), np.concatenate(cl)
    )
    return cand_p, cand_n, cand_link, slices, [names[i] for i in order]


def _ignored_link_pairs(spec: HandSpec, link_index: Mapping[str, int]) -> set[tuple[int, int]]:
    """The spec's ``self_collision_ignore`` as ``(min, max)`` link index pairs."""
    ignore = set()
    for a_name, b_name in spec.self_collision_ignore:
        a_i, b_i = (
            find_link(spec.name, link_index, a_name, "self_collision_ignore link"),
            find_link(spec.name, link_index, b_name, "self_collision_ignore link"),
        )
        ignore.add((min(a_i, b_i), max(a_i, b_i)))
    return ignore


def build_hand(
    spec: HandSpec,
    tree: KinematicTree,
    joint_names: list[str],
    lower: torch.Tensor,
    upper: torch.Tensor,
    q_open: torch.Tensor,
    config: HandConfig,
) -> tuple[HandBuffers, HandLayout]:
    """The buffers and layout of a hand (``lower``, ``upper``, ``q_open`` (J,) float64 in
    ``joint_names`` order; the buffers hold clones of the limits).

    Raises:
        DescriptionError: no primitives, an unknown link in the spec, a contact region on a
            link without primitives or with fewer surface points than its ``count``.
    """
    link_names = tree.link_names
    link_index = {n: i for i, n in enumerate(link_names)}
    kin = build_kinematic_buffers(tree, joint_names)
    kp_link = torch.tensor(
        [find_link(spec.name, link_index, k.link, "keypoint link") for k in spec.keypoints], dtype=torch.long
    )
    kp_off = torch.tensor([k.offset for k in spec.keypoints], dtype=torch.float64).reshape(-1, 3)
    caps = [c for link in spec.primitives for c in spec.primitives[link]]
    if not caps:
        raise DescriptionError(f"{spec.name}: no collision primitives")
    cap_link = np.array([find_link(spec.name, link_index, c.link, "primitive link") for c in caps])
    a = np.array([c.a for c in caps])
    b = np.array([c.b for c in caps])
    r = np.array([c.radius for c in caps])
    collision_links = [link_names[i] for i in sorted(set(cap_link.tolist()))]
    # surface samples: dense pool on each link's union surface, then farthest-point subsets
    pools = _surface_pools(cap_link, a, b, r, np.random.default_rng(config.seed))
    surf_p, surf_n, surf_link, surf_slices = _surface_samples(pools, config.num_surface_points)
    cand_p, cand_n, cand_link, cand_slices, region_names = _contact_candidates(spec, link_index, pools)
    # self-collision pairs: not parent/child among collision links, not ignored, can come close
    kept = self_collision_pairs(
        PairSearch(kin, cap_link, a, b, r, lower, upper, q_open),
        link_parents(tree, link_names),
        _ignored_link_pairs(spec, link_index),
        config,
    )
    # capsule endpoints sorted by link for the grouped transform (a of every capsule, then b)
    ends_h = np.concatenate([np.c_[a, np.ones(len(r))], np.c_[b - a, np.zeros(len(r))]])  # (2C, 4)
    cap_ends, _, _, cap_slices, ends_order = sort_by_link(
        ends_h, np.zeros((2 * len(r), 3)), np.concatenate([cap_link, cap_link])
    )
    f64 = torch.float64
    buffers = HandBuffers(
        kin,
        kp_link,
        kp_off,
        torch.as_tensor(cap_link, dtype=torch.long),
        torch.as_tensor(a, dtype=f64),
        torch.as_tensor(b, dtype=f64),
        torch.as_tensor(r, dtype=f64),
        torch.as_tensor(cap_ends, dtype=f64),
        torch.as_tensor(np.argsort(ends_order, kind="stable")),
        torch.as_tensor(surf_p, dtype=f64),
        torch.as_tensor(surf_n, dtype=f64),
        torch.as_tensor(surf_link),
        torch.as_tensor(cand_p, dtype=f64),
        torch.as_tensor(cand_n, dtype=f64),
        torch.as_tensor(cand_link),
        torch.as_tensor(kept.pair_i),
        torch.as_tensor(kept.pair_j),
        torch.as_tensor(kept.gather),
        torch.as_tensor(r[kept.pair_i] + r[kept.pair_j], dtype=f64),
        torch.as_tensor(kept.pair_link),
        lower.clone(),
        upper.clone(),
    )
    link_pairs = [(link_names[i], link_names[j]) for i, j in kept.link_pairs]
    layout = HandLayout(surf_slices, cand_slices, cap_slices, collision_links, region_names, link_pairs)
    return buffers, layout
