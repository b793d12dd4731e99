"""The per-hand YAML: what a kinematic description alone does not say about a hand.

A hand is a kinematic description (URDF, or MJCF with a root body) plus this YAML (STYLE.md
point 8). The YAML names the side, fingertips, keypoints matched to the 21 MediaPipe human
keypoints, the open pose and closing direction, contact regions on pads and palm, the
collision primitives file and link pairs that may touch by design. ``docs/hands.md`` lists
every key; :func:`load_hand_spec` checks them all and names the offending key on error.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal

import yaml

from synmandex.errors import AssetNotFoundError, DescriptionError, OptionalDependencyError
from synmandex.hands.fitting import CapsuleSpec

Side = Literal["left", "right"]


@dataclasses.dataclass(frozen=True)
class KeypointSpec:
    """A point fixed to a link, optionally matched to a MediaPipe human keypoint index."""

    name: str
    link: str
    offset: tuple[float, float, float]
    human_index: int | None


@dataclasses.dataclass(frozen=True)
class ContactRegionSpec:
    """Contact candidates: ``count`` points of ``link``'s primitive surface whose outward
    normal lies within ``cone_deg`` of ``normal`` (link frame) and, when given, inside the
    box ``[bounds_min, bounds_max]`` (link frame, metres)."""

    name: str
    link: str
    normal: tuple[float, float, float]
    cone_deg: float
    count: int
    bounds_min: tuple[float, float, float] | None = None
    bounds_max: tuple[float, float, float] | None = None


@dataclasses.dataclass(frozen=True)
class HandSpec:
    """Everything in a hand YAML, paths resolved against the YAML's folder."""

    name: str
    side: Side
    description: Path
    description_format: Literal["urdf", "mjcf"]
    root_link: str | None
    palm_link: str
    palm_frame: dict[str, str]
    fingertips: tuple[str, ...]
    keypoints: tuple[KeypointSpec, ...]
    q_open: dict[str, float]
    closing_direction: dict[str, float]
    contact_regions: tuple[ContactRegionSpec, ...]
    primitives: dict[str, tuple[CapsuleSpec, ...]]
    self_collision_ignore: tuple[tuple[str, str], ...]
    limits: dict[str, tuple[float, float]]
    notes: str
    drop_root_joints: bool = False
    description_root: Path | None = None  # the package folder of a package:// description


_KEYS = {
    "description_extra",
    "drop_root_joints",
    "name",
    "side",
    "description",
    "root_link",
    "palm_link",
    "palm_frame",
    "fingertips",
    "keypoints",
    "q_open",
    "closing_direction",
    "contact_regions",
    "primitives",
    "self_collision_ignore",
    "limits",
    "notes",
}


def _vec3(value: Any, where: str) -> tuple[float, float, float]:
    if not (isinstance(value, list | tuple) and len(value) == 3):
        raise DescriptionError(f"{where}: expected a list of 3 numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise DescriptionError(f"{where}: expected finite numbers, got {value!r}")
        out.append(float(v))
    return (out[0], out[1], out[2])


def _num_map(value: Any, where: str) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise DescriptionError(f"{where}: expected a mapping of joint names to numbers, got {value!r}")
    out = {}
    for k, v in value.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise DescriptionError(f"{where}.{k}: expected a finite number, got {v!r}")
        out[str(k)] = float(v)
    return out


def load_primitives(path: Path) -> dict[str, tuple[CapsuleSpec, ...]]:
    """Read a primitives YAML written by ``synmandex hands fit-primitives``."""
    if not path.is_file():
        raise AssetNotFoundError(f"primitives file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{path}: invalid YAML: {exc}") from exc
    links = doc.get("links") if isinstance(doc, dict) else None
    if not isinstance(links, dict):
        raise DescriptionError(f"{path}: expected a 'links' mapping of link names to capsules")
    out: dict[str, tuple[CapsuleSpec, ...]] = {}
    for link, entry in links.items():
        caps = entry.get("capsules") if isinstance(entry, dict) else None
        if not isinstance(caps, list) or not caps:
            raise DescriptionError(f"{path}: links.{link}.capsules must be a non-empty list")
        specs = []
        for i, c in enumerate(caps):
            where = f"{path}: links.{link}.capsules[{i}]"
            if not isinstance(c, dict):
                raise DescriptionError(f"{where}: expected a mapping with a, b, radius")
            r = c.get("radius")
            if isinstance(r, bool) or not isinstance(r, int | float) or not (r > 0 and math.isfinite(r)):
                raise DescriptionError(f"{where}.radius: expected a finite number > 0, got {r!r}")
            specs.append(
                CapsuleSpec(
                    str(link), _vec3(c.get("a"), f"{where}.a"), _vec3(c.get("b"), f"{where}.b"), float(r)
                )
            )
        out[str(link)] = tuple(specs)
    return out


def _parse_keypoints(items: Any, p: Path) -> list[KeypointSpec]:
    kps = []
    for i, kp in enumerate(items or []):
        where = f"{p}: keypoints[{i}]"
        if not isinstance(kp, dict) or "name" not in kp or "link" not in kp:
            raise DescriptionError(f"{where}: expected a mapping with name, link, offset, human")
        h = kp.get("human")
        if h is not None and (isinstance(h, bool) or not isinstance(h, int) or not 0 <= h <= 20):
            raise DescriptionError(f"{where}.human: expected a MediaPipe index 0..20 or null, got {h!r}")
        kps.append(
            KeypointSpec(str(kp["name"]), str(kp["link"]), _vec3(kp.get("offset", [0, 0, 0]), where), h)
        )
    return kps


def _parse_regions(items: Any, p: Path) -> list[ContactRegionSpec]:
    regions = []
    for i, rg in enumerate(items or []):
        where = f"{p}: contact_regions[{i}]"
        if not isinstance(rg, dict) or "link" not in rg or "normal" not in rg:
            raise DescriptionError(f"{where}: expected a mapping with link, normal, cone_deg, count")
        count = rg.get("count", 8)
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise DescriptionError(f"{where}.count: expected an integer >= 1, got {count!r}")
        cone = float(rg.get("cone_deg", 45.0))
        if not 0 < cone <= 180:
            raise DescriptionError(f"{where}.cone_deg: expected a number in (0, 180], got {cone!r}")
        bmin = _vec3(rg["bounds_min"], f"{where}.bounds_min") if "bounds_min" in rg else None
        bmax = _vec3(rg["bounds_max"], f"{where}.bounds_max") if "bounds_max" in rg else None
        name = str(rg.get("name", rg["link"]))
        regions.append(
            ContactRegionSpec(name, str(rg["link"]), _vec3(rg["normal"], where), cone, count, bmin, bmax)
        )
    return regions


def _parse_pairs_and_limits(
    doc: dict[str, Any], p: Path
) -> tuple[list[tuple[str, str]], dict[str, tuple[float, float]]]:
    ignore = []
    for i, pair in enumerate(doc.get("self_collision_ignore") or []):
        if not (isinstance(pair, list) and len(pair) == 2):
            raise DescriptionError(
                f"{p}: self_collision_ignore[{i}]: expected [link_a, link_b], got {pair!r}"
            )
        ignore.append((str(pair[0]), str(pair[1])))
    limits: dict[str, tuple[float, float]] = {}
    for j, lim in (doc.get("limits") or {}).items():
        if not (isinstance(lim, list) and len(lim) == 2 and all(isinstance(v, int | float) for v in lim)):
            raise DescriptionError(f"{p}: limits.{j}: expected [lower, upper], got {lim!r}")
        limits[str(j)] = (float(lim[0]), float(lim[1]))
    return ignore, limits


def load_hand_spec(path: str | Path) -> HandSpec:
    """Parse and check a hand YAML.

    Raises:
        AssetNotFoundError: the YAML, its description or its primitives file is missing.
        DescriptionError: unknown or missing keys, wrong types, bad values; the message
            names the key.
    """
    p = Path(path)
    if not p.is_file():
        raise AssetNotFoundError(f"hand YAML not found: {p}")
    try:
        doc = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{p}: invalid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise DescriptionError(f"{p}: expected a mapping at the top level")
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise DescriptionError(f"{p}: unknown key(s) {unknown}; valid keys: {sorted(_KEYS)}")
    for key in ("name", "side", "description", "palm_link", "fingertips", "keypoints", "primitives"):
        if key not in doc:
            raise DescriptionError(f"{p}: missing required key {key!r}")
    side = doc["side"]
    if side not in ("left", "right"):
        raise DescriptionError(f"{p}: side must be 'left' or 'right', got {side!r}")
    base = p.parent
    raw = str(doc["description"])
    desc = resolve_description(raw, base, doc.get("description_extra"), str(doc["name"]))
    # a package's MJCF may use files elsewhere in its package (gymnasium's ../stls/hand)
    pkg_rel = raw.partition("://")[2].partition("/")[2] if raw.startswith("package://") else ""
    desc_root = desc.parents[len(Path(pkg_rel).parts) - 1] if pkg_rel else None
    if not desc.is_file():
        raise AssetNotFoundError(f"{p}: description file not found: {desc}")
    fmt: Literal["urdf", "mjcf"] = "mjcf" if desc.suffix.lower() == ".xml" else "urdf"
    kps = _parse_keypoints(doc["keypoints"], p)
    regions = _parse_regions(doc.get("contact_regions"), p)
    ignore, limits = _parse_pairs_and_limits(doc, p)
    palm_frame = doc.get("palm_frame") or {}
    if not isinstance(palm_frame, dict):
        raise DescriptionError(f"{p}: palm_frame must map x, y, z (and origin) to descriptions")
    return HandSpec(
        name=str(doc["name"]),
        side=side,
        description=desc,
        description_root=desc_root,
        description_format=fmt,
        root_link=str(doc["root_link"]) if doc.get("root_link") else None,
        palm_link=str(doc["palm_link"]),
        palm_frame={str(k): str(v) for k, v in palm_frame.items()},
        fingertips=tuple(str(f) for f in doc["fingertips"]),
        keypoints=tuple(kps),
        q_open=_num_map(doc.get("q_open"), f"{p}: q_open"),
        closing_direction=_num_map(doc.get("closing_direction"), f"{p}: closing_direction"),
        contact_regions=tuple(regions),
        primitives=load_primitives((base / str(doc["primitives"])).resolve()),
        self_collision_ignore=tuple(ignore),
        limits=limits,
        notes=str(doc.get("notes", "")),
        drop_root_joints=bool(doc.get("drop_root_joints", False)),
    )


def resolve_description(description: str, base: Path, extra: object, hand: str) -> Path:
    """Path of a hand's description: relative to the YAML's folder ``base``, or
    ``package://PKG/PATH`` inside an installed Python package (an optional extra).

    Raises:
        OptionalDependencyError: ``PKG`` is not installed; the message names ``extra``.
        DescriptionError: a ``package://`` description without ``description_extra``.
    """
    prefix = "package://"
    if not description.startswith(prefix):
        return (base / description).resolve()
    if not isinstance(extra, str) or not extra:
        raise DescriptionError(
            f"hand {hand!r}: description {description!r} lies in a package; "
            "name the synmandex extra that installs it in description_extra"
        )
    import importlib.util

    pkg, _, rel = description[len(prefix) :].partition("/")
    found = importlib.util.find_spec(pkg) if pkg else None
    if found is None or not found.submodule_search_locations:
        raise OptionalDependencyError(pkg, extra, f"hand {hand!r} (its description {description!r})")
    return (Path(next(iter(found.submodule_search_locations))) / rel).resolve()
