"""Fused CPU kernels (numba) for the hand's self-collision query.

The eager torch path of :meth:`HandModel.self_collision_distance` makes about 35 passes over
``(capsule pairs, B)`` tensors (gathers, dot products, clamps); at B = 1024 that is ~0.6 M
segment-segment problems and memory traffic dominates. Here the whole query after the capsule
poses runs as one loop per capsule pair whose inner loop over the batch is contiguous, so
LLVM vectorises it: closest points of the two axes (the clamp form of Ericson, *Real-Time
Collision Detection* 5.1.9, the same steps and values as
:func:`synmandex.hands.collision.capsule_pair_distance_soa`), ``|w| - r_i - r_j``, and the
running minimum over each link pair's capsule pairs with the index of the pair that attains
it. The backward pass recomputes the closest points of those minimising pairs only
(``(link pairs, B)`` problems) and scatters ``u``, ``s u``, ``-u``, ``-t u`` (``u`` the unit
vector between the closest points) to the capsules' start points and axes.

numba compiles each kernel on first use per dtype (about a second; cached on disk by numba
afterwards). CPU tensors only: other devices use the torch path (``HandConfig.kernels``).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import torch


def available() -> bool:
    """Whether numba imports here (the fused kernels can run)."""
    try:
        _kernels()
    except ImportError:
        return False
    return True


@cache
def _kernels() -> tuple[Any, Any]:
    """The two kernels, compiled lazily (importing numba costs ~0.3 s, so only when used)."""
    import numba

    jit = numba.njit(cache=True, boundscheck=False, nogil=True)

    @numba.njit(inline="always", cache=True)
    def closest(
        d1x: float,
        d1y: float,
        d1z: float,
        d2x: float,
        d2y: float,
        d2z: float,
        rx: float,
        ry: float,
        rz: float,
        zero: float,
        one: float,
        eps: float,
    ) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled by numba
        # closest-point parameters s, t of axes d1, d2 with r = a1 - a2, and w = p1 - p2
        aa = d1x * d1x + d1y * d1y + d1z * d1z
        ee = d2x * d2x + d2y * d2y + d2z * d2z
        bb = d1x * d2x + d1y * d2y + d1z * d2z
        cc = d1x * rx + d1y * ry + d1z * rz
        ff = d2x * rx + d2y * ry + d2z * rz
        ae = aa * ee
        den = ae - bb * bb
        s = (bb * ff - cc * ee) / max(den, eps)
        s = min(max(s if den > eps * (ae + eps) else zero, zero), one)
        t = min(max((bb * s + ff) / max(ee, eps), zero), one)
        s = min(max((bb * t - cc) / max(aa, eps), zero), one)
        return s, t, rx + s * d1x - t * d2x, ry + s * d1y - t * d2y, rz + s * d1z - t * d2z

    @jit
    def self_min_forward(
        a: np.ndarray,
        d: np.ndarray,
        pair_i: np.ndarray,
        pair_j: np.ndarray,
        pair_r: np.ndarray,
        pair_link: np.ndarray,
        out: np.ndarray,
        arg: np.ndarray,
    ) -> None:  # pragma: no cover - compiled by numba
        # a, d: (C, 3, B) capsule start points and axes; pair_*: (Pp,); out: (pairs, B) +inf
        # on entry, the minimum on exit; arg: (pairs, B) the capsule pair attaining it.
        n_pairs = pair_i.shape[0]
        B = a.shape[2]
        zero = a.dtype.type(0.0)
        one = a.dtype.type(1.0)
        eps = a.dtype.type(1e-14)
        tiny = a.dtype.type(1e-18)
        row = np.empty(B, a.dtype)
        for p in range(n_pairs):
            a1 = a[pair_i[p]]
            a2 = a[pair_j[p]]
            d1 = d[pair_i[p]]
            d2 = d[pair_j[p]]
            r = pair_r[p]
            for b in range(B):
                d1x, d1y, d1z = d1[0, b], d1[1, b], d1[2, b]
                d2x, d2y, d2z = d2[0, b], d2[1, b], d2[2, b]
                rx, ry, rz = a1[0, b] - a2[0, b], a1[1, b] - a2[1, b], a1[2, b] - a2[2, b]
                _, _, wx, wy, wz = closest(d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, zero, one, eps)
                row[b] = np.sqrt(wx * wx + wy * wy + wz * wz + tiny) - r
            o = out[pair_link[p]]
            g = arg[pair_link[p]]
            for b in range(B):
                better = row[b] < o[b]
                o[b] = row[b] if better else o[b]
                g[b] = p if better else g[b]

    @jit
    def self_min_backward(
        a: np.ndarray,
        d: np.ndarray,
        pair_i: np.ndarray,
        pair_j: np.ndarray,
        arg: np.ndarray,
        grad: np.ndarray,
        g_a: np.ndarray,
        g_d: np.ndarray,
    ) -> None:  # pragma: no cover - compiled by numba
        # grad: (pairs, B) upstream gradient; g_a, g_d: (C, 3, B) zeros on entry.
        n_links, B = arg.shape
        zero = a.dtype.type(0.0)
        one = a.dtype.type(1.0)
        eps = a.dtype.type(1e-14)
        tiny = a.dtype.type(1e-18)
        for k in range(n_links):
            for b in range(B):
                g = grad[k, b]
                if g == zero:
                    continue
                p = arg[k, b]
                i, j = pair_i[p], pair_j[p]
                d1x, d1y, d1z = d[i, 0, b], d[i, 1, b], d[i, 2, b]
                d2x, d2y, d2z = d[j, 0, b], d[j, 1, b], d[j, 2, b]
                rx, ry, rz = a[i, 0, b] - a[j, 0, b], a[i, 1, b] - a[j, 1, b], a[i, 2, b] - a[j, 2, b]
                s, t, wx, wy, wz = closest(d1x, d1y, d1z, d2x, d2y, d2z, rx, ry, rz, zero, one, eps)
                gn = g / np.sqrt(wx * wx + wy * wy + wz * wz + tiny)
                ux, uy, uz = gn * wx, gn * wy, gn * wz
                g_a[i, 0, b] += ux
                g_a[i, 1, b] += uy
                g_a[i, 2, b] += uz
                g_d[i, 0, b] += s * ux
                g_d[i, 1, b] += s * uy
                g_d[i, 2, b] += s * uz
                g_a[j, 0, b] -= ux
                g_a[j, 1, b] -= uy
                g_a[j, 2, b] -= uz
                g_d[j, 0, b] -= t * ux
                g_d[j, 1, b] -= t * uy
                g_d[j, 2, b] -= t * uz

    return self_min_forward, self_min_backward


def _np(x: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().numpy())


class _SelfCollisionMin(torch.autograd.Function):
    """Link-pair minimum of capsule-pair signed distances, forward and backward in numba."""

    @staticmethod
    def forward(ctx: Any, *args: Any) -> torch.Tensor:
        a, d, pair_i, pair_j, pair_r, pair_link, num_link_pairs = args
        fwd, _ = _kernels()
        B = a.shape[2]
        an, dn = _np(a), _np(d)
        out = np.full((num_link_pairs, B), np.inf, dtype=an.dtype)
        arg = np.zeros((num_link_pairs, B), dtype=np.int32)
        if B and pair_i.shape[0]:
            fwd(an, dn, _np(pair_i), _np(pair_j), _np(pair_r), _np(pair_link), out, arg)
        ctx.save_for_backward(a, d, pair_i, pair_j, torch.from_numpy(arg))
        return torch.from_numpy(out)  # (pairs, B)

    @staticmethod
    def backward(ctx: Any, *grads: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        (grad,) = grads  # (pairs, B)
        a, d, pair_i, pair_j, arg = ctx.saved_tensors
        _, bwd = _kernels()
        an, dn = _np(a), _np(d)
        g_a, g_d = np.zeros_like(an), np.zeros_like(dn)
        if arg.numel():
            bwd(an, dn, _np(pair_i), _np(pair_j), _np(arg), _np(grad.to(a.dtype)), g_a, g_d)
        return torch.from_numpy(g_a), torch.from_numpy(g_d), None, None, None, None, None


def self_collision_min(
    a: torch.Tensor,
    d: torch.Tensor,
    pair_i: torch.Tensor,
    pair_j: torch.Tensor,
    pair_r: torch.Tensor,
    pair_link: torch.Tensor,
    num_link_pairs: int,
) -> torch.Tensor:
    """Signed distance of every link pair: the minimum over its capsule pairs, differentiable.

    Args:
        a, d: (C, 3, B) capsule start points and axes ``b - a`` (CPU, float32 or float64).
        pair_i, pair_j: (Pp,) long capsule indices of the kept capsule pairs.
        pair_r: (Pp,) ``r_i + r_j``, same dtype as ``a``.
        pair_link: (Pp,) long, the link pair (row of the output) of each capsule pair.
        num_link_pairs: number of link pairs (rows); a row with no capsule pair stays +inf.

    Returns:
        (pairs, B) signed distances (negative: overlap). Gradients flow to ``a`` and ``d``
        through each row's minimising capsule pair, as in the torch path.
    """
    out: torch.Tensor = _SelfCollisionMin.apply(a, d, pair_i, pair_j, pair_r, pair_link, num_link_pairs)  # type: ignore[no-untyped-call]
    return out
