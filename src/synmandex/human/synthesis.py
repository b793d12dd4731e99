"""Taxonomy-driven human grasp synthesis on a prepared object, with pre-grasps.

The object rests on a table in its most stable pose (``obj.stable_poses[0]``,
:func:`table_frame`); everything is computed and stored in the object frame. Steps (all
batched over B candidates, one seeded ``torch.Generator``):

1. **Targets**: for every graspable functional part, :func:`~synmandex.human.taxonomy.choose_types`
   gives the suited types; a candidate draws a (part, type) pair, then a surface sample inside
   the part's box (+5 mm) whose normal suits the type's approach relative to the table's
   ``up`` (never from below, ``n . up > -0.3``; ``top``: > 0.6; ``side``: across the part's
   long axis or ``up``) and that lies further than 2 cm from every part left free.
2. **Wrist**: palm normal (+z of the wrist frame) along ``-n``; fingers (+x) across the
   part's long axis for wrap and hook types (``x = axis x n``, either sign), else a random
   direction in the tangent plane; +-15 degrees of random roll; fingers pointing up are
   turned round (the forearm would be under the table).
3. **Approach**: the type's anchor (palm centre, or where the active fingertips meet in the
   closed pose) is put at ``p + d n`` for the smallest ``d`` of a ladder (-3 cm to +8 cm in
   1 cm steps, then one 5 mm refinement) at which the approaching hand (flat fingers and the
   pre-shaped thumb for palm types; the pre-shape for tip types) touches neither object nor
   table (<= ``close_tol_m``), plus the type's stand-off.
4. **Closing by contact**: each digit walks its own path, from the flat pose (``s = -1``)
   through the pre-shape (``s = 0``) along the synergy ``preshape + s (closed - preshape)``
   to the target (``s = 1``) and, unless the type leaves it free, on to ``close_beyond``
   (clamped to the limits); ``s`` is the last of ``close_levels`` levels before that digit
   penetrates, refined by ``bisect_steps`` bisections. Power types then flex each digit's
   distal joints on until they touch as well.
5. **Checks**: skin penetration into object or table <= ``max_penetration_m``; the type's
   contacts (digit or palm skin within ``contact_m``); curled fingers for power types; the
   type's thumb opposition (:func:`thumb_opposition`); wrist and forearm above the table.
   Penetration and contact are measured per capsule as ``r - sdf(c)`` at 9 points ``c`` along
   its axis (an upper bound on the depth of any skin point; see :func:`~synmandex.human.contact.skin_wrist`).
6. **Pre-grasp** (the frame 0.2 s before contact): wrist backed off ``backoff_m`` along the
   approach (-z of the wrist), joints ``start + pre_close (grasp - start)`` with ``start`` the
   pre-shape (or the flat pose for a digit that had to open), projected into the posture
   prior's 95 % region (``pregrasp_posture``); it must pass the same penetration and arm
   checks.
7. **Selection**: of the candidates that pass, the ones with the most human-like finger
   posture under the posture prior (:mod:`synmandex.human.posture`, ``posture="rank"``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.human import anthropometry as anth
from synmandex.human.config import SynthConfig as SynthConfig
from synmandex.human.contact import AXIS_SAMPLES as AXIS_SAMPLES
from synmandex.human.contact import CONTACT_NAMES as CONTACT_NAMES
from synmandex.human.contact import THUMB_DISTAL as THUMB_DISTAL
from synmandex.human.contact import Table as Table
from synmandex.human.contact import (
    arm_clear,
    axis_radii,
    group_min,
    scene_sdf,
    skin_wrist,
    to_object,
)
from synmandex.human.contact import contact_rule as contact_rule
from synmandex.human.contact import table_frame as table_frame
from synmandex.human.contact import thumb_opposition as thumb_opposition
from synmandex.human.grasp_set import FORMAT_VERSION as FORMAT_VERSION
from synmandex.human.grasp_set import HumanGraspSet as HumanGraspSet
from synmandex.human.grasp_set import load_grasp_set as load_grasp_set
from synmandex.human.grasp_set import prior_feature_names as prior_feature_names
from synmandex.human.grasp_set import save_grasp_set as save_grasp_set
from synmandex.human.grasp_set import to_prior_data as to_prior_data
from synmandex.human.hand_model import HumanHand
from synmandex.human.posture import PosturePrior, default_posture_prior
from synmandex.human.skin import capsule_sdf, capsule_surface_points
from synmandex.human.taxonomy import (
    DOF_GROUPS,
    FINGER_GROUPS,
    FREE_MARGIN_M,
    FREE_ROLES,
    GRASP_TYPES,
    MIN_OPPOSITION,
    TYPE_NAMES,
    choose_types,
)
from synmandex.objects import FunctionalPart, PreparedObject

__all__ = [
    "CONTACT_NAMES",
    "THUMB_DISTAL",
    "HumanGraspSet",
    "SynthConfig",
    "contact_rule",
    "load_grasp_set",
    "save_grasp_set",
    "synthesize_grasps",
    "table_frame",
    "thumb_opposition",
    "to_prior_data",
]

#: A target: a part, a grasp type and an optional (P,) mask over the surface samples.
Spec = tuple[FunctionalPart, str, "np.ndarray | None"]


# ---------------------------------------------------------------------------------------
# Kernels


def _wrist_frames(n: torch.Tensor, x_hint: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) wrist rotations: z = -n, x = the part of ``x_hint`` orthogonal to z."""
    z = -n
    x = x_hint - (x_hint * z).sum(-1, keepdim=True) * z  # (B, 3)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    y = torch.linalg.cross(z, x)
    return torch.stack([x, y, z], dim=-1)  # columns (B, 3, 3)


_DOF_IDX = {n: i for i, n in enumerate(anth.DOF_NAMES)}


@dataclasses.dataclass(frozen=True)
class _Candidates:
    """B candidates of one hand side: types, anchors, approach normals, wrist rotations."""

    type_idx: torch.Tensor  # (B,)
    p: torch.Tensor  # (B, 3) surface points
    n: torch.Tensor  # (B, 3) outward normals
    R: torch.Tensor  # (B, 3, 3) R_object_wrist
    shape: torch.Tensor  # (B, S)
    part: list[str]


def _place_and_close(
    hand: HumanHand, obj: PreparedObject, cand: _Candidates, cfg: SynthConfig
) -> dict[str, Any]:
    """Approach, close and check B candidates; returns per-candidate tensors and ``ok`` (B,)."""
    B = cand.p.shape[0]
    table = table_frame(obj, cfg.table)
    types = [GRASP_TYPES[TYPE_NAMES[int(i)]] for i in cand.type_idx]
    q0 = torch.tensor(np.stack([t.preshape for t in types]), dtype=torch.float32)  # (B, D)
    q1 = torch.tensor(np.stack([t.closed for t in types]), dtype=torch.float32)  # (B, D)
    lower, upper = hand.limits(torch.float32)
    n_caps = len(hand.capsule_names)

    # Approach ladder with the pre-shape: the anchor goes to p + d n.
    fk0, pts0 = skin_wrist(hand, q0, cand.shape)
    rad = axis_radii(hand, cand.shape)  # (B, P)
    kp0 = fk0.keypoints  # (B, 21, 3)
    palm_c = kp0[:, [0, 5, 9, 13, 17]].mean(1)  # (B, 3)
    tips = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "pinky": 20}
    # Tip-anchored types aim the point where the active tips meet in the *closed* pose at the
    # target (the ladder below then backs it off until the open hand fits around the object),
    # so thumb and fingers converge on the object from opposite sides.
    kp1 = hand.forward(q1, cand.shape).keypoints  # (B, 21, 3)
    anchors = []
    for b, t in enumerate(types):
        if t.anchor == "palm":
            anchors.append(palm_c[b])
        else:
            active = t.active if len(t.active) >= 2 else ("thumb", "index", "middle")
            anchors.append(kp1[b, [tips[a] for a in active]].mean(0))
    anchor = torch.stack(anchors)  # (B, 3)
    d_lad = torch.arange(-0.03, 0.0801, 0.01, dtype=torch.float32)  # (Ld,) coarse ladder
    Ld = d_lad.shape[0]
    t_base = cand.p - torch.einsum("bij,bj->bi", cand.R, anchor)  # (B, 3)

    # Palm-anchored types approach with the flat hand (the start of every digit's path) until
    # it touches; tip-anchored types with the pre-shaped hand (it must enclose the object).
    is_palm = torch.tensor([t.anchor == "palm" for t in types])  # (B,)
    # The flat fingers with the thumb already in its pre-shape (abducted away from the palm's
    # plane): the palm stops where the thumb still fits beside the object, so the thumb can
    # close around it instead of being pinned flat against the surface by the palm.
    q_app = torch.zeros_like(q0)  # (B, D)
    q_app[:, list(DOF_GROUPS["thumb"])] = q0[:, list(DOF_GROUPS["thumb"])]
    _, pts_flat = skin_wrist(hand, q_app, cand.shape)
    pts_app = torch.where(is_palm[:, None, None], pts_flat, pts0)  # (B, P, 3)

    def approach_pen(d: torch.Tensor) -> torch.Tensor:
        """(B, M) offsets along n -> (B, M) deepest penetration of the approaching hand."""
        M = d.shape[1]
        t_lad = t_base[:, None] + d[..., None] * cand.n[:, None]  # (B, M, 3)
        p_obj = to_object(
            cand.R.repeat_interleave(M, 0), t_lad.reshape(-1, 3), pts_app.repeat_interleave(M, 0)
        )  # (B * M, P, 3)
        return torch.relu(rad.repeat_interleave(M, 0) - scene_sdf(obj, table, p_obj)).amax(-1).reshape(B, M)

    free = approach_pen(d_lad[None].expand(B, -1)) <= cfg.close_tol_m  # (B, Ld)
    first = torch.where(free.any(1), free.float().argmax(1), torch.full((B,), Ld - 1))  # (B,)
    d_first = d_lad[first]  # (B,)
    d_half = (d_first - 0.005)[:, None]  # (B, 1) one refinement step
    closer = (approach_pen(d_half)[:, 0] <= cfg.close_tol_m) & (first > 0)
    d_first = torch.where(closer, d_half[:, 0], d_first)
    standoff = torch.tensor([t.standoff_m for t in types], dtype=torch.float32)
    d = d_first + standoff  # (B,)
    t_wrist = t_base + d[:, None] * cand.n  # (B, 3)

    # Per-digit closing ladder along the synergy, then bisection. A digit the type does not
    # leave free keeps closing past its target (the synergy extrapolated, clamped to the
    # limits) until its skin touches: s in [-1, 2] instead of [-1, 1].
    delta = q1 - q0  # (B, D)
    digit_caps = [FINGER_GROUPS[g] for g in DOF_GROUPS]
    dof_mask = torch.zeros(5, q0.shape[1])
    for k, idx in enumerate(DOF_GROUPS.values()):
        dof_mask[k, list(idx)] = 1.0
    digits = list(DOF_GROUPS)
    free = torch.tensor([[d in t.free for d in digits] for t in types])  # (B, 5)
    s_max = torch.where(free, torch.ones(()), torch.full((), cfg.close_beyond))  # (B, 5)

    def digit_pose(s: torch.Tensor) -> torch.Tensor:
        """s (M, 5) per-digit path parameter -> (M, D) poses (M a multiple of B).

        s < 0 opens the digit from the pre-shape toward the flat pose (s = -1), s > 0 closes it
        along the synergy toward ``closed`` (s = 1) and beyond (s > 1, clamped to the limits)."""
        rep = s.shape[0] // B
        s_d = s @ dof_mask  # (M, D)
        q0r = q0.repeat(rep, 1)
        q = q0r + torch.relu(s_d) * delta.repeat(rep, 1) + torch.clamp(s_d, max=0.0) * q0r
        return torch.minimum(torch.maximum(q, lower), upper)

    def digit_pen(q: torch.Tensor) -> torch.Tensor:
        """(M, D) poses for candidates repeated M / B times -> (M, 5) penetration per digit."""
        rep = q.shape[0] // B
        _, pts = skin_wrist(hand, q, cand.shape.repeat(rep, 1))
        dist = scene_sdf(
            obj, table, to_object(cand.R.repeat(rep, 1, 1), t_wrist.repeat(rep, 1), pts)
        )  # (M, P)
        per_cap = torch.relu(rad.repeat(rep, 1) - dist).reshape(dist.shape[0], n_caps, -1).amax(-1)  # (M, C)
        return torch.stack([per_cap[:, list(c)].amax(-1) for c in digit_caps], dim=-1)  # (M, 5)

    def ladder(path: Any, s_lo: torch.Tensor, s_hi: torch.Tensor, L: int, n_bisect: int) -> torch.Tensor:
        """Per digit, the last path parameter in [s_lo, s_hi] (B, 5) before it penetrates more
        than ``close_tol_m``: ``close_levels`` levels, then ``bisect_steps`` bisections.
        ``path`` maps (M, 5) parameters to (M, D) poses."""
        u = torch.linspace(0.0, 1.0, L)  # (L,)
        s_l = s_lo[None] + u[:, None, None] * (s_hi - s_lo)[None]  # (L, B, 5) level-major
        pen_l = digit_pen(path(s_l.reshape(L * B, 5))).reshape(L, B, 5) <= cfg.close_tol_m
        n_ok = torch.cumprod(pen_l.int(), dim=0).bool().sum(0)  # (B, 5) levels passed
        idx = (n_ok - 1).clamp_min(0)
        lo = torch.gather(s_l, 0, idx[None]).squeeze(0)  # n_ok = 0: even the start penetrates
        hi = torch.where(n_ok < L, torch.gather(s_l, 0, n_ok.clamp_max(L - 1)[None]).squeeze(0), s_hi)
        for _ in range(n_bisect):
            mid = 0.5 * (lo + hi)
            good = digit_pen(path(mid)) <= cfg.close_tol_m  # (B, 5)
            lo = torch.where(good, mid, lo)
            hi = torch.where(good, hi, mid)
        return torch.where(n_ok >= L, s_hi, lo)  # (B, 5)

    s_lo = torch.full((B, 5), -1.0)  # the approach pose: flat fingers; a palm type's thumb pre-shaped
    s_lo[:, 0] = torch.where(is_palm, 0.0, -1.0)
    s = ladder(digit_pose, s_lo, s_max, cfg.close_levels, cfg.bisect_steps)  # (B, 5)
    q = digit_pose(s)  # (B, D)

    # Distal wrap (power types): with the proximal joint of each digit held where the digit
    # stopped, its distal joints keep flexing (toward their upper limits) until they touch too.
    wrap = torch.tensor([t.wrap_distal for t in types])[:, None] & ~free  # (B, 5)
    distal = torch.zeros(5, q0.shape[1])
    for k, digit in enumerate(digits):
        joints = ("mcp_flex", "ip_flex") if digit == "thumb" else ("pip_flex", "dip_flex")
        for nm in joints:
            distal[k, hand.dof_names.index(f"{digit}_{nm}")] = 1.0
    q_a = q

    def distal_pose(s_d: torch.Tensor) -> torch.Tensor:
        rep = s_d.shape[0] // B
        qa = q_a.repeat(rep, 1)
        return qa + (s_d @ distal) * (upper - qa)  # (M, D), inside the limits

    s2 = ladder(distal_pose, torch.zeros(B, 5), wrap.float(), 5, 3)  # (B, 5); 0 where no wrap
    q = distal_pose(s2)

    T = torch.eye(4).repeat(B, 1, 1)
    T[:, :3, :3] = cand.R
    T[:, :3, 3] = t_wrist
    fk, pts = skin_wrist(hand, q, cand.shape)
    p_final = to_object(cand.R, t_wrist, pts)  # (B, P, 3)
    dist = obj.sdf.query(p_final).sdf - rad  # (B, P) skin-to-object distance (contacts)
    penetration = torch.relu(-dist).amax(-1)  # (B,) into the object
    into_table = torch.relu(rad - scene_sdf(obj, table, p_final)).amax(-1)  # (B,) object or table
    contacts = group_min(dist, n_caps) <= cfg.contact_m  # (B, 6)
    kp = to_object(cand.R, t_wrist, fk.keypoints)  # (B, 21, 3)
    tip_contact = dist.reshape(B, n_caps, -1)[:, THUMB_DISTAL].amin(-1) <= cfg.contact_m  # (B,)
    rules = [t.opposition for t in types]
    opposition = thumb_opposition(obj, kp, contacts, rules, cand.n, tip_contact)  # (B,)
    fails: dict[str, torch.Tensor] = {"penetration": into_table > cfg.max_penetration_m}
    fails["contacts"] = torch.tensor(
        [not contact_rule(t, c) for t, c in zip(types, contacts.tolist(), strict=True)]
    )
    # A wrap holds with curled fingers: a finger of a wrap type lying flat on a face (MCP + PIP
    # + DIP under ``min_wrap_flex_deg``) is not closed onto the object.
    flat = (q[:, _FINGER_FLEX].reshape(B, 4, 3).sum(-1) < math.radians(cfg.min_wrap_flex_deg)) & contacts[
        :, 1:5
    ]
    is_wrap = torch.tensor([t.wrap_distal for t in types])
    fails["flat_fingers"] = is_wrap & flat.any(1)
    min_opp = torch.tensor([MIN_OPPOSITION[t.opposition] for t in types])
    fails["opposition"] = (
        (opposition < min_opp) if cfg.require_opposition else torch.zeros(B, dtype=torch.bool)
    )
    posture_d2 = cfg_posture(cfg).mahalanobis2(q.double()).float() if cfg.posture != "off" else torch.zeros(B)
    fails["posture"] = torch.zeros(B, dtype=torch.bool)
    if cfg.posture == "reject":
        fails["posture"] = posture_d2 > cfg_posture(cfg).threshold(cfg.posture_level)

    # Pre-grasp: back off along the approach, open toward the pre-shape.
    q_start = torch.where((s @ dof_mask) >= 0, q0, torch.zeros_like(q0))  # start of each digit's path
    q_pre = q_start + cfg.pre_close * (q - q_start)
    if cfg.pregrasp_posture == "project":  # off the object: a relaxed, human-like finger posture
        q_pre = cfg_posture(cfg).project(q_pre.double(), cfg.posture_level).to(q_pre.dtype)
    t_pre = t_wrist + cfg.backoff_m * cand.n
    fk_pre, pts_pre = skin_wrist(hand, q_pre, cand.shape)
    pen_pre = torch.relu(rad - scene_sdf(obj, table, to_object(cand.R, t_pre, pts_pre))).amax(-1)
    fails["pregrasp"] = pen_pre > cfg.max_penetration_m
    # The arm comes from above or the side: wrist and a forearm point behind it above the table.
    fails["arm"] = ~(arm_clear(table, cand.R, t_wrist, cfg) & arm_clear(table, cand.R, t_pre, cfg))
    ok = ~torch.stack(list(fails.values())).any(0)  # (B,)
    T_pre = T.clone()
    T_pre[:, :3, 3] = t_pre
    kp_pre = to_object(cand.R, t_pre, fk_pre.keypoints)
    return {
        "ok": ok,
        "fails": fails,
        "T": T,
        "q": q,
        "kp": kp,
        "T_pre": T_pre,
        "q_pre": q_pre,
        "kp_pre": kp_pre,
        "pen": penetration,
        "contacts": contacts,
        "opposition": opposition,
        "posture_d2": posture_d2,
        "caps_obj": hand.capsules(fk),
        "R": cand.R,
        "t": t_wrist,
    }


_POSTURE: dict[str, PosturePrior] = {}


def cfg_posture(cfg: SynthConfig) -> PosturePrior:
    """The posture prior of ``cfg`` (loaded once per process)."""
    key = cfg.posture_path or ""
    if key not in _POSTURE:
        _POSTURE[key] = default_posture_prior(cfg.posture_path or None)
    return _POSTURE[key]


#: Pose columns of the MCP, PIP and DIP flexion of index, middle, ring and little finger.
_FINGER_FLEX = [
    i
    for f in ("index", "middle", "ring", "pinky")
    for j in ("mcp", "pip", "dip")
    for i in [_DOF_IDX[f"{f}_{j}_flex"]]
]


# ---------------------------------------------------------------------------------------
# Targets


def _free_mask(obj: PreparedObject, pts: np.ndarray) -> np.ndarray:
    """(P,) True where a surface point is further than FREE_MARGIN_M from every free part."""
    keep = np.ones(len(pts), dtype=bool)
    if obj.metadata is None:
        return keep
    has_lid = any(p.role == "lid" for p in obj.metadata.parts)
    for part in obj.metadata.parts:
        if part.role not in FREE_ROLES or (part.role == "opening" and has_lid):
            continue  # a lid covers the opening: touching it is fine
        o = np.asarray(part.origin)
        if part.kind == "axis":
            keep &= np.linalg.norm(pts - o, axis=1) > FREE_MARGIN_M + 0.005
        else:
            he = np.asarray(part.half_extents) + 0.002  # a region part: its own box
            keep &= ~(np.abs(pts - o) <= he).all(axis=1)
    return keep


def _part_long_axis(part: FunctionalPart) -> np.ndarray | None:
    he = np.asarray(part.half_extents)
    order = np.argsort(he)
    if he[order[2]] < 1.3 * he[order[1]]:
        return None
    axis = np.zeros(3)
    axis[order[2]] = 1.0
    return axis


def _whole_object_part(obj: PreparedObject) -> FunctionalPart:
    lo, hi = obj.mesh.bounds
    return FunctionalPart(
        "object", "grip", "region", tuple((lo + hi) / 2), (1.0, 0.0, 0.0), tuple((hi - lo) / 2)
    )


def _targets(obj: PreparedObject, types: tuple[str, ...]) -> list[tuple[FunctionalPart, str]]:
    """(part, type) pairs the object allows, in a fixed order."""
    parts = list(obj.metadata.parts) if obj.metadata is not None else []
    out = [(p, t) for p in parts if p.kind == "region" for t in choose_types(p.role, p.half_extents)]
    if not out:
        whole = _whole_object_part(obj)
        out = [(whole, t) for t in choose_types("grip", whole.half_extents)]
    if types:
        out = [(p, t) for p, t in out if t in types]
        if not out:
            whole = _whole_object_part(obj)
            out = [(whole, t) for t in types]
    return out


_WRAP_TYPES = ("large_diameter", "small_diameter")
_AXIS_TYPES = ("large_diameter", "small_diameter", "hook", "lateral_pinch")


def _point_mask(
    obj: PreparedObject,
    part: FunctionalPart,
    tname: str,
    up: np.ndarray,
    extra: np.ndarray | None = None,
) -> np.ndarray:
    """(P,) surface samples a candidate of type ``tname`` on ``part`` may target: inside the
    part's box, a normal that suits the approach relative to the table's ``up`` (never from
    below: ``n . up > -0.3``; ``top``: > 0.6; ``side``: |n . axis| < 0.7 with ``axis`` the part's
    long axis for wraps and hooks, else ``up``), clear of free parts."""
    pts = obj.surface_points.numpy().astype(np.float64)
    nrm = obj.surface_normals.numpy().astype(np.float64)
    he = np.asarray(part.half_extents) + 0.005
    inside = (np.abs(pts - np.asarray(part.origin)) <= he).all(axis=1)
    approach = GRASP_TYPES[tname].approach
    nz = nrm @ up
    ok_n = nz > -0.3
    if approach == "side":
        axis = _part_long_axis(part) if tname in _AXIS_TYPES else None
        ok_n &= np.abs(nrm @ (axis if axis is not None else up)) < 0.7
    elif approach == "top":
        ok_n &= nz > 0.6
    if part.role == "handle":
        ok_n &= nrm @ np.asarray(part.direction) > 0.0
    mask = inside & ok_n & _free_mask(obj, pts)
    if extra is not None:
        mask &= extra
    return np.asarray(mask, dtype=bool)


def _draw_candidates(
    obj: PreparedObject,
    hand: HumanHand,
    specs: list[Spec],
    count: int,
    cfg: SynthConfig,
    gen: torch.Generator,
) -> _Candidates | None:
    """``count`` candidates drawn uniformly over the ``(part, type, point mask)`` specs."""
    pts = obj.surface_points
    nrm = obj.surface_normals
    up = table_frame(obj, cfg.table)[0].double().numpy()
    masks = [_point_mask(obj, p, t, up, extra) for p, t, extra in specs]
    usable = [i for i, m in enumerate(masks) if m.any()]
    if not usable or count <= 0:
        return None
    pick = torch.randint(len(usable), (count,), generator=gen)
    idx, type_idx, x_hint, parts = [], [], [], []
    u = torch.rand(count, 2, generator=gen)
    for b in range(count):
        spec = usable[int(pick[b])]
        part, tname, _ = specs[spec]
        allowed = np.flatnonzero(masks[spec])
        i = int(allowed[int(u[b, 0] * len(allowed)) % len(allowed)])
        idx.append(i)
        type_idx.append(TYPE_NAMES.index(tname))
        parts.append(part.name)
        axis = _part_long_axis(part)
        n_b = nrm[i].double().numpy()
        ang = float(u[b, 1]) * 2 * np.pi
        if axis is not None and tname in _AXIS_TYPES:
            h = np.cross(axis, n_b)
            if np.linalg.norm(h) > 0.3:
                h = h / np.linalg.norm(h) * (1.0 if u[b, 1] < 0.5 else -1.0)
                ang = (float(u[b, 1]) % 0.5 - 0.25) * np.radians(60.0)  # +-15 deg roll
                if tname in _WRAP_TYPES:  # the part lies obliquely across the palm
                    ang += np.radians(cfg.wrap_roll_deg) * (1.0 if hand.side == "right" else -1.0)
                t1 = h
                t2 = np.cross(n_b, t1)
                x_hint.append(np.cos(ang) * t1 + np.sin(ang) * t2)
                continue
        t1 = np.cross(n_b, [0.0, 0.0, 1.0] if abs(n_b[2]) < 0.9 else [1.0, 0.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n_b, t1)
        x_hint.append(np.cos(ang) * t1 + np.sin(ang) * t2)
    ii = torch.tensor(idx)
    n = nrm[ii].float()
    xh = np.stack(x_hint)  # (B, 3)
    flip = xh @ up > 0.3  # fingers pointing up put the forearm under the table: turn the hand
    xh[flip] *= -1.0
    R = _wrist_frames(n, torch.tensor(xh, dtype=torch.float32))
    shape = torch.zeros(count, hand.num_shape)
    shape[:, 0] = cfg.shape_scale_std * torch.randn(count, generator=gen)
    return _Candidates(torch.tensor(type_idx), pts[ii].float(), n, R, shape, parts)


def _bimanual_specs(
    obj: PreparedObject,
) -> (
    tuple[
        str,
        list[Spec],
        list[Spec],
    ]
    | None
):
    """The object's bimanual pattern and the (right, left) target specs, or None."""
    dims = np.asarray(obj.frame.dims_m)
    pts = obj.surface_points.numpy()
    parts = list(obj.metadata.parts) if obj.metadata is not None else []
    grips = [p for p in parts if p.kind == "region" and p.role in ("grip", "handle", "body")]
    lids = [p for p in parts if p.kind == "region" and p.role == "lid"]
    long_i = int(np.argmax(dims[:2])) if dims[2] < max(dims[:2]) else 2
    srt = np.sort(dims)
    if srt[2] > 0.25 and srt[2] > 2.5 * srt[1] and grips:
        axis = np.zeros(3)
        axis[long_i] = 1.0
        g = max(grips, key=lambda p: max(p.half_extents))
        ts = [t for t in choose_types("grip", g.half_extents) if t in ("small_diameter", "large_diameter")]
        t = ts[0] if ts else "small_diameter"
        coord = pts @ axis
        return "two_hand_wrap", [(g, t, coord > 0.05 * srt[2])], [(g, t, coord < -0.05 * srt[2])]
    if max(dims[:2]) > 0.2 and not lids:
        whole = _whole_object_part(obj)
        axis = np.zeros(3)
        axis[int(np.argmax(dims[:2]))] = 1.0
        nrm = obj.surface_normals.numpy()
        return (
            "two_hand_support",
            [(whole, "large_diameter", nrm @ axis > 0.5)],
            [(whole, "large_diameter", nrm @ axis < -0.5)],
        )
    if lids and grips and max(dims) > 0.15:
        holders = [p for p in grips if p.role == "handle"] or grips
        hold = [(p, t) for p in holders for t in choose_types(p.role, p.half_extents) if t != "hook"]
        steady: list[Spec] = [(lids[0], t, None) for t in choose_types("lid", lids[0].half_extents)]
        if hold and steady:
            held: list[Spec] = [(p, t, None) for p, t in hold]
            return "hold_and_stabilise", held, steady
    return None


# ---------------------------------------------------------------------------------------
# Public API


def synthesize_grasps(obj: PreparedObject, n_grasps: int, config: SynthConfig | None = None) -> HumanGraspSet:
    """Synthesise up to ``n_grasps`` grasps (a bimanual grasp, two hand rows, counts once).

    Deterministic for ``config.seed``. Fewer grasps come back when too many candidates fail.
    Bimanual patterns are only drawn when ``config.types`` is empty (all types).

    Raises:
        ShapeError: ``n_grasps`` not a positive integer.
        UnknownNameError: an unknown type in ``config.types``.
    """
    cfg = config or SynthConfig()
    if not isinstance(n_grasps, int) or n_grasps < 1:
        raise ShapeError(f"n_grasps must be an integer >= 1, got {n_grasps!r}")
    gen = torch.Generator().manual_seed(cfg.seed)
    right, left = HumanHand("right"), HumanHand("left")
    bim = _bimanual_specs(obj) if not cfg.types else None
    n_bi = round(cfg.bimanual_fraction * n_grasps) if bim is not None else 0
    n_single = n_grasps - n_bi
    rows: list[dict[str, Any]] = []

    single_specs: list[Spec] = [(p, t, None) for p, t in _targets(obj, cfg.types)]
    for _ in range(cfg.rounds):  # redraw for the shortfall, deterministically
        missing = n_single - len(rows)
        cand = _draw_candidates(obj, right, single_specs, cfg.oversample * missing, cfg, gen)
        if cand is None:
            break
        res = _place_and_close(right, obj, cand, cfg)
        for b in _keep(res, res["ok"], missing, cfg):
            rows.append(_row(res, b, cand, "single", "right", "none", -1))
    if bim is not None and n_bi > 0:
        pattern, spec_r, spec_l = bim
        k = cfg.oversample * n_bi
        c_r = _draw_candidates(obj, right, spec_r, k, cfg, gen)
        c_l = _draw_candidates(obj, left, spec_l, k, cfg, gen)
        if c_r is not None and c_l is not None:
            r_r = _place_and_close(right, obj, c_r, cfg)
            r_l = _place_and_close(left, obj, c_l, cfg)
            clear = _hands_apart(right, r_r, r_l)
            both = _keep(r_r, r_l["ok"] & r_r["ok"] & clear, n_bi, cfg, r_l)
            roles = {"two_hand_wrap": ("wrap", "wrap"), "two_hand_support": ("support", "support")}
            role_r, role_l = roles.get(pattern, ("hold", "stabilise"))
            for b in both:
                i = len(rows)
                rows.append(_row(r_r, b, c_r, pattern, "right", role_r, i + 1))
                rows.append(_row(r_l, b, c_l, pattern, "left", role_l, i))
    return _assemble(obj.name, rows, right)


def _keep(
    res: dict[str, Any], ok: torch.Tensor, k: int, cfg: SynthConfig, other: dict[str, Any] | None = None
) -> list[int]:
    """Up to ``k`` accepted candidates: in draw order, or (``posture="rank"``) the ``k`` with the
    lowest posture-prior Mahalanobis distance (both hands' summed for a pair), in draw order."""
    idx = torch.nonzero(ok).flatten()
    if cfg.posture == "rank" and len(idx) > k:
        d2 = res["posture_d2"] + (other["posture_d2"] if other is not None else 0.0)
        idx = idx[torch.argsort(d2[idx], stable=True)[:k]].sort().values
    return [int(i) for i in idx[:k]]


def _hands_apart(right: HumanHand, r_r: dict[str, Any], r_l: dict[str, Any]) -> torch.Tensor:
    """(B,) True where the two hands' skins (object frame) are at least 2 mm apart."""
    from synmandex.kernels.capsules import Capsules

    def obj_caps(res: dict[str, Any]) -> Capsules:
        c = res["caps_obj"]
        return Capsules(to_object(res["R"], res["t"], c.a), to_object(res["R"], res["t"], c.b), c.radius)

    cr, cl = obj_caps(r_r), obj_caps(r_l)
    cfg = right.config
    pts_l, _ = capsule_surface_points(cl, cfg.skin_rings, cfg.skin_around, cfg.skin_cap)
    return capsule_sdf(pts_l, cr).amin(-1) > 0.002


def _row(
    res: dict[str, Any], b: int, cand: _Candidates, pattern: str, side: str, role: str, pair: int
) -> dict[str, Any]:
    return {
        "T": res["T"][b],
        "q": res["q"][b],
        "shape": cand.shape[b],
        "kp": res["kp"][b],
        "T_pre": res["T_pre"][b],
        "q_pre": res["q_pre"][b],
        "kp_pre": res["kp_pre"][b],
        "type": TYPE_NAMES[int(cand.type_idx[b])],
        "pattern": pattern,
        "side": side,
        "role": role,
        "pair": pair,
        "part": cand.part[b],
        "pen": res["pen"][b],
        "contacts": res["contacts"][b],
    }


def _assemble(name: str, rows: list[dict[str, Any]], hand: HumanHand) -> HumanGraspSet:
    D, S = hand.num_dofs, hand.num_shape

    def stack(key: str, shape: tuple[int, ...], dtype: Any = np.float32) -> np.ndarray:
        if not rows:
            return np.zeros((0, *shape), dtype=dtype)
        return np.stack([np.asarray(r[key]) for r in rows]).astype(dtype)

    return HumanGraspSet(
        object_name=name,
        T_object_wrist=stack("T", (4, 4)),
        pose=stack("q", (D,)),
        shape=stack("shape", (S,)),
        keypoints=stack("kp", (21, 3)),
        T_object_wrist_pre=stack("T_pre", (4, 4)),
        pose_pre=stack("q_pre", (D,)),
        keypoints_pre=stack("kp_pre", (21, 3)),
        grasp_type=tuple(r["type"] for r in rows),
        pattern=tuple(r["pattern"] for r in rows),
        side=tuple(r["side"] for r in rows),
        role=tuple(r["role"] for r in rows),
        pair=np.array([r["pair"] for r in rows], dtype=np.int64),
        part=tuple(r["part"] for r in rows),
        penetration_m=stack("pen", ()),
        contacts=stack("contacts", (6,), bool),
        dof_names=tuple(hand.dof_names),
        shape_names=tuple(hand.shape_names),
    )
