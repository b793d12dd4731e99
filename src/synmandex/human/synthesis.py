"""Taxonomy-driven human grasp synthesis on a prepared object, with pre-grasps.

Steps (all batched over B candidates, one seeded ``torch.Generator``):

1. **Targets**: for every graspable functional part, :func:`~synmandex.human.taxonomy.choose_types`
   gives the suited types; a candidate draws a (part, type) pair, then a surface sample inside
   the part's box (+5 mm) whose normal suits the type's approach (``side``: |n_z| < 0.7,
   ``top``: n_z > 0.6; never from below, n_z > -0.3) and that lies further than 2 cm from
   every part left free (lens, spout, nozzle, button, trigger, screen, opening, hole).
2. **Wrist**: palm normal (+z of the wrist frame) along ``-n``; fingers (+x) across the
   part's long axis for wrap and hook types (``x = axis x n``, either sign), else a random
   direction in the tangent plane; +-15 degrees of random roll about the normal.
3. **Approach**: the type's anchor (palm centre or fingertip centroid of the pre-shape) is
   put at ``p + d n`` for the smallest ``d`` of a ladder (-3 cm to +8 cm in 1 cm steps, then
   one 5 mm refinement) at which the flat hand (palm-anchored types) or the pre-shaped hand
   (tip-anchored types) does not penetrate (<= ``close_tol_m``), plus the type's stand-off.
4. **Closing**: each digit walks its own path, from the flat pose (``s = -1``) through the
   pre-shape (``s = 0``) along the synergy ``preshape + s (closed - preshape)`` to ``s = 1``;
   ``s`` is the last of ``close_levels`` levels in [-1, 1] before that digit penetrates,
   refined by ``bisect_steps`` bisections: fingers close until contact (or their target), and
   a digit whose pre-shape would penetrate opens until it does not.
5. **Checks**: keep candidates whose whole skin penetrates the object or the table under it
   (the plane at the object's lowest point, z up) <= ``max_penetration_m`` and whose
   contacts (digit or palm skin within ``contact_m``) satisfy the type. Penetration and
   contact are measured per capsule as ``r - sdf(c)`` at 9 points ``c`` along its axis (an
   upper bound on the depth of any skin point; see :func:`_skin_wrist`).
6. **Pre-grasp** (the frame 0.2 s before contact): wrist backed off ``backoff_m`` along the
   approach (-z of the wrist), joints ``start + pre_close (grasp - start)`` with ``start`` the
   pre-shape (or the flat pose for a digit that had to open); it must not penetrate either.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from synmandex._io import atomic_write
from synmandex.config import Config, require_in_range, require_positive
from synmandex.errors import DatasetError, ShapeError
from synmandex.geometry import matrix_to_rot6d
from synmandex.human.hand_model import HumanHand, HumanHandFK
from synmandex.human.skin import capsule_sdf, capsule_surface_points
from synmandex.human.taxonomy import (
    DOF_GROUPS,
    FINGER_GROUPS,
    FREE_MARGIN_M,
    FREE_ROLES,
    GRASP_TYPES,
    TYPE_NAMES,
    choose_types,
    grasp_type,
)
from synmandex.objects import FunctionalPart, PreparedObject

__all__ = [
    "CONTACT_NAMES",
    "HumanGraspSet",
    "SynthConfig",
    "load_grasp_set",
    "save_grasp_set",
    "synthesize_grasps",
    "to_prior_data",
]

CONTACT_NAMES: tuple[str, ...] = tuple(FINGER_GROUPS)
#: A target: a part, a grasp type and an optional (P,) mask over the surface samples.
Spec = tuple[FunctionalPart, str, "np.ndarray | None"]
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SynthConfig(Config):
    """Settings of :func:`synthesize_grasps`.

    Attributes:
        oversample: candidates drawn per missing grasp (failures are rejected).
        rounds: draws of single-hand candidates at most (each for the shortfall).
        types: restrict to these single-hand types (empty: all that suit the object).
        bimanual_fraction: share of grasps that are two-hand patterns where the object allows.
        max_penetration_m: accepted skin penetration into the object.
        close_tol_m: penetration at which a digit stops closing (and the approach stops).
        contact_m: a digit or the palm touches when its skin is within this of the surface.
        close_levels: levels of the per-digit closing ladder; ``bisect_steps`` refinements.
        backoff_m: pre-grasp back-off along the approach (0.2 s at 0.25 m/s).
        pre_close: pre-grasp joints = start + pre_close (grasp - start), start = the digit path start.
        shape_scale_std: std of the log hand size drawn per grasp (other shape terms zero).
        seed: generator seed.
    """

    oversample: int = 3
    rounds: int = 2
    types: tuple[str, ...] = ()
    bimanual_fraction: float = 0.25
    max_penetration_m: float = 0.002
    close_tol_m: float = 0.0012
    contact_m: float = 0.004
    close_levels: int = 11
    bisect_steps: int = 3
    backoff_m: float = 0.05
    pre_close: float = 0.3
    shape_scale_std: float = 0.06
    seed: int = 0

    def __post_init__(self) -> None:
        require_positive("oversample", self.oversample)
        require_positive("rounds", self.rounds)
        for t in self.types:
            grasp_type(t)
        require_in_range("bimanual_fraction", self.bimanual_fraction, 0.0, 1.0)
        require_positive("max_penetration_m", self.max_penetration_m)
        require_positive("close_tol_m", self.close_tol_m)
        require_positive("contact_m", self.contact_m)
        require_positive("close_levels", self.close_levels)
        require_positive("backoff_m", self.backoff_m)
        require_in_range("pre_close", self.pre_close, 0.0, 1.0)
        require_in_range("shape_scale_std", self.shape_scale_std, 0.0, 0.3)


@dataclasses.dataclass(frozen=True)
class HumanGraspSet:
    """Synthesised grasps of one object (object frame, metres, radians). N hand rows.

    Attributes:
        object_name: the prepared object's name.
        T_object_wrist: (N, 4, 4) grasp wrist poses; ``T_object_wrist_pre`` the pre-grasps.
        pose: (N, D) joint angles in ``dof_names`` order; ``pose_pre`` the pre-grasps.
        shape: (N, S) shape vectors.
        keypoints: (N, 21, 3) MediaPipe keypoints; ``keypoints_pre`` the pre-grasps.
        grasp_type: N type names (a bimanual row: its hand's type).
        pattern: N pattern names: ``"single"`` or one of ``BIMANUAL_PATTERNS``.
        side: N ``"right"`` / ``"left"``.
        role: N bimanual roles: ``"none"``, ``"wrap"``, ``"support"``, ``"hold"``, ``"stabilise"``.
        pair: (N,) int, the row of the other hand of a bimanual grasp, -1 for single-hand.
        part: N names of the targeted part.
        penetration_m: (N,) deepest penetration of the grasp's skin into the object (the
            capsule-axis bound of :func:`_skin_wrist`; the table is checked but not stored).
        contacts: (N, 6) bool, ``CONTACT_NAMES`` (thumb, index, middle, ring, pinky, palm).
        dof_names, shape_names: column names.
    """

    object_name: str
    T_object_wrist: np.ndarray
    pose: np.ndarray
    shape: np.ndarray
    keypoints: np.ndarray
    T_object_wrist_pre: np.ndarray
    pose_pre: np.ndarray
    keypoints_pre: np.ndarray
    grasp_type: tuple[str, ...]
    pattern: tuple[str, ...]
    side: tuple[str, ...]
    role: tuple[str, ...]
    pair: np.ndarray
    part: tuple[str, ...]
    penetration_m: np.ndarray
    contacts: np.ndarray
    dof_names: tuple[str, ...]
    shape_names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.pose.shape[0])

    def type_counts(self) -> dict[str, int]:
        """Grasps per type; a bimanual grasp counts once, under its pattern name."""
        out: dict[str, int] = {}
        for i, (t, pat) in enumerate(zip(self.grasp_type, self.pattern, strict=True)):
            if pat != "single" and self.pair[i] < i:
                continue
            key = t if pat == "single" else pat
            out[key] = out.get(key, 0) + 1
        return out


# ---------------------------------------------------------------------------------------
# Kernels


def _wrist_frames(n: torch.Tensor, x_hint: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) wrist rotations: z = -n, x = the part of ``x_hint`` orthogonal to z."""
    z = -n
    x = x_hint - (x_hint * z).sum(-1, keepdim=True) * z  # (B, 3)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    y = torch.linalg.cross(z, x)
    return torch.stack([x, y, z], dim=-1)  # columns (B, 3, 3)


AXIS_SAMPLES = 9  # spheres per capsule axis for the penetration and contact tests


def _skin_wrist(hand: HumanHand, pose: torch.Tensor, shape: torch.Tensor) -> tuple[HumanHandFK, torch.Tensor]:
    """FK in the wrist frame and sphere centres on the capsule axes, (B, C * AXIS_SAMPLES, 3).

    A capsule penetrates an object by ``max(0, r - sdf(c))`` over its axis points ``c``: as
    the SDF is 1-Lipschitz this bounds the depth of every point of its skin (up to the axis
    sampling), unlike a sparse sample of skin points, which can miss the deepest one.
    """
    fk = hand.forward(pose, shape)
    caps = hand.capsules(fk)
    t = torch.linspace(0.0, 1.0, AXIS_SAMPLES, dtype=pose.dtype)  # (Q,)
    c = caps.a[:, :, None] + t[None, None, :, None] * (caps.b - caps.a)[:, :, None]  # (B, C, Q, 3)
    return fk, c.reshape(c.shape[0], -1, 3)


def _radii(hand: HumanHand, shape: torch.Tensor) -> torch.Tensor:
    """(B, C * AXIS_SAMPLES) capsule radius of every axis point."""
    fk = hand.forward(hand.zero_pose(shape.shape[0], shape.dtype), shape)
    return hand.capsules(fk).radius.repeat_interleave(AXIS_SAMPLES, dim=1)


def _group_min(d: torch.Tensor, n_caps: int) -> torch.Tensor:
    """(..., C * Q) signed distances -> (..., 6) minimum per contact group."""
    per_cap = d.reshape(*d.shape[:-1], n_caps, -1).amin(-1)  # (..., C)
    return torch.stack([per_cap[..., list(idx)].amin(-1) for idx in FINGER_GROUPS.values()], dim=-1)


def _sdf(obj: PreparedObject, p: torch.Tensor) -> torch.Tensor:
    """Object SDF at (B, P, 3) points -> (B, P)."""
    return obj.sdf.query(p).sdf


def _scene_sdf(obj: PreparedObject, p: torch.Tensor) -> torch.Tensor:
    """Distance to the object or the table under it (the plane z = lowest mesh point), (B, P).

    The object stands as its frame has it (z up) on a table; the hand may touch neither."""
    z_table = float(obj.mesh.bounds[0][2])
    return torch.minimum(obj.sdf.query(p).sdf, p[..., 2] - z_table)


def _to_object(R: torch.Tensor, t: torch.Tensor, p_wrist: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3), (B, 3), (B, P, 3) -> (B, P, 3) object-frame points."""
    return torch.einsum("bij,bpj->bpi", R, p_wrist) + t[:, None, :]


@dataclasses.dataclass(frozen=True)
class _Candidates:
    """B candidates of one hand side: types, anchors, approach normals, wrist rotations."""

    type_idx: torch.Tensor  # (B,)
    p: torch.Tensor  # (B, 3) surface points
    n: torch.Tensor  # (B, 3) outward normals
    R: torch.Tensor  # (B, 3, 3) R_object_wrist
    shape: torch.Tensor  # (B, S)
    part: list[str]


class _Result:
    """Arrays of the accepted candidates of :func:`_place_and_close`."""

    def __init__(self, **kw: torch.Tensor | list[str]) -> None:
        self.__dict__.update(kw)


def _place_and_close(
    hand: HumanHand, obj: PreparedObject, cand: _Candidates, cfg: SynthConfig
) -> dict[str, Any]:
    """Approach, close and check B candidates; returns per-candidate tensors and ``ok`` (B,)."""
    B = cand.p.shape[0]
    types = [GRASP_TYPES[TYPE_NAMES[int(i)]] for i in cand.type_idx]
    q0 = torch.tensor(np.stack([t.preshape for t in types]), dtype=torch.float32)  # (B, D)
    q1 = torch.tensor(np.stack([t.closed for t in types]), dtype=torch.float32)  # (B, D)
    lower, upper = hand.limits(torch.float32)
    n_caps = len(hand.capsule_names)

    # Approach ladder with the pre-shape: the anchor goes to p + d n.
    fk0, pts0 = _skin_wrist(hand, q0, cand.shape)
    rad = _radii(hand, cand.shape)  # (B, P)
    kp0 = fk0.keypoints  # (B, 21, 3)
    palm_c = kp0[:, [0, 5, 9, 13, 17]].mean(1)  # (B, 3)
    tips = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "pinky": 20}
    anchors = []
    for b, t in enumerate(types):
        if t.anchor == "palm":
            anchors.append(palm_c[b])
        else:
            active = t.active if len(t.active) >= 2 else ("thumb", "index", "middle")
            anchors.append(kp0[b, [tips[a] for a in active]].mean(0))
    anchor = torch.stack(anchors)  # (B, 3)
    d_lad = torch.arange(-0.03, 0.0801, 0.01, dtype=torch.float32)  # (Ld,) coarse ladder
    Ld = d_lad.shape[0]
    t_base = cand.p - torch.einsum("bij,bj->bi", cand.R, anchor)  # (B, 3)

    # Palm-anchored types approach with the flat hand (the start of every digit's path) until
    # it touches; tip-anchored types with the pre-shaped hand (it must enclose the object).
    is_palm = torch.tensor([t.anchor == "palm" for t in types])  # (B,)
    _, pts_flat = _skin_wrist(hand, torch.zeros_like(q0), cand.shape)
    pts_app = torch.where(is_palm[:, None, None], pts_flat, pts0)  # (B, P, 3)

    def approach_pen(d: torch.Tensor) -> torch.Tensor:
        """(B, M) offsets along n -> (B, M) deepest penetration of the approaching hand."""
        M = d.shape[1]
        t_lad = t_base[:, None] + d[..., None] * cand.n[:, None]  # (B, M, 3)
        p_obj = _to_object(
            cand.R.repeat_interleave(M, 0), t_lad.reshape(-1, 3), pts_app.repeat_interleave(M, 0)
        )  # (B * M, P, 3)
        return torch.relu(rad.repeat_interleave(M, 0) - _scene_sdf(obj, p_obj)).amax(-1).reshape(B, M)

    free = approach_pen(d_lad[None].expand(B, -1)) <= cfg.close_tol_m  # (B, Ld)
    first = torch.where(free.any(1), free.float().argmax(1), torch.full((B,), Ld - 1))  # (B,)
    d_first = d_lad[first]  # (B,)
    d_half = (d_first - 0.005)[:, None]  # (B, 1) one refinement step
    closer = (approach_pen(d_half)[:, 0] <= cfg.close_tol_m) & (first > 0)
    d_first = torch.where(closer, d_half[:, 0], d_first)
    standoff = torch.tensor([t.standoff_m for t in types], dtype=torch.float32)
    d = d_first + standoff  # (B,)
    t_wrist = t_base + d[:, None] * cand.n  # (B, 3)

    # Per-digit closing ladder along the synergy, then bisection.
    delta = q1 - q0  # (B, D)
    digit_caps = [FINGER_GROUPS[g] for g in DOF_GROUPS]
    dof_mask = torch.zeros(5, q0.shape[1])
    for k, idx in enumerate(DOF_GROUPS.values()):
        dof_mask[k, list(idx)] = 1.0

    def digit_pose(s: torch.Tensor) -> torch.Tensor:
        """s (M, 5) per-digit path parameter in [-1, 1] -> (M, D) poses (M a multiple of B).

        s < 0 opens the digit from the pre-shape toward the flat pose (s = -1), s > 0 closes it
        along the synergy toward ``closed`` (s = 1)."""
        rep = s.shape[0] // B
        s_d = s @ dof_mask  # (M, D)
        q0r = q0.repeat(rep, 1)
        q = q0r + torch.relu(s_d) * delta.repeat(rep, 1) + torch.clamp(s_d, max=0.0) * q0r
        return torch.minimum(torch.maximum(q, lower), upper)

    def digit_pen(s: torch.Tensor) -> torch.Tensor:
        """s (M, 5) path parameters for candidates repeated M / B times -> (M, 5) penetration."""
        rep = s.shape[0] // B
        q = digit_pose(s)
        _, pts = _skin_wrist(hand, q, cand.shape.repeat(rep, 1))
        dist = _scene_sdf(obj, _to_object(cand.R.repeat(rep, 1, 1), t_wrist.repeat(rep, 1), pts))  # (M, P)
        per_cap = torch.relu(rad.repeat(rep, 1) - dist).reshape(dist.shape[0], n_caps, -1).amax(-1)  # (M, C)
        return torch.stack([per_cap[:, list(c)].amax(-1) for c in digit_caps], dim=-1)  # (M, 5)

    L = cfg.close_levels
    levels = torch.linspace(-1.0, 1.0, L)  # (L,) from flat to closed
    s_all = levels.repeat_interleave(B)[:, None].expand(-1, 5)  # (L * B, 5), level-major
    pen_l = digit_pen(s_all).reshape(L, B, 5) <= cfg.close_tol_m  # (L, B, 5)
    ok_prefix = torch.cumprod(pen_l.int(), dim=0).bool()  # (L, B, 5)
    n_ok = ok_prefix.sum(0)  # (B, 5) levels passed
    lo = levels[(n_ok - 1).clamp_min(0)]  # (B, 5); n_ok = 0: even flat penetrates (rejected)
    hi = torch.where(n_ok < L, levels[n_ok.clamp_max(L - 1)], torch.ones(()))
    for _ in range(cfg.bisect_steps):
        mid = 0.5 * (lo + hi)
        good = digit_pen(mid) <= cfg.close_tol_m  # (B, 5)
        lo = torch.where(good, mid, lo)
        hi = torch.where(good, hi, mid)
    s = torch.where(n_ok >= L, torch.ones(()), lo)  # (B, 5)
    q = digit_pose(s)  # (B, D)

    T = torch.eye(4).repeat(B, 1, 1)
    T[:, :3, :3] = cand.R
    T[:, :3, 3] = t_wrist
    fk, pts = _skin_wrist(hand, q, cand.shape)
    p_final = _to_object(cand.R, t_wrist, pts)  # (B, P, 3)
    dist = _sdf(obj, p_final) - rad  # (B, P) skin-to-object distance (contacts)
    penetration = torch.relu(-dist).amax(-1)  # (B,) into the object
    into_table = torch.relu(rad - _scene_sdf(obj, p_final)).amax(-1)  # (B,) object or table
    contacts = _group_min(dist, n_caps) <= cfg.contact_m  # (B, 6)
    names = list(CONTACT_NAMES)
    ok = into_table <= cfg.max_penetration_m
    for b, t in enumerate(types):
        c = contacts[b]
        fingers = int(c[1:5].sum())
        need = all(bool(c[names.index(a)]) for a in t.active)
        need &= fingers >= t.min_fingers
        if t.thumb_or_palm:
            need &= bool(c[0] or c[5])
        ok[b] &= need

    # Pre-grasp: back off along the approach, open toward the pre-shape.
    q_start = torch.where((s @ dof_mask) >= 0, q0, torch.zeros_like(q0))  # start of each digit's path
    q_pre = q_start + cfg.pre_close * (q - q_start)
    t_pre = t_wrist + cfg.backoff_m * cand.n
    fk_pre, pts_pre = _skin_wrist(hand, q_pre, cand.shape)
    pen_pre = torch.relu(rad - _scene_sdf(obj, _to_object(cand.R, t_pre, pts_pre))).amax(-1)
    ok &= pen_pre <= cfg.max_penetration_m
    T_pre = T.clone()
    T_pre[:, :3, 3] = t_pre
    kp = _to_object(cand.R, t_wrist, fk.keypoints)
    kp_pre = _to_object(cand.R, t_pre, fk_pre.keypoints)
    return {
        "ok": ok,
        "T": T,
        "q": q,
        "kp": kp,
        "T_pre": T_pre,
        "q_pre": q_pre,
        "kp_pre": kp_pre,
        "pen": penetration,
        "contacts": contacts,
        "caps_obj": hand.capsules(fk),
        "R": cand.R,
        "t": t_wrist,
    }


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


def _point_mask(
    obj: PreparedObject, part: FunctionalPart, approach: str, extra: np.ndarray | None = None
) -> np.ndarray:
    pts = obj.surface_points.numpy().astype(np.float64)
    nrm = obj.surface_normals.numpy().astype(np.float64)
    he = np.asarray(part.half_extents) + 0.005
    inside = (np.abs(pts - np.asarray(part.origin)) <= he).all(axis=1)
    nz = nrm[:, 2]
    if approach == "side":
        ok_n = np.abs(nz) < 0.7
    elif approach == "top":
        ok_n = nz > 0.6
    else:
        ok_n = nz > -0.3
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
    masks = [_point_mask(obj, p, GRASP_TYPES[t].approach, extra) for p, t, extra in specs]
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
        if axis is not None and tname in ("large_diameter", "small_diameter", "hook", "lateral_pinch"):
            h = np.cross(axis, n_b)
            if np.linalg.norm(h) > 0.3:
                h = h / np.linalg.norm(h) * (1.0 if u[b, 1] < 0.5 else -1.0)
                ang = (float(u[b, 1]) % 0.5 - 0.25) * np.radians(60.0)  # +-15 deg roll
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
    R = _wrist_frames(n, torch.tensor(np.stack(x_hint), dtype=torch.float32))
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
        for b in torch.nonzero(res["ok"]).flatten().tolist()[:missing]:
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
            both = torch.nonzero(r_r["ok"] & r_l["ok"] & clear).flatten().tolist()[:n_bi]
            roles = {"two_hand_wrap": ("wrap", "wrap"), "two_hand_support": ("support", "support")}
            role_r, role_l = roles.get(pattern, ("hold", "stabilise"))
            for b in both:
                i = len(rows)
                rows.append(_row(r_r, b, c_r, pattern, "right", role_r, i + 1))
                rows.append(_row(r_l, b, c_l, pattern, "left", role_l, i))
    return _assemble(obj.name, rows, right)


def _hands_apart(right: HumanHand, r_r: dict[str, Any], r_l: dict[str, Any]) -> torch.Tensor:
    """(B,) True where the two hands' skins (object frame) are at least 2 mm apart."""
    from synmandex.human.hand_model import Capsules

    def obj_caps(res: dict[str, Any]) -> Capsules:
        c = res["caps_obj"]
        return Capsules(_to_object(res["R"], res["t"], c.a), _to_object(res["R"], res["t"], c.b), c.radius)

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


_ARRAYS = (
    "T_object_wrist", "pose", "shape", "keypoints", "T_object_wrist_pre", "pose_pre",
    "keypoints_pre", "pair", "penetration_m", "contacts",
)  # fmt: skip
_LABELS = ("grasp_type", "pattern", "side", "role", "part", "dof_names", "shape_names")


def save_grasp_set(grasps: HumanGraspSet, stem: str | Path) -> tuple[Path, Path]:
    """Write ``stem.npz`` (arrays) and ``stem.json`` (labels, names, counts), each atomically."""
    stem = Path(stem)
    npz, js = stem.with_suffix(".npz"), stem.with_suffix(".json")
    arrays = {k: getattr(grasps, k) for k in _ARRAYS}
    atomic_write(npz, lambda p: np.savez(p, **arrays))
    meta: dict[str, Any] = {k: list(getattr(grasps, k)) for k in _LABELS}
    meta |= {"version": FORMAT_VERSION, "object_name": grasps.object_name, "n": len(grasps)}
    meta["type_counts"] = grasps.type_counts()
    atomic_write(js, lambda p: Path(p).write_text(json.dumps(meta, indent=1) + "\n"))
    return npz, js


def load_grasp_set(stem: str | Path) -> HumanGraspSet:
    """Read a set written by :func:`save_grasp_set` (``stem`` with or without a suffix)."""
    stem = Path(stem)
    stem = stem.with_suffix("") if stem.suffix in (".npz", ".json") else stem
    try:
        meta = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz")) as z:
            arrays = {k: z[k] for k in _ARRAYS}
        if meta.get("version") != FORMAT_VERSION:
            raise DatasetError(f"{stem}: format version {meta.get('version')!r}, expected {FORMAT_VERSION}")
        labels: dict[str, Any] = {k: tuple(meta[k]) for k in _LABELS}
        return HumanGraspSet(object_name=str(meta["object_name"]), **arrays, **labels)
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read grasp set {stem}: {exc}") from exc


def prior_feature_names(grasps: HumanGraspSet) -> tuple[str, ...]:
    """Feature columns of :func:`to_prior_data`: translation, rot6d, joints, shape."""
    return (
        "wrist_x",
        "wrist_y",
        "wrist_z",
        *tuple(f"wrist_rot6d_{i}" for i in range(6)),
        *grasps.dof_names,
        *grasps.shape_names,
    )


def to_prior_data(sets: list[HumanGraspSet], objects: list[PreparedObject], n_points: int = 1024) -> Any:
    """Pre-grasp training data for the diffusion prior.

    Args:
        sets: grasp sets; ``sets[i]`` belongs to ``objects[i]``.
        objects: the prepared objects (their surface samples become ``object_points``).
        n_points: surface points per object (the first ``n_points`` samples).

    Returns:
        :class:`~synmandex.human.prior.model.PriorData` with features (N, 3 + 6 + D + S) of the
        pre-grasps: wrist translation, wrist rot6d (``matrix_to_rot6d``), joints, shape.
    """
    from synmandex.human.prior.model import PriorData

    if len(sets) != len(objects) or not sets:
        raise ShapeError(f"need one object per grasp set, got {len(sets)} sets and {len(objects)} objects")
    feats, index = [], []
    for i, g in enumerate(sets):
        T = torch.as_tensor(g.T_object_wrist_pre, dtype=torch.float64)
        r6 = matrix_to_rot6d(T[:, :3, :3]).numpy()  # (N, 6)
        feats.append(np.concatenate([g.T_object_wrist_pre[:, :3, 3], r6, g.pose_pre, g.shape], axis=1))
        index.append(np.full(len(g), i, dtype=np.int64))
    points = np.stack([o.surface_points[:n_points].numpy() for o in objects]).astype(np.float32)
    return PriorData(
        features=np.concatenate(feats).astype(np.float32),
        object_index=np.concatenate(index),
        object_points=points,
        feature_names=prior_feature_names(sets[0]),
        object_names=tuple(o.name for o in objects),
    )
