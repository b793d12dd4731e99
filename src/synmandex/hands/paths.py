"""Where a description's files may lie: inside its folder, for URDF and MJCF alike.

``_confined`` resolves a path a description names and refuses it when it is absolute or
leaves the folder; :func:`synmandex.hands.urdf.resolve_mesh_path` uses it for URDF mesh
filenames and :func:`synmandex.hands.mjcf.check_mjcf_paths` for MJCF includes, compiler
folders and asset files.
"""

from __future__ import annotations

from pathlib import Path

from synmandex.errors import DescriptionError


def _confined(name: str, base: Path, root: Path, where: str, what: str, shown: str | None = None) -> Path:
    """``base / name`` resolved, refused (:class:`DescriptionError`) when absolute or outside
    ``root``. The check looks at the path only, so the message is the same whether or not a
    file exists there."""
    root_r = root.resolve()
    path = (base / name).resolve()
    if Path(name).is_absolute() or not path.is_relative_to(root_r):
        raise DescriptionError(
            f"{where}: {what} {shown if shown is not None else name!r} escapes the description's folder "
            f"{root_r}; the files a description uses must lie inside it"
        )
    return path
