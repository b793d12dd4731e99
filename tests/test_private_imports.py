"""No module of one stage imports a private name (``_x``) of another stage.

A stage is a subpackage of ``synmandex`` (``hands``, ``arm``, ``sim``, ``kernels``, ``cli``,
...). Inside a stage anything goes; across stages only public names of public modules:
``from synmandex.sim.evaluate import worker_pool``, not ``_pool``, and not
``synmandex.hands._numba_kernels``. The package's own top-level modules (``_io``,
``_optional``, ``errors``, ``config``, ``cache``) are foundations every stage may import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import synmandex

ROOT = Path(synmandex.__file__).parent
STAGES = frozenset(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())

#: (importing file relative to src/synmandex, imported module, name) -> why it is allowed.
#: Empty: every cross-stage import goes through a public name.
ALLOWED: dict[tuple[str, str, str], str] = {}


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _module_parts(path: Path) -> tuple[str, ...]:
    """``synmandex.hands.model`` -> ("synmandex", "hands", "model"); packages end at the folder."""
    parts = ("synmandex", *path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def private_cross_stage_imports(rel: str, source: str) -> list[tuple[str, str, str]]:
    """``(file, module, name)`` of every import in ``source`` (the module at ``rel``, relative
    to ``src/synmandex``) that reaches a private module or name of another stage; ``name`` is
    "" for ``import synmandex.x._y``."""
    path = ROOT / rel
    here = _module_parts(path)
    package = here if path.name == "__init__.py" else here[:-1]
    own_stage = here[1] if len(here) > 1 and here[1] in STAGES else None
    found: list[tuple[str, str, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            targets = [(module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [(a.name, "") for a in node.names]
        else:
            continue
        for module, name in targets:
            parts = module.split(".")
            if parts[0] != "synmandex" or len(parts) < 2 or parts[1] not in STAGES or parts[1] == own_stage:
                continue
            if any(_private(p) for p in parts[2:]) or _private(name):
                found.append((rel, module, name))
    return found


def test_the_check_finds_private_reach() -> None:
    """The walker sees absolute, relative and module imports of private names."""
    src = (
        "from synmandex.sim.evaluate import _pool, shutdown_pool\n"
        "import synmandex.hands._numba_kernels\n"
        "def f():\n"
        "    from ..hands.model import _Buffers\n"
        "from synmandex.arm.robot import _private_but_same_stage\n"
        "from synmandex._io import atomic_write\n"
    )
    assert private_cross_stage_imports("arm/example.py", src) == [
        ("arm/example.py", "synmandex.sim.evaluate", "_pool"),
        ("arm/example.py", "synmandex.hands._numba_kernels", ""),
        ("arm/example.py", "synmandex.hands.model", "_Buffers"),
    ]


def test_no_stage_imports_a_private_name_of_another() -> None:
    found = [
        f
        for path in sorted(ROOT.rglob("*.py"))
        for f in private_cross_stage_imports(path.relative_to(ROOT).as_posix(), path.read_text())
    ]
    new = [f for f in found if f not in ALLOWED]
    assert new == [], (
        "cross-stage imports of private names (make the name public or allow-list it):\n"
        + "\n".join(f"  {rel}: from {module} import {name or '(the module)'}" for rel, module, name in new)
    )
    stale = sorted(set(ALLOWED) - set(found))
    assert stale == [], f"allow-list entries that no longer occur: {stale}"
