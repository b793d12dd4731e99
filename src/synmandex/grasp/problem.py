"""Building a grasp problem: hands, object, optional table, as tensors on one device.

``build_grasp_problem`` does every piece of set-up once (object point subsample, characteristic
length, contact-region tables, fixed force-closure directions) so that the energy evaluated
hundreds of times inside the optimiser only does batched tensor maths.

Frames: everything is in the **object** frame. Wrist poses are ``T_object_wrist``; the table,
when present, is the plane ``n_object . x = offset`` with the free half-space on the normal's
side.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import torch

from synmandex.errors import ConfigError
from synmandex.grasp.config import EnergyConfig, GraspConfig
from synmandex.grasp.energy import sphere_directions
from synmandex.hands.model import HandModel
from synmandex.objects.prepare import PreparedObject
from synmandex.objects.sdf import SDFGrid


@dataclasses.dataclass(frozen=True)
class TablePlane:
    """A table as a plane in the object frame: ``normal . x = offset``, free side along ``normal``."""

    normal: tuple[float, float, float]
    offset: float


@dataclasses.dataclass(frozen=True)
class MountCapsules:
    """M capsules of what carries a hand, rigid with its wrist (e.g. the arm links behind the
    flange), in the hand's **wrist** frame: endpoints ``a``, ``b`` (M, 3), radii ``radius`` (M,).

    The optimiser keeps them out of the object, above the table and clear of the other hand
    and its mount (:mod:`synmandex.grasp.objective`), so a grasp leaves room for its arm.
    """

    a: tuple[tuple[float, float, float], ...]
    b: tuple[tuple[float, float, float], ...]
    radius: tuple[float, ...]

    def __post_init__(self) -> None:
        M = len(self.radius)
        if len(self.a) != M or len(self.b) != M or M == 0:
            raise ConfigError(
                f"mount capsules need M >= 1 endpoints a, b and radii alike, got {len(self.a)}, "
                f"{len(self.b)}, {M}"
            )
        vals = [v for row in (*self.a, *self.b) for v in row]
        if any(len(row) != 3 for row in (*self.a, *self.b)) or not np.all(np.isfinite(vals)):
            raise ConfigError("mount capsule endpoints must be finite 3-vectors")
        if not all(np.isfinite(r) and r > 0 for r in self.radius):
            raise ConfigError(f"mount capsule radii must be positive, got {self.radius}")

    def posed(self, T_frame_wrist: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Endpoints (B, M, 3) x 2 and radii (M,) in the frame of ``T_frame_wrist (B, 4, 4)``."""
        like = T_frame_wrist
        a = torch.tensor(self.a, dtype=like.dtype, device=like.device)  # (M, 3)
        b = torch.tensor(self.b, dtype=like.dtype, device=like.device)
        R, t = T_frame_wrist[:, None, :3, :3], T_frame_wrist[:, None, :3, 3]
        r = torch.tensor(self.radius, dtype=like.dtype, device=like.device)
        return (R @ a[None, :, :, None])[..., 0] + t, (R @ b[None, :, :, None])[..., 0] + t, r


@dataclasses.dataclass(frozen=True)
class HandRegions:
    """Contact regions of one hand: candidates grouped by link.

    Attributes:
        table: (R, Kmax) long index into the hand's contact candidates, padded with -1.
        capsule_table: (R, Cmax) long index of the capsules on each region's link, padded -1.
        names: R region names (``thumb_distal``, ``palm``, ...), from the hand's description.
        link_index: (R,) the link of each region.
        is_thumb: (R,) bool, region on the thumb.
        is_finger: (R,) bool, a distal (fingertip) region of a non-thumb finger.
    """

    table: torch.Tensor
    capsule_table: torch.Tensor
    names: tuple[str, ...]
    link_index: torch.Tensor
    is_thumb: torch.Tensor
    is_finger: torch.Tensor


@dataclasses.dataclass(frozen=True)
class GraspProblem:
    """Everything the energy needs, precomputed (see the module docstring)."""

    hands: tuple[HandModel, ...]
    opt_hands: tuple[HandModel, ...]  # the same hands with opt_surface_points surface points
    regions: tuple[HandRegions, ...]
    object_name: str
    sdf: SDFGrid
    object_points: torch.Tensor  # (P, 3) object surface subsample, object frame (evaluation)
    opt_object_points: torch.Tensor  # (P', 3) sparser subsample used by the optimiser
    com: torch.Tensor  # (3,) centre of mass, object frame
    radius: float  # characteristic length L: largest surface distance from the COM (m)
    centre: torch.Tensor  # (3,) bounding-sphere centre used by the initialiser
    table: TablePlane | None
    table_margins: tuple[torch.Tensor, ...]  # per hand (C,): each capsule's clearance from the table
    fc_directions: torch.Tensor  # (Dir, 6)
    config: GraspConfig
    device: torch.device
    dtype: torch.dtype
    mounts: tuple[MountCapsules | None, ...] = ()  # per hand, or () for none

    @property
    def num_hands(self) -> int:
        """H, 1 or 2."""
        return len(self.hands)


_OPT_HANDS: dict[tuple[str, str, int, int], HandModel] = {}


def table_margins(hand: HandModel, energy: EnergyConfig) -> torch.Tensor:
    """The clearance (C,) float64 each of ``hand``'s capsules keeps from the table plane.

    ``energy.table_margin_m`` for every capsule, ``energy.table_margin_tip_m`` (when set) for
    those of the distal phalanges (:attr:`~synmandex.hands.model.HandModel.fingertip_capsule_mask`).
    """
    tip = hand.fingertip_capsule_mask  # (C,)
    m = torch.full(tip.shape, energy.table_margin_m, dtype=torch.float64)
    if energy.table_margin_tip_m is not None:
        m[tip] = energy.table_margin_tip_m
    return m


def _sparse_hand(hand: HandModel, num_surface_points: int) -> HandModel:
    """``hand`` rebuilt with fewer surface points (cached)."""
    if hand.config.num_surface_points == num_surface_points:
        return hand
    key = (hand.name, str(hand.spec.description), num_surface_points, hand.config.seed)
    if key not in _OPT_HANDS:
        cfg = dataclasses.replace(hand.config, num_surface_points=num_surface_points)
        _OPT_HANDS[key] = HandModel(hand.spec, hand.tree, cfg)
    return _OPT_HANDS[key]


def _regions(hand: HandModel, device: torch.device) -> HandRegions:
    link = hand.contact_link_index.cpu().numpy()  # (K,)
    spec_regions = {r.link: r.name for r in hand.spec.contact_regions}
    links = sorted(set(link.tolist()))
    kmax = max(int((link == lk).sum()) for lk in links)
    table = -np.ones((len(links), kmax), dtype=np.int64)
    names = []
    for r, lk in enumerate(links):
        idx = np.nonzero(link == lk)[0]
        table[r, : len(idx)] = idx
        names.append(spec_regions.get(hand.link_names[lk], hand.link_names[lk]))
    cap_link = hand.capsule_link_index.cpu().numpy()  # (C,)
    per_link = [np.nonzero(cap_link == lk)[0] for lk in links]
    cmax = max(max((len(c) for c in per_link), default=1), 1)
    cap_table = -np.ones((len(links), cmax), dtype=np.int64)
    for r, caps in enumerate(per_link):
        cap_table[r, : len(caps)] = caps
    is_thumb = torch.tensor(["thumb" in n for n in names], dtype=torch.bool, device=device)
    is_finger = torch.tensor(
        [("distal" in n or "tip" in n) and "thumb" not in n for n in names], device=device
    )
    return HandRegions(
        table=torch.as_tensor(table, device=device),
        capsule_table=torch.as_tensor(cap_table, device=device),
        names=tuple(names),
        link_index=torch.as_tensor(links, dtype=torch.long, device=device),
        is_thumb=is_thumb,
        is_finger=is_finger.to(torch.bool),
    )


def build_grasp_problem(
    hands: Sequence[HandModel],
    obj: PreparedObject,
    config: GraspConfig | None = None,
    table: TablePlane | None = None,
    device: torch.device | str = "cpu",
    mounts: Sequence[MountCapsules | None] | None = None,
) -> GraspProblem:
    """Precompute the tensors of a grasp problem (build, then :func:`~synmandex.grasp.optimize`).

    Args:
        hands: one hand, or two for a bimanual grasp (e.g. ``xhand_right``, ``xhand_left``).
        obj: the prepared object.
        config: grasp settings.
        table: optional table plane in the object frame.
        device: torch device for every tensor.
        mounts: optional per hand, the capsules rigid with its wrist that must stay clear
            (:class:`MountCapsules`, e.g. :meth:`synmandex.arm.robot.ArmHand.mount_capsules`).
    """
    cfg = config or GraspConfig()
    if len(hands) not in (1, 2):
        raise ConfigError(f"a grasp problem takes 1 or 2 hands, got {len(hands)}")
    if mounts is not None and len(mounts) != len(hands):
        raise ConfigError(f"mounts needs one entry per hand ({len(hands)}), got {len(mounts)}")
    dev = torch.device(device)
    dtype = torch.float64 if cfg.dtype == "float64" else torch.float32
    gen = torch.Generator().manual_seed(cfg.seed)
    pts = obj.surface_points.to(torch.float64)
    n_sub = min(cfg.num_object_points, pts.shape[0])
    sub = torch.randperm(pts.shape[0], generator=gen)[:n_sub]
    com = torch.as_tensor(np.asarray(obj.mass.com_object), dtype=torch.float64)
    radius = float((pts - com).norm(dim=-1).max())
    lo, hi = pts.min(0).values, pts.max(0).values
    centre = 0.5 * (lo + hi)
    return GraspProblem(
        hands=tuple(hands),
        opt_hands=tuple(_sparse_hand(h, cfg.opt_surface_points) for h in hands),
        regions=tuple(_regions(h, dev) for h in hands),
        object_name=obj.name,
        sdf=obj.sdf,
        object_points=pts[sub].to(dev, dtype),
        opt_object_points=pts[sub[: min(cfg.opt_object_points, n_sub)]].to(dev, dtype),
        com=com.to(dev, dtype),
        radius=radius,
        centre=centre.to(dev, dtype),
        table=table,
        table_margins=tuple(table_margins(h, cfg.energy).to(dev, dtype) for h in hands),
        fc_directions=sphere_directions(cfg.energy.fc_directions, dtype=dtype, device=dev),
        config=cfg,
        device=dev,
        dtype=dtype,
        mounts=tuple(mounts) if mounts is not None and any(m is not None for m in mounts) else (),
    )
