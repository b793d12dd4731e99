"""Self-collision pair pruning: which capsule pairs of a hand can come close, kept on disk.

The candidates are the capsule pairs of every two collision links that are not parent and
child (the parent being the nearest ancestor that carries capsules) and not listed in the
hand's ``self_collision_ignore``. A pair is kept when it comes within
``HandConfig.pair_margin`` in at least one of ``pair_samples`` random in-limit configurations
or the open pose (:func:`pairs_that_come_close`); the pairs between one and three margins
apart at their closest sample are refined by projected gradient descent on their own
distance (:func:`refine_pair_distance`). The mask is cached through :mod:`synmandex.cache`
under the ``hands`` namespace (:func:`cached_pairs_that_come_close`), keyed by every input
and :data:`PAIR_CACHE_VERSION`. :func:`group_pairs` lays the kept pairs out as the rows of
the self-collision query (one row per link pair).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch

from synmandex.cache import cache_key, cache_root, entry_path, load_or_compute_array
from synmandex.hands import collision as col
from synmandex.hands.config import HandConfig
from synmandex.hands.kinematics import KinematicBuffers, forward_kinematics, points_on_links
from synmandex.hands.tree import KinematicTree

#: Bump when the pair search of ``HandModel`` changes meaning (invalidates the disk cache).
PAIR_CACHE_VERSION = "pairs-2"


class PairSearch(NamedTuple):
    """The hand a pair search runs on: its FK buffers, C capsules and joint limits."""

    kin: KinematicBuffers
    cap_link: np.ndarray  # (C,) int, link of each capsule
    a: np.ndarray  # (C, 3) first endpoints, link frame
    b: np.ndarray  # (C, 3) second endpoints, link frame
    r: np.ndarray  # (C,) radii
    lower: torch.Tensor  # (J,) float64 joint limits
    upper: torch.Tensor  # (J,) float64
    q_open: torch.Tensor  # (J,) float64 open pose


class SelfCollisionPairs(NamedTuple):
    """The kept capsule pairs, grouped by link pair (the rows of the self-collision query)."""

    link_pairs: list[tuple[int, int]]  # (pairs,) link indices of each row
    pair_i: np.ndarray  # (Pp,) int64 capsule index
    pair_j: np.ndarray  # (Pp,) int64
    gather: np.ndarray  # (pairs, M) int64 into cat([d, inf]): each row's capsule pairs, padded
    pair_link: np.ndarray  # (Pp,) int64 row of each capsule pair


def link_parents(tree: KinematicTree, link_names: Sequence[str]) -> tuple[int, ...]:
    """Parent link index of every link of ``tree`` (-1 for the root), in ``link_names`` order."""
    idx = {n: i for i, n in enumerate(link_names)}
    parent = [-1] * len(link_names)
    for j in tree.joints:
        parent[idx[j.child]] = idx[j.parent]
    return tuple(parent)


def collision_link_pairs(
    cap_link: np.ndarray, parent: Sequence[int], ignore: set[tuple[int, int]]
) -> list[tuple[int, int]]:
    """Link pairs ``(i, j)``, ``i < j``, of the links carrying capsules (``cap_link (C,)``)
    that are not parent and child among those links and not in ``ignore`` (``(min, max)``)."""
    has = set(cap_link.tolist())

    def collision_parent(i: int) -> int:
        p = parent[i]
        while p >= 0 and p not in has:
            p = parent[p]
        return p

    links = sorted(has)
    out = []
    for x in range(len(links)):
        for y in range(x + 1, len(links)):
            i, j = links[x], links[y]
            if collision_parent(i) == j or collision_parent(j) == i or (i, j) in ignore:
                continue
            out.append((i, j))
    return out


def capsule_pair_candidates(
    cap_link: np.ndarray, link_pairs: Sequence[tuple[int, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Every capsule pair ``(ci, cj)`` (Pp,) each, of the link pairs, in their order."""
    cand_i = np.array(
        [x for i, j in link_pairs for x in np.nonzero(cap_link == i)[0] for _ in np.nonzero(cap_link == j)[0]]
    )
    cand_j = np.array(
        [y for i, j in link_pairs for _ in np.nonzero(cap_link == i)[0] for y in np.nonzero(cap_link == j)[0]]
    )
    return cand_i, cand_j


def self_collision_pairs(
    search: PairSearch, parent: Sequence[int], ignore: set[tuple[int, int]], config: HandConfig
) -> SelfCollisionPairs:
    """The capsule pairs of the :func:`collision_link_pairs` that can come close (searched
    or read from the cache), grouped by link pair."""
    link_pairs = collision_link_pairs(search.cap_link, parent, ignore)
    ci, cj = capsule_pair_candidates(search.cap_link, link_pairs)
    near = cached_pairs_that_come_close(search, ci, cj, config)
    return group_pairs(link_pairs, search.cap_link, ci, cj, near)


def cached_pairs_that_come_close(
    search: PairSearch, ci: np.ndarray, cj: np.ndarray, config: HandConfig
) -> np.ndarray:
    """:func:`pairs_that_come_close`, kept on disk (:mod:`synmandex.cache`, under
    ``$SYNMANDEX_CACHE/hands``, else ``~/.cache/synmandex/hands``) keyed by every input, so a
    hand is searched once per machine, not at every build. An unwritable cache only costs
    the search."""
    s = search
    key = cache_key(
        config.seed, config.pair_samples, config.pair_margin, s.cap_link, s.a, s.b, s.r, ci, cj,
        s.lower, s.upper, s.q_open, s.kin, version=PAIR_CACHE_VERSION,
    )  # fmt: skip
    return load_or_compute_array(
        entry_path(cache_root() / "hands", key),
        lambda: pairs_that_come_close(search, ci, cj, config),
        (len(ci),),
        np.bool_,
        write_errors="ignore",
    ).value


def pairs_that_come_close(
    search: PairSearch, ci: np.ndarray, cj: np.ndarray, config: HandConfig
) -> np.ndarray:
    """Mask (Pp,) of capsule pairs ``(ci, cj)`` (Pp,) each closer than ``pair_margin`` in some
    sample."""
    s = search
    if config.pair_samples == 0 or len(ci) == 0:
        return np.ones(len(ci), dtype=bool)
    gen = torch.Generator().manual_seed(config.seed)
    u = torch.rand(config.pair_samples, s.lower.shape[0], generator=gen, dtype=torch.float64)
    q = torch.cat([s.q_open[None], s.lower + u * (s.upper - s.lower)])  # (S + 1, J)
    link = torch.as_tensor(s.cap_link)
    ti, tj = torch.as_tensor(ci), torch.as_tensor(cj)
    best = torch.full((len(ci),), math.inf, dtype=torch.float64)
    q_best = q[:1].repeat(len(ci), 1)  # (Pp, J) the closest sample of every pair
    for chunk in torch.split(q, 512):
        T = forward_kinematics(chunk, s.kin)  # (S, L, 4, 4)
        A = points_on_links(T, link, torch.as_tensor(s.a))  # (S, C, 3)
        Bp = points_on_links(T, link, torch.as_tensor(s.b))  # (S, C, 3)
        caps = col.Capsules(A, Bp, torch.as_tensor(s.r), link)
        d_min, arg = col.capsule_pair_distance(caps, caps, ti, tj).min(dim=0)  # (Pp,) each
        closer = d_min < best
        best = torch.where(closer, d_min, best)
        q_best[closer] = chunk[arg[closer]]
    # Refine only the undecided pairs: kept ones are kept anyway, and a pair more than three
    # margins apart at its closest sample does not close that gap by local descent.
    m = config.pair_margin
    todo = torch.nonzero((best >= m) & (best < 3 * m)).flatten()
    if len(todo):
        refined = refine_pair_distance(search, link, ti[todo], tj[todo], q_best[todo])
        best[todo] = torch.minimum(best[todo], refined)
    mask: np.ndarray = (best < config.pair_margin).numpy()
    return mask


def refine_pair_distance(
    search: PairSearch,
    link: torch.Tensor,
    ti: torch.Tensor,
    tj: torch.Tensor,
    q0: torch.Tensor,
    steps: int = 40,
) -> torch.Tensor:
    """Smallest distance (Pp,) of each capsule pair ``(ti, tj)`` found by descending from
    ``q0 (Pp, J)``; ``link (C,)`` is ``search.cap_link`` as a tensor.

    Projected gradient descent (Adam, joint limits by clamping) on each pair's own
    distance, one configuration per pair, so pairs that come close only in a corner of
    the joint space the samples missed are still found.
    """
    s = search
    q = q0.clone().requires_grad_(True)
    opt = torch.optim.Adam([q], lr=0.05)
    rows = torch.arange(len(ti))
    best = torch.full((len(ti),), math.inf, dtype=torch.float64)
    a_t, b_t, r_t = torch.as_tensor(s.a), torch.as_tensor(s.b), torch.as_tensor(s.r)
    for _ in range(steps):
        T = forward_kinematics(q, s.kin)  # (Pp, L, 4, 4)
        A = points_on_links(T, link, a_t)  # (Pp, C, 3)
        Bp = points_on_links(T, link, b_t)
        d = col.capsule_capsule_distance(
            A[rows, ti], Bp[rows, ti], r_t[ti], A[rows, tj], Bp[rows, tj], r_t[tj]
        )
        best = torch.minimum(best, d.detach())  # (Pp,)
        opt.zero_grad()
        torch.autograd.backward(d.sum())
        opt.step()
        with torch.no_grad():
            q.copy_(torch.maximum(torch.minimum(q, s.upper), s.lower))
    return best


def group_pairs(
    link_pairs: Sequence[tuple[int, int]],
    cap_link: np.ndarray,
    cand_i: np.ndarray,
    cand_j: np.ndarray,
    near: np.ndarray,
) -> SelfCollisionPairs:
    """The candidate pairs ``(cand_i, cand_j)`` kept by ``near (Pp,)``, grouped by link pair;
    link pairs left with no capsule pair are dropped."""
    pi: list[int] = []
    pj: list[int] = []
    gather: list[list[int]] = []
    kept_pairs = []
    for i, j in link_pairs:
        start = len(pi)
        sel = near & (cap_link[cand_i] == i) & (cap_link[cand_j] == j)
        pi += [int(x) for x in cand_i[sel]]
        pj += [int(y) for y in cand_j[sel]]
        if len(pi) > start:
            gather.append(list(range(start, len(pi))))
            kept_pairs.append((i, j))
    width = max((len(g) for g in gather), default=1)
    pad = len(pi)  # index of the +inf column
    gather_arr = np.array([g + [pad] * (width - len(g)) for g in gather], dtype=np.int64).reshape(-1, width)
    pair_link = np.zeros(len(pi), dtype=np.int64)  # the link pair (row) of each capsule pair
    for row, g in enumerate(gather):
        pair_link[g] = row
    return SelfCollisionPairs(
        kept_pairs, np.array(pi, dtype=np.int64), np.array(pj, dtype=np.int64), gather_arr, pair_link
    )
