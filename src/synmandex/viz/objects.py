"""Offscreen renders of objects with MuJoCo (imported by the CLI only).

``MUJOCO_GL`` must be set before mujoco is imported; the CLI defaults it to ``egl``.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from synmandex.objects import PreparedObject, object_scene_xml


def render_views(
    obj: PreparedObject, n_views: int = 4, size: tuple[int, int] = (320, 240), elevation_deg: float = -25.0
) -> np.ndarray:
    """Render the object standing as its object frame has it (z up, lowest point on the table).

    Returns:
        (H, n_views * W, 3) uint8 image, the views side by side.
    """
    import mujoco

    w, h = size
    z_min = float(obj.mesh.bounds[0][2])
    upright = (0.0, 0.0, -z_min, 1.0, 0.0, 0.0, 0.0)
    xml = object_scene_xml(obj.mjcf("obj", pose7=upright, visual=True), offscreen=(w, h))
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lookat = obj.mass.com_object + np.array([0.0, 0.0, -z_min])
    extent = float(np.max(obj.frame.dims_m))
    tiles = []
    with mujoco.Renderer(model, h, w) as renderer:
        for k in range(n_views):
            cam = mujoco.MjvCamera()
            cam.lookat[:] = lookat
            cam.distance = 2.2 * extent + 0.05
            cam.azimuth = 30.0 + 360.0 * k / n_views
            cam.elevation = elevation_deg
            renderer.update_scene(data, camera=cam)
            tiles.append(renderer.render().copy())
    return np.concatenate(tiles, axis=1)


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG (zlib only, no imaging library needed)."""
    Path(path).write_bytes(png_bytes(image))


def png_bytes(image: np.ndarray) -> bytes:
    """The PNG encoding of an (H, W, 3) uint8 image (zlib only)."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    height, width, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(height))  # filter type 0 per row

    def chunk(tag: bytes, payload: bytes) -> bytes:
        return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    return png
