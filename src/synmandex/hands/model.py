"""``HandModel``: a thin class holding a hand's precomputed buffers; the maths is in kernels.

Build one with :func:`synmandex.hands.get_hand` (built-in names) or :meth:`HandModel.from_yaml`.
All query methods take a :class:`HandFK` from :meth:`HandModel.forward_kinematics`, are
batched, differentiable in ``q`` and the wrist pose, and run on the device and dtype of
their inputs (buffers are cast once per device/dtype and cached).

Joint limits at the API boundary (``forward_kinematics(..., limits=...)``):
``"raise"`` (default) rejects NaN/inf and values outside ``[lower, upper]`` (tolerance 1e-6
rad) with :class:`JointLimitError`; ``"clamp"`` clamps (gradient zero outside); ``"ignore"``
evaluates the kinematics as given (for optimisers that penalise limits themselves).

The buffers are built by :mod:`synmandex.hands.build` (self-collision pairs:
:mod:`synmandex.hands.pairs`), the query kernels chosen by :mod:`synmandex.hands.backend`;
the config and the records the queries return live in :mod:`synmandex.hands.config` and
:mod:`synmandex.hands.records` and are re-exported here. The file is over 500 lines because
it is the one class: each query is a short method over those modules' kernels, and
splitting the class would scatter one API over several files.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import torch

from synmandex.errors import ConfigError, DescriptionError, ShapeError
from synmandex.hands import collision as col
from synmandex.hands import fused
from synmandex.hands.backend import FusedArrays, fused_arrays, runs_fused
from synmandex.hands.build import HandBuffers, build_hand, find_link
from synmandex.hands.config import HandConfig as HandConfig
from synmandex.hands.kinematics import (
    KinematicBuffers,
    forward_kinematics_soa,
    points_on_links_grouped,
    points_on_links_soa,
    rotate_on_links_grouped,
    soa_to_matrices,
)
from synmandex.hands.mjcf import parse_mjcf
from synmandex.hands.pairs import PAIR_CACHE_VERSION as PAIR_CACHE_VERSION
from synmandex.hands.pairs import link_parents
from synmandex.hands.records import CapsuleGeometry as CapsuleGeometry
from synmandex.hands.records import ContactCandidates as ContactCandidates
from synmandex.hands.records import HandFK as HandFK
from synmandex.hands.records import JointLimitError as JointLimitError
from synmandex.hands.records import JointLimits as JointLimits
from synmandex.hands.records import KeypointGeometry as KeypointGeometry
from synmandex.hands.records import LimitMode as LimitMode
from synmandex.hands.records import SurfacePoints as SurfacePoints
from synmandex.hands.spec import HandSpec, load_hand_spec
from synmandex.hands.tree import KinematicTree
from synmandex.hands.urdf import parse_urdf

if TYPE_CHECKING:
    from synmandex.hands.vendor_meshes import MeshPenetration, VendorMeshes


class HandModel:
    """A robot hand: kinematics, keypoints, capsule collision model, contact candidates.

    Attributes:
        name, side: the hand's name and ``"left"``/``"right"``.
        joint_names: the J movable joints, in the order of ``q``'s columns.
        link_names: the L links, root first (parents before children).
        lower, upper, q_open, closing_direction: (J,) float64 CPU tensors.
        keypoint_names, keypoint_human_index: N names and MediaPipe indices (-1: none).
        collision_links: links that carry capsules; ``self_collision_pairs`` the link pairs
            that :meth:`self_collision_distance` reports (columns in that order).
    """

    def __init__(self, spec: HandSpec, tree: KinematicTree, config: HandConfig | None = None) -> None:
        self.spec = spec
        self.config = config or HandConfig()
        self.tree = tree
        self.name = spec.name
        self.side = spec.side
        self.joint_names = [j.name for j in tree.movable_joints]
        self.link_names = tree.link_names
        self._link_index = {n: i for i, n in enumerate(self.link_names)}
        joints = {j.name: j for j in tree.movable_joints}
        for key, mapping in (("q_open", spec.q_open), ("closing_direction", spec.closing_direction)):
            bad = sorted(set(mapping) - set(joints))
            if bad:
                raise DescriptionError(
                    f"{spec.name}: {key} names unknown joint(s) {bad}; joints: {self.joint_names}"
                )
        self.lower = torch.tensor([joints[n].lower for n in self.joint_names], dtype=torch.float64)
        self.upper = torch.tensor([joints[n].upper for n in self.joint_names], dtype=torch.float64)
        self.q_open = torch.tensor([spec.q_open.get(n, 0.0) for n in self.joint_names], dtype=torch.float64)
        if ((self.q_open < self.lower - 1e-9) | (self.q_open > self.upper + 1e-9)).any():
            raise DescriptionError(f"{spec.name}: q_open lies outside the joint limits")
        self.closing_direction = torch.tensor(
            [spec.closing_direction.get(n, 0.0) for n in self.joint_names], dtype=torch.float64
        )
        self.fingertip_links = list(spec.fingertips)
        for lk in [spec.palm_link, *spec.fingertips, *(k.link for k in spec.keypoints)]:
            self._idx(lk, "link")
        self.keypoint_names = [k.name for k in spec.keypoints]
        self.keypoint_human_index = [(-1 if k.human_index is None else k.human_index) for k in spec.keypoints]
        self._buffers64, layout = build_hand(
            spec, tree, self.joint_names, self.lower, self.upper, self.q_open, self.config
        )
        self._surf_slices, self._cand_slices, self._cap_slices = (
            layout.surf_slices,
            layout.cand_slices,
            layout.cap_slices,
        )
        self.collision_links = layout.collision_links
        self.contact_region_names = layout.contact_region_names
        self.self_collision_pairs = layout.self_collision_pairs
        self._cache: dict[tuple[str, torch.dtype], HandBuffers] = {}
        self._fused_cache: dict[torch.dtype, FusedArrays] = {}
        self.vendor_meshes: VendorMeshes | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_yaml(cls, path: str | Path, config: HandConfig | None = None) -> HandModel:
        """Build a hand from its YAML (which names its URDF/MJCF and primitives)."""
        spec = load_hand_spec(path)
        if spec.description_format == "urdf":
            tree = parse_urdf(spec.description, check_meshes=False)
            if spec.root_link:
                tree = tree.subtree(spec.root_link)
        else:
            if not spec.root_link:
                raise DescriptionError(f"{path}: an MJCF hand needs root_link (the hand's root body)")
            tree = parse_mjcf(spec.description, spec.root_link, spec.drop_root_joints, spec.description_root)
        if spec.limits:
            tree = tree.with_limits(spec.limits)
        return cls(spec, tree, config)

    def _idx(self, link: str, what: str) -> int:
        return find_link(self.name, self._link_index, link, what)

    def _buf(self, like: torch.Tensor) -> HandBuffers:
        """The buffers in ``like``'s device and dtype (cast once per device/dtype)."""
        key = (str(like.device), like.dtype)
        if key not in self._cache:
            with torch.inference_mode(False):  # normal tensors even when first called in inference mode
                self._cache[key] = self._buffers64.to(like.device, like.dtype)
        return self._cache[key]

    def _fused_arrays(self, like: torch.Tensor) -> FusedArrays:
        """The numpy buffers of the fused kernels in ``like``'s dtype (built once per dtype)."""
        key = like.dtype
        if key not in self._fused_cache:
            self._fused_cache[key] = fused_arrays(self._buf(like), self._surf_slices, self._cand_slices)
        return self._fused_cache[key]

    def _fused(self, x: torch.Tensor) -> bool:
        """Whether a query on ``x`` runs the fused numba kernels (``config.kernels``, CPU)."""
        return runs_fused(self.config.kernels, x)

    # ------------------------------------------------------------------ geometry records
    def capsule_geometry(self, like: torch.Tensor | None = None) -> CapsuleGeometry:
        """The capsules in their links' frames, in ``like``'s device and dtype (float64 CPU
        without ``like``). The tensors are the model's cached buffers: read them, do not
        write to them."""
        b = self._buf(self._like(like))
        return CapsuleGeometry(b.cap_link, b.cap_a, b.cap_b, b.cap_r)

    def keypoint_geometry(self, like: torch.Tensor | None = None) -> KeypointGeometry:
        """The keypoints' links and offsets, in ``like``'s device and dtype (float64 CPU
        without ``like``); cached buffers, read-only."""
        b = self._buf(self._like(like))
        return KeypointGeometry(b.kp_link, b.kp_offset)

    def joint_limits(self, like: torch.Tensor | None = None) -> JointLimits:
        """``lower`` and ``upper`` (J,) in ``like``'s device and dtype (float64 CPU without
        ``like``); cached buffers, read-only (``lower`` / ``upper`` are the copies to keep)."""
        b = self._buf(self._like(like))
        return JointLimits(b.lower, b.upper)

    def kinematic_buffers(self, like: torch.Tensor | None = None) -> KinematicBuffers:
        """The FK buffers of :mod:`synmandex.hands.kinematics` for this hand's tree and joint
        order, in ``like``'s device and dtype (float64 CPU without ``like``); read-only."""
        return self._buf(self._like(like)).kin

    @property
    def palm_normal_wrist(self) -> np.ndarray:
        """(3,) unit palm normal in the wrist frame: the normal of the hand's contact region on
        its palm link (XHand right: +y, left: -y).

        Raises:
            DescriptionError: no contact region on the palm link, or the palm link is not the
                root link (the wrist frame).
        """
        for region in self.spec.contact_regions:
            if region.link == self.spec.palm_link:
                n = np.asarray(region.normal, dtype=np.float64)
                if self.spec.palm_link != self.link_names[0]:
                    raise DescriptionError(
                        f"{self.name}: the palm link {self.spec.palm_link!r} must be the root link "
                        f"{self.link_names[0]!r} to derive an approach direction"
                    )
                out: np.ndarray = n / np.linalg.norm(n)
                return out
        raise DescriptionError(
            f"{self.name}: no contact region on the palm link {self.spec.palm_link!r}; "
            "its normal gives the approach direction for the pre-grasp"
        )

    @staticmethod
    def _like(like: torch.Tensor | None) -> torch.Tensor:
        return torch.empty(0, dtype=torch.float64) if like is None else like

    # ------------------------------------------------------------------ properties
    @property
    def num_joints(self) -> int:
        """J, the number of movable joints."""
        return len(self.joint_names)

    @property
    def num_links(self) -> int:
        """L, the number of links (fixed frames included)."""
        return len(self.link_names)

    def link_index(self, name: str) -> int:
        """Position of link ``name`` in ``link_names``; unknown names raise with the list."""
        from synmandex.errors import UnknownNameError

        if name not in self._link_index:
            raise UnknownNameError("link", name, self.link_names)
        return self._link_index[name]

    @property
    def fingertip_index(self) -> list[int]:
        """Link indices of the fingertips (thumb, index, middle, ring, little where present)."""
        return [self._link_index[n] for n in self.fingertip_links]

    @property
    def contact_link_index(self) -> torch.Tensor:
        """(K,) link index of every contact candidate."""
        return self._buffers64.cand_link.clone()

    @property
    def surface_link_index(self) -> torch.Tensor:
        """(P,) link index of every surface point."""
        return self._buffers64.surf_link.clone()

    @property
    def capsule_link_index(self) -> torch.Tensor:
        """(C,) link index of every capsule."""
        return self._buffers64.cap_link.clone()

    @property
    def fingertip_capsule_mask(self) -> torch.Tensor:
        """(C,) bool: the capsules of the links that carry the fingertips.

        A fingertip is usually a frame without capsules on the distal phalanx; its capsules
        are those of the nearest ancestor link that has some (the distal phalanx itself).
        """
        cap_link = self._buffers64.cap_link
        has = set(cap_link.tolist())
        parent = link_parents(self.tree, self.link_names)
        carriers = set()
        for tip in self.fingertip_index:
            lk = tip
            while lk >= 0 and lk not in has:
                lk = parent[lk]
            if lk >= 0:
                carriers.add(lk)
        return torch.tensor([int(lk) in carriers for lk in cap_link.tolist()], dtype=torch.bool)

    # ------------------------------------------------------------------ kinematics
    def check_q(self, q: torch.Tensor, limits: LimitMode = "raise") -> torch.Tensor:
        """Validate ``q (B, J)`` and apply the limit policy (see the module docstring)."""
        if not isinstance(q, torch.Tensor):
            raise ShapeError(
                f"q must be a torch.Tensor of shape (B, {self.num_joints}), got {type(q).__name__}"
            )
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise ShapeError(
                f"q must have shape (B, {self.num_joints}) for {self.name} "
                f"(joints: {', '.join(self.joint_names)}), "
                f"got {tuple(q.shape)}"
            )
        if not q.is_floating_point():
            raise ShapeError(f"q must be a floating-point tensor, got {q.dtype}")
        if limits == "ignore":
            return q
        b = self._buf(q)
        if limits == "clamp":
            return torch.maximum(torch.minimum(q, b.upper), b.lower)
        if limits != "raise":
            raise ConfigError(f"limits must be one of ['raise', 'clamp', 'ignore'], got limits={limits!r}")
        if not torch.isfinite(q).all():
            raise JointLimitError(f"q holds NaN or inf values ({self.name})")
        bad = (q < b.lower - 1e-6) | (q > b.upper + 1e-6)
        if bad.any():
            rows, cols = torch.nonzero(bad, as_tuple=True)
            r, c = int(rows[0]), int(cols[0])
            raise JointLimitError(
                f"q[{r}, {c}] = {float(q[r, c]):.4f} for joint {self.joint_names[c]!r} is outside its limits "
                f"[{float(b.lower[c]):.4f}, {float(b.upper[c]):.4f}] "
                f"({int(bad.sum())} values out of limits); "
                "pass limits='clamp' to clamp or limits='ignore' to evaluate as given"
            )
        return q

    def forward_kinematics(
        self, q: torch.Tensor, T_world_wrist: torch.Tensor | None = None, limits: LimitMode = "raise"
    ) -> HandFK:
        """Link poses (B, L, 4, 4) and keypoints (B, N, 3) for joint values ``q (B, J)``.

        Args:
            q: (B, J) joint values in ``joint_names`` order (radians / metres).
            T_world_wrist: optional (B, 4, 4) pose of the hand's root (wrist) link.
            limits: ``"raise"``, ``"clamp"`` or ``"ignore"`` (module docstring).
        """
        q = self.check_q(q, limits)
        b = self._buf(q)
        if T_world_wrist is not None and (
            not isinstance(T_world_wrist, torch.Tensor) or T_world_wrist.shape != (q.shape[0], 4, 4)
        ):
            shape = (
                tuple(T_world_wrist.shape) if isinstance(T_world_wrist, torch.Tensor) else type(T_world_wrist)
            )
            raise ShapeError(f"T_world_wrist must have shape ({q.shape[0]}, 4, 4), got {shape}")
        if self._fused(q) and (
            T_world_wrist is None or (T_world_wrist.dtype == q.dtype and T_world_wrist.device == q.device)
        ):
            T_fused, kp_fused = fused.forward_kinematics(q, T_world_wrist, self._fused_arrays(q).fk)
            return HandFK(T_fused, kp_fused)  # (B, L, 4, 4), (B, N, 3)
        T_soa = forward_kinematics_soa(q, b.kin, T_world_wrist)  # (L, 3, 4, B)
        kp = points_on_links_soa(T_soa, b.kp_link, b.kp_offset)  # (B, N, 3)
        return HandFK(soa_to_matrices(T_soa), kp)  # (B, L, 4, 4) in the world (or wrist) frame

    def sample_q(
        self, n: int, generator: torch.Generator | None = None, dtype: torch.dtype = torch.float64
    ) -> torch.Tensor:
        """``n`` joint vectors drawn uniformly within the limits: (n, J), on the generator's device."""
        device = generator.device if generator is not None else torch.device("cpu")
        u = torch.rand(n, self.num_joints, generator=generator, dtype=dtype, device=device)
        lo, hi = self.lower.to(device, dtype), self.upper.to(device, dtype)
        return lo + u * (hi - lo)

    # ------------------------------------------------------------------ collision geometry
    def capsules(self, fk: HandFK) -> col.Capsules:
        """The capsules posed by ``fk``: endpoints (B, C, 3), radii (C,), link index (C,)."""
        b = self._buf(fk.T_world_link)
        a, d = self._capsule_axes(fk)  # (C, 3, B) each
        return col.Capsules(a.permute(2, 0, 1), (a + d).permute(2, 0, 1), b.cap_r, b.cap_link)

    def _capsule_axes(self, fk: HandFK) -> tuple[torch.Tensor, torch.Tensor]:
        """Capsule start points ``a`` and axes ``b - a``, each ``(C, 3, B)`` (batch innermost).

        One GEMM per link, ``[a, 1] / [b - a, 0] (E_l, 4) @ T_world_link (4, 3 B)``, on the
        link poses laid out ``(L, 4, 3, B)``.
        """
        b = self._buf(fk.T_world_link)
        B = fk.T_world_link.shape[0]
        C = b.cap_r.shape[0]
        T = fk.T_world_link[:, :, :3, :].permute(1, 3, 2, 0).contiguous()  # (L, 4, 3, B)
        ends = torch.cat(
            [b.cap_ends[s:e] @ T[link].view(4, 3 * B) for link, s, e in self._cap_slices]
        )  # (2C, 3 B) sorted by link
        ends = ends.index_select(0, b.cap_ends_inverse).view(2 * C, 3, B)  # (2C, 3, B): a, then b - a
        return ends[:C], ends[C:]

    def surface_points(self, fk: HandFK) -> SurfacePoints:
        """Points (B, P, 3) on the outer surface of the capsules and outward normals (B, P, 3).

        P = ``config.num_surface_points``, shared among links by surface area and placed by
        farthest-point sampling (even spacing), in ``fk``'s frame. The normals are made when
        first read (:class:`SurfacePoints`).
        """
        b = self._buf(fk.T_world_link)
        p = self._link_points(fk.T_world_link, b.surf_p, "surf", True)  # (B, P, 3)
        return SurfacePoints(p, lambda: self._link_points(fk.T_world_link, b.surf_n, "surf", False))

    def _link_points(
        self, T: torch.Tensor, v: torch.Tensor, which: Literal["surf", "cand"], affine: bool
    ) -> torch.Tensor:
        """Points (``affine``) or directions ``v`` (sorted by link, the surface's or the contact
        candidates' slices) posed by ``T (B, L, 4, 4)``: (B, n, 3), numba or torch kernel."""
        if self._fused(T):
            fa = self._fused_arrays(T)
            return fused.points_on_links(T, v, fa.surf_rows if which == "surf" else fa.cand_rows, affine)
        slices = self._surf_slices if which == "surf" else self._cand_slices
        return (points_on_links_grouped if affine else rotate_on_links_grouped)(T, v, slices)

    def contact_candidates(self, fk: HandFK) -> ContactCandidates:
        """Contact candidates on pads and palm: points, normals (B, K, 3), link index (K,)."""
        b = self._buf(fk.T_world_link)
        if not self._cand_slices:
            empty = fk.T_world_link.new_zeros(fk.T_world_link.shape[0], 0, 3)
            return ContactCandidates(empty, empty, b.cand_link)
        p = self._link_points(fk.T_world_link, b.cand_p, "cand", True)  # (B, K, 3)
        n = self._link_points(fk.T_world_link, b.cand_n, "cand", False)  # (B, K, 3)
        return ContactCandidates(p, n, b.cand_link)

    def signed_distance(self, fk: HandFK, x: torch.Tensor) -> torch.Tensor:
        """Signed distance (B, Q) from query points ``x (B, Q, 3)`` to the hand (negative inside)."""
        B = fk.T_world_link.shape[0]
        if not isinstance(x, torch.Tensor) or x.ndim != 3 or x.shape[0] != B or x.shape[2] != 3:
            shape = tuple(x.shape) if isinstance(x, torch.Tensor) else type(x).__name__
            raise ShapeError(f"x must have shape ({B}, Q, 3), got {shape}")
        nearest = fused.nearest_capsule if self._fused(x) and x.dtype == fk.T_world_link.dtype else None
        return col.union_signed_distance_fast(x, self.capsules(fk), nearest)  # (B, Q)

    def self_collision_distance(self, fk: HandFK) -> torch.Tensor:
        """Signed distance (B, pairs) between the link pairs in ``self_collision_pairs``.

        Each column is the minimum over the two links' capsule pairs; negative means overlap.
        """
        b = self._buf(fk.T_world_link)
        if self._fused(fk.T_world_link):
            T = fk.T_world_link
            cap_d = self._fused_arrays(b.cap_a).cap_d
            pairs = b.pair_gather.shape[0]

            def chunk(b0: int, b1: int) -> torch.Tensor:
                a, ax = fused.capsule_axes(T[b0:b1], b.cap_link, b.cap_a, cap_d)  # (C, 3, b1 - b0)
                return fused.self_collision_min(a, ax, b.pair_i, b.pair_j, b.pair_r, b.pair_link, pairs)

            B = T.shape[0]
            parts = fused.map_chunks(chunk, B, fused.num_chunks(B, b.pair_i.shape[0]))
            return (parts[0] if len(parts) == 1 else torch.cat(parts, 1)).T  # (B, pairs)
        a, ax = self._capsule_axes(fk)  # (C, 3, B)
        n = col.capsule_pair_distance_soa(a, ax, a, ax, b.pair_i, b.pair_j)  # (Pp, B)
        d = n - b.pair_r[:, None]  # (Pp, B) signed distances
        pairs, width = b.pair_gather.shape
        grad = torch.is_grad_enabled() and d.requires_grad
        with torch.no_grad():
            d_pad = torch.cat([d, d.new_full((1, d.shape[1]), math.inf)], dim=0)  # (Pp + 1, B)
            d_pad = d_pad.index_select(0, b.pair_gather.view(-1)).view(pairs, width, -1)  # (pairs, M, B)
            if not grad:
                return d_pad.amin(dim=1).T  # (B, pairs)
            # the nearest capsule pair of each link pair, then one gather with autograd: the
            # backward pass is a scatter of (pairs, B), not a mask over (pairs, M, B)
            rows = torch.gather(b.pair_gather, 1, d_pad.argmin(dim=1))  # (pairs, B) rows of d
        return d.gather(0, rows).T  # (B, pairs)

    def hand_hand_distance(self, fk: HandFK, other: HandModel, fk_other: HandFK) -> torch.Tensor:
        """Signed distance (B, C, C_other) between every capsule of this hand and of ``other``."""
        ca, co = self.capsules(fk), other.capsules(fk_other)
        if ca.a.shape[0] != co.a.shape[0]:
            raise ShapeError(f"both hands need the same batch size, got {ca.a.shape[0]} and {co.a.shape[0]}")
        C, Co = ca.radius.shape[0], co.radius.shape[0]
        i = torch.arange(C, device=ca.a.device).repeat_interleave(Co)  # (C * C_other,)
        j = torch.arange(Co, device=ca.a.device).repeat(C)  # (C * C_other,)
        d = col.capsule_pair_distance(ca, co, i, j)  # (B, C * C_other)
        return d.reshape(-1, C, Co)  # (B, C, C_other)

    def plane_distance(
        self, fk: HandFK, normal: torch.Tensor, offset: torch.Tensor | float = 0.0
    ) -> torch.Tensor:
        """Signed distance (B, C) of each capsule to the plane ``normal . x = offset``.

        ``normal`` is (3,) or (B, 3); positive distances lie on the normal's side.
        """
        n = torch.as_tensor(normal, dtype=fk.T_world_link.dtype, device=fk.T_world_link.device)
        if n.shape not in ((3,), (fk.T_world_link.shape[0], 3)):
            raise ShapeError(f"normal must have shape (3,) or (B, 3), got {tuple(n.shape)}")
        return col.capsule_plane_distance(self.capsules(fk), n, offset)

    # ------------------------------------------------------------------ vendor meshes
    def with_vendor_meshes(
        self, vendor_urdf: str | Path, samples_per_link: int = 2000, seed: int = 0
    ) -> HandModel:
        """A copy of this hand (buffers shared) that also holds the vendor's meshes.

        See :func:`synmandex.hands.vendor_meshes.load_vendor_meshes` (typed errors for
        missing files and mesh paths that escape the vendor file's folder).
        """
        from synmandex.hands.vendor_meshes import load_vendor_meshes

        out = copy.copy(self)
        out.vendor_meshes = load_vendor_meshes(self, vendor_urdf, samples_per_link, seed)
        return out

    def mesh_penetration(
        self, fk: HandFK, object_sdf: object, object_points: torch.Tensor | None = None
    ) -> MeshPenetration:
        """Mesh-accurate penetration depths (mm, (B,) each) of the vendor meshes and an object.

        Needs :meth:`with_vendor_meshes`; see
        :func:`synmandex.hands.vendor_meshes.mesh_penetration` for ``object_sdf`` (a
        callable on world points or a ``trimesh.Trimesh``) and ``object_points``.
        """
        from synmandex.hands.vendor_meshes import mesh_penetration

        if self.vendor_meshes is None:
            raise ConfigError(
                f"{self.name} holds no vendor meshes; build it with hand.with_vendor_meshes(VENDOR.urdf)"
            )
        return mesh_penetration(self.vendor_meshes, fk, object_sdf, object_points)

    # ------------------------------------------------------------------ export
    def to_mujoco(self, config: object | None = None) -> str:
        """MJCF text of this hand with a mocap-welded floating base; see ``mujoco_export``."""
        from synmandex.hands.mujoco_export import MujocoExportConfig, hand_to_mjcf

        if config is not None and not isinstance(config, MujocoExportConfig):
            raise ConfigError(f"config must be a MujocoExportConfig, got {type(config).__name__}")
        return hand_to_mjcf(self, config)

    def describe(self) -> dict[str, object]:
        """Plain summary used by ``synmandex hands show``."""
        return {
            "name": self.name,
            "side": self.side,
            "dof": self.num_joints,
            "joints": [
                {"name": n, "lower": float(lo), "upper": float(hi), "open": float(o), "closing": float(c)}
                for n, lo, hi, o, c in zip(
                    self.joint_names, self.lower, self.upper, self.q_open, self.closing_direction, strict=True
                )
            ],
            "links": self.link_names,
            "fingertips": self.fingertip_links,
            "keypoints": [
                {"name": n, "human_index": h}
                for n, h in zip(self.keypoint_names, self.keypoint_human_index, strict=True)
            ],
            "collision_links": self.collision_links,
            "num_capsules": int(self._buffers64.cap_r.shape[0]),
            "num_surface_points": int(self._buffers64.surf_link.shape[0]),
            "num_contact_candidates": int(self._buffers64.cand_link.shape[0]),
            "num_self_collision_pairs": len(self.self_collision_pairs),
            "palm_frame": self.spec.palm_frame,
            "description": self.spec.description.name,
        }
