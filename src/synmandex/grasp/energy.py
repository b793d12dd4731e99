"""Differentiable energy terms of the grasp optimiser (paper eq. ``opt``), as pure kernels.

Every term maps batched tensors to a per-candidate energy (B,) and is differentiable in its
inputs, so autograd carries the gradient back through the hand's kinematics and the object's
SDF to the wrist pose and the joints.

Force-closure surrogate. ``Q_FC`` itself (:mod:`synmandex.grasp.wrench`) is a min over
facets of a convex hull: piecewise smooth and zero (flat) outside force closure, so it gives
no gradient where the optimiser needs one most. :func:`soft_fc_margin` replaces both the min
over the sphere of directions and the max over edge wrenches by temperature-controlled soft
versions on a fixed set of directions:

    h_soft(d) = tau_w * logsumexp_j(d . w_j / tau_w)              (soft support function)
    Q_soft    = -tau_d * log mean_i exp(-h_soft(d_i) / tau_d)      (soft min over directions)

``Q_soft`` approaches the support-function margin ``min_d max_j d . w_j`` as the
temperatures go to 0 and the directions get dense; unlike ``Q_FC`` it is negative (and keeps
improving) when the origin lies outside the wrench hull, i.e. it grades *how far* a grasp is
from force closure. We use ``L_FC = -Q_soft``. Why this and not DexGraspNet's net-wrench
energy ``|G n|^2`` (also provided, :func:`net_wrench_energy`): the net-wrench energy rewards
frictionless equilibrium of unit normal forces, which is neither necessary nor sufficient for
frictional force closure; the soft margin optimises a smooth version of the very metric the
admission gate tests, and is cheap (B x M x directions multiply-adds).
"""

from __future__ import annotations

import math

import torch

from synmandex.errors import ShapeError

__all__ = [
    "contact_distance_energy",
    "joint_limit_energy",
    "lowest_directions",
    "margin_energy",
    "net_wrench_energy",
    "penetration_energy",
    "separating_directions",
    "soft_fc_margin",
    "sphere_directions",
    "worst_directions",
]


#: ``exp`` arguments are clamped here: smaller terms are below float32's normal range (~1e-38),
#: where CPUs compute denormals 20x slower, and are negligible next to the largest term (1).
_LSE_FLOOR = -60.0


class _LogSumExp(torch.autograd.Function):
    """``logsumexp`` over the last axis, underflow-clamped, with the softmax saved for backward."""

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: torch.Tensor) -> torch.Tensor:
        m = x.detach().amax(dim=-1, keepdim=True)
        e = (x.detach() - m).clamp_(min=_LSE_FLOOR).exp_()
        total = e.sum(dim=-1, keepdim=True)
        ctx.save_for_backward(e.div_(total))  # softmax
        return (total.log_() + m).squeeze(-1)

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, g: torch.Tensor) -> torch.Tensor:
        (p,) = ctx.saved_tensors  # type: ignore[attr-defined]
        out: torch.Tensor = g.unsqueeze(-1) * p
        return out


def logsumexp_last(x: torch.Tensor) -> torch.Tensor:
    """``log sum exp`` over the last axis, (..., N) -> (...), differentiable.

    Equal to :func:`torch.logsumexp` up to terms ``exp(-60)`` times the largest, and several
    times faster on a CPU for the soft-margin shapes (a small last axis; no denormals).
    """
    out: torch.Tensor = _LogSumExp.apply(x)  # type: ignore[no-untyped-call]
    return out


def sphere_directions(
    n: int,
    dim: int = 6,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
) -> torch.Tensor:
    """``n`` fixed, seeded unit directions in R^dim, with each direction's antipode included.

    Args:
        n: number of directions (even; rounded up).
        dim: dimension (6 for wrenches).
        seed: seed of the fixed set.

    Returns:
        (n, dim) unit vectors.
    """
    gen = torch.Generator().manual_seed(seed)
    half = torch.randn((n + 1) // 2, dim, generator=gen, dtype=torch.float64)
    half = half / half.norm(dim=-1, keepdim=True)
    return torch.cat([half, -half]).to(device=device, dtype=dtype)


def soft_fc_margin(
    wrenches: torch.Tensor,
    directions: torch.Tensor,
    mask: torch.Tensor | None = None,
    tau_w: float = 0.02,
    tau_d: float = 0.02,
    weights: torch.Tensor | None = None,
    extra_directions: torch.Tensor | None = None,
    weight_scale: float | None = None,
) -> torch.Tensor:
    """Smooth force-closure margin ``Q_soft`` (see the module docstring).

    Args:
        wrenches: (B, M, 6) unit edge wrenches.
        directions: (Dir, 6) unit directions (:func:`sphere_directions`).
        mask: optional (B, M) bool; False wrenches are ignored.
        tau_w: temperature of the soft max over wrenches.
        tau_d: temperature of the soft min over directions.
        weights: optional (B, M) soft membership in (0, 1] of each wrench (e.g. how close its
            contact is to the surface):
            ``h_soft(d) = tau_w log sum_j exp((d.w_j + s log weight_j) / tau_w)``, i.e. about
            ``max_j (d.w_j + s log weight_j)``: a wrench with a small weight barely counts, and
            its gradient says "touch here".
        extra_directions: optional (B, K, 6) unit directions per candidate (e.g. its worst
            directions from :func:`worst_directions`), added to the shared set. A fixed set
            of a few hundred directions is far too sparse in 6-D to catch the narrow
            directions along which a grasp fails; the per-candidate worst ones are.
        weight_scale: ``s`` above, metres of support per unit log-weight (default ``tau_w``).
            Separate from ``tau_w`` so that a sharp soft max (small ``tau_w``, little bias from
            the number of wrenches) still discounts far regions strongly.

    Returns:
        (B,) soft margin; > 0 suggests force closure, larger is better.
    """
    if wrenches.ndim != 3 or wrenches.shape[-1] != 6:
        raise ShapeError(f"wrenches must have shape (B, M, 6), got {tuple(wrenches.shape)}")
    if directions.ndim != 2 or directions.shape[-1] != 6:
        raise ShapeError(f"directions must have shape (Dir, 6), got {tuple(directions.shape)}")
    B, M, _ = wrenches.shape
    n_dir = directions.shape[0]
    # logits_dj = d.w_j / tau_w + log weight_j (masked wrenches get a huge negative bias), formed
    # by one fused batched matmul-add: this is the stage's hottest kernel.
    bias = wrenches.new_zeros(B, M)
    if weights is not None:
        if weights.shape != wrenches.shape[:2]:
            raise ShapeError(
                f"weights must have shape {tuple(wrenches.shape[:2])}, got {tuple(weights.shape)}"
            )
        bias = torch.log(weights.clamp(min=1e-12)) * (
            (tau_w if weight_scale is None else weight_scale) / tau_w
        )
    if mask is not None:
        if mask.shape != wrenches.shape[:2]:
            raise ShapeError(f"mask must have shape {tuple(wrenches.shape[:2])}, got {tuple(mask.shape)}")
        bias = bias.masked_fill(~mask, -1e4 / tau_w)
    # (B, Dir, M): the soft max then reduces over the contiguous last axis.
    logits = torch.baddbmm(
        bias.unsqueeze(1), (directions / tau_w).expand(B, -1, -1), wrenches.transpose(1, 2)
    )
    h = tau_w * logsumexp_last(logits)  # (B, Dir) soft support function
    if extra_directions is not None:
        if extra_directions.ndim != 3 or extra_directions.shape[0] != B or extra_directions.shape[-1] != 6:
            raise ShapeError(
                f"extra_directions must have shape ({B}, K, 6), got {tuple(extra_directions.shape)}"
            )
        lx = torch.baddbmm(bias.unsqueeze(1), extra_directions / tau_w, wrenches.transpose(1, 2))  # (B, K, M)
        h = torch.cat([h, tau_w * logsumexp_last(lx)], dim=1)  # (B, Dir + K)
        n_dir = h.shape[1]
    q: torch.Tensor = -tau_d * (logsumexp_last(-h / tau_d) - math.log(n_dir))  # (B,)
    return q


@torch.no_grad()
def worst_directions(
    wrenches: torch.Tensor,
    start: torch.Tensor,
    weights: torch.Tensor | None = None,
    steps: int = 5,
    tau: float = 0.01,
    weight_scale: float | None = None,
    step_size: float = 0.1,
) -> torch.Tensor:
    """Per-candidate directions of smallest soft support: descent on the unit sphere.

    Minimises ``h(d) = tau log sum_j exp((d.w_j + s log weight_j) / tau)`` over unit ``d`` from each start
    by Riemannian gradient steps (the gradient ``sum_j softmax_j w_j``, projected onto the
    tangent space, then renormalised). The minimum of the (hard) support function over the
    sphere is the L1 Ferrari-Canny margin's support form, so these are the directions along
    which a grasp is weakest, or fails. Not differentiated.

    Args:
        wrenches: (B, M, 6) unit edge wrenches.
        start: (B, K, 6) unit start directions (e.g. the previous call's result).
        weights: optional (B, M) soft membership of each wrench (as in :func:`soft_fc_margin`).
        steps: descent steps.
        tau: temperature of the soft support.
        weight_scale: ``s``, as in :func:`soft_fc_margin` (default ``tau``).
        step_size: step length in radians per unit gradient.

    Returns:
        (B, K, 6) unit directions.
    """
    if start.ndim != 3 or start.shape[0] != wrenches.shape[0] or start.shape[-1] != 6:
        raise ShapeError(f"start must have shape ({wrenches.shape[0]}, K, 6), got {tuple(start.shape)}")
    w = wrenches.detach()
    s = tau if weight_scale is None else weight_scale
    bias = (
        torch.log(weights.detach().clamp(min=1e-12)).unsqueeze(1) * (s / tau)
        if weights is not None
        else w.new_zeros(w.shape[0], 1, w.shape[1])
    )  # (B, 1, M)
    d = start / start.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    for _ in range(steps):
        z = torch.baddbmm(bias, d / tau, w.transpose(1, 2))  # (B, K, M)
        p = (z - z.amax(dim=-1, keepdim=True)).clamp_(min=_LSE_FLOOR).exp_()
        p = p / p.sum(dim=-1, keepdim=True)  # softmax without denormals
        g = p @ w  # (B, K, 6) gradient of h
        g = g - (g * d).sum(-1, keepdim=True) * d  # tangent part
        d = d - step_size * g
        d = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    out: torch.Tensor = d
    return out


@torch.no_grad()
def separating_directions(
    wrenches: torch.Tensor, mask: torch.Tensor | None = None, iterations: int = 64
) -> tuple[torch.Tensor, torch.Tensor]:
    """Direction along which each wrench set fails force closure, by Gilbert's algorithm.

    Finds the point ``x`` of ``conv(w_j)`` nearest the origin (Gilbert's distance algorithm: move
    ``x`` towards the hull's support point in ``-x``, with an exact line search on the segment).
    When the origin lies outside the hull (no force closure), ``d = -x / |x|`` is the direction
    of least support, ``max_j d.w_j = -|x|``: the exact worst direction of the L1 margin, which
    no fixed direction set resolves reliably in 6-D. When the origin is inside (``|x| -> 0``)
    the returned distance is ~0 and the direction is arbitrary.

    Args:
        wrenches: (B, M, 6).
        mask: optional (B, M) bool of the wrenches that count (e.g. regions in contact).
        iterations: Gilbert steps (the distance converges to ~1e-3 of the hull's scale in a few
            dozen).

    Returns:
        ``(d, dist)``: (B, 6) unit directions and (B,) distances ``|x|`` (0 for a set with no
        wrench).
    """
    w = wrenches.detach()
    B, M, _ = w.shape
    m = torch.ones(B, M, dtype=torch.bool, device=w.device) if mask is None else mask
    cnt = m.sum(1, keepdim=True)  # (B, 1)
    x = (w * m.unsqueeze(-1)).sum(1) / cnt.clamp(min=1)  # (B, 6) the centroid, inside the hull
    inf = torch.finfo(w.dtype).max
    for _ in range(iterations):
        proj = (w @ x.unsqueeze(-1)).squeeze(-1).masked_fill(~m, inf)  # (B, M)
        s = torch.gather(w, 1, proj.argmin(1)[:, None, None].expand(-1, 1, 6)).squeeze(1)  # (B, 6)
        dx = s - x
        t = (-(x * dx).sum(-1) / (dx * dx).sum(-1).clamp(min=1e-30)).clamp(0.0, 1.0)  # (B,)
        x = x + t.unsqueeze(-1) * dx
    dist = x.norm(dim=-1) * (cnt.squeeze(1) > 0)
    d = -x / x.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return d, dist


def lowest_directions(
    wrenches: torch.Tensor,
    directions: torch.Tensor,
    k: int,
    weights: torch.Tensor | None = None,
    weight_scale: float = 0.03,
) -> torch.Tensor:
    """The ``k`` directions of ``directions`` (Dir, 6) of smallest support per candidate: (B, k, 6).

    Support ``max_j (d.w_j + weight_scale log weight_j)``, the hard form of :func:`soft_fc_margin`'s.
    """
    with torch.no_grad():
        proj = wrenches.detach() @ directions.T  # (B, M, Dir)
        if weights is not None:
            proj = proj + weight_scale * torch.log(weights.detach().clamp(min=1e-12)).unsqueeze(-1)
        h = proj.max(dim=1).values  # (B, Dir)
        idx = h.topk(min(k, directions.shape[0]), dim=1, largest=False).indices  # (B, k)
        return directions[idx]


def net_wrench_energy(p_com: torch.Tensor, n_in: torch.Tensor, characteristic_length: float) -> torch.Tensor:
    """DexGraspNet's force-closure energy ``|G n|^2``: net wrench of unit normal forces.

    Args:
        p_com: (B, K, 3) contact points relative to the centre of mass.
        n_in: (B, K, 3) unit normals into the object.
        characteristic_length: torque normalisation (metres).

    Returns:
        (B,).
    """
    if p_com.shape != n_in.shape or p_com.ndim != 3:
        raise ShapeError(f"p_com and n_in must be (B, K, 3), got {tuple(p_com.shape)}, {tuple(n_in.shape)}")
    force = n_in.sum(1)  # (B, 3)
    torque = torch.linalg.cross(p_com, n_in, dim=-1).sum(1) / characteristic_length  # (B, 3)
    out: torch.Tensor = (force**2).sum(-1) + (torque**2).sum(-1)
    return out


def penetration_energy(signed_dist: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Sum of penetration depths ``sum relu(-d)`` (metres) of points with signed distances ``d``.

    Args:
        signed_dist: (B, P), negative inside.
        mask: optional (B, P) bool.

    Returns:
        (B,).
    """
    pen = torch.relu(-signed_dist)
    if mask is not None:
        pen = pen * mask
    out: torch.Tensor = pen.sum(-1)
    return out


def margin_energy(dist: torch.Tensor, margin: float | torch.Tensor = 0.0) -> torch.Tensor:
    """Hinge on distances that must exceed ``margin``: ``sum relu(margin - d)``.

    Args:
        dist: (B, N) distances (e.g. self-collision pairs, hand-to-table).
        margin: required clearance (metres), one for all or (N,) one per distance.

    Returns:
        (B,).
    """
    out: torch.Tensor = torch.relu(margin - dist).sum(-1)
    return out


def contact_distance_energy(contact_dist: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Pull chosen contact points onto the surface: ``sum |d|``.

    Args:
        contact_dist: (B, K) signed distances of contact points to the object surface.
        mask: optional (B, K) bool of active contacts.

    Returns:
        (B,).
    """
    d = contact_dist.abs()
    if mask is not None:
        d = d * mask
    out: torch.Tensor = d.sum(-1)
    return out


def joint_limit_energy(q: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor) -> torch.Tensor:
    """``sum relu(q - upper) + relu(lower - q)``.

    Args:
        q: (B, J) joints.
        lower: (J,).
        upper: (J,).

    Returns:
        (B,).
    """
    if q.shape[-1:] != lower.shape or lower.shape != upper.shape:
        raise ShapeError(f"q (B, J) and limits (J,) disagree: {tuple(q.shape)}, {tuple(lower.shape)}")
    out: torch.Tensor = (torch.relu(q - upper) + torch.relu(lower - q)).sum(-1)
    return out
