"""Candidate grasps: what a hand may aim at on an object, and the wrist poses drawn for it.

A target :data:`Spec` is a functional part, a grasp type and an optional mask over the
object's surface samples. :func:`object_targets` lists the (part, type) pairs an object
allows for one hand, :func:`bimanual_specs` its two-hand pattern and the targets of each
hand. :func:`draw_candidates` draws B :class:`Candidates` over a list of specs with one
seeded generator: a surface sample whose normal suits the type's approach relative to the
table's ``up`` (never from below, ``n . up > -0.3``; ``top``: > 0.6; ``side``: across the
part's long axis or ``up``), clear of every free part, and a wrist rotation with its palm
normal along ``-n``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from synmandex.human.config import SynthConfig
from synmandex.human.contact import table_frame
from synmandex.human.hand_model import HumanHand
from synmandex.human.taxonomy import FREE_MARGIN_M, FREE_ROLES, GRASP_TYPES, TYPE_NAMES, choose_types
from synmandex.objects import FunctionalPart, PreparedObject

__all__ = ["Candidates", "Spec", "bimanual_specs", "draw_candidates", "object_targets"]

#: A target: a part, a grasp type and an optional (P,) mask over the surface samples.
Spec = tuple[FunctionalPart, str, "np.ndarray | None"]


@dataclasses.dataclass(frozen=True)
class Candidates:
    """B candidates of one hand side: types, anchors, approach normals, wrist rotations."""

    type_idx: torch.Tensor  # (B,)
    p: torch.Tensor  # (B, 3) surface points
    n: torch.Tensor  # (B, 3) outward normals
    R: torch.Tensor  # (B, 3, 3) R_object_wrist
    shape: torch.Tensor  # (B, S)
    part: list[str]


def _wrist_frames(n: torch.Tensor, x_hint: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) wrist rotations: z = -n, x = the part of ``x_hint`` orthogonal to z."""
    z = -n
    x = x_hint - (x_hint * z).sum(-1, keepdim=True) * z  # (B, 3)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    y = torch.linalg.cross(z, x)
    return torch.stack([x, y, z], dim=-1)  # columns (B, 3, 3)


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


def object_targets(obj: PreparedObject, types: tuple[str, ...]) -> list[tuple[FunctionalPart, str]]:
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


def draw_candidates(
    obj: PreparedObject,
    hand: HumanHand,
    specs: list[Spec],
    count: int,
    cfg: SynthConfig,
    gen: torch.Generator,
) -> Candidates | None:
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
    return Candidates(torch.tensor(type_idx), pts[ii].float(), n, R, shape, parts)


def bimanual_specs(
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
