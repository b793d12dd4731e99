"""The on-disk dataset: one zarr v3 store per run, one group per object (docs/dataset.md).

Layout under ``RUN_DIR``::

    RUN_DIR/dataset.zarr/                  root group; attrs: schema_version, package_version,
                                           meta_hash, meta (the run's config, hands, mode, prior)
    RUN_DIR/dataset.zarr/objects/<name>/   one group per object: every ObjectEntry array
    RUN_DIR/dataset.zarr/objects/<name>/metrics/<metric>
    RUN_DIR/.dataset.lock                  held (flock) by the one open DatasetWriter

Each object is committed atomically: :meth:`DatasetWriter.write_object` writes the group into
a hidden sibling ``objects/.tmp-<name>-<pid>``, flushes it to disk and renames it into place,
so a reader (and :meth:`DatasetWriter.finished`) sees an object whole or not at all. Hidden
entries (``.tmp-*``, ``.old-*``) left by a killed writer are never objects and are removed
when the next writer opens the store.

Before the rename each object group is sealed (:mod:`synmandex.dataset.integrity`): the
SHA-256 of every file under it and of its attributes, in its ``checksums`` attribute; the root
group is sealed when the store is created. Readers check seals where it is cheap (the
attributes behind :meth:`Dataset.summary` and :meth:`Dataset.provenance`), a reopening writer
checks every committed object's, and :func:`synmandex.dataset.validate_dataset` checks all.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from synmandex.dataset.integrity import SEAL_ATTR, check_seal, make_seal, read_node_doc
from synmandex.dataset.rates import FunnelRates, funnel_rates
from synmandex.dataset.schema import FAILURE_LABELS, SCHEMA_VERSION, ObjectEntry, check_entry, funnel_counts
from synmandex.errors import (
    AssetNotFoundError,
    ConfigError,
    DatasetCorruptError,
    DatasetError,
    DatasetMismatchError,
)

__all__ = [
    "ARRAY_FIELDS",
    "OBJECT_ATTRS",
    "ROOT_ATTRS",
    "STORE_NAME",
    "Dataset",
    "DatasetWriter",
    "committed_names",
    "meta_hash",
    "open_dataset",
]

STORE_NAME = "dataset.zarr"
LOCK_NAME = ".dataset.lock"
OBJECTS = "objects"
METRICS = "metrics"

#: The ObjectEntry fields stored as arrays in an object's group (``metrics`` is a sub-group).
ARRAY_FIELDS = tuple(
    f.name
    for f in dataclasses.fields(ObjectEntry)
    if f.name not in ("name", "source", "hands", "joint_names", "region_names", "metrics", "provenance")
)

#: Axis-0 chunk length: candidates for per-candidate arrays, steps for trajectory arrays.
CANDIDATE_CHUNK = 256
STEP_CHUNK = 8192


def meta_hash(meta: Mapping[str, Any]) -> str:
    """SHA-256 (hex, 16 digits) of the canonical JSON of a run's ``meta`` (key order ignored)."""
    return hashlib.sha256(_canonical(meta).encode()).hexdigest()[:16]


def _canonical(meta: Mapping[str, Any]) -> str:
    try:
        return json.dumps(meta, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"dataset meta must be a JSON-serialisable dict without NaN: {exc}") from exc


def _check_name(name: str) -> str:
    if not name or "/" in name or "\\" in name or name.startswith((".", "__")):
        raise ConfigError(
            f"object name {name!r} cannot name a dataset group: expected a non-empty name without "
            "'/' that starts with neither '.' nor '__'"
        )
    return name


def _package_version() -> str:
    from synmandex import __version__

    return __version__


def _fsync_dir(path: str | Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(root: Path) -> None:
    """Flush every file and folder under ``root`` to disk (before the commit rename)."""
    for folder, _dirs, files in os.walk(root):
        for f in files:
            _fsync_dir(Path(folder) / f)  # opening read-only and fsync works for files too
        _fsync_dir(folder)


def _write_array(group: Any, name: str, a: np.ndarray, chunk0: int) -> None:
    a = np.asarray(a)
    chunks = (max(1, min(a.shape[0], chunk0)), *(max(1, s) for s in a.shape[1:])) if a.ndim else ()
    if a.dtype.kind in "UTO":  # strings: variable-length UTF-8, numpy dtype kept in the attrs
        z = group.create_array(name, shape=a.shape, dtype=str, chunks=chunks, fill_value="")
        if a.size:
            z[...] = a.astype(object)
        z.attrs["numpy_dtype"] = a.dtype.str
    else:
        z = group.create_array(name, shape=a.shape, dtype=a.dtype, chunks=chunks)
        if a.size:
            z[...] = a


def _read_arrays(path: Path, names: Sequence[str], where: str) -> dict[str, np.ndarray]:
    """Arrays ``names`` (``"q_grasp"``, ``"metrics/g1"``) of the group at ``path``, read
    concurrently (one round trip through zarr's event loop instead of one per array), each in
    the numpy dtype it was written with (the ``numpy_dtype`` attribute of string arrays).

    Raises:
        DatasetError: the group does not open, or an array is missing or any of its files
            cannot be read or decoded (a truncated or edited chunk: zarr's codec error, named
            with the array); the first in ``names`` order.
    """
    import asyncio

    import zarr.api.asynchronous as zarr_async
    from zarr.core.sync import sync

    async def one(g: Any, name: str) -> np.ndarray:
        try:
            z = await g.getitem(name)
        except KeyError:
            raise DatasetError(f"{where}: missing array {name!r}") from None
        except Exception as exc:
            raise DatasetError(f"{where}: array {name!r} metadata cannot be read ({_why(exc)})") from exc
        try:
            a = np.asarray(await z.getitem(...))
            saved = z.attrs.get("numpy_dtype")
            return a.astype(np.dtype(saved)) if saved is not None else a
        except Exception as exc:  # zstd / blosc / JSON errors of a damaged chunk
            raise DatasetError(f"{where}: array {name!r} cannot be read ({_why(exc)})") from exc

    async def every() -> list[np.ndarray | BaseException]:
        g = await zarr_async.open_group(store=str(path), mode="r", zarr_format=3)
        return list(await asyncio.gather(*(one(g, n) for n in names), return_exceptions=True))

    try:
        got = sync(every())
    except Exception as exc:
        raise DatasetError(f"{path}: not a readable zarr v3 object group ({_why(exc)})") from exc
    for value in got:
        if isinstance(value, BaseException):
            raise value
    return {n: v for n, v in zip(names, got, strict=True) if isinstance(v, np.ndarray)}


def corrupt_error(what: str, problems: Sequence[str]) -> DatasetCorruptError:
    """A :class:`DatasetCorruptError` saying ``what`` is damaged, with the first five problems
    and a pointer to ``synmandex dataset validate``."""
    more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
    return DatasetCorruptError(
        f"{what}: {'; '.join(problems[:5])}{more}; `synmandex dataset validate` lists every problem",
        problems,
    )


def _why(exc: BaseException) -> str:
    """An exception as ``Type: message`` on one line."""
    text = " ".join(str(exc).split()) or "no message"
    return f"{type(exc).__name__}: {text[:300]}"


def _open_group(path: Path, what: str) -> Any:
    """The zarr v3 group at ``path``, read-only; :class:`DatasetError` naming ``what`` if not."""
    import zarr

    try:
        return zarr.open_group(store=str(path), mode="r", zarr_format=3)
    except Exception as exc:  # FileNotFoundError, ValueError, JSON or pydantic-like errors
        raise DatasetError(f"{path}: not a readable zarr v3 {what} ({_why(exc)})") from exc


def commit_summary(e: ObjectEntry) -> dict[str, Any]:
    """The counts recorded with an object at commit (its ``summary`` attribute)."""
    labels = e.first_failed.tolist()
    return {
        "n": e.n,
        "admitted": int(e.admitted.sum()),
        "funnel": funnel_counts(e.first_failed),
        "failures": {lab: labels.count(lab) for lab in FAILURE_LABELS if lab in labels},
        "rollouts": int(e.traj_candidate.shape[0]),
        "steps": int(e.traj_t.shape[0]),
    }


def _write_group(path: Path, e: ObjectEntry) -> None:
    import zarr

    g = zarr.open_group(store=str(path), mode="w", zarr_format=3)
    for field in ARRAY_FIELDS:
        chunk0 = (
            STEP_CHUNK
            if field in ("traj_t", "traj_q_arm", "traj_q_hand", "traj_object_pose7")
            else (CANDIDATE_CHUNK)
        )
        _write_array(g, field, getattr(e, field), chunk0)
    m = g.create_group(METRICS)
    for key, v in e.metrics.items():
        _check_name(key)
        _write_array(m, key, np.asarray(v), CANDIDATE_CHUNK)
    g.attrs.update(
        {
            "schema_version": SCHEMA_VERSION,
            "name": e.name,
            "source": e.source,
            "hands": list(e.hands),
            "joint_names": [list(x) for x in e.joint_names],
            "region_names": [list(x) for x in e.region_names],
            "metric_names": list(e.metrics),
            "provenance": json.loads(json.dumps(dict(e.provenance), allow_nan=False)),
            "summary": commit_summary(e),
        }
    )
    g.attrs[SEAL_ATTR] = make_seal(path)  # last: it hashes everything written above


def _attrs(node: Any) -> dict[str, Any]:
    """A zarr node's attributes as a plain dict (zarr types them as JSON unions)."""
    out: dict[str, Any] = dict(node.attrs)
    return out


def _tuple2(x: Any) -> tuple[tuple[str, ...], ...]:
    return tuple(tuple(str(s) for s in names) for names in x)


#: The attributes of an object group (``checksums``: its seal, absent in older stores).
OBJECT_ATTRS = (
    "schema_version", "name", "source", "hands", "joint_names", "region_names", "metric_names",
    "provenance", "summary", SEAL_ATTR,
)  # fmt: skip


def read_group(path: Path, check: bool = True) -> ObjectEntry:
    """The :class:`ObjectEntry` stored in one object group folder (its seal is not checked
    here: :func:`object_seal_problems`).

    Raises:
        DatasetError: a missing or unreadable group, array or attribute (a damaged chunk
            included), or (``check``) an entry that fails :func:`check_entry`.
    """
    where = str(path)
    g = _open_group(path, "object group")
    attrs = _attrs(g)
    need = ("schema_version", "name", "source", "hands", "joint_names", "region_names", "metric_names")
    missing = [k for k in (*need, "provenance") if k not in attrs]
    if missing:
        raise DatasetError(f"{where}: object group lacks attribute(s) {missing}")
    if attrs["schema_version"] != SCHEMA_VERSION:
        raise DatasetError(
            f"{where}: object written with schema version {attrs['schema_version']}, "
            f"this synmandex reads version {SCHEMA_VERSION}"
        )
    _metrics_group(g, where)
    names = attrs["metric_names"]
    if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
        raise DatasetError(f"{where}: attribute 'metric_names' is not a list of names: {names!r}")
    read = _read_arrays(path, [*ARRAY_FIELDS, *(f"{METRICS}/{k}" for k in names)], where)
    arrays = {f: read[f] for f in ARRAY_FIELDS}
    metrics = {k: read[f"{METRICS}/{k}"] for k in names}
    try:
        e = ObjectEntry(
            name=str(attrs["name"]),
            source=str(attrs["source"]),
            hands=tuple(str(h) for h in attrs["hands"]),
            joint_names=_tuple2(attrs["joint_names"]),
            region_names=_tuple2(attrs["region_names"]),
            metrics=metrics,
            provenance=dict(attrs["provenance"]),
            **arrays,
        )
    except (TypeError, ValueError, AttributeError) as exc:  # attributes of the wrong JSON type
        raise DatasetError(f"{where}: object group attributes of the wrong type ({_why(exc)})") from exc
    if check:
        try:
            check_entry(e)
        except (ValueError, IndexError) as exc:
            raise DatasetError(f"{where}: {exc}") from exc
    return e


def _metrics_group(g: Any, where: str) -> Any:
    try:
        return g[METRICS]
    except KeyError:
        raise DatasetError(f"{where}: missing group {METRICS!r}") from None
    except Exception as exc:
        raise DatasetError(f"{where}: group {METRICS!r} cannot be read ({_why(exc)})") from exc


def object_seal_problems(path: Path, where: str) -> list[str] | None:
    """What in object group ``path`` no longer matches its seal (:func:`check_seal`, every file
    under the group); ``None`` when the group carries no seal (a store written before seals).

    A group whose ``zarr.json`` cannot be read gives that one problem; one without a seal but
    with attributes other than :data:`OBJECT_ATTRS` (a damaged seal key) is a problem too.
    """
    try:
        doc = read_node_doc(path)
    except (OSError, ValueError) as exc:
        return [f"{where}: object group zarr.json cannot be read ({_why(exc)})"]
    attrs = doc.get("attributes")
    if not isinstance(attrs, dict):
        return [f"{where}: object group zarr.json has no attributes"]
    if SEAL_ATTR in attrs:
        return check_seal(path, doc, where, groups=(METRICS,))
    unknown = sorted(set(attrs) - set(OBJECT_ATTRS))
    if unknown:
        return [f"{where}: no {SEAL_ATTR!r} attribute but unknown attribute(s) {unknown} (a damaged seal?)"]
    return None


def _node_folders(path: Path) -> list[str]:
    """Relative paths (``/``-joined) of the folders under ``path`` that hold a ``zarr.json``."""
    return sorted(p.parent.relative_to(path).as_posix() for p in path.rglob("zarr.json") if p.parent != path)


def _node_doc_problem(path: Path, rel: str, where: str, what: str | None = None) -> str | None:
    """Why node ``rel`` (``""``: ``path`` itself) under ``path``, called ``what`` (default
    ``node 'rel'``, ``object group``), has no zarr v3 ``zarr.json``; ``None`` when it has."""
    what = what or (f"node {rel!r}" if rel else "object group")
    try:
        doc = read_node_doc(path / rel)
    except (OSError, ValueError) as exc:
        return f"{where}: {what} zarr.json cannot be read ({_why(exc)})"
    if doc.get("zarr_format") != 3 or doc.get("node_type") not in ("array", "group"):
        return f"{where}: {what} zarr.json is not zarr v3 array or group metadata"
    return None


def _hidden(p: Path) -> bool:
    return p.name.startswith(".")


#: The root attributes every store synmandex writes carries (any schema version).
_ROOT_ATTRS = ("schema_version", "meta_hash", "meta")
#: Every root attribute synmandex writes (``checksums``: the root's seal, absent in older stores).
ROOT_ATTRS = ("schema_version", "package_version", "meta_hash", "meta", SEAL_ATTR)
#: The files under the root that its seal covers (the object groups seal themselves).
_ROOT_SEALED = (f"{OBJECTS}/zarr.json",)


def _foreign_store_reason(path: Path) -> str | None:
    """Why ``path`` (a run's ``dataset.zarr``) is not a store synmandex wrote, or ``None``.

    ``None`` when the path is absent, an empty folder, or a zarr v3 group whose root
    ``zarr.json`` carries :data:`_ROOT_ATTRS`; otherwise the reason in words, e.g. a folder of
    someone's files, or a run whose root ``zarr.json`` was lost (its objects are then named).
    A writer refuses such a path instead of opening it with zarr's mode ``"w"``, which would
    delete everything in it.
    """
    if not path.exists() and not path.is_symlink():
        return None
    if not path.is_dir():
        return "exists and is not a folder"
    root = path / "zarr.json"
    if not root.is_file():
        if not any(path.iterdir()):
            return None
        folder = path / OBJECTS
        objects = sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
        held = (
            f" but holds {len(objects)} object folder(s) under {OBJECTS}/ ({', '.join(objects[:5])}), "
            "so its root metadata was lost and the run cannot be resumed"
            if objects
            else " and is not empty"
        )
        return f"has no root zarr.json{held}"
    try:
        doc = json.loads(root.read_bytes())
    except (OSError, ValueError) as exc:
        return f"has a root zarr.json that is not JSON ({exc})"
    attrs = doc.get("attributes") if isinstance(doc, dict) else None
    if not isinstance(doc, dict) or doc.get("zarr_format") != 3 or doc.get("node_type") != "group":
        return "has a root zarr.json that is not a zarr v3 group"
    if not isinstance(attrs, dict) or not set(_ROOT_ATTRS) <= set(attrs):
        return f"has a root zarr.json without synmandex's attributes {list(_ROOT_ATTRS)}"
    return None


class Dataset:
    """A run's dataset opened for reading (:func:`open_dataset`).

    Reads check the seals (:mod:`synmandex.dataset.integrity`) of what they read and raise
    :class:`DatasetCorruptError` naming the object and array when a file no longer matches:
    :meth:`entry` every file of the object, :meth:`summary` and :meth:`provenance` its
    attributes, :meth:`admitted` and :meth:`rates` the arrays they read. Objects of a store
    written before seals carry none and are read unchecked.

    Attributes:
        run_dir: the run folder; ``path`` the ``dataset.zarr`` store inside it.
        schema_version, package_version, meta_hash: from the root attributes.
        meta: the run's meta dict as the writer was given it (config, hands, mode, prior).
        sealed: whether the root carries a seal (every store written since seals existed); in
            such a store an object without a seal is damaged.
        objects: names of the objects committed when it was opened, sorted (half-written ones
            never appear).
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / STORE_NAME
        if not self.run_dir.is_dir():
            raise AssetNotFoundError(f"run folder not found: {self.run_dir}")
        if not (self.path / "zarr.json").is_file():
            raise DatasetError(f"{self.run_dir}: no dataset (expected a zarr v3 store at {self.path})")
        root = _open_group(self.path, "root group")
        attrs = _attrs(root)
        version = attrs.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DatasetError(
                f"{self.path}: dataset schema version {version!r}; this synmandex reads version "
                f"{SCHEMA_VERSION} (docs/dataset.md, 'Versioning')"
            )
        self.schema_version = int(version)
        self.package_version = str(attrs.get("package_version", ""))
        self.meta_hash = str(attrs.get("meta_hash", ""))
        meta = attrs.get("meta", {})
        if not isinstance(meta, dict):
            raise DatasetError(f"{self.path}: root attribute 'meta' is a {type(meta).__name__}, not a dict")
        self.meta: dict[str, Any] = dict(meta)
        self.sealed = SEAL_ATTR in attrs
        self._root_attr_keys = tuple(attrs)
        folder = self.path / OBJECTS
        found = [] if not folder.is_dir() else sorted(
            p.name for p in folder.iterdir() if p.is_dir() and not _hidden(p)
        )  # fmt: skip
        self.objects: tuple[str, ...] = tuple(found)
        self.stale: tuple[str, ...] = tuple(
            sorted(p.name for p in folder.iterdir() if _hidden(p)) if folder.is_dir() else ()
        )

    def root_problems(self) -> list[str]:
        """What is wrong with the root: its seal (attributes and ``objects/zarr.json``), a
        ``meta_hash`` that is not the hash of ``meta``, unknown attributes beside no seal."""
        where = str(self.path)
        out = []
        if self.sealed:
            try:
                doc = read_node_doc(self.path)
                out += check_seal(self.path, doc, f"{where} (root)", scope="listed", groups=(OBJECTS,))
            except (OSError, ValueError) as exc:
                out.append(f"{where}: root zarr.json cannot be read ({_why(exc)})")
        else:
            unknown = sorted(set(self._root_attr_keys) - set(ROOT_ATTRS))
            if unknown:
                out.append(f"{where}: root has no {SEAL_ATTR!r} attribute but unknown attribute(s) {unknown}")
            problem = _node_doc_problem(self.path, OBJECTS, where, f"group {OBJECTS!r}")
            if problem is not None:
                out.append(problem)
        try:
            got = meta_hash(self.meta)
        except ConfigError as exc:
            got = f"unhashable ({exc})"
        if got != self.meta_hash:
            out.append(f"{where}: root meta_hash {self.meta_hash!r} is not the hash of its meta ({got!r})")
        return out

    def seal_problems(
        self, name: str, under: Sequence[str] | None = None, metadata_only: bool = False
    ) -> list[str] | None:
        """What in object ``name`` no longer matches its seal (every file, those of the nodes
        ``under``, or with ``metadata_only`` every node's ``zarr.json``); ``None`` when it has
        no seal and the root has none either (a store written before seals), ``[...]`` naming
        the missing seal when the root has one."""
        path = self._group(name)
        if under is None and not metadata_only:
            found = object_seal_problems(path, name)
        else:
            try:
                doc = read_node_doc(path)
            except (OSError, ValueError) as exc:
                return [f"{name}: object group zarr.json cannot be read ({_why(exc)})"]
            attrs = doc.get("attributes")
            found = (
                check_seal(path, doc, name, under=under, groups=(METRICS,), metadata_only=metadata_only)
                if isinstance(attrs, dict) and SEAL_ATTR in attrs
                else None
            )
        if found is None and self.sealed:
            return [f"{name}: object group has no {SEAL_ATTR!r} attribute, but the store's root is sealed"]
        return found

    def metadata_problems(self, name: str) -> list[str]:
        """What is damaged in object ``name``'s metadata, every ``zarr.json`` under its group
        (attributes, array names, shapes, dtypes, codecs; a few kB, no chunk is read): against
        its seal, or in a store written before seals, each must parse as a zarr v3 node."""
        found = self.seal_problems(name, metadata_only=True)
        if found is not None:
            return found
        path = self._group(name)
        return [p for rel in ("", *_node_folders(path)) if (p := _node_doc_problem(path, rel, name))]

    def _verify(self, name: str, under: Sequence[str] | None = None) -> None:
        problems = self.seal_problems(name, under)
        if problems:
            raise corrupt_error(f"{self.path}: object {name!r} is damaged", problems)

    def _group(self, name: str) -> Path:
        if name not in self.objects:
            raise DatasetError(
                f"{self.path}: no object {name!r}; objects: {', '.join(self.objects) or '(none)'}"
            )
        return self.path / OBJECTS / name

    def entry(self, name: str, check: bool = True, verify: bool = True) -> ObjectEntry:
        """Object ``name``'s entry, arrays and dtypes exactly as written.

        Args:
            check: run :func:`check_entry` on it.
            verify: check the object's seal first (every file hashed).

        Raises:
            DatasetCorruptError: ``verify`` and a file no longer matches the seal.
            DatasetError: a missing or unreadable array or attribute, or a failed ``check``.
        """
        if verify:
            self._verify(name)
        return read_group(self._group(name), check=check)

    def admitted(self, name: str) -> np.ndarray:
        """(N,) bool: which candidates of ``name`` were admitted (reads one array)."""
        self._verify(name, under=("first_failed",))
        labels = _read_arrays(self._group(name), ["first_failed"], str(self._group(name)))["first_failed"]
        return np.asarray(labels == "", dtype=bool)

    def rates(self, name: str) -> FunnelRates:
        """Object ``name``'s :class:`~synmandex.dataset.rates.FunnelRates` (reads ``first_failed``
        and ``metrics/g1`` only)."""
        g1 = f"{METRICS}/g1"
        self._verify(name, under=("first_failed", g1))
        read = _read_arrays(self._group(name), ["first_failed", g1], str(self._group(name)))
        return funnel_rates(read["first_failed"], read[g1])

    def _object_attrs(self, name: str, key: str) -> Any:
        """Attribute ``key`` of object ``name``, after checking the attributes against the seal."""
        path = self._group(name)
        try:
            doc = read_node_doc(path)
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: object group zarr.json cannot be read ({_why(exc)})") from exc
        attrs = doc.get("attributes")
        if not isinstance(attrs, dict):
            raise DatasetError(f"{path}: object group zarr.json has no attributes")
        if SEAL_ATTR in attrs or self.sealed:
            self._verify(name, under=())
        if key not in attrs:
            raise DatasetError(f"{path}: object group lacks attribute {key!r}")
        return attrs[key]

    def provenance(self, name: str) -> dict[str, Any]:
        """Object ``name``'s ``provenance`` attribute, read without the arrays."""
        value = self._object_attrs(name, "provenance")
        if not isinstance(value, dict):
            raise DatasetError(f"{self._group(name)}: attribute 'provenance' is not a dict")
        return dict(value)

    def summary(self, name: str) -> dict[str, Any]:
        """The counts recorded at commit (``n``, ``admitted``, ``funnel``, ``failures``,
        ``rollouts``, ``steps``), read without the arrays."""
        value = self._object_attrs(name, "summary")
        if not isinstance(value, dict):
            raise DatasetError(f"{self._group(name)}: attribute 'summary' is not a dict")
        return dict(value)

    def __len__(self) -> int:
        return len(self.objects)

    def __contains__(self, name: object) -> bool:
        return name in self.objects

    def __iter__(self) -> Iterator[ObjectEntry]:
        """Entries in name order (each verified against its seal)."""
        for name in self.objects:
            yield self.entry(name)


def committed_names(run_dir: str | Path) -> set[str]:
    """Names of the objects committed to ``RUN_DIR/dataset.zarr`` (their group folders; a
    half-written one is hidden and never among them), read without opening the store or
    checking it; empty when there is none."""
    folder = Path(run_dir) / STORE_NAME / OBJECTS
    if not folder.is_dir():
        return set()
    return {p.name for p in folder.iterdir() if p.is_dir() and not _hidden(p)}


def open_dataset(run_dir: str | Path) -> Dataset:
    """Open ``RUN_DIR/dataset.zarr`` for reading.

    Raises:
        AssetNotFoundError: ``run_dir`` does not exist.
        DatasetError: no store in it, or one of another schema version.
    """
    return Dataset(run_dir)


class DatasetWriter:
    """Creates or reopens a run's dataset and commits objects to it, one at a time, atomically.

    One writer per dataset at a time: it holds an exclusive lock on ``RUN_DIR/.dataset.lock``
    until :meth:`close` (or process exit, SIGKILL included), and on opening removes the hidden
    ``objects/.tmp-*`` / ``.old-*`` folders a killed writer left behind.

    Args:
        run_dir: the run folder (created when missing).
        meta: JSON-serialisable run description (config, hands, mode, prior, ...). Reopening a
            dataset written with a different meta (by :func:`meta_hash`) raises
            :class:`DatasetMismatchError` unless ``overwrite`` is set.
        overwrite: on a meta mismatch, delete the existing dataset and start an empty one.
        fsync: flush each object's files to disk before its commit rename, so that a commit
            survives a power loss too (a killed process needs no flush: the rename suffices).
        verify: on reopening a store, check the root's and every committed object's seal
            (every file hashed; an object of an older store without a seal is read and
            checked instead), so that resuming never builds on damaged data.

    Raises:
        ConfigError: ``meta`` is not JSON-serialisable.
        DatasetMismatchError: the existing dataset has another meta.
        DatasetCorruptError: ``verify`` and the reopened store's committed data is damaged
            (the problems are listed, naming object and array); nothing is written.
        DatasetError: another writer holds the lock, the store has another schema version, or
            ``dataset.zarr`` exists and is not a store synmandex wrote
            (:func:`_foreign_store_reason`: someone's files, a lost root ``zarr.json``); such a
            path is never emptied, ``overwrite`` or not.
    """

    def __init__(
        self,
        run_dir: str | Path,
        meta: Mapping[str, Any],
        overwrite: bool = False,
        fsync: bool = True,
        verify: bool = True,
    ) -> None:
        if not isinstance(meta, Mapping):
            raise ConfigError(f"dataset meta must be a dict, got {type(meta).__name__}")
        self._lock: int | None = None
        self.fsync = fsync
        self.verify = verify
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / STORE_NAME
        self.meta = json.loads(_canonical(meta))
        self.meta_hash = meta_hash(meta)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        lock_path = self.run_dir / LOCK_NAME
        new_lock = not lock_path.exists()
        self._lock = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock)
            self._lock = None
            raise DatasetError(f"{self.run_dir}: another DatasetWriter has this dataset open") from None
        try:
            self._open(overwrite)
        except BaseException:
            self.close()
            if new_lock:
                lock_path.unlink(missing_ok=True)
            raise

    def _open(self, overwrite: bool) -> None:
        import zarr

        reason = _foreign_store_reason(self.path)
        if reason is not None:
            raise DatasetError(
                f"{self.path} {reason}: not recognisably a synmandex dataset; refused, nothing was "
                "touched (synmandex never empties a store it cannot recognise as its own, overwrite "
                "or not); move it aside or choose another run folder"
            )
        if (self.path / "zarr.json").is_file():
            attrs = _attrs(_open_group(self.path, "root group"))
            if attrs.get("schema_version") != SCHEMA_VERSION:
                if not overwrite:
                    raise DatasetError(
                        f"{self.path}: written with schema version {attrs.get('schema_version')!r}, "
                        f"this synmandex writes {SCHEMA_VERSION}; pass overwrite to start afresh"
                    )
            elif attrs.get("meta_hash") == self.meta_hash:
                self._clean_hidden()
                if self.verify:
                    self._verify_committed()
                return
            elif not overwrite:
                old = attrs.get("meta", {})
                diff = sorted(k for k in set(old) | set(self.meta) if old.get(k) != self.meta.get(k))
                raise DatasetMismatchError(
                    f"{self.path} was written with meta hash {attrs.get('meta_hash')!r}, not "
                    f"{self.meta_hash!r} (keys that differ: {diff}); use another run folder, "
                    "or overwrite to delete it"
                )
            shutil.rmtree(self.path)
        # "w-": create only; the path is absent, an empty folder or our own store just removed
        root = zarr.open_group(store=str(self.path), mode="w-", zarr_format=3)
        root.create_group(OBJECTS)
        root.attrs.update(
            {
                "schema_version": SCHEMA_VERSION,
                "package_version": _package_version(),
                "meta_hash": self.meta_hash,
                "meta": self.meta,
            }
        )
        root.attrs[SEAL_ATTR] = make_seal(self.path, only=_ROOT_SEALED)

    def _verify_committed(self) -> None:
        """Raise :class:`DatasetCorruptError` when the root or a committed object no longer
        matches its seal (objects without one, of an older store, are read and checked)."""
        ds = Dataset(self.run_dir)
        problems = ds.root_problems()
        for name in ds.objects:
            found = ds.seal_problems(name)
            if found is None:  # written before seals: the entry must at least read and check
                try:
                    read_group(ds.path / OBJECTS / name, check=True)
                    found = []
                except DatasetError as exc:
                    found = [str(exc)]
            problems += found
        if problems:
            raise corrupt_error(
                f"{self.path}: the committed data is damaged, refused (nothing was written; delete a "
                "damaged objects/<name> folder to have it generated again)",
                problems,
            )

    def _clean_hidden(self) -> None:
        folder = self.path / OBJECTS
        folder.mkdir(exist_ok=True)
        for p in folder.iterdir():
            if _hidden(p):
                shutil.rmtree(p) if p.is_dir() else p.unlink()

    def finished(self) -> set[str]:
        """Names of the committed objects (a half-written one is never among them)."""
        return committed_names(self.run_dir)

    def write_object(self, entry: ObjectEntry, replace: bool = False) -> Path:
        """Validate ``entry`` (:func:`check_entry`) and commit it as ``objects/<name>``.

        An object already in the store raises :class:`DatasetError` unless ``replace``; then
        the old group is renamed aside, the new one renamed in and the old one deleted (a crash
        between the two renames leaves neither committed, never a mixture).

        Returns:
            the committed group folder.

        Raises:
            ShapeError, NonFiniteError: from :func:`check_entry`. ConfigError: a name that
            cannot be a group name. DatasetError: the object exists and ``replace`` is false,
            or the writer was closed.
        """
        if self._lock is None:
            raise DatasetError(f"{self.run_dir}: this DatasetWriter is closed")
        check_entry(entry)
        name = _check_name(entry.name)
        hands = self.meta.get("hands")
        if hands is not None and list(hands) != list(entry.hands):
            raise DatasetError(f"entry {name!r} has hands {list(entry.hands)}; the run's are {hands}")
        folder = self.path / OBJECTS
        final = folder / name
        if final.exists() and not replace:
            raise DatasetError(f"{self.path}: object {name!r} is already committed (pass replace=True)")
        tmp = folder / f".tmp-{name}-{os.getpid()}"
        if tmp.exists():
            shutil.rmtree(tmp)
        try:
            _write_group(tmp, entry)
            if self.fsync:
                _fsync_tree(tmp)
            if final.exists():
                old = folder / f".old-{name}-{os.getpid()}"
                final.rename(old)
                tmp.rename(final)
                shutil.rmtree(old)
            else:
                tmp.rename(final)
            if self.fsync:
                _fsync_dir(folder)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        return final

    def close(self) -> None:
        """Release the writer's lock (idempotent)."""
        if self._lock is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock, fcntl.LOCK_UN)
            os.close(self._lock)
            self._lock = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()
