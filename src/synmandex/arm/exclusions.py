"""Hand link pairs that can never touch, found once per hand, excluded from the arm scene's
collision detection.

The hand's MuJoCo export already excludes the link pairs that its self-collision filter
(:class:`~synmandex.hands.model.HandModel`, ``pair_margin`` 1 cm) never sees within 1 cm. Among
the pairs it keeps, some come within 1 cm but never touch: the middle, ring and little fingers
flex in parallel planes, so a proximal link and its neighbour's distal link stay about 1-2 mm
apart at every flexion. MuJoCo still runs its mid-phase on them at every step (they overlap in
bounding boxes all the time), which is what :func:`apart_link_pairs` removes.

:func:`apart_link_pairs` bounds, for every kept pair, the smallest distance between the two
links' capsules (the same capsules the MuJoCo export writes, one geom per capsule) over the
joint ranges widened by ``pad_rad`` on each side, as MuJoCo's soft joint limits let the joints
pass their limits a little (at most 0.021 rad in the bimanual box rollouts of
``benchmarks/bench_arm.py``): every corner of the widened box, ``samples`` uniform draws, then
projected gradient descent on each pair's own distance from its ``refine_starts`` closest
configurations. Pairs whose bound stays above ``clearance_m`` are returned; a pair that does
not touch produces no contact, so excluding it leaves every trajectory unchanged (tested:
array-equal rollouts with and without). The result is kept in the disk cache
(:mod:`synmandex.cache`, under ``$SYNMANDEX_CACHE/arm``, else ``~/.cache/synmandex/arm``), keyed
by every input.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from synmandex.cache import cache_key, cache_root, entry_path, load_or_compute_array
from synmandex.errors import ConfigError
from synmandex.hands.collision import capsule_capsule_distance

if TYPE_CHECKING:
    from synmandex.hands.model import HandModel

#: Bump when the search of :func:`apart_link_pairs` changes meaning (invalidates the disk cache).
APART_CACHE_VERSION = "apart-1"
#: Defaults: joint ranges widened by 0.1 rad (about 5x the largest overshoot seen), 0.5 mm gap.
PAD_RAD = 0.1
CLEARANCE_M = 5e-4


def min_pair_distances(
    hand: HandModel,
    pad_rad: float = PAD_RAD,
    samples: int = 4096,
    refine_starts: int = 4,
    refine_steps: int = 100,
    seed: int = 0,
) -> np.ndarray:
    """(pairs,) the smallest signed distance found between the two links of each pair of
    ``hand.self_collision_pairs`` (the minimum over every capsule of one link against every
    capsule of the other) over the joint ranges widened by ``pad_rad`` (module docstring):
    the corners of that box (all of them up to 14 joints), ``samples`` uniform draws, then Adam
    on each capsule pair's distance (clamped to the box) from its ``refine_starts`` closest
    configurations, for the link pairs still apart after sampling."""
    if pad_rad < 0 or samples < 1 or refine_starts < 1 or refine_steps < 0:
        raise ConfigError(
            "min_pair_distances needs pad_rad >= 0, samples >= 1, refine_starts >= 1, refine_steps >= 0, "
            f"got {pad_rad!r}, {samples!r}, {refine_starts!r}, {refine_steps!r}"
        )
    J = hand.num_joints
    lo = hand.lower.to(torch.float64) - pad_rad
    hi = hand.upper.to(torch.float64) + pad_rad
    gen = torch.Generator().manual_seed(seed)
    u = [torch.rand(samples, J, generator=gen, dtype=torch.float64)]
    if J <= 14:
        u.insert(0, torch.tensor(list(itertools.product((0.0, 1.0), repeat=J)), dtype=torch.float64))
    q = torch.cat([hand.q_open.to(torch.float64)[None], lo + torch.cat(u) * (hi - lo)])
    # a pair that overlaps in the hand's own self-collision query (a subset of its capsule
    # pairs) at some sample touches; only the others are searched over every capsule pair
    with torch.no_grad():
        quick = (
            torch.cat(
                [
                    hand.self_collision_distance(hand.forward_kinematics(c, limits="ignore"))
                    .min(0)
                    .values[None]
                    for c in torch.split(q, 2048)
                ]
            )
            .min(0)
            .values
        )
    cap_link = hand.capsule_link_index.tolist()
    ti_l: list[int] = []
    tj_l: list[int] = []
    owner_l: list[int] = []
    for k, (la, lb) in enumerate(hand.self_collision_pairs):
        if quick[k] <= 0:
            continue
        ia, ib = hand.link_index(la), hand.link_index(lb)
        for ci, cj in itertools.product(range(len(cap_link)), repeat=2):
            if cap_link[ci] == ia and cap_link[cj] == ib:
                ti_l.append(ci)
                tj_l.append(cj)
                owner_l.append(k)
    if not owner_l:
        out0: np.ndarray = quick.numpy()
        return out0
    ti, tj, owner = torch.tensor(ti_l), torch.tensor(tj_l), torch.tensor(owner_l)

    def dist(x: torch.Tensor) -> torch.Tensor:  # (S, J) -> (S, capsule pairs)
        caps = hand.capsules(hand.forward_kinematics(x, limits="ignore"))
        return capsule_capsule_distance(
            caps.a[:, ti], caps.b[:, ti], caps.radius[ti], caps.a[:, tj], caps.b[:, tj], caps.radius[tj]
        )

    with torch.no_grad():
        D = torch.cat([dist(c) for c in torch.split(q, 2048)])  # (S, capsule pairs)
    best = D.min(0).values  # (capsule pairs,)
    per_link = quick.clone().scatter_reduce(0, owner, best, "amin", include_self=False)
    todo = torch.nonzero(per_link[owner] > 0)[:, 0]  # capsule pairs of link pairs still apart
    if len(todo) and refine_steps:
        K = min(refine_starts, q.shape[0])
        starts = D[:, todo].topk(K, dim=0, largest=False).indices  # (K, T)
        sub_i, sub_j = ti[todo].repeat(K), tj[todo].repeat(K)
        x = q[starts.reshape(-1)].clone().requires_grad_(True)  # (K T, J)
        opt = torch.optim.Adam([x], lr=0.02)
        found = torch.full((x.shape[0],), math.inf, dtype=torch.float64)
        for _ in range(refine_steps):
            caps = hand.capsules(hand.forward_kinematics(x, limits="ignore"))
            rows = torch.arange(x.shape[0])
            d = capsule_capsule_distance(
                caps.a[rows, sub_i],
                caps.b[rows, sub_i],
                caps.radius[sub_i],
                caps.a[rows, sub_j],
                caps.b[rows, sub_j],
                caps.radius[sub_j],
            )
            found = torch.minimum(found, d.detach())
            opt.zero_grad()
            torch.autograd.backward(d.sum())
            opt.step()
            with torch.no_grad():
                x.copy_(torch.maximum(torch.minimum(x, hi), lo))
        best[todo] = torch.minimum(best[todo], found.reshape(K, -1).min(0).values)
        per_link = quick.clone().scatter_reduce(0, owner, best, "amin", include_self=False)
    out: np.ndarray = per_link.detach().numpy()
    return out


@functools.lru_cache(maxsize=8)
def _apart_cached(hand: HandModel, pad_rad: float, clearance_m: float) -> tuple[tuple[str, str], ...]:
    caps, kin = hand.capsule_geometry(), hand.kinematic_buffers()
    key = cache_key(
        hand.name, pad_rad, clearance_m, hand.self_collision_pairs,
        caps.link, caps.a, caps.b, caps.radius, hand.lower, hand.upper, kin,
        version=APART_CACHE_VERSION,
    )  # fmt: skip
    mask = load_or_compute_array(
        entry_path(cache_root() / "arm", key),
        lambda: min_pair_distances(hand, pad_rad) > clearance_m,
        (len(hand.self_collision_pairs),),
        np.bool_,
        write_errors="ignore",
    ).value
    return tuple(p for p, m in zip(hand.self_collision_pairs, mask.tolist(), strict=True) if m)


def apart_link_pairs(
    hand: HandModel, pad_rad: float = PAD_RAD, clearance_m: float = CLEARANCE_M
) -> tuple[tuple[str, str], ...]:
    """The link pairs of ``hand.self_collision_pairs`` whose capsules stay more than
    ``clearance_m`` apart over the joint ranges widened by ``pad_rad`` (module docstring);
    computed once per hand and machine (disk cache), once per process (memory)."""
    if pad_rad < 0 or clearance_m < 0:
        raise ConfigError(f"pad_rad and clearance_m must be >= 0, got {pad_rad!r} and {clearance_m!r}")
    return _apart_cached(hand, float(pad_rad), float(clearance_m))
