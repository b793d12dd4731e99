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

This module holds steps 3-7 and :func:`synthesize_grasps`. The targets and candidate wrists
(steps 1-2) are drawn by :mod:`synmandex.human.candidates`, the table, skin samples and
checks are in :mod:`synmandex.human.contact`, the settings (:class:`SynthConfig`) in
:mod:`synmandex.human.config`, and the result, its files and its prior features in
:mod:`synmandex.human.grasp_set`. The synthesis API is importable from here in one place:
this module re-exports ``SynthConfig``, ``HumanGraspSet``, ``save_grasp_set``,
``load_grasp_set``, ``to_prior_data``, ``table_frame``, ``contact_rule``, ``thumb_opposition``
and their constants.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.human import anthropometry as anth
from synmandex.human.candidates import Candidates, bimanual_specs, draw_candidates, object_targets
from synmandex.human.candidates import Spec as Spec
from synmandex.human.config import SynthConfig as SynthConfig
from synmandex.human.contact import AXIS_SAMPLES as AXIS_SAMPLES
from synmandex.human.contact import CONTACT_NAMES as CONTACT_NAMES
from synmandex.human.contact import THUMB_DISTAL as THUMB_DISTAL
from synmandex.human.contact import Table as Table
from synmandex.human.contact import arm_clear, axis_radii, group_min, scene_sdf, skin_wrist, to_object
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
from synmandex.human.taxonomy import DOF_GROUPS, FINGER_GROUPS, GRASP_TYPES, MIN_OPPOSITION, TYPE_NAMES
from synmandex.objects import PreparedObject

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

# ---------------------------------------------------------------------------------------
# Placing and closing one hand's candidates


_DOF_IDX = {n: i for i, n in enumerate(anth.DOF_NAMES)}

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


def _place_and_close(
    hand: HumanHand, obj: PreparedObject, cand: Candidates, cfg: SynthConfig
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
    bim = bimanual_specs(obj) if not cfg.types else None
    n_bi = round(cfg.bimanual_fraction * n_grasps) if bim is not None else 0
    n_single = n_grasps - n_bi
    rows: list[dict[str, Any]] = []

    single_specs: list[Spec] = [(p, t, None) for p, t in object_targets(obj, cfg.types)]
    for _ in range(cfg.rounds):  # redraw for the shortfall, deterministically
        missing = n_single - len(rows)
        cand = draw_candidates(obj, right, single_specs, cfg.oversample * missing, cfg, gen)
        if cand is None:
            break
        res = _place_and_close(right, obj, cand, cfg)
        for b in _keep(res, res["ok"], missing, cfg):
            rows.append(_row(res, b, cand, "single", "right", "none", -1))
    if bim is not None and n_bi > 0:
        pattern, spec_r, spec_l = bim
        k = cfg.oversample * n_bi
        c_r = draw_candidates(obj, right, spec_r, k, cfg, gen)
        c_l = draw_candidates(obj, left, spec_l, k, cfg, gen)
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
    res: dict[str, Any], b: int, cand: Candidates, pattern: str, side: str, role: str, pair: int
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
