"""Content hashes ("seals") of a stored dataset, written at commit and checked on reading.

A zarr store keeps no checksums of its own, and a chunk file that is missing reads back as
the fill value, so deleting, truncating or editing a file would otherwise be invisible. Each
node synmandex writes therefore carries a seal in its ``zarr.json`` attribute ``checksums``::

    {"algorithm": "sha256",
     "document": "<sha256 of the node's zarr.json, seal left out, as canonical JSON>",
     "files": {"q_grasp/zarr.json": "<sha256>", "q_grasp/c/0/0/0": "<sha256>", ...}}

``document`` covers every attribute (summary, provenance, names, ...) and the node's own
metadata; ``files`` lists every file under the node's folder but its own ``zarr.json``, by
``/``-joined relative path, with the SHA-256 of its bytes. An object group's seal covers the
whole object (arrays, chunks, the ``metrics`` group); the root's covers the root attributes
(``meta``, ``meta_hash``, ...) and ``objects/zarr.json``. Stores written before seals existed
have none: they read as before, and :func:`check_seal` is never asked about them.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "ALGORITHM",
    "SEAL_ATTR",
    "check_document",
    "check_seal",
    "file_digests",
    "make_seal",
    "read_node_doc",
]

#: The attribute of a node's ``zarr.json`` that holds its seal.
SEAL_ATTR = "checksums"
ALGORITHM = "sha256"
_META = "zarr.json"


def _sha256_file(path: Path) -> str:
    """The file's SHA-256 hex, or ``unreadable (...)`` (which matches no digest)."""
    try:
        with path.open("rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError as exc:  # a folder or a dangling link where a file was, no permission
        return f"unreadable ({type(exc).__name__})"


def _files(folder: str, prefix: str = "") -> Iterator[str]:
    """Relative paths (``/``-joined) of every file under ``folder``, depth first."""
    with os.scandir(folder) as it:
        entries = sorted(it, key=lambda d: d.name)
    for d in entries:
        if d.is_dir(follow_symlinks=False):
            yield from _files(d.path, f"{prefix}{d.name}/")
        else:
            yield f"{prefix}{d.name}"


def file_digests(folder: Path, only: Iterable[str] | None = None) -> dict[str, str]:
    """SHA-256 hex of the files under ``folder`` by ``/``-joined relative path, sorted, the
    folder's own ``zarr.json`` left out; ``only``: just these relative paths (each must exist)."""
    rels = sorted(only) if only is not None else sorted(r for r in _files(str(folder)) if r != _META)
    return {rel: _sha256_file(folder / rel) for rel in rels}


def _under(folder: Path, node: str) -> dict[str, str]:
    """:func:`file_digests` of sub-folder ``node``, keyed relative to ``folder``."""
    return {f"{node}/{rel}": d for rel, d in file_digests(folder / node).items()} | (
        {f"{node}/{_META}": _sha256_file(folder / node / _META)} if (folder / node / _META).is_file() else {}
    )


def _is_meta(rel: str) -> bool:
    """Whether relative path ``rel`` is a node's ``zarr.json`` (not the sealed node's own)."""
    return rel.endswith("/" + _META)


def read_node_doc(folder: Path) -> dict[str, Any]:
    """A node's ``zarr.json`` parsed.

    Raises:
        OSError: unreadable. ValueError: not JSON (UnicodeDecodeError included) or not an object.
    """
    doc = json.loads((folder / _META).read_bytes())
    if not isinstance(doc, dict):
        raise ValueError(f"expected a JSON object, got {type(doc).__name__}")
    return doc


def _document_digest(doc: Mapping[str, Any]) -> str:
    """SHA-256 of a ``zarr.json`` document with its seal left out, as canonical JSON."""
    body = dict(doc)
    attrs = body.get("attributes")
    if isinstance(attrs, dict):
        body["attributes"] = {k: v for k, v in attrs.items() if k != SEAL_ATTR}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def make_seal(folder: Path, only: Iterable[str] | None = None) -> dict[str, Any]:
    """The seal of the node at ``folder`` as it is on disk now (write it as the node's
    :data:`SEAL_ATTR` attribute last): its document digest and :func:`file_digests`."""
    return {
        "algorithm": ALGORITHM,
        "document": _document_digest(read_node_doc(folder)),
        "files": file_digests(folder, only),
    }


def _node_of(rel: str, nodes: list[str]) -> str:
    """The deepest sealed node folder holding file ``rel`` ("" for the sealed node itself)."""
    best = ""
    for node in nodes:
        if rel.startswith(node + "/") and len(node) > len(best):
            best = node
    return best


def _kind(node: str, nodes: list[str], groups: Collection[str]) -> str:
    """``"group"`` for a node named in ``groups`` or holding other sealed nodes, else ``"array"``."""
    return "group" if node in groups or any(n.startswith(node + "/") for n in nodes) else "array"


def _describe(rel: str, nodes: list[str], groups: Collection[str]) -> str:
    """``array 'q_grasp' chunk c/0/0``, ``group 'metrics' metadata zarr.json``, ``file x``."""
    node = _node_of(rel, nodes)
    if not node:
        return f"file {rel}"
    kind = _kind(node, nodes, groups)
    part = rel[len(node) + 1 :]
    what = "metadata" if part == _META else "chunk"
    return f"{kind} {node!r} {what} {part}"


def _seal_of(doc: Mapping[str, Any]) -> dict[str, Any] | None:
    """The well-formed seal in a parsed ``zarr.json``, or ``None``."""
    attrs = doc.get("attributes")
    seal = attrs.get(SEAL_ATTR) if isinstance(attrs, dict) else None
    if (
        not isinstance(seal, dict)
        or seal.get("algorithm") != ALGORITHM
        or not isinstance(seal.get("document"), str)
        or not isinstance(seal.get("files"), dict)
        or not all(isinstance(v, str) for v in seal["files"].values())
    ):
        return None
    return seal


def check_document(doc: Mapping[str, Any], where: str) -> list[str]:
    """The part of :func:`check_seal` that needs no file but ``zarr.json``: a malformed seal,
    or attributes / metadata changed since the seal was made."""
    seal = _seal_of(doc)
    if seal is None:
        return [f"{where}: malformed {SEAL_ATTR!r} attribute (expected algorithm {ALGORITHM!r}, "
                f"a document digest and a files map)"]  # fmt: skip
    if _document_digest(doc) != seal["document"]:
        return [f"{where}: attributes or metadata in zarr.json changed since commit (SHA-256 mismatch)"]
    return []


def check_seal(
    folder: Path,
    doc: Mapping[str, Any],
    where: str,
    scope: str = "all",
    under: Sequence[str] | None = None,
    groups: Collection[str] = (),
    metadata_only: bool = False,
) -> list[str]:
    """What no longer matches the seal in ``doc`` (the parsed ``zarr.json`` of ``folder``).

    Args:
        folder: the sealed node's folder.
        doc: its parsed ``zarr.json``, which holds the seal under ``attributes``.
        where: the prefix of each problem (e.g. the object's name).
        scope: ``"all"``: any file under ``folder`` not in the seal is a problem too (an object
            group owns its whole folder); ``"listed"``: only the sealed files are checked (the
            root, whose folder holds the objects).
        under: check only the files of these nodes (``["first_failed", "metrics/g1"]``), for
            a reader of a few arrays; ``None``: every file.
        groups: nodes to call groups in the problems (a node holding other nodes is one
            anyway; the rest are arrays).
        metadata_only: (``under=None``) check only the nodes' ``zarr.json`` files (names, shapes, dtypes,
            codecs; a few kB), not the chunks: what a reader of the attributes needs to trust
            that every array still means what it meant at commit.

    Returns:
        one line per problem, naming the array (or group, or attribute document) and the file:
        a malformed seal, a changed document, a deleted, changed or unexpected file.
    """
    out = check_document(doc, where)
    seal = _seal_of(doc)
    if seal is None:
        return out
    sealed: dict[str, str] = seal["files"]
    nodes = sorted({rel.rsplit("/", 1)[0] for rel in sealed if rel.endswith("/" + _META)})
    if under is not None:
        keep = tuple(f"{u}/" for u in under)
        sealed = {rel: d for rel, d in sealed.items() if rel.startswith(keep)}
        present = {rel: d for u in under if (folder / u).is_dir() for rel, d in _under(folder, u).items()}
    elif metadata_only:
        sealed = {rel: d for rel, d in sealed.items() if _is_meta(rel)}
        rels = (r for r in _files(str(folder)) if _is_meta(r)) if scope == "all" else sealed
        present = {rel: _sha256_file(folder / rel) for rel in rels if (folder / rel).is_file()}
    elif scope == "all":
        present = file_digests(folder)
    else:
        present = {rel: _sha256_file(folder / rel) for rel in sealed if (folder / rel).is_file()}
    missing = set(sealed) - set(present)
    gone = [
        n
        for n in nodes
        if f"{n}/{_META}" in missing
        and all(rel in missing for rel in sealed if rel.startswith(n + "/"))
        and not (metadata_only and (folder / n).exists())  # its chunks may still be there
    ]
    gone = [n for n in gone if not any(n.startswith(g + "/") for g in gone)]  # outermost only
    for node in gone:
        kind = _kind(node, nodes, groups)
        out.append(f"{where}: {kind} {node!r} is missing (all its files deleted since commit)")
    for rel in sorted(set(sealed) | set(present)):
        if rel in missing and any(rel.startswith(g + "/") for g in gone):
            continue
        if rel not in present:
            out.append(f"{where}: {_describe(rel, nodes, groups)} is missing (deleted since commit)")
        elif rel not in sealed:
            out.append(f"{where}: {_describe(rel, nodes, groups)} is not part of the committed object")
        elif present[rel] != sealed[rel]:
            out.append(f"{where}: {_describe(rel, nodes, groups)} changed since commit (SHA-256 mismatch)")
    return out
