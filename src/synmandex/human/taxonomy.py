"""Grasp taxonomy: named human grasp types, their pre-shapes, closing synergies and rules.

Each single-hand type (after Feix et al. 2016, "The GRASP taxonomy of human grasp types") is a
:class:`GraspType`: an open pre-shape and a closed target pose (joint space, degrees), the
anchor that is placed on the object (palm centre for power grasps, the centroid of the active
fingertips for precision grasps), an extra palm stand-off and the contacts a grasp of that type
must have. Fingers close from the pre-shape along ``closed - preshape`` (the type's synergy).
:func:`choose_types` maps an object part (role and size) to the types that suit it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from synmandex.human import anthropometry as anth

__all__ = [
    "BIMANUAL_PATTERNS",
    "FINGER_GROUPS",
    "GRASP_TYPES",
    "MIN_OPPOSITION",
    "TYPE_NAMES",
    "GraspType",
    "choose_types",
    "grasp_type",
]

Anchor = Literal["palm", "tips"]
Approach = Literal["side", "top", "any"]
Opposition = Literal["pads", "across", "none"]
#: Least thumb opposition (:func:`~synmandex.human.contact.thumb_opposition`) a grasp of each
#: opposition rule must reach: the thumb's contact normal at least 120 degrees from the
#: fingers' (pads); at least 60 degrees from the palm's approach normal (across: the thumb
#: presses from another side than the palm, not lying beside it).
MIN_OPPOSITION: dict[str, float] = {"pads": 0.5, "across": -0.5, "none": -1.0}
_TUCKED = ("ring", "pinky")

#: Contact groups: the five digits and the palm (index into ``HumanHand.capsule_names``).
FINGER_GROUPS: dict[str, tuple[int, ...]] = {
    "thumb": (0, 1, 2),
    "index": (3, 4, 5),
    "middle": (6, 7, 8),
    "ring": (9, 10, 11, 17),
    "pinky": (12, 13, 14, 18, 19),
    "palm": (15, 16, 20),
}
#: DoFs moved by each digit's closing search (ring and little CMC belong to their finger).
DOF_GROUPS: dict[str, tuple[int, ...]] = {
    "thumb": (0, 1, 2, 3, 4, 5),
    "index": (6, 7, 8, 9),
    "middle": (10, 11, 12, 13),
    "ring": (14, 15, 16, 17, 18),
    "pinky": (19, 20, 21, 22, 23),
}
BIMANUAL_PATTERNS: tuple[str, ...] = ("two_hand_wrap", "two_hand_support", "hold_and_stabilise")


def _pose(
    thumb: tuple[float, float, float, float, float, float] = (0, 0, 0, 0, 0, 0),
    fingers: dict[str, tuple[float, float, float]] | None = None,
    all_fingers: tuple[float, float, float] = (0, 0, 0),
    abd: tuple[float, float, float, float] = (0, 0, 0, 0),
    cmc: tuple[float, float] = (0, 0),
) -> np.ndarray:
    """A (D,) pose in radians from degrees: thumb (cmc flex, abd, rot, mcp flex, mcp abd, ip),
    finger (mcp, pip, dip) flexion (``all_fingers`` unless given in ``fingers``), finger MCP
    abduction (index, middle, ring, pinky) and ring/pinky CMC flexion."""
    q = dict(zip(anth.DOF_NAMES, [0.0] * len(anth.DOF_NAMES), strict=True))
    for name, v in zip(
        ["cmc_flex", "cmc_abd", "cmc_rot", "mcp_flex", "mcp_abd", "ip_flex"], thumb, strict=True
    ):
        q[f"thumb_{name}"] = v
    for i, fin in enumerate(("index", "middle", "ring", "pinky")):
        mcp, pip, dip = (fingers or {}).get(fin, all_fingers)
        q[f"{fin}_mcp_flex"], q[f"{fin}_pip_flex"], q[f"{fin}_dip_flex"] = mcp, pip, dip
        q[f"{fin}_mcp_abd"] = abd[i]
    q["ring_cmc_flex"], q["pinky_cmc_flex"] = cmc
    lo = np.array([d.lower for d in anth.DOFS])
    up = np.array([d.upper for d in anth.DOFS])
    return np.clip(np.radians([q[n] for n in anth.DOF_NAMES]), lo, up)


@dataclasses.dataclass(frozen=True)
class GraspType:
    """One grasp type.

    Attributes:
        name: taxonomy name, e.g. ``"large_diameter"``.
        kind: ``"power"``, ``"precision"`` or ``"intermediate"`` (Feix et al.).
        preshape: (D,) open pose, radians.
        closed: (D,) fully closed target; fingers close along ``closed - preshape``.
        anchor: ``"palm"`` puts the palm centre on the surface point, ``"tips"`` the centroid
            of the ``active`` fingertips.
        standoff_m: extra gap added along the approach after the first collision-free placement.
        approach: ``"side"`` / ``"top"`` / ``"any"``: which surface normals may be approached.
        active: digits that must touch the object (besides ``min_fingers``).
        min_fingers: at least this many of index..pinky in contact.
        thumb_or_palm: the thumb or the palm must touch as well (wrap types).
        free: digits the type leaves off the object (tucked or extended): they close to their
            target and stop there; every other digit closes until its skin touches the object
            (past its target, along the synergy, up to the joint limits).
        opposition: ``"pads"``: the thumb tip faces the active fingertips across the object
            (pinch, tripod, sphere and disk types); ``"across"``: the thumb lies across the
            object from the fingers (wraps); ``"none"``: no rule (hook, lateral pinch). See
            :func:`~synmandex.human.contact.thumb_opposition`.
        wrap_distal: after the whole digit stops, its distal joints keep closing until they
            touch as well (power types: the phalanges wrap the object one after another).
    """

    name: str
    kind: str
    preshape: np.ndarray
    closed: np.ndarray
    anchor: Anchor
    standoff_m: float
    approach: Approach
    active: tuple[str, ...]
    min_fingers: int
    thumb_or_palm: bool
    free: tuple[str, ...] = ()
    opposition: Opposition = "none"
    wrap_distal: bool = False


_TUCK = (75.0, 95.0, 60.0)  # fingers out of the way in precision grasps
_SPREAD = (15.0, 0.0, -12.0, -25.0)
# Precision thumbs: open across from the index tip, closing to meet it (the closed angles were
# solved once so the thumb tip lands within 1 cm of the closed index / index-middle tips).
_THUMB_OPEN = (-10.0, 30.0, 30.0, 0.0, 0.0, 0.0)
_PINCH = (29.0, 32.0, 45.0, 0.0, 15.0, 0.0)
_OPPOSE = (30.0, 43.0, 45.0, 12.0, 15.0, 0.0)

GRASP_TYPES: dict[str, GraspType] = {
    t.name: t
    for t in [
        GraspType(
            "large_diameter", "power",
            _pose((0, 55, 20, 0, 0, 0), all_fingers=(10, 10, 5)),
            _pose((35, 50, 40, 50, 0, 60), all_fingers=(90, 105, 80), cmc=(10, 20)),
            "palm", 0.0, "side", (), 3, True, (), "across", True,
        ),
        GraspType(
            "small_diameter", "power",
            _pose((10, 50, 25, 10, 0, 10), all_fingers=(25, 35, 15)),
            _pose((40, 45, 40, 55, 0, 70), all_fingers=(95, 110, 85), cmc=(12, 22)),
            "palm", 0.0, "side", (), 3, True, (), "across", True,
        ),
        GraspType(
            "power_sphere", "power",
            _pose((0, 65, 30, 0, 0, 0), all_fingers=(15, 15, 5), abd=_SPREAD),
            _pose((30, 60, 40, 45, 0, 55), all_fingers=(85, 95, 70), abd=_SPREAD, cmc=(12, 22)),
            "palm", 0.0, "any", (), 3, True, (), "across", True,
        ),
        GraspType(
            "precision_sphere", "precision",
            _pose(_THUMB_OPEN, all_fingers=(10, 10, 5), abd=_SPREAD),
            _pose(_OPPOSE, all_fingers=(65, 45, 25), abd=_SPREAD),
            "tips", 0.0, "any", ("thumb",), 2, False, (), "pads",
        ),
        GraspType(
            "precision_disk", "precision",
            _pose(_THUMB_OPEN, all_fingers=(5, 10, 5), abd=(20, 0, -15, -30)),
            _pose(_OPPOSE, all_fingers=(65, 45, 25), abd=(20, 0, -15, -30)),
            "tips", 0.0, "top", ("thumb",), 2, False, (), "pads",
        ),
        GraspType(
            "tripod", "precision",
            _pose(_THUMB_OPEN, {"index": (20, 20, 10), "middle": (20, 20, 10)}, _TUCK),
            _pose(_PINCH, {"index": (55, 45, 25), "middle": (55, 45, 25)}, _TUCK),
            "tips", 0.0, "any", ("thumb", "index", "middle"), 2, False, _TUCKED, "pads",
        ),
        GraspType(
            "palmar_pinch", "precision",
            _pose(_THUMB_OPEN, {"index": (20, 15, 10)}, _TUCK),
            _pose(_PINCH, {"index": (55, 45, 25)}, _TUCK),
            "tips", 0.0, "any", ("thumb", "index"), 1, False, ("middle", *_TUCKED), "pads",
        ),
        GraspType(
            "lateral_pinch", "intermediate",
            _pose((-15, 5, 0, 0, 0, 0), {"index": (45, 60, 30)}, (80, 100, 70)),
            _pose((40, 10, 15, 50, 0, 70), {"index": (70, 95, 60)}, (80, 100, 70)),
            "tips", 0.0, "side", ("thumb", "index"), 1, False, ("middle", *_TUCKED),
        ),
        GraspType(
            "hook", "power",
            _pose((-20, 0, -10, 0, 0, 0), all_fingers=(0, 20, 10)),
            _pose((-20, 0, -10, 0, 0, 0), all_fingers=(35, 105, 85)),
            "palm", 0.005, "side", (), 2, False, ("thumb",), "none", True,
        ),
    ]
}  # fmt: skip
TYPE_NAMES: tuple[str, ...] = tuple(GRASP_TYPES)


def grasp_type(name: str) -> GraspType:
    """The :class:`GraspType` called ``name``; :class:`UnknownNameError` lists the choices."""
    from synmandex.errors import check_choice

    check_choice("grasp type", name, TYPE_NAMES)
    return GRASP_TYPES[name]


GRASPABLE_ROLES = ("handle", "grip", "body", "head", "stem", "band", "ear_cup", "support", "lid")
#: Parts left free: a hand never touches within ``FREE_MARGIN_M`` of them (lens, spout...).
FREE_ROLES = ("lens", "spout", "nozzle", "button", "trigger", "screen", "opening", "hole")
FREE_MARGIN_M = 0.02


def choose_types(role: str, half_extents: tuple[float, float, float]) -> tuple[str, ...]:
    """Grasp types suited to a part of ``role`` with box ``half_extents`` (metres).

    With ``t <= w <= l`` the sorted full sides (thickness, width, length):

    - ``handle``: hook; small diameter wrap if thinner than 4 cm.
    - ``lid`` (approached from the top): precision disk if narrower than 12 cm; tripod and
      palmar pinch if narrower than 5 cm.
    - flat (``t < 2.5 cm`` and ``w > 5 cm``): lateral and palmar pinch.
    - elongated (``l > 1.6 w``): small diameter wrap (``w < 3.5 cm``, plus palmar and lateral
      pinch below 2.5 cm) or large diameter wrap (plus tripod below 6 cm).
    - compact: below 6 cm precision sphere, tripod, palmar pinch; 6-11 cm power sphere,
      precision sphere, large diameter wrap; larger power sphere and large diameter wrap.
    - any other role: nothing (the part is left free).
    """
    if role not in GRASPABLE_ROLES:
        return ()
    t, w, length = sorted(2.0 * h for h in half_extents)
    if role == "handle":
        return ("hook", "small_diameter") if t < 0.04 else ("hook",)
    if role == "lid":
        if w >= 0.12:
            return ()
        return ("precision_disk", "tripod", "palmar_pinch") if w < 0.05 else ("precision_disk",)
    if t < 0.025 and w > 0.05:
        return ("lateral_pinch", "palmar_pinch")
    if length > 1.6 * w and not math.isclose(w, 0.0):
        if w < 0.025:
            return ("small_diameter", "palmar_pinch", "lateral_pinch")
        if w < 0.035:
            return ("small_diameter",)
        return ("large_diameter", "tripod") if w < 0.06 else ("large_diameter",)
    if length < 0.06:
        return ("precision_sphere", "tripod", "palmar_pinch")
    if length < 0.11:
        return ("power_sphere", "precision_sphere", "large_diameter")
    return ("power_sphere", "large_diameter")
