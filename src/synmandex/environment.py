"""What this machine offers synmandex: versions, torch device, offscreen rendering, assets.

Pure functions returning typed results; the CLI (``synmandex doctor``) prints them.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Literal

RenderBackend = Literal["egl", "osmesa"]
RENDER_BACKENDS: tuple[RenderBackend, ...] = ("egl", "osmesa")

#: Environment variable that points at the development assets (vendor XHand, UR5e, human keypoints).
ASSETS_ENV = "SYNMANDEX_ASSETS"

# A tiny scene rendered offscreen to prove a backend works (not just imports).
_RENDER_PROBE = """
import sys, mujoco, numpy as np
xml = '''<mujoco><visual><quality shadowsize="512"/><global offwidth="64" offheight="64"/></visual>
<worldbody><light pos="0 0 1"/><geom type="sphere" size="0.1" rgba="1 0 0 1"/></worldbody></mujoco>'''
m = mujoco.MjModel.from_xml_string(xml)
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
with mujoco.Renderer(m, 64, 64) as r:
    cam = mujoco.MjvCamera()
    cam.lookat[:] = 0; cam.distance = 0.5; cam.elevation = -30
    r.update_scene(d, camera=cam)
    img = r.render()
ok = img.shape == (64, 64, 3) and int(img[..., 0].max()) > 50
sys.exit(0 if ok else 3)
"""


@dataclasses.dataclass(frozen=True)
class TorchDevice:
    """The torch compute device synmandex would use by default."""

    default: str
    cuda_available: bool
    cuda_device_count: int
    num_threads: int


@dataclasses.dataclass(frozen=True)
class DoctorReport:
    """Everything ``synmandex doctor`` reports; ``to_json_dict`` gives the documented keys."""

    versions: dict[str, str]
    torch_device: TorchDevice
    render_backend: RenderBackend | None
    render_errors: dict[str, str]
    assets_dir: str | None
    allocator: str = "not configured"  # synmandex.allocator: "applied" or why not

    def to_json_dict(self) -> dict[str, object]:
        """The JSON layout of ``synmandex doctor --json``."""
        return {
            "versions": self.versions,
            "torch_device": dataclasses.asdict(self.torch_device),
            "render_backend": self.render_backend,
            "render_errors": self.render_errors,
            "assets_dir": self.assets_dir,
            "allocator": self.allocator,
        }


def library_versions() -> dict[str, str]:
    """Versions of Python and the core libraries (``"missing"`` where not importable)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in ("synmandex", "torch", "mujoco", "numba", "numpy", "scipy", "trimesh", "libigl", "coacd"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "missing"
    return out


def torch_device() -> TorchDevice:
    """Report the default torch device (CUDA when available) and the CPU thread count."""
    import torch

    cuda = torch.cuda.is_available()
    return TorchDevice(
        default="cuda" if cuda else "cpu",
        cuda_available=cuda,
        cuda_device_count=torch.cuda.device_count() if cuda else 0,
        num_threads=torch.get_num_threads(),
    )


def check_torch_device(name: str) -> str:
    """``name`` when torch can put tensors on that device here, else a :class:`ConfigError`.

    Checked before any work, so ``--device cuda:7`` on a machine without CUDA (or with fewer
    GPUs) is one clear error instead of a traceback from deep inside a kernel.

    Raises:
        ConfigError: not a torch device string, CUDA not available, a CUDA index out of range,
            or another device type torch cannot allocate on.
    """
    import torch

    from synmandex.errors import ConfigError

    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"device {name!r} is not a torch device (cpu, cuda, cuda:N, ...): {exc}") from None
    if dev.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0:
            build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a build without CUDA"
            raise ConfigError(
                f"device {name!r}: CUDA is not available here (torch {torch.__version__}, {build}); use cpu"
            )
        if dev.index is not None and dev.index >= n:
            raise ConfigError(f"device {name!r}: this machine has {n} CUDA device(s), cuda:0 to cuda:{n - 1}")
    elif dev.type != "cpu":
        try:
            torch.empty(0, device=dev)
        except (RuntimeError, AssertionError) as exc:
            raise ConfigError(f"device {name!r} cannot be used here: {exc}") from None
    return name


def probe_render_backend(backend: RenderBackend, timeout_s: float = 60.0) -> str | None:
    """Render a small MuJoCo scene offscreen with ``MUJOCO_GL=backend`` in a subprocess.

    MuJoCo picks its GL backend once per process, so each backend is tried in a fresh
    interpreter.

    Returns:
        ``None`` when the backend rendered a correct image, else a short reason.
    """
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _RENDER_PROBE],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout_s:.0f} s"
    if proc.returncode == 0:
        return None
    if proc.returncode == 3:
        return "rendered, but the image was empty"
    lines = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()]
    return lines[-1][:300] if lines else f"exit status {proc.returncode}"


def find_render_backend() -> tuple[RenderBackend | None, dict[str, str]]:
    """Try ``egl`` then ``osmesa``; return the first that renders and the others' errors."""
    errors: dict[str, str] = {}
    for backend in RENDER_BACKENDS:
        err = probe_render_backend(backend)
        if err is None:
            return backend, errors
        errors[backend] = err
    return None, errors


def find_assets_dir() -> Path | None:
    """The development assets folder: ``$SYNMANDEX_ASSETS``, else ``../shared/assets``.

    ``../shared/assets`` is looked for relative to the current directory and to the source
    checkout (beside the repository root that holds ``src/``). Returns ``None`` when neither
    exists.
    """
    env = os.environ.get(ASSETS_ENV)
    if env:
        p = Path(env).expanduser()
        return p.resolve() if p.is_dir() else None
    here = Path(__file__).resolve()
    candidates = [Path.cwd() / ".." / "shared" / "assets"]
    if len(here.parents) > 2:  # .../REPO/src/synmandex/environment.py -> REPO/../shared/assets
        candidates.append(here.parents[2] / ".." / "shared" / "assets")
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    return None


def doctor(check_render: bool = True) -> DoctorReport:
    """Collect the full environment report."""
    backend: RenderBackend | None = None
    errors: dict[str, str] = {}
    if check_render:
        backend, errors = find_render_backend()
    from synmandex.allocator import allocator_settings

    assets = find_assets_dir()
    alloc = allocator_settings()
    return DoctorReport(
        versions=library_versions(),
        torch_device=torch_device(),
        render_backend=backend,
        render_errors=errors,
        assets_dir=str(assets) if assets else None,
        allocator="not configured" if alloc is None else alloc.reason,
    )
