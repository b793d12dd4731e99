"""GRAB-style sequences: the pre-contact frame, and grasp sets to train the prior on.

GRAB (Taheri et al. 2020) cannot be redistributed, so synmandex reads sequences in a small
**GRAB-style layout**, one ``.npz`` per sequence (world frame, metres, a z-up world):

* ``framerate`` () frames per second (GRAB: 120);
* ``rhand_joints`` (T, 21, 3) right-hand joints (optional ``lhand_joints``), in the order
  named by ``joint_order`` (``"mano"``, the default, or ``"mediapipe"``;
  see :mod:`synmandex.human.keypoints`);
* ``object_transl`` (T, 3) and ``object_global_orient`` (T, 3) axis-angle: ``T_world_object``;
* ``object_mesh`` (): path of the object mesh (absolute, or relative to the file), object frame.

Instead of ``rhand_joints`` a sequence may carry MANO parameters (``rhand_global_orient``
(T, 3), ``rhand_fullpose`` (T, 45), ``rhand_transl`` (T, 3), optional ``rhand_betas`` (10,)),
as GRAB does; the joints are then computed with the ``smplx`` package and the MANO model
files the user has registered for (``mano_dir``); both are optional and only imported then.

**Pre-contact frame** (:func:`pre_contact_frame`): first contact is the first frame at which
the minimum distance from the hand's joints to the object surface is below
``contact_m``; the pre-contact frame is ``round(0.2 s x framerate)`` frames earlier (clamped
at frame 0). Joint centres lie inside the skin, so ``contact_m`` (15 mm) is about a finger
radius plus a few millimetres.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import trimesh

from synmandex.config import Config, require_positive
from synmandex.errors import AssetNotFoundError, DatasetError, OptionalDependencyError, ShapeError
from synmandex.geometry import axis_angle_to_matrix
from synmandex.human.keypoints import mano_to_mediapipe


@dataclasses.dataclass(frozen=True)
class GrabConfig(Config):
    """Pre-contact extraction settings.

    Attributes:
        contact_m: a frame is in contact when a joint is closer than this to the surface.
        pre_contact_s: the pre-contact frame is this long before first contact.
        mano_dir: folder of the MANO model files (only for sequences with MANO parameters).
    """

    contact_m: float = 0.015
    pre_contact_s: float = 0.2
    mano_dir: str = ""

    def __post_init__(self) -> None:
        require_positive("contact_m", self.contact_m)
        if self.pre_contact_s < 0:
            raise ShapeError(f"pre_contact_s must be >= 0, got {self.pre_contact_s=}")


@dataclasses.dataclass(frozen=True)
class GrabSequence:
    """One sequence in the GRAB-style layout (world frame, metres).

    Attributes:
        framerate: frames per second.
        joints: side -> (T, 21, 3) MediaPipe-order joints.
        T_world_object: (T, 4, 4) object poses.
        object_mesh: path of the object mesh.
    """

    framerate: float
    joints: dict[str, np.ndarray]
    T_world_object: np.ndarray
    object_mesh: Path

    @property
    def num_frames(self) -> int:
        """``T``."""
        return int(self.T_world_object.shape[0])


@dataclasses.dataclass(frozen=True)
class PreContact:
    """The pre-contact frame of one hand of a sequence.

    Attributes:
        side: ``"right"`` or ``"left"``.
        contact_frame: first frame in contact.
        frame: the pre-contact frame (``contact_frame - round(pre_contact_s * framerate)``, >= 0).
        keypoints: (21, 3) MediaPipe-order joints at ``frame`` in the object frame.
        keypoints_contact: (21, 3) the same at ``contact_frame``.
        min_distance_m: (T,) minimum joint-to-surface distance per frame.
    """

    side: str
    contact_frame: int
    frame: int
    keypoints: np.ndarray
    keypoints_contact: np.ndarray
    min_distance_m: np.ndarray


def _mano_joints(z: Any, side: str, mano_dir: str) -> np.ndarray:
    """(T, 21, 3) MANO-order joints (16 + 5 tips) from MANO parameters, via ``smplx``."""
    try:
        import smplx  # type: ignore[import-not-found]
    except ImportError as exc:
        raise OptionalDependencyError(
            "smplx", "mano", "a sequence with MANO parameters (and no <side>hand_joints)"
        ) from exc
    if not mano_dir or not Path(mano_dir).is_dir():
        raise AssetNotFoundError(f"MANO model folder not found: {mano_dir!r} (GrabConfig.mano_dir)")
    k = side[0] + "hand"
    pose = torch.as_tensor(z[f"{k}_fullpose"], dtype=torch.float32)
    n = pose.shape[0]
    mano = smplx.create(mano_dir, "mano", is_rhand=side == "right", use_pca=False, batch_size=n)
    betas = (
        torch.as_tensor(z[f"{k}_betas"], dtype=torch.float32).reshape(1, -1).expand(n, -1)
        if f"{k}_betas" in z
        else None
    )
    out = mano(
        global_orient=torch.as_tensor(z[f"{k}_global_orient"], dtype=torch.float32),
        hand_pose=pose,
        transl=torch.as_tensor(z[f"{k}_transl"], dtype=torch.float32),
        betas=betas,
    )
    verts = out.vertices  # smplx's MANO joints lack the tips: take them from the usual vertices
    tips = verts[:, [744, 320, 443, 554, 671]]  # thumb, index, middle, ring, pinky
    return torch.cat([out.joints[:, :16], tips], dim=1).detach().numpy()


def load_grab_sequence(path: str | Path, config: GrabConfig | None = None) -> GrabSequence:
    """Read a GRAB-style ``.npz`` (see the module docstring).

    Raises:
        AssetNotFoundError: the file or its object mesh does not exist.
        DatasetError: a key is missing or an array has the wrong shape.
        OptionalDependencyError: MANO parameters without ``smplx`` installed.
    """
    cfg = config or GrabConfig()
    p = Path(path)
    if not p.is_file():
        raise AssetNotFoundError(f"GRAB-style sequence not found: {p}")
    try:
        z = dict(np.load(p, allow_pickle=False))
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read {p} as an .npz: {exc}") from exc
    need = ("framerate", "object_transl", "object_global_orient", "object_mesh")
    missing = [k for k in need if k not in z]
    if missing:
        raise DatasetError(
            f"{p}: missing keys {missing}; a GRAB-style sequence needs {list(need)} and rhand_joints"
        )
    order = str(z.get("joint_order", "mano"))
    if order not in ("mano", "mediapipe"):
        raise DatasetError(f"{p}: joint_order must be 'mano' or 'mediapipe', got {order!r}")
    T = int(np.asarray(z["object_transl"]).shape[0])
    joints: dict[str, np.ndarray] = {}
    for side in ("right", "left"):
        k = side[0] + "hand"
        if f"{k}_joints" in z:
            j = np.asarray(z[f"{k}_joints"], dtype=np.float64)
            src_order = order
        elif f"{k}_fullpose" in z:
            j, src_order = _mano_joints(z, side, cfg.mano_dir).astype(np.float64), "mano"
        else:
            continue
        if j.shape != (T, 21, 3):
            raise DatasetError(f"{p}: {k}_joints must be ({T}, 21, 3), got {j.shape}")
        if src_order == "mano":
            j = mano_to_mediapipe(torch.as_tensor(j)).numpy()
        joints[side] = j
    if "right" not in joints:
        raise DatasetError(f"{p}: no right hand (rhand_joints or rhand_fullpose)")
    rot = np.asarray(z["object_global_orient"], dtype=np.float64)
    tr = np.asarray(z["object_transl"], dtype=np.float64)
    if rot.shape != (T, 3) or tr.shape != (T, 3):
        raise DatasetError(
            f"{p}: object_transl and object_global_orient must be ({T}, 3), got {tr.shape}, {rot.shape}"
        )
    Two = np.tile(np.eye(4), (T, 1, 1))
    Two[:, :3, :3] = axis_angle_to_matrix(torch.as_tensor(rot)).numpy()
    Two[:, :3, 3] = tr
    mesh = Path(str(z["object_mesh"]))
    mesh = mesh if mesh.is_absolute() else p.parent / mesh
    if not mesh.is_file():
        raise AssetNotFoundError(f"{p}: object mesh not found: {mesh}")
    fps = float(z["framerate"])
    if not fps > 0:
        raise DatasetError(f"{p}: framerate must be > 0, got {fps}")
    return GrabSequence(fps, joints, Two, mesh)


def joints_in_object(seq: GrabSequence, side: str) -> np.ndarray:
    """(T, 21, 3) the hand's joints in the object frame: ``R^T (p - t)``."""
    j = seq.joints[side]
    R, t = seq.T_world_object[:, :3, :3], seq.T_world_object[:, :3, 3]
    out: np.ndarray = np.einsum("tji,tkj->tki", R, j - t[:, None])
    return out


def pre_contact_frame(
    seq: GrabSequence, side: Literal["right", "left"] = "right", config: GrabConfig | None = None
) -> PreContact:
    """The frame ``pre_contact_s`` before the hand's first contact (module docstring).

    Raises:
        DatasetError: the hand never comes within ``contact_m`` of the object, or is absent.
    """
    cfg = config or GrabConfig()
    if side not in seq.joints:
        raise DatasetError(f"the sequence has no {side} hand; it has {sorted(seq.joints)}")
    mesh: Any = trimesh.load(seq.object_mesh, force="mesh")
    kp = joints_in_object(seq, side)  # (T, 21, 3)
    T = kp.shape[0]
    _, dist, _ = trimesh.proximity.closest_point(mesh, kp.reshape(-1, 3))  # type: ignore[no-untyped-call]
    inside = mesh.contains(kp.reshape(-1, 3)) if mesh.is_watertight else np.zeros(T * 21, bool)
    d = np.where(inside, 0.0, dist).reshape(T, 21).min(1)  # (T,)
    hits = np.flatnonzero(d < cfg.contact_m)
    if hits.size == 0:
        raise DatasetError(
            f"the {side} hand never comes within {cfg.contact_m} m of the object (closest {d.min():.4f} m)"
        )
    contact = int(hits[0])
    frame = max(0, contact - round(cfg.pre_contact_s * seq.framerate))
    return PreContact(side, contact, frame, kp[frame], kp[contact], d)


def _nearest_type(pose: torch.Tensor, closed: dict[str, torch.Tensor]) -> str:
    """The taxonomy type whose closed pose is nearest (Euclidean, radians) to ``pose`` (D,)."""
    return min(closed, key=lambda k: float((pose - closed[k]).norm()))


def save_grab_grasps(
    sequences: list[str | Path], out_dir: str | Path, config: GrabConfig | None = None
) -> list[Path]:
    """Fit the human hand to the pre-contact (and contact) frames and write grasp sets.

    One :class:`~synmandex.human.grasp_set.HumanGraspSet` per object mesh, in the layout of
    ``synmandex human synthesize``, so ``synmandex prior train --data OUT_DIR`` trains on
    them. Each hand that touches the object gives a row (``pattern`` ``"single"``): the
    pre-grasp is the fit at the pre-contact frame, the grasp the fit at first contact; the
    type is the taxonomy type whose closed pose is nearest to the contact fit's joints (a
    heuristic: GRAB has no type labels); penetration and contacts are not measured (0, False).

    Returns:
        The written ``.npz`` paths.
    """
    from synmandex.human.fitting import FitConfig, fit_keypoints
    from synmandex.human.grasp_set import HumanGraspSet, save_grasp_set
    from synmandex.human.hand_model import HumanHand
    from synmandex.human.taxonomy import GRASP_TYPES

    cfg = config or GrabConfig()
    by_mesh: dict[Path, list[tuple[str, Any, Any]]] = {}
    for s in sequences:
        seq = load_grab_sequence(s, cfg)
        for side in sorted(seq.joints):
            try:
                pc = pre_contact_frame(seq, side, cfg)  # type: ignore[arg-type]
            except DatasetError:
                continue  # this hand never touches the object
            hand = HumanHand(side)  # type: ignore[arg-type]
            kp = torch.as_tensor(np.stack([pc.keypoints, pc.keypoints_contact]), dtype=torch.float32)
            fit = fit_keypoints(hand, kp, FitConfig(fit_shape="scale"))
            by_mesh.setdefault(seq.object_mesh.resolve(), []).append((side, fit, hand))
    written = []
    closed = {n: torch.as_tensor(t.closed, dtype=torch.float32) for n, t in GRASP_TYPES.items()}
    for mesh, rows in by_mesh.items():
        hand = rows[0][2]
        n = len(rows)

        def stack(f: Any, rows: list[tuple[str, Any, Any]] = rows) -> np.ndarray:
            return np.stack([f(fit) for _, fit, _ in rows]).astype(np.float32)

        types = tuple(_nearest_type(fit.pose[1], closed) for _, fit, _ in rows)
        g = HumanGraspSet(
            object_name=str(mesh),
            T_object_wrist=stack(lambda f: f.T_data_wrist[1].numpy()),
            pose=stack(lambda f: f.pose[1].numpy()),
            shape=stack(lambda f: f.shape[0].numpy()),
            keypoints=stack(lambda f: f.keypoints[1].numpy()),
            T_object_wrist_pre=stack(lambda f: f.T_data_wrist[0].numpy()),
            pose_pre=stack(lambda f: f.pose[0].numpy()),
            keypoints_pre=stack(lambda f: f.keypoints[0].numpy()),
            grasp_type=types,
            pattern=("single",) * n,
            side=tuple(side for side, _, _ in rows),
            role=("none",) * n,
            pair=np.full(n, -1, dtype=np.int64),
            part=("object",) * n,
            penetration_m=np.zeros(n, np.float32),
            contacts=np.zeros((n, 6), bool),
            dof_names=tuple(hand.dof_names),
            shape_names=tuple(hand.shape_names),
        )
        npz, _ = save_grasp_set(g, Path(out_dir) / mesh.stem)
        written.append(npz)
    return written
