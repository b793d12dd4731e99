"""The energy of eq. ``opt`` for a batch of grasp states, term by term.

    E = w_collision (w_pen E_pen + w_obj_in_hand E_obj + w_self E_self + w_hand_hand E_hh
                     + w_table E_table)
      + w_fc (-Q_soft) + w_contact E_contact
      + w_reg_wrist |T - T_init|^2 + w_reg_joints |q - q_init|^2 + w_limits E_limits

Contact regions: the links that carry contact candidates (pads and palm,
:class:`HandRegions`). A region's distance to the object is the smallest gap between its
link's capsules and the object surface, found at samples along the capsule axes (see
:func:`region_contacts`); the contact is the object surface point facing it, with the
object's normal. The *active* regions of a
candidate (thumb plus a few fingertips, sampled at initialisation) are pulled onto the surface
by ``E_contact`` and form the contact set of the force-closure surrogate ``Q_soft``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import torch

from synmandex.grasp.energy import (
    contact_distance_energy,
    joint_limit_energy,
    margin_energy,
    penetration_energy,
    soft_fc_margin,
)
from synmandex.grasp.problem import GraspProblem, HandRegions
from synmandex.grasp.state import GraspState
from synmandex.grasp.wrench import edge_wrenches
from synmandex.hands.collision import Capsules, capsule_capsule_distance, capsule_plane_distance
from synmandex.hands.model import HandFK, HandModel
from synmandex.objects.sdf import SDFGrid, SDFQuery


@dataclasses.dataclass(frozen=True)
class EnergyTerms:
    """Each term (B,), unweighted, and the weighted total (B,)."""

    pen: torch.Tensor
    obj_in_hand: torch.Tensor
    self_collision: torch.Tensor
    hand_hand: torch.Tensor
    table: torch.Tensor
    fc: torch.Tensor
    contact: torch.Tensor
    reg_wrist: torch.Tensor
    reg_joints: torch.Tensor
    limits: torch.Tensor
    total: torch.Tensor

    def means(self) -> dict[str, float]:
        """Batch means of every term, for logs and records."""
        return {f.name: float(getattr(self, f.name).detach().mean()) for f in dataclasses.fields(self)}


@dataclasses.dataclass(frozen=True)
class RegionContacts:
    """Per-region nearest contact points of one hand, (B, R, ...)."""

    points: torch.Tensor  # (B, R, 3) the link's capsule-surface point nearest the object
    sdf: torch.Tensor  # (B, R) its signed distance (negative: overlap)
    surface_points: torch.Tensor  # (B, R, 3) projected onto the surface
    normals_out: torch.Tensor  # (B, R, 3) object outward normal there


class _FirstOrderSDF(torch.autograd.Function):
    """SDF value differentiable to first order only; the gradient output is a constant."""

    @staticmethod
    def forward(
        ctx: torch.autograd.function.FunctionCtx, points: torch.Tensor, grid: SDFGrid
    ) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            q = grid.query(points)
        ctx.save_for_backward(q.grad)
        ctx.mark_non_differentiable(q.grad)
        return q.sdf, q.grad

    @staticmethod
    def backward(
        ctx: torch.autograd.function.FunctionCtx, g_sdf: torch.Tensor, _g_grad: torch.Tensor
    ) -> tuple[torch.Tensor, None]:
        (grad,) = ctx.saved_tensors  # type: ignore[attr-defined]
        return g_sdf.unsqueeze(-1) * grad, None


def sdf_first_order(grid: SDFGrid, points: torch.Tensor) -> SDFQuery:
    """SDF and gradient at ``points`` (..., 3), with ``d sdf / d points = grad`` and no second order.

    The value's gradient with respect to the points is the (analytic) SDF gradient, exactly
    as in :meth:`SDFGrid.query`; the returned ``grad`` is treated as a constant, so backward
    costs one multiply per point instead of differentiating the trilinear blend twice. Use it
    where only the values feed the energy (penetration over all capsule-axis samples), and the
    full :meth:`SDFGrid.query` where normals must carry curvature (the few contact points).
    """
    s, g = _FirstOrderSDF.apply(points, grid)  # type: ignore[no-untyped-call]
    return SDFQuery(s, g)


def _unit_normals(grad: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Unit SDF gradients (..., 3); where the gradient vanishes (on the medial axis of the
    interpolated grid, e.g. the axis of a cylinder deep inside it) the direction from the
    object-frame origin to the point, or +z, so that contact normals stay finite."""
    g_norm = grad.norm(dim=-1, keepdim=True)
    r = x.detach()
    r_norm = r.norm(dim=-1, keepdim=True)
    up = torch.zeros_like(r)
    up[..., 2] = 1.0
    fallback = torch.where(r_norm > 1e-9, r / r_norm.clamp(min=1e-9), up)
    return torch.where(g_norm > 1e-6, grad / g_norm.clamp(min=1e-6), fallback)


def region_contacts(
    regions: HandRegions,
    axis_sdf: torch.Tensor,
    axis_grad: torch.Tensor,
    axis_points: torch.Tensor,
    axis_r: torch.Tensor,
    samples: int,
    requery: SDFGrid | None = None,
) -> RegionContacts:
    """Contact of every region's link with the object, from its capsules' axis samples.

    A link's distance to the object is ``min (sdf(x) - r)`` over the axis samples ``x`` of
    its capsules (radius ``r``); the contact point is that sample's projection onto the
    capsule surface towards the object, ``x - r n`` (``n`` the SDF gradient), and the object's
    surface point facing it is ``x - sdf(x) n``.

    Args:
        regions: the hand's region tables.
        axis_sdf, axis_grad: (B, C*S) SDF and (B, C*S, 3) gradient at the axis samples.
        axis_points: (B, C*S, 3) the axis samples.
        axis_r: (C*S,) capsule radius per sample.
        samples: S, samples per capsule.
        requery: when given, the SDF and normal at each region's chosen sample are queried
            again from this grid with full (second-order) differentiability, so the contact
            normals follow the surface's curvature in the force-closure gradient while the
            dense samples use cheap first-order values.
    """
    B = axis_sdf.shape[0]
    caps = regions.capsule_table  # (R, Cmax), -1 padded
    s_idx = torch.arange(samples, device=caps.device)
    idx = (caps.clamp(min=0)[:, :, None] * samples + s_idx).reshape(caps.shape[0], -1)  # (R, Cmax*S)
    valid = (caps >= 0)[:, :, None].expand(-1, -1, samples).reshape(caps.shape[0], -1)
    gap = axis_sdf - axis_r  # (B, C*S) capsule surface to object
    g = torch.where(valid, gap[:, idx], torch.full_like(gap[:, idx], float("inf")))  # (B, R, Cmax*S)
    best = torch.gather(idx.expand(B, -1, -1), 2, g.argmin(dim=-1, keepdim=True)).squeeze(-1)  # (B, R)
    x = torch.gather(axis_points, 1, best.unsqueeze(-1).expand(-1, -1, 3))  # (B, R, 3)
    r = axis_r[best]
    if requery is not None:
        q = requery.query(x)
        s, grad = q.sdf, q.grad
        d = s - r
    else:
        d = torch.gather(gap, 1, best)  # (B, R)
        grad = torch.gather(axis_grad, 1, best.unsqueeze(-1).expand(-1, -1, 3))
        s = torch.gather(axis_sdf, 1, best)
    n_out = _unit_normals(grad, x)
    return RegionContacts(x - r.unsqueeze(-1) * n_out, d, x - s.unsqueeze(-1) * n_out, n_out)


def capsule_axis_points(hand: HandModel, fk: HandFK, samples: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Points along every capsule axis and the capsule radius at each: (B, C*S, 3), (C*S,).

    A capsule (segment a-b swept by a sphere of radius r) meets the object iff the object's
    SDF is below r somewhere on its axis, since the SDF is the distance to the surface. So
    ``relu(r - sdf(axis point))`` measures overlap in *both* directions (hand into object and
    object into hand) at the cost of a few SDF queries per capsule.
    """
    caps = hand.capsules(fk)
    return axis_points(caps.a, caps.b, caps.radius, samples)


def axis_points(
    a: torch.Tensor, b: torch.Tensor, radius: torch.Tensor, samples: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """``samples`` points along each capsule axis ``a``-``b`` (B, C, 3) and the radius at each:
    (B, C*S, 3), (C*S,)."""
    t = torch.linspace(0.0, 1.0, samples, dtype=a.dtype, device=a.device)  # (S,)
    pts = a[:, :, None] + t[:, None] * (b - a)[:, :, None]  # (B, C, S, 3)
    r = radius[:, None].expand(-1, samples).reshape(-1)  # (C*S,)
    return pts.reshape(pts.shape[0], -1, 3), r


def _mount_distances(problem: GraspProblem, state: GraspState, fks: Sequence[HandFK]) -> torch.Tensor:
    """(B, K) signed distances of each hand's mount capsules to the other hand's capsules and
    mount (two hands, :class:`~synmandex.grasp.problem.MountCapsules`)."""
    caps = [hand.capsules(fk) for hand, fk in zip(problem.opt_hands, fks, strict=True)]
    posed = [
        m.posed(hs.T_object_wrist) if m is not None else None
        for m, hs in zip(problem.mounts, state.hands, strict=True)
    ]
    out = []
    for h in (0, 1):
        mine, other = posed[h], caps[1 - h]
        if mine is None:
            continue
        a, b, r = mine
        d = capsule_capsule_distance(
            a[:, :, None], b[:, :, None], r[:, None], other.a[:, None], other.b[:, None], other.radius[None]
        )  # (B, M, C_other)
        out.append(d.flatten(1))
        theirs = posed[1 - h]
        if h == 0 and theirs is not None:  # mount-mount once
            a1, b1, r1 = theirs
            d = capsule_capsule_distance(
                a[:, :, None], b[:, :, None], r[:, None], a1[:, None], b1[:, None], r1[None]
            )
            out.append(d.flatten(1))
    return torch.cat(out, 1)


def hand_fks(problem: GraspProblem, state: GraspState) -> list[HandFK]:
    """Forward kinematics of every hand in the object frame (joints as given, no limit check)."""
    return [
        hand.forward_kinematics(hs.q, hs.T_object_wrist, limits="ignore")
        for hand, hs in zip(problem.hands, state.hands, strict=True)
    ]


def _opt_fks(problem: GraspProblem, state: GraspState) -> list[HandFK]:
    return [
        hand.forward_kinematics(hs.q, hs.T_object_wrist, limits="ignore")
        for hand, hs in zip(problem.opt_hands, state.hands, strict=True)
    ]


@dataclasses.dataclass(frozen=True)
class WrenchProbe:
    """The force-closure surrogate's inputs of a batch, detached: for the worst-direction search.

    Attributes:
        wrenches: (B, M, 6) unit edge wrenches of every region of every hand.
        weights: (B, M) their soft in-contact weights.
    """

    wrenches: torch.Tensor
    weights: torch.Tensor


def evaluate_energy(
    problem: GraspProblem,
    state: GraspState,
    init: GraspState,
    worst_directions: torch.Tensor | None = None,
) -> EnergyTerms:
    """All energy terms of a batch (differentiable w.r.t. ``state``).

    Args:
        problem: from :func:`~synmandex.grasp.problem.build_grasp_problem`.
        state: current variables.
        init: the initial (seed) variables for the regulariser ``|q - q_init|^2``.
        worst_directions: optional (B, K, 6) per-candidate wrench-space directions added to
            the surrogate's fixed set (see :func:`~synmandex.grasp.energy.worst_directions`).
    """
    return evaluate_energy_and_wrenches(problem, state, init, worst_directions)[0]


def evaluate_energy_and_wrenches(
    problem: GraspProblem,
    state: GraspState,
    init: GraspState,
    worst_directions: torch.Tensor | None = None,
) -> tuple[EnergyTerms, WrenchProbe]:
    """:func:`evaluate_energy` plus the detached wrenches it used (for the direction search)."""
    w = problem.config.energy
    soft_m = w.fc_contact_soft_m
    B = state.batch_size
    zero = torch.zeros(B, dtype=problem.dtype, device=problem.device)
    fks = _opt_fks(problem, state)
    pen = zero.clone()
    obj_in = zero.clone()
    self_c = zero.clone()
    table_e = zero.clone()
    contact = zero.clone()
    reg_w = zero.clone()
    reg_j = zero.clone()
    limits = zero.clone()
    p_list, n_list, m_list, wt_list = [], [], [], []
    obj_pts = problem.opt_object_points.expand(B, -1, -1)  # (B, P, 3)
    for h, (hand, hs, fk) in enumerate(zip(problem.opt_hands, state.hands, fks, strict=True)):
        axis_pts, axis_r = capsule_axis_points(hand, fk, w.capsule_samples)  # (B, C*S, 3), (C*S,)
        aq = sdf_first_order(problem.sdf, axis_pts)
        overlap = aq.sdf - axis_r - w.collision_margin_m  # (B, C*S)
        pen = pen + penetration_energy(overlap)  # capsule-object overlap, both directions
        if w.w_obj_in_hand > 0:
            obj_in = obj_in + penetration_energy(hand.signed_distance(fk, obj_pts))  # object into hand
        self_c = self_c + margin_energy(hand.self_collision_distance(fk), w.collision_margin_m)
        if problem.table is not None:
            n_table = torch.tensor(problem.table.normal, dtype=problem.dtype, device=problem.device)
            dist = hand.plane_distance(fk, n_table, problem.table.offset)  # (B, C)
            table_e = table_e + margin_energy(dist, problem.table_margins[h])
        rc = region_contacts(
            problem.regions[h], aq.sdf, aq.grad, axis_pts, axis_r, w.capsule_samples, requery=problem.sdf
        )
        act = hs.active_regions  # (B, R)
        contact = contact + contact_distance_energy(rc.sdf, act)
        p_list.append(rc.surface_points - problem.com)
        n_list.append(-rc.normals_out)
        m_list.append(act)
        # Soft "in contact" weight: ~1 at the surface, ~0 a centimetre away.
        wt_list.append(torch.sigmoid((soft_m - rc.sdf) / (0.4 * soft_m)))
        mount = problem.mounts[h] if problem.mounts else None
        if mount is not None:
            ma, mb, mr = mount.posed(hs.T_object_wrist)  # (B, M, 3) x 2, (M,)
            m_pts, m_r = axis_points(ma, mb, mr, w.capsule_samples)  # (B, M*S, 3), (M*S,)
            m_sdf = sdf_first_order(problem.sdf, m_pts).sdf
            pen = pen + penetration_energy(m_sdf - m_r - w.collision_margin_m)
            if problem.table is not None:
                m_caps = Capsules(ma, mb, mr, torch.zeros_like(mr, dtype=torch.long))
                dist = capsule_plane_distance(m_caps, n_table, problem.table.offset)
                table_e = table_e + margin_energy(dist, problem.config.energy.table_margin_m)
        ini = init.hands[h]
        reg_w = reg_w + ((hs.t_object_wrist - ini.t_object_wrist) ** 2).sum(-1)
        reg_w = reg_w + 0.01 * ((hs.rot6d_object_wrist - ini.rot6d_object_wrist) ** 2).sum(-1)
        reg_j = reg_j + ((hs.q - ini.q) ** 2).sum(-1)
        lo = hand.lower.to(problem.device, problem.dtype)
        hi = hand.upper.to(problem.device, problem.dtype)
        limits = limits + joint_limit_energy(hs.q, lo, hi)
    hh = zero.clone()
    if problem.num_hands == 2:
        d = problem.opt_hands[0].hand_hand_distance(fks[0], problem.opt_hands[1], fks[1])  # (B, C0, C1)
        hh = margin_energy(d.flatten(1), w.collision_margin_m)
        if problem.mounts:
            hh = hh + margin_energy(_mount_distances(problem, state, fks), w.collision_margin_m)
    p = torch.cat(p_list, dim=1)  # (B, R_all, 3)
    n_in = torch.cat(n_list, dim=1)
    wr = edge_wrenches(p, n_in, problem.radius, problem.config.gates.mu, 4)  # (B, R_all * 4, 6)
    # only the active regions count in the surrogate when fc_active_only
    wmask = torch.cat(m_list, dim=1).repeat_interleave(4, dim=1) if w.fc_active_only else None
    wts = torch.cat(wt_list, dim=1).repeat_interleave(4, dim=1)  # (B, R_all * 4)
    fc = -soft_fc_margin(
        wr,
        problem.fc_directions,
        wmask,
        tau_w=w.fc_tau_wrench,
        tau_d=w.fc_tau,
        weights=wts,
        extra_directions=worst_directions,
        weight_scale=w.fc_weight_scale,
    )
    coll = (
        w.w_pen * pen
        + w.w_obj_in_hand * obj_in
        + w.w_self * self_c
        + w.w_hand_hand * hh
        + w.w_table * table_e
    )
    total = (
        w.w_collision * coll
        + w.w_fc * fc
        + w.w_contact * contact
        + w.w_reg_wrist * reg_w
        + w.w_reg_joints * reg_j
        + w.w_limits * limits
    )
    terms = EnergyTerms(pen, obj_in, self_c, hh, table_e, fc, contact, reg_w, reg_j, limits, total)
    probe_w = wts if wmask is None else wts * wmask
    return terms, WrenchProbe(wr.detach(), probe_w.detach())
