"""GRAB-style loader: pre-contact extraction on a sequence the test writes, and grasp sets from it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from synmandex.errors import AssetNotFoundError, DatasetError, OptionalDependencyError
from synmandex.human.hand_model import HumanHand
from synmandex.human.keypoints import mediapipe_to_mano
from synmandex.human.prior.dataset import load_grasp_dir
from synmandex.human.prior.grab import GrabConfig, load_grab_sequence, pre_contact_frame, save_grab_grasps

HALF = np.array([0.03, 0.025, 0.045])  # box half extents
FPS = 30.0


def _box_distance(p: np.ndarray) -> np.ndarray:
    """Closed-form unsigned distance of (..., 3) points to the surface of the box (0 inside)."""
    q = np.abs(p) - HALF
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1)


def _write_sequence(root: Path, order: str = "mano", frames: int = 40) -> tuple[Path, np.ndarray]:
    """A right hand sliding toward a moving, rotating box at 0.5 m/s; returns the file and the
    hand's keypoints in the object frame (T, 21, 3), MediaPipe order."""
    mesh = root / "box.obj"
    trimesh.creation.box(2 * HALF).export(mesh)
    hand = HumanHand("right")
    kp_wrist = hand.forward(hand.closed_pose(torch.tensor([0.3])), None).keypoints[0].double().numpy()
    R_ow = Rotation.from_euler("y", 180, degrees=True).as_matrix()  # palm (+z) facing -z: from above
    t = np.arange(frames) / FPS
    start = np.array([-0.04, 0.0, 0.20])
    kp_obj = np.stack([kp_wrist @ R_ow.T + start - np.array([0, 0, 0.5 * s]) for s in t])  # (T, 21, 3)
    rotvec = np.stack([[0.0, 0.0, 0.3 * s] for s in t])  # the object turns about z and drifts along x
    transl = np.stack([[0.1 * s, 0.02, 0.8] for s in t])
    Rw = Rotation.from_rotvec(rotvec).as_matrix()  # (T, 3, 3)
    kp_world = np.einsum("tij,tkj->tki", Rw, kp_obj) + transl[:, None]
    joints = mediapipe_to_mano(torch.as_tensor(kp_world)).numpy() if order == "mano" else kp_world
    f = root / "seq.npz"
    np.savez(
        f,
        framerate=FPS,
        rhand_joints=joints,
        joint_order=order,
        object_transl=transl,
        object_global_orient=rotvec,
        object_mesh="box.obj",
    )
    return f, kp_obj


@pytest.mark.parametrize("order", ["mano", "mediapipe"])
def test_pre_contact_frame_matches_closed_form(tmp_path: Path, order: str) -> None:
    f, kp_obj = _write_sequence(tmp_path, order)
    seq = load_grab_sequence(f)
    assert seq.framerate == FPS
    assert seq.num_frames == kp_obj.shape[0]
    pc = pre_contact_frame(seq, "right")
    d = _box_distance(kp_obj).min(axis=1)  # (T,) independent of trimesh
    contact = int(np.flatnonzero(d < 0.015)[0])
    assert pc.contact_frame == contact
    assert pc.frame == contact - round(0.2 * FPS)
    np.testing.assert_allclose(pc.min_distance_m, d, atol=1e-6)
    np.testing.assert_allclose(pc.keypoints, kp_obj[pc.frame], atol=1e-9)
    late = pre_contact_frame(seq, "right", GrabConfig(pre_contact_s=10.0))
    assert late.frame == 0  # clamped at the first frame


def test_never_touching_and_bad_files(tmp_path: Path) -> None:
    f, _ = _write_sequence(tmp_path, frames=5)  # stops 18 cm above the box
    with pytest.raises(DatasetError, match="never comes within"):
        pre_contact_frame(load_grab_sequence(f), "right")
    with pytest.raises(AssetNotFoundError):
        load_grab_sequence(tmp_path / "none.npz")
    z = dict(np.load(f))
    np.savez(tmp_path / "nokey.npz", **{k: v for k, v in z.items() if k != "object_transl"})
    with pytest.raises(DatasetError, match="missing keys"):
        load_grab_sequence(tmp_path / "nokey.npz")
    np.savez(tmp_path / "badshape.npz", **{**z, "rhand_joints": z["rhand_joints"][:, :20]})
    with pytest.raises(DatasetError, match="rhand_joints"):
        load_grab_sequence(tmp_path / "badshape.npz")
    np.savez(tmp_path / "nomesh.npz", **{**z, "object_mesh": "gone.obj"})
    with pytest.raises(AssetNotFoundError, match="mesh"):
        load_grab_sequence(tmp_path / "nomesh.npz")
    mano = {k: v for k, v in z.items() if k != "rhand_joints"}
    T = z["object_transl"].shape[0]
    mano |= {
        "rhand_fullpose": np.zeros((T, 45)),
        "rhand_global_orient": np.zeros((T, 3)),
        "rhand_transl": np.zeros((T, 3)),
    }
    np.savez(tmp_path / "mano.npz", **mano)
    if importlib.util.find_spec("smplx") is None:
        with pytest.raises(OptionalDependencyError, match="smplx"):
            load_grab_sequence(tmp_path / "mano.npz")
    else:
        with pytest.raises(AssetNotFoundError, match="MANO"):
            load_grab_sequence(tmp_path / "mano.npz")


def test_grab_grasp_sets_train_layout(tmp_path: Path) -> None:
    f, _kp_obj = _write_sequence(tmp_path)
    out = tmp_path / "sets"
    written = save_grab_grasps([f], out)
    assert len(written) == 1
    (g,) = load_grasp_dir(out)
    assert len(g) == 1
    assert g.pattern == ("single",)
    assert g.grasp_type[0] in {
        "large_diameter",
        "small_diameter",
        "power_sphere",
        "precision_sphere",
        "precision_disk",
        "tripod",
        "palmar_pinch",
        "lateral_pinch",
        "hook",
    }
    pc = pre_contact_frame(load_grab_sequence(f), "right")
    # The fitted pre-grasp reproduces the pre-contact keypoints (fit error, millimetres).
    err = np.linalg.norm(g.keypoints_pre[0] - pc.keypoints, axis=-1)
    assert err.max() < 0.003
    hand = HumanHand("right")
    fk = hand.forward(
        torch.as_tensor(g.pose_pre), torch.as_tensor(g.shape), torch.as_tensor(g.T_object_wrist_pre)
    )
    np.testing.assert_allclose(fk.keypoints.numpy(), g.keypoints_pre, atol=1e-5)
    assert Path(g.object_name).name == "box.obj"
