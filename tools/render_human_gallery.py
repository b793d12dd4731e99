"""Render galleries of human grasps: synthesised ones, or samples of the pre-grasp prior.

Synthesiser (one grasp per class, the first of each class's first object)::

    synmandex objects manifest --instances 25 --seed 0 --out classes.json
    synmandex human synthesize --manifest classes.json --per-object 20 --out DIR
    MUJOCO_GL=egl .venv/bin/python tools/render_human_gallery.py DIR [--out docs/human_grasps_gallery.png]

Prior (a sample per class of the shipped or given checkpoint, on the same objects)::

    MUJOCO_GL=egl .venv/bin/python tools/render_human_gallery.py --prior [CKPT] \\
        --manifest classes.json --out docs/human_prior_gallery.png

Each tile shows the object resting on the table in its most stable pose
(``obj.stable_poses[0]``, the pose the synthesiser and ``generate`` use), the hand's capsule
skin (right skin-toned, left blue) and, for prior samples, the sample after the skin
projection. The camera looks from the side of the approach, 25 degrees from above. Tiles are
5 per row.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch

from synmandex.human.hand_model import HumanHand
from synmandex.human.synthesis import HumanGraspSet, load_grasp_set
from synmandex.objects import Manifest, PreparedObject, object_scene_xml, prepare
from synmandex.viz.objects import write_png

_RGBA = {"right": "0.93 0.72 0.6 1", "left": "0.45 0.6 0.9 1"}


def _pose7(T: np.ndarray) -> tuple[float, ...]:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return (*T[:3, 3], w, x, y, z)


def render_on_table(
    obj: PreparedObject, g: HumanGraspSet, index: int, size: tuple[int, int] = (192, 144)
) -> np.ndarray:
    """(H, W, 3) render of grasp ``index`` (and its partner) with the object in its stable pose."""
    import mujoco

    T_table_object = np.asarray(obj.stable_poses[0].T_table_object, dtype=np.float64)
    verts = np.asarray(obj.mesh.vertices) @ T_table_object[:3, :3].T + T_table_object[:3, 3]
    T_table_object = T_table_object.copy()
    T_table_object[2, 3] -= verts[:, 2].min()  # the lowest point on the table (z = 0)
    rows = [index] + ([int(g.pair[index])] if g.pair[index] >= 0 else [])
    geoms, kps = [], []
    for i in rows:
        hand = HumanHand(g.side[i])  # type: ignore[arg-type]
        T = torch.as_tensor(T_table_object @ g.T_object_wrist[i])[None]
        fk = hand.forward(
            torch.as_tensor(g.pose[i][None], dtype=torch.float64),
            torch.as_tensor(g.shape[i][None], dtype=torch.float64),
            T,
        )
        kps.append(fk.keypoints[0].numpy())
        caps = hand.capsules(fk)
        for c in range(caps.a.shape[1]):
            ft = " ".join(f"{v:.5f}" for v in (*caps.a[0, c].numpy(), *caps.b[0, c].numpy()))
            geoms.append(
                f'<geom type="capsule" fromto="{ft}" size="{float(caps.radius[0, c]):.5f}" '
                f'rgba="{_RGBA[g.side[i]]}" contype="0" conaffinity="0"/>'
            )
    w, h = size
    xml = object_scene_xml(obj.mjcf("obj", pose7=_pose7(T_table_object), visual=True), offscreen=(w, h))
    xml = xml.replace("</worldbody>", "".join(geoms) + "</worldbody>", 1)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    kp = np.concatenate(kps)
    com = T_table_object[:3, :3] @ obj.mass.com_object + T_table_object[:3, 3]
    extent = float(max(np.max(obj.frame.dims_m), np.ptp(kp, axis=0).max()))
    approach = (T_table_object[:3, :3] @ g.T_object_wrist[index][:3, :3])[:, 2]  # palm normal
    cam = mujoco.MjvCamera()
    cam.lookat[:] = 0.5 * com + 0.5 * kp.mean(0)
    cam.distance = 2.0 * extent + 0.08
    cam.azimuth = float(np.degrees(np.arctan2(-approach[1], -approach[0]))) + 90.0
    cam.elevation = -25.0
    with mujoco.Renderer(model, h, w) as renderer:
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()


def _grid(tiles: list[np.ndarray], out: Path) -> None:
    while len(tiles) % 5:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i : i + 5], axis=1) for i in range(0, len(tiles), 5)]
    write_png(str(out), np.concatenate(rows, axis=0))
    print(f"wrote {out} ({len(tiles)} tiles)")


def synth_tiles(folder: Path) -> list[np.ndarray]:
    tiles, seen = [], set()
    for js in sorted(folder.glob("*.json")):
        if js.name == "summary.json":
            continue
        g = load_grasp_set(js)
        cls = g.object_name.split("/")[0]
        if cls in seen or len(g) == 0:
            continue
        seen.add(cls)
        tiles.append(render_on_table(prepare(g.object_name), g, 0))
    return tiles


def prior_tiles(checkpoint: Path | None, manifest: Path) -> list[np.ndarray]:
    from synmandex.human.prior.dataset import default_checkpoint
    from synmandex.human.prior.model import load_checkpoint
    from synmandex.human.prior.pregrasp import ProjectConfig, sample_pregrasps

    model = load_checkpoint(checkpoint or default_checkpoint())
    tiles, seen = [], set()
    for k, e in enumerate(Manifest.load(manifest).entries):
        if e.class_name in seen:
            continue
        seen.add(e.class_name)
        obj = prepare(e.name)
        res = sample_pregrasps(model, obj, 1, torch.Generator().manual_seed(k), project=ProjectConfig())
        tiles.append(render_on_table(obj, res.grasps, 0))
    return tiles


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", nargs="?", type=Path, help="Grasp sets from `synmandex human synthesize`.")
    ap.add_argument(
        "--prior", nargs="?", const="", default=None, help="Sample a prior (checkpoint, or the shipped)."
    )
    ap.add_argument("--manifest", type=Path, default=None, help="Objects for --prior (first of each class).")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.prior is not None:
        if args.manifest is None:
            raise SystemExit("--prior needs --manifest")
        tiles = prior_tiles(Path(args.prior) if args.prior else None, args.manifest)
        _grid(tiles, args.out or Path("docs/human_prior_gallery.png"))
    else:
        if args.folder is None:
            raise SystemExit("give the folder of grasp sets, or --prior")
        _grid(synth_tiles(args.folder), args.out or Path("docs/human_grasps_gallery.png"))


if __name__ == "__main__":
    main()
