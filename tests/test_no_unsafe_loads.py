"""No unrestricted unpickling of user data anywhere in ``src/`` (issue 22).

Walks every module's syntax tree for loads that can run code from a file: ``np.load`` with
``allow_pickle=True``, ``pickle.load``/``loads``/``Unpickler``, ``torch.load`` without
``weights_only=True``, ``yaml.load`` without a safe loader (and ``yaml.unsafe_load`` /
``full_load``). The one restricted reader, ``synmandex._io.load_pickled_npy``, subclasses
``pickle.Unpickler`` and is the only exception.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "synmandex"
RESTRICTED_READER = SRC / "_io.py"
UNPICKLERS = {"pickle.load", "pickle.loads", "pickle.Unpickler", "_pickle.load", "_pickle.loads"}
UNSAFE_LOADERS = {"read_pickle", "unsafe_load", "full_load", "unsafe_load_all", "full_load_all"}
SAFE_YAML_LOADERS = {"SafeLoader", "CSafeLoader", "BaseLoader", "CBaseLoader"}


def _dotted(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def _kw(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def _is_true(node: ast.expr | None) -> bool:
    return isinstance(node, ast.Constant) and node.value is True


def unsafe_loads(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) for every call in ``tree`` that may unpickle or construct arbitrary objects."""
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func)
        last = name.rsplit(".", 1)[-1]
        if _is_true(_kw(node, "allow_pickle")) and last == "load":
            found.append((node.lineno, f"{name}(allow_pickle=True)"))
        elif name in UNPICKLERS or last in UNSAFE_LOADERS:
            found.append((node.lineno, name))
        elif name == "torch.load" and not _is_true(_kw(node, "weights_only")):
            found.append((node.lineno, "torch.load without weights_only=True"))
        elif name in {"yaml.load", "yaml.load_all"}:
            loader = _kw(node, "Loader") or (node.args[1] if len(node.args) > 1 else None)
            if loader is None or _dotted(loader).rsplit(".", 1)[-1] not in SAFE_YAML_LOADERS:
                found.append((node.lineno, f"{name} without a safe Loader"))
    return sorted(found)


def test_the_walker_finds_unsafe_loads() -> None:
    bad = """
import numpy as np, pickle, torch, yaml
np.load(f, allow_pickle=True)
pickle.loads(b)
pickle.Unpickler(fh).load()
torch.load(p)
torch.load(p, weights_only=False)
yaml.load(s)
yaml.load(s, Loader=yaml.FullLoader)
yaml.unsafe_load(s)
"""
    good = """
np.load(f, allow_pickle=False); np.load(f); np.save(f, a, allow_pickle=True)
torch.load(p, map_location="cpu", weights_only=True)
yaml.safe_load(s); yaml.load(s, Loader=yaml.SafeLoader); yaml.load(s, yaml.CSafeLoader)
"""
    assert [line for line, _ in unsafe_loads(ast.parse(bad))] == [3, 4, 5, 6, 7, 8, 9, 10]
    assert unsafe_loads(ast.parse(good)) == []


def test_no_unrestricted_unpickling_in_src() -> None:
    files = sorted(SRC.rglob("*.py"))
    assert RESTRICTED_READER in files
    problems = [
        f"{f.relative_to(SRC.parent)}:{line}: {what}"
        for f in files
        if f != RESTRICTED_READER
        for line, what in unsafe_loads(ast.parse(f.read_text(), str(f)))
    ]
    assert problems == [], (
        "unrestricted loads of user data (use synmandex._io.load_pickled_npy):\n" + "\n".join(problems)
    )
    reader = ast.parse(RESTRICTED_READER.read_text())
    assert unsafe_loads(reader) == [], "the restricted reader must not call an unrestricted load"
