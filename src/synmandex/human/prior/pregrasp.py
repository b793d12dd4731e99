"""Human pre-grasps <-> prior vectors: the two-hand layout, sampling and a skin projection.

**Layout.** One prior vector holds one grasp: a single-hand grasp or a bimanual pair. Its
``D = 2 x 64`` columns are the right hand then the left hand, each ``wrist_x, wrist_y, wrist_z``
(object frame, metres), the wrist rotation as rot6d (:func:`~synmandex.geometry.matrix_to_rot6d`),
the 24 joint angles and the 31 shape terms of :class:`~synmandex.human.hand_model.HumanHand`
(columns prefixed ``right.`` / ``left.``). A single-hand grasp uses its hand's half only.

**Labels.** Every vector carries its grasp's label: the taxonomy type of a single right hand
(``"tripod"``; ``"tripod@left"`` for a left one) or ``"<pattern>:<right type>+<left type>"``
for a bimanual pair (``"two_hand_wrap:small_diameter+small_diameter"``). Each label's column
mask selects the halves it uses. The prior's type head learns ``p(label | object)``; sampling
draws the label from it (restricted to single-hand or to bimanual labels), then the pose.

**Projection** (optional, after sampling), on the wrist translation only (rotation, joints
and shape untouched): a far hand first moves straight toward the object's nearest surface
sample (:func:`_approach`), then Adam steps on ``E = sum_c relu(margin - d_c)^2 +
w relu(min_c d_c - reach)^2``, with ``d_c = sdf(c) - r`` the skin distance at the capsule-axis
points ``c`` (the bound the synthesiser uses). It pushes a penetrating hand out and pulls a
far one in; the quality figures are reported with and without it.

**Mirroring** (:func:`sample_left_by_mirroring`): a left hand on an object is the mirror
image of a right hand on the mirrored object (object points ``S p``, ``S`` a reflection
through a plane of the object frame): ``R_left = S R M``, ``t_left = S t`` with the hand
mirror ``M = diag(1, -1, 1)``, the same joints and shape, so a prior trained on right hands
also proposes left ones.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
import torch

from synmandex.config import Config, require_positive
from synmandex.errors import DatasetError, ShapeError
from synmandex.geometry import matrix_to_rot6d, rot6d_to_matrix
from synmandex.human.contact import axis_radii, group_min, skin_wrist
from synmandex.human.grasp_set import HumanGraspSet
from synmandex.human.hand_model import HumanHand
from synmandex.human.prior.model import PriorData, PriorModel
from synmandex.objects import PreparedObject

SIDES: tuple[str, str] = ("right", "left")
#: Bimanual roles per pattern (right, left), as the synthesiser writes them.
PATTERN_ROLES: dict[str, tuple[str, str]] = {
    "two_hand_wrap": ("wrap", "wrap"),
    "two_hand_support": ("support", "support"),
    "hold_and_stabilise": ("hold", "stabilise"),
}


def hand_feature_names() -> tuple[str, ...]:
    """The 64 columns of one hand: translation, rot6d, joints, shape."""
    hand = HumanHand("right")
    return (
        "wrist_x",
        "wrist_y",
        "wrist_z",
        *(f"wrist_rot6d_{i}" for i in range(6)),
        *hand.dof_names,
        *hand.shape_names,
    )


def feature_names() -> tuple[str, ...]:
    """The ``2 x 64`` columns of the two-hand layout."""
    return tuple(f"{side}.{n}" for side in SIDES for n in hand_feature_names())


def _hand_vectors(g: HumanGraspSet, rows: np.ndarray) -> np.ndarray:
    """(R, 64) pre-grasp vectors of rows ``rows`` of ``g``."""
    T = torch.as_tensor(g.T_object_wrist_pre[rows], dtype=torch.float64)  # (R, 4, 4)
    r6 = matrix_to_rot6d(T[:, :3, :3]).numpy()  # (R, 6)
    return np.concatenate([g.T_object_wrist_pre[rows, :3, 3], r6, g.pose_pre[rows], g.shape[rows]], axis=1)


def grasp_labels(g: HumanGraspSet) -> list[tuple[str, list[int]]]:
    """``(label, rows)`` per grasp of ``g``: rows is ``[i]`` or ``[right row, left row]``."""
    out: list[tuple[str, list[int]]] = []
    for i in range(len(g)):
        j = int(g.pair[i])
        if g.pattern[i] == "single" or j < 0:
            out.append((g.grasp_type[i] + ("" if g.side[i] == "right" else "@left"), [i]))
        elif j > i:
            r, lft = (i, j) if g.side[i] == "right" else (j, i)
            out.append((f"{g.pattern[i]}:{g.grasp_type[r]}+{g.grasp_type[lft]}", [r, lft]))
    return out


def label_uses(label: str) -> tuple[bool, bool]:
    """Which halves (right, left) a label's vectors use."""
    if ":" in label:
        return True, True
    left = label.endswith("@left")
    return not left, left


def pregrasp_prior_data(
    sets: list[HumanGraspSet], objects: list[PreparedObject], n_points: int = 1024
) -> PriorData:
    """Labelled two-hand-layout :class:`PriorData` of the pre-grasps of ``sets``.

    Args:
        sets: grasp sets; ``sets[i]`` belongs to ``objects[i]``.
        objects: prepared objects (their first ``n_points`` surface samples are the points).
        n_points: surface points per object.

    Raises:
        ShapeError: ``sets`` and ``objects`` differ in length or are empty.
        DatasetError: the sets hold no grasp at all.
    """
    if len(sets) != len(objects) or not sets:
        raise ShapeError(f"need one object per grasp set, got {len(sets)} sets and {len(objects)} objects")
    H = len(hand_feature_names())
    feats, index, names = [], [], []
    for k, g in enumerate(sets):
        for label, rows in grasp_labels(g):
            v = np.zeros(2 * H)
            if len(rows) == 2:
                v[:H], v[H:] = _hand_vectors(g, np.array(rows))
            else:
                off = 0 if g.side[rows[0]] == "right" else H
                v[off : off + H] = _hand_vectors(g, np.array(rows))[0]
            feats.append(v)
            index.append(k)
            names.append(label)
    if not feats:
        raise DatasetError("the grasp sets hold no grasps")
    label_names = tuple(sorted(set(names)))
    masks = np.zeros((len(label_names), 2 * H), dtype=bool)
    for i, lab in enumerate(label_names):
        r, lft = label_uses(lab)
        masks[i, :H], masks[i, H:] = r, lft
    return PriorData(
        features=np.stack(feats).astype(np.float32),
        object_index=np.asarray(index, dtype=np.int64),
        object_points=np.stack([o.surface_points[:n_points].numpy() for o in objects]).astype(np.float32),
        feature_names=feature_names(),
        object_names=tuple(o.name for o in objects),
        labels=np.asarray([label_names.index(n) for n in names], dtype=np.int64),
        label_names=label_names,
        label_masks=masks,
    )


@dataclasses.dataclass(frozen=True)
class ProjectConfig(Config):
    """The post-hoc skin projection of sampled pre-grasps (wrist translation only).

    First a hand whose skin is further than ``reach_m - 5 mm`` from the object's surface
    samples moves straight toward the nearest one until it is that far; then ``steps`` Adam
    steps on the energy of the module docstring.

    Attributes:
        steps: Adam steps (0 disables the projection).
        lr_m: Adam step size, metres.
        margin_m: skin points closer than this to the surface are pushed out.
        reach_m: a hand whose nearest skin point is further than this is pulled in.
        reach_weight: weight of the pull-in term.
    """

    steps: int = 40
    lr_m: float = 0.003
    margin_m: float = 0.002
    reach_m: float = 0.025
    reach_weight: float = 0.1

    def __post_init__(self) -> None:
        if self.steps < 0:
            raise ShapeError(f"steps must be >= 0, got {self.steps=}")
        require_positive("lr_m", self.lr_m)
        require_positive("reach_m", self.reach_m)


class HandParams(NamedTuple):
    """Hands in the object frame: ``R_object_wrist`` (n, 3, 3), ``t`` (n, 3), ``pose`` (n, 24),
    ``shape`` (n, 31)."""

    R: torch.Tensor
    t: torch.Tensor
    pose: torch.Tensor
    shape: torch.Tensor


def skin_distance(hand: HumanHand, obj: PreparedObject, p: HandParams) -> torch.Tensor:
    """(n, C * Q) skin-to-object distance ``sdf(c) - r`` at the capsule-axis points (negative: inside)."""
    _, c = skin_wrist(hand, p.pose, p.shape)  # (n, CQ, 3) wrist frame
    c_obj = torch.einsum("nij,npj->npi", p.R, c) + p.t[:, None]
    return obj.sdf.query(c_obj).sdf - axis_radii(hand, p.shape)


def _approach(
    obj: PreparedObject, c_rot: torch.Tensor, rad: torch.Tensor, t: torch.Tensor, target_m: float
) -> torch.Tensor:
    """Translate hands whose skin is further than ``target_m`` from the object straight toward it.

    The nearest (axis point, surface sample) pair is found by brute force over the object's
    surface samples (the SDF grid ends a few cm beyond the object, so its gradient cannot pull
    a far hand), and the hand moves along it until that skin point is ``target_m`` away.
    c_rot (n, CQ, 3) rotated axis points, rad (n, CQ), t (n, 3) -> (n, 3).
    """
    surf = obj.surface_points[:1024].to(t.dtype)  # (P, 3)
    c = c_rot + t[:, None]  # (n, CQ, 3)
    d = torch.cdist(c, surf[None].expand(c.shape[0], -1, -1))  # (n, CQ, P)
    d_skin = d - rad[..., None]
    flat = d_skin.reshape(d.shape[0], -1).argmin(-1)  # (n,)
    i_c, i_s = flat // surf.shape[0], flat % surf.shape[0]
    rows = torch.arange(c.shape[0])
    gap = d_skin[rows, i_c, i_s]  # (n,)
    v = surf[i_s] - c[rows, i_c]  # (n, 3)
    move = torch.clamp(gap - target_m, min=0.0)[:, None] * v / v.norm(dim=-1, keepdim=True).clamp(min=1e-9)
    out: torch.Tensor = t + move
    return out


def project_hands(hand: HumanHand, obj: PreparedObject, p: HandParams, cfg: ProjectConfig) -> HandParams:
    """Move each hand's wrist (translation only) out of the object and toward its surface."""
    if cfg.steps == 0 or p.t.shape[0] == 0:
        return p
    _, c = skin_wrist(hand, p.pose, p.shape)
    c_rot = torch.einsum("nij,npj->npi", p.R, c).detach()  # (n, CQ, 3)
    rad = axis_radii(hand, p.shape)  # (n, CQ)
    t = _approach(obj, c_rot, rad, p.t.detach().clone(), cfg.reach_m - 0.005)
    m1, m2 = (
        torch.zeros_like(t),
        torch.zeros_like(t),
    )  # Adam moments (written out: torch.optim imports dynamo)
    b1, b2 = 0.9, 0.999
    for k in range(1, cfg.steps + 1):
        t.requires_grad_(True)
        d = obj.sdf.query(c_rot + t[:, None]).sdf - rad  # (n, CQ)
        e = (torch.relu(cfg.margin_m - d) ** 2).sum(-1) + cfg.reach_weight * torch.relu(
            d.amin(-1) - cfg.reach_m
        ) ** 2  # (n,)
        (g,) = torch.autograd.grad(e.sum(), t)
        with torch.no_grad():
            m1 = b1 * m1 + (1 - b1) * g
            m2 = b2 * m2 + (1 - b2) * g * g
            step = cfg.lr_m * (m1 / (1 - b1**k)) / ((m2 / (1 - b2**k)).sqrt() + 1e-12)
            t = (t - torch.where(g.abs().sum(-1, keepdim=True) > 0, step, torch.zeros_like(step))).detach()
    return HandParams(p.R, t.detach(), p.pose, p.shape)


def _decode_hand(h: torch.Tensor, hand: HumanHand) -> HandParams:
    """(n, 64) vectors -> hand parameters, joints clamped into the limits."""
    lower, upper = hand.limits(h.dtype, h.device)
    D = hand.num_dofs
    return HandParams(
        rot6d_to_matrix(h[:, 3:9]),
        h[:, :3],
        torch.minimum(torch.maximum(h[:, 9 : 9 + D], lower), upper),
        h[:, 9 + D :],
    )


class PregraspSample(NamedTuple):
    """Result of :func:`sample_pregrasps`: the (projected) set and the raw set (before projection)."""

    grasps: HumanGraspSet
    raw: HumanGraspSet


def sample_pregrasps(
    model: PriorModel,
    obj: PreparedObject,
    n: int,
    generator: torch.Generator | None = None,
    bimanual: bool = False,
    num_steps: int = 20,
    project: ProjectConfig | None = None,
    n_points: int = 1024,
) -> PregraspSample:
    """Draw ``n`` single-hand grasps (or ``n`` bimanual pairs) from a two-hand-layout prior.

    The rows are pre-grasps; the grasp fields of the returned :class:`HumanGraspSet`
    (``T_object_wrist``, ``pose``, ``keypoints``) repeat the pre-grasp, ``part`` is
    ``"prior"``, ``penetration_m`` and ``contacts`` are measured on the pre-grasp.

    Raises:
        ShapeError: the model's layout is not :func:`feature_names`, or ``n`` < 1.
        DatasetError: the model has no label of the requested kind (single-hand or bimanual).
    """
    _check_layout(model)
    bi = torch.tensor([":" in lab for lab in model.label_names])
    allowed = bi if bimanual else ~bi
    if not bool(allowed.any()):
        kind = "bimanual" if bimanual else "single-hand"
        raise DatasetError(f"this prior was trained without {kind} grasps; labels: {list(model.label_names)}")
    pts = obj.surface_points[:n_points]
    out = model.sample(pts, n, generator, num_steps=num_steps, allowed=allowed)
    h = out.h.cpu().to(torch.float32)
    labels = [model.label_names[int(i)] for i in out.label]
    H = len(hand_feature_names())
    cfg = project or ProjectConfig(steps=0)
    hands = {s: HumanHand(s) for s in SIDES}  # type: ignore[arg-type]
    raw_rows: list[tuple[str, int, HandParams]] = []  # (side, grasp index, params of one row)
    for k, side in enumerate(SIDES):
        use = [i for i, lab in enumerate(labels) if label_uses(lab)[k]]
        if use:
            raw_rows.append((side, k, _decode_hand(h[use, k * H : (k + 1) * H], hands[side])))
    sets = []
    for do_project in (False, True):
        parts = {}
        for side, _, p in raw_rows:
            parts[side] = project_hands(hands[side], obj, p, cfg) if do_project else p
        sets.append(_assemble(obj, labels, parts, hands))
    return PregraspSample(grasps=sets[1], raw=sets[0])


def _check_layout(model: PriorModel) -> None:
    if model.feature_names != feature_names():
        raise ShapeError(f"the prior's columns are not the two-hand pre-grasp layout ({model.dim} columns)")


#: ``S``: the reflection of the object frame that :func:`sample_left_by_mirroring` uses (x -> -x).
OBJECT_MIRROR: tuple[float, float, float] = (-1.0, 1.0, 1.0)
#: ``M``: the wrist-frame mirror between the human hands (``p_left = M p_right``, docs/human.md).
HAND_MIRROR: tuple[float, float, float] = (1.0, -1.0, 1.0)


def mirror_right_to_left(p: HandParams, reflection: tuple[float, float, float] = OBJECT_MIRROR) -> HandParams:
    """Right hands on the mirrored object ``S X`` -> the mirror-image left hands on ``X``.

    With ``S = diag(reflection)`` (a reflection, ``det S = -1``) and the hand mirror
    ``M = diag(1, -1, 1)``: ``R_left = S R M``, ``t_left = S t``, the same joints and shape.
    Why: a left hand's wrist-frame keypoints are ``M k`` where the right hand's are ``k``
    (same joints and shape), so its object-frame keypoints are ``S R M M k + S t =
    S (R k + t)``: the reflection of the right hand's keypoints. ``det(S R M) = +1``, so
    ``R_left`` is a rotation. Every entry only changes sign: exact in floating point.

    Args:
        p: n right hands (``R`` (n, 3, 3), ``t`` (n, 3), ``pose`` (n, 24), ``shape`` (n, 31))
            in the frame of the mirrored object.
        reflection: the diagonal of ``S``, one entry -1 and two +1.

    Raises:
        ShapeError: ``reflection`` is not a reflection through a coordinate plane.
    """
    if sorted(reflection) != [-1.0, 1.0, 1.0]:
        raise ShapeError(f"reflection must be a permutation of (-1, 1, 1), got {reflection}")
    s = torch.tensor(reflection, dtype=p.R.dtype, device=p.R.device)  # (3,)
    m = torch.tensor(HAND_MIRROR, dtype=p.R.dtype, device=p.R.device)  # (3,)
    return HandParams(p.R * (s[:, None] * m[None, :]), p.t * s, p.pose, p.shape)  # (n, 3, 3), (n, 3)


def sample_left_by_mirroring(
    model: PriorModel,
    obj: PreparedObject,
    n: int,
    generator: torch.Generator | None = None,
    num_steps: int = 20,
    project: ProjectConfig | None = None,
    n_points: int = 1024,
    reflection: tuple[float, float, float] = OBJECT_MIRROR,
) -> PregraspSample:
    """Draw ``n`` left-hand pre-grasps on ``obj`` from the prior's right-hand grasps.

    A prior trained on right hands only has no left-hand labels. A left hand on an object
    ``X`` is the mirror image of a right hand on the mirrored object ``S X``, ``S =
    diag(reflection)`` (a reflection through a plane of the object frame). Steps:

    1. condition the prior on the mirrored surface points ``S p`` (P, 3) and draw ``n``
       single right-hand grasps ``(R, t, pose, shape)`` (labels: the single right-hand ones);
    2. mirror each into a left hand on ``X``: ``R_left = S R M``, ``t_left = S t``, the same
       joints and shape, ``M = diag(1, -1, 1)`` (:func:`mirror_right_to_left`); its 21
       keypoints are ``S`` applied to the right hand's on ``S X``;
    3. the skin projection (:func:`project_hands`) of the left hands on ``X`` (``project``;
       ``None``: none).

    Returns:
        :class:`PregraspSample` of ``n`` rows, side ``"left"``, pattern ``"single"``, the
        right-hand type names; ``raw`` before the projection.

    Raises:
        ShapeError: the model's layout is not :func:`feature_names`, or ``n`` < 1.
        DatasetError: the model has no single right-hand label.
    """
    _check_layout(model)
    allowed = torch.tensor([label_uses(lab) == (True, False) for lab in model.label_names])
    if not bool(allowed.any()):
        raise DatasetError(f"this prior has no single right-hand grasps; labels: {list(model.label_names)}")
    S = torch.tensor(reflection, dtype=obj.surface_points.dtype)  # (3,)
    pts = obj.surface_points[:n_points] * S  # (P, 3) the mirrored object
    out = model.sample(pts, n, generator, num_steps=num_steps, allowed=allowed)
    h = out.h.cpu().to(torch.float32)  # (n, 2 x 64), right half used
    labels = [model.label_names[int(i)] + "@left" for i in out.label]
    hands = {s: HumanHand(s) for s in SIDES}  # type: ignore[arg-type]
    H = len(hand_feature_names())
    left = mirror_right_to_left(_decode_hand(h[:, :H], hands["right"]), reflection)
    cfg = project or ProjectConfig(steps=0)
    raw = _assemble(obj, labels, {"left": left}, hands)
    grasps = _assemble(obj, labels, {"left": project_hands(hands["left"], obj, left, cfg)}, hands)
    return PregraspSample(grasps=grasps, raw=raw)


def _assemble(
    obj: PreparedObject, labels: list[str], parts: dict[str, HandParams], hands: dict[str, HumanHand]
) -> HumanGraspSet:
    """Rows in grasp order (right before left for a pair), with FK keypoints and measurements."""
    rows: list[tuple[str, int, int]] = []  # (side, grasp index, index into parts[side])
    count = dict.fromkeys(SIDES, 0)
    for g, lab in enumerate(labels):
        for k, side in enumerate(SIDES):
            if label_uses(lab)[k]:
                rows.append((side, g, count[side]))
                count[side] += 1
    n_rows = len(rows)
    T = np.tile(np.eye(4, dtype=np.float32), (n_rows, 1, 1))
    pose = np.zeros((n_rows, 24), np.float32)
    shape = np.zeros((n_rows, 31), np.float32)
    kp = np.zeros((n_rows, 21, 3), np.float32)
    pen = np.zeros(n_rows, np.float32)
    contacts = np.zeros((n_rows, 6), bool)
    for side, p in parts.items():
        hand = hands[side]
        sel = [i for i, r in enumerate(rows) if r[0] == side]
        Tw = torch.eye(4).repeat(p.t.shape[0], 1, 1)
        Tw[:, :3, :3], Tw[:, :3, 3] = p.R, p.t
        with torch.no_grad():
            fk = hand.forward(p.pose, p.shape, T_world_wrist=Tw)
            d = skin_distance(hand, obj, p)  # (n, CQ)
        T[sel], pose[sel], shape[sel] = Tw.numpy(), p.pose.numpy(), p.shape.numpy()
        kp[sel] = fk.keypoints.numpy()
        pen[sel] = torch.relu(-d).amax(-1).numpy()
        contacts[sel] = (group_min(d, len(hand.capsule_names)) <= 0.004).numpy()
    pattern, types, role, pair = [], [], [], np.full(n_rows, -1, dtype=np.int64)
    for i, (side, g, _) in enumerate(rows):
        lab = labels[g]
        if ":" in lab:
            pat, pair_types = lab.split(":")
            tr, tl = pair_types.split("+")
            pattern.append(pat)
            types.append(tr if side == "right" else tl)
            role.append(PATTERN_ROLES.get(pat, ("hold", "stabilise"))[SIDES.index(side)])
            pair[i] = i + 1 if side == "right" else i - 1
        else:
            pattern.append("single")
            types.append(lab.removesuffix("@left"))
            role.append("none")
    hand = hands["right"]
    return HumanGraspSet(
        object_name=obj.name,
        T_object_wrist=T,
        pose=pose,
        shape=shape,
        keypoints=kp,
        T_object_wrist_pre=T.copy(),
        pose_pre=pose.copy(),
        keypoints_pre=kp.copy(),
        grasp_type=tuple(types),
        pattern=tuple(pattern),
        side=tuple(r[0] for r in rows),
        role=tuple(role),
        pair=pair,
        part=("prior",) * n_rows,
        penetration_m=pen,
        contacts=contacts,
        dof_names=tuple(hand.dof_names),
        shape_names=tuple(hand.shape_names),
    )


class PregraspQuality(NamedTuple):
    """Per-row quality of pre-grasps on an object (fractions over hand rows)."""

    n_rows: int
    pen_le_5mm_frac: float
    within_3cm_frac: float
    both_frac: float


def pregrasp_quality(grasps: HumanGraspSet, obj: PreparedObject) -> PregraspQuality:
    """Penetration <= 5 mm and nearest skin within 3 cm of the surface (capsule-axis bound), per row."""
    if len(grasps) == 0:
        return PregraspQuality(0, 0.0, 0.0, 0.0)
    pen_ok, near = np.zeros(len(grasps), bool), np.zeros(len(grasps), bool)
    for side in SIDES:
        sel = np.array([s == side for s in grasps.side])
        if not sel.any():
            continue
        T = torch.as_tensor(grasps.T_object_wrist_pre[sel], dtype=torch.float32)
        p = HandParams(
            T[:, :3, :3],
            T[:, :3, 3],
            torch.as_tensor(grasps.pose_pre[sel], dtype=torch.float32),
            torch.as_tensor(grasps.shape[sel], dtype=torch.float32),
        )
        with torch.no_grad():
            d = skin_distance(HumanHand(side), obj, p)  # type: ignore[arg-type]
        pen_ok[sel] = (torch.relu(-d).amax(-1) <= 0.005).numpy()
        near[sel] = (d.amin(-1) <= 0.03).numpy()
    n = len(grasps)
    return PregraspQuality(n, float(pen_ok.mean()), float(near.mean()), float((pen_ok & near).mean()))


__all__ = [
    "HAND_MIRROR",
    "OBJECT_MIRROR",
    "PATTERN_ROLES",
    "SIDES",
    "HandParams",
    "PregraspQuality",
    "PregraspSample",
    "ProjectConfig",
    "feature_names",
    "grasp_labels",
    "hand_feature_names",
    "label_uses",
    "mirror_right_to_left",
    "pregrasp_prior_data",
    "pregrasp_quality",
    "project_hands",
    "sample_left_by_mirroring",
    "sample_pregrasps",
    "skin_distance",
]
