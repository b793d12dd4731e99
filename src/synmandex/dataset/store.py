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
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from synmandex.dataset.rates import FunnelRates, funnel_rates
from synmandex.dataset.schema import FAILURE_LABELS, SCHEMA_VERSION, ObjectEntry, check_entry, funnel_counts
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError, DatasetMismatchError

__all__ = [
    "ARRAY_FIELDS",
    "STORE_NAME",
    "Dataset",
    "DatasetWriter",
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


def _read_array(group: Any, name: str, where: str) -> np.ndarray:
    try:
        z = group[name]
    except KeyError:
        raise DatasetError(f"{where}: missing array {name!r}") from None
    a = np.asarray(z[...])
    saved = z.attrs.get("numpy_dtype")
    if saved is not None:
        a = a.astype(np.dtype(saved))
    return a


def _summary(e: ObjectEntry) -> dict[str, Any]:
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
            "summary": _summary(e),
        }
    )


def _attrs(node: Any) -> dict[str, Any]:
    """A zarr node's attributes as a plain dict (zarr types them as JSON unions)."""
    out: dict[str, Any] = dict(node.attrs)
    return out


def _tuple2(x: Any) -> tuple[tuple[str, ...], ...]:
    return tuple(tuple(str(s) for s in names) for names in x)


def read_group(path: Path, check: bool = True) -> ObjectEntry:
    """The :class:`ObjectEntry` stored in one object group folder.

    Raises:
        DatasetError: a missing group, array or attribute, or (``check``) an entry that fails
            :func:`check_entry`.
    """
    import zarr

    where = str(path)
    try:
        g = zarr.open_group(store=str(path), mode="r", zarr_format=3)
    except (FileNotFoundError, ValueError) as exc:
        raise DatasetError(f"{where}: not a zarr v3 object group ({exc})") from exc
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
    arrays = {f: _read_array(g, f, where) for f in ARRAY_FIELDS}
    try:
        mg = g[METRICS]
    except KeyError:
        raise DatasetError(f"{where}: missing group {METRICS!r}") from None
    metrics = {k: _read_array(mg, k, f"{where}/{METRICS}") for k in attrs["metric_names"]}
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
    if check:
        try:
            check_entry(e)
        except (ValueError, IndexError) as exc:
            raise DatasetError(f"{where}: {exc}") from exc
    return e


def _hidden(p: Path) -> bool:
    return p.name.startswith(".")


#: The root attributes every store synmandex writes carries (any schema version).
_ROOT_ATTRS = ("schema_version", "meta_hash", "meta")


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

    Attributes:
        run_dir: the run folder; ``path`` the ``dataset.zarr`` store inside it.
        schema_version, package_version, meta_hash: from the root attributes.
        meta: the run's meta dict as the writer was given it (config, hands, mode, prior).
        objects: names of the objects committed when it was opened, sorted (half-written ones
            never appear).
    """

    def __init__(self, run_dir: str | Path) -> None:
        import zarr

        self.run_dir = Path(run_dir)
        self.path = self.run_dir / STORE_NAME
        if not self.run_dir.is_dir():
            raise AssetNotFoundError(f"run folder not found: {self.run_dir}")
        if not (self.path / "zarr.json").is_file():
            raise DatasetError(f"{self.run_dir}: no dataset (expected a zarr v3 store at {self.path})")
        try:
            root = zarr.open_group(store=str(self.path), mode="r", zarr_format=3)
        except (FileNotFoundError, ValueError) as exc:
            raise DatasetError(f"{self.path}: not a zarr v3 group ({exc})") from exc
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
        self.meta: dict[str, Any] = dict(attrs.get("meta", {}))
        folder = self.path / OBJECTS
        found = [] if not folder.is_dir() else sorted(
            p.name for p in folder.iterdir() if p.is_dir() and not _hidden(p)
        )  # fmt: skip
        self.objects: tuple[str, ...] = tuple(found)
        self.stale: tuple[str, ...] = tuple(
            sorted(p.name for p in folder.iterdir() if _hidden(p)) if folder.is_dir() else ()
        )

    def _group(self, name: str) -> Path:
        if name not in self.objects:
            raise DatasetError(
                f"{self.path}: no object {name!r}; objects: {', '.join(self.objects) or '(none)'}"
            )
        return self.path / OBJECTS / name

    def entry(self, name: str, check: bool = True) -> ObjectEntry:
        """Object ``name``'s entry, arrays and dtypes exactly as written."""
        return read_group(self._group(name), check=check)

    def admitted(self, name: str) -> np.ndarray:
        """(N,) bool: which candidates of ``name`` were admitted (reads one array)."""
        import zarr

        g = zarr.open_group(store=str(self._group(name)), mode="r", zarr_format=3)
        return np.asarray(_read_array(g, "first_failed", str(self._group(name))) == "", dtype=bool)

    def rates(self, name: str) -> FunnelRates:
        """Object ``name``'s :class:`~synmandex.dataset.rates.FunnelRates` (reads ``first_failed``
        and ``metrics/g1`` only)."""
        import zarr

        where = str(self._group(name))
        g = zarr.open_group(store=where, mode="r", zarr_format=3)
        try:
            mg = g[METRICS]
        except KeyError:
            raise DatasetError(f"{where}: missing group {METRICS!r}") from None
        return funnel_rates(
            _read_array(g, "first_failed", where), _read_array(mg, "g1", f"{where}/{METRICS}")
        )

    def provenance(self, name: str) -> dict[str, Any]:
        """Object ``name``'s ``provenance`` attribute, read without the arrays."""
        import zarr

        g = zarr.open_group(store=str(self._group(name)), mode="r", zarr_format=3)
        if "provenance" not in g.attrs:
            raise DatasetError(f"{self._group(name)}: object group lacks attribute 'provenance'")
        return dict(_attrs(g)["provenance"])

    def summary(self, name: str) -> dict[str, Any]:
        """The counts recorded at commit (``n``, ``admitted``, ``funnel``, ``failures``,
        ``rollouts``, ``steps``), read without the arrays."""
        import zarr

        g = zarr.open_group(store=str(self._group(name)), mode="r", zarr_format=3)
        if "summary" not in g.attrs:
            raise DatasetError(f"{self._group(name)}: object group lacks attribute 'summary'")
        summary: dict[str, Any] = _attrs(g)["summary"]
        return summary

    def __len__(self) -> int:
        return len(self.objects)

    def __contains__(self, name: object) -> bool:
        return name in self.objects

    def __iter__(self) -> Iterator[ObjectEntry]:
        """Entries in name order."""
        for name in self.objects:
            yield self.entry(name)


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

    Raises:
        ConfigError: ``meta`` is not JSON-serialisable.
        DatasetMismatchError: the existing dataset has another meta.
        DatasetError: another writer holds the lock, the store has another schema version, or
            ``dataset.zarr`` exists and is not a store synmandex wrote
            (:func:`_foreign_store_reason`: someone's files, a lost root ``zarr.json``); such a
            path is never emptied, ``overwrite`` or not.
    """

    def __init__(
        self, run_dir: str | Path, meta: Mapping[str, Any], overwrite: bool = False, fsync: bool = True
    ) -> None:
        if not isinstance(meta, Mapping):
            raise ConfigError(f"dataset meta must be a dict, got {type(meta).__name__}")
        self._lock: int | None = None
        self.fsync = fsync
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
            root = zarr.open_group(store=str(self.path), mode="r", zarr_format=3)
            attrs = _attrs(root)
            if attrs.get("schema_version") != SCHEMA_VERSION:
                if not overwrite:
                    raise DatasetError(
                        f"{self.path}: written with schema version {attrs.get('schema_version')!r}, "
                        f"this synmandex writes {SCHEMA_VERSION}; pass overwrite to start afresh"
                    )
            elif attrs.get("meta_hash") == self.meta_hash:
                self._clean_hidden()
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

    def _clean_hidden(self) -> None:
        folder = self.path / OBJECTS
        folder.mkdir(exist_ok=True)
        for p in folder.iterdir():
            if _hidden(p):
                shutil.rmtree(p) if p.is_dir() else p.unlink()

    def finished(self) -> set[str]:
        """Names of the committed objects (a half-written one is never among them)."""
        folder = self.path / OBJECTS
        return {p.name for p in folder.iterdir() if p.is_dir() and not _hidden(p)}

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
