"""GeoRT maps ``g_psi``: human keypoints (wrist frame) -> robot joint angles, one per hand.

After Yin et al. 2025 (GeoRT) as the paper uses it (eq. ``geort_train``): a small MLP is
trained without objects on human hand poses and FK-sampled robot keypoint clouds, with

``L = w_dir L_dir + w_cov L_cov + w_flat L_flat + w_pinch L_pinch + w_self L_self``

(:mod:`synmandex.retarget.losses`). The map's input is the 21 human keypoints expressed in
their palm frame (:func:`~synmandex.retarget.correspondence.palm_frame`) and divided by the
hand length, so it does not depend on the frame the keypoints come in or on the hand's size;
its output ``lower + (upper - lower) sigmoid(.)`` lies inside the robot's joint limits by
construction.

Training data (object-free): the real human frames when given (``real_frames``) plus poses of
:class:`~synmandex.human.hand_model.HumanHand` sampled around the taxonomy's synergies
(:func:`sample_human_poses`). Direction and flatness perturb a sampled pose by a small random
joint-space step, so ``delta`` is a displacement along the human hand's own manifold.

Checkpoints are ``.pt`` files (``torch.save`` of tensors and a JSON string, read back with
``weights_only=True``); the package ships one per XHand side, made by
``synmandex retarget train --hand NAME`` (docs/retarget.md).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pickle
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from synmandex._io import atomic_write
from synmandex.config import Config, require_in_range, require_non_negative, require_positive
from synmandex.errors import ConfigError, DatasetError, UnknownNameError
from synmandex.hands.model import HandFK, HandModel
from synmandex.human.hand_model import HumanHand
from synmandex.human.keypoints import check_keypoints
from synmandex.human.taxonomy import DOF_GROUPS, GRASP_TYPES
from synmandex.retarget import losses
from synmandex.retarget.correspondence import (
    PALM_FRAME_POINTS,
    Correspondence,
    Side,
    correspondence,
    human_hand_length,
    palm_frame,
)

CHECKPOINT_VERSION = 1
_CKPT_PACKAGE = "synmandex.retarget"
_CKPT_DIR = "checkpoints"


@dataclasses.dataclass(frozen=True)
class GeoRTConfig(Config):
    """Settings of :func:`train_geort` (network, data, loss weights, optimiser).

    Lengths inside the loss are in centimetres (so the Chamfer and flatness terms are in cm^2).
    """

    hidden: int = 256
    layers: int = 2
    steps: int = 600
    batch_size: int = 128
    self_batch: int = 128
    lr: float = 1e-3
    seed: int = 0
    human_samples: int = 20000
    cloud_points: int = 2048
    pose_noise_deg: float = 8.0
    delta_deg: float = 3.0
    w_dir: float = 1.0
    w_cov: float = 1.0
    w_flat: float = 10.0
    w_pinch: float = 10.0
    w_self: float = 100.0
    tau_human_m: float = 0.02
    tau_robot_m: float = 0.012
    self_margin_m: float = 0.002

    def __post_init__(self) -> None:
        for name in (
            "hidden",
            "layers",
            "steps",
            "batch_size",
            "self_batch",
            "human_samples",
            "cloud_points",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {name}={v!r}")
        require_positive("lr", self.lr)
        require_in_range("delta_deg", self.delta_deg, 1e-3, 30.0)
        require_non_negative("pose_noise_deg", self.pose_noise_deg)
        for name in ("w_dir", "w_cov", "w_flat", "w_pinch", "w_self", "self_margin_m"):
            require_non_negative(name, getattr(self, name))
        require_positive("tau_human_m", self.tau_human_m)
        require_positive("tau_robot_m", self.tau_robot_m)


class GeoRTNet(nn.Module):
    """MLP (63 -> hidden x layers -> J), ELU activations; outputs unconstrained logits."""

    def __init__(self, num_joints: int, hidden: int, layers: int) -> None:
        super().__init__()
        dims = [63] + [hidden] * layers
        mods: list[nn.Module] = []
        for a, b in itertools.pairwise(dims):
            mods += [nn.Linear(a, b), nn.ELU()]
        mods.append(nn.Linear(dims[-1], num_joints))
        self.mlp = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 63) normalised keypoints -> (B, J) logits."""
        out: torch.Tensor = self.mlp(x)
        return out


def normalise_keypoints(keypoints: torch.Tensor, side: Side) -> torch.Tensor:
    """Keypoints (N, 21, 3), any frame -> (N, 21, 3) in their palm frame / hand length.

    The network input of :class:`GeoRTMap` (flattened to 63).
    """
    T = palm_frame(keypoints[:, list(PALM_FRAME_POINTS)], side)  # (N, 4, 4) T_input_palm
    R, t = T[:, :3, :3], T[:, :3, 3]
    local = (keypoints - t[:, None]) @ R  # (N, 21, 3): R^T (x - t)
    return local / human_hand_length(keypoints)[:, None, None].clamp_min(1e-6)


class GeoRTMap:
    """A trained ``g_psi`` for one robot hand: ``g(keypoints (N, 21, 3)) -> q (N, J)``.

    Attributes:
        hand_name, side, joint_names: the robot hand it maps to.
        net: the :class:`GeoRTNet`.
        lower, upper: (J,) joint limits used by the output squashing.
        meta: training record (config, seconds, loss history, data counts).
    """

    def __init__(
        self,
        hand_name: str,
        side: Side,
        joint_names: tuple[str, ...],
        net: GeoRTNet,
        lower: torch.Tensor,
        upper: torch.Tensor,
        meta: dict[str, Any],
    ) -> None:
        self.hand_name = hand_name
        self.side = side
        self.joint_names = joint_names
        self.net = net
        self.lower = lower
        self.upper = upper
        self.meta = meta

    def joints_from_normalised(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 21, 3) normalised keypoints -> (B, J) joints inside the limits (differentiable)."""
        logits = self.net(x.reshape(x.shape[0], 63).to(self.lower.dtype))
        return self.lower + (self.upper - self.lower) * torch.sigmoid(logits)

    def __call__(self, keypoints: torch.Tensor) -> torch.Tensor:
        """Joint angles (N, J) for human keypoints (N, 21, 3) of this map's side, any frame.

        Raises:
            ShapeError, NonFiniteError: keypoints not a finite (N, 21, 3) float tensor.
        """
        check_keypoints(keypoints)
        with torch.no_grad():
            q = self.joints_from_normalised(normalise_keypoints(keypoints.to(torch.float32), self.side))
        return q.to(keypoints.dtype)

    def check_hand(self, hand: HandModel) -> None:
        """Raise :class:`ConfigError` unless ``hand`` has this map's joints."""
        if tuple(hand.joint_names) != self.joint_names:
            raise ConfigError(
                f"GeoRT map for {self.hand_name} has joints {list(self.joint_names)}; "
                f"hand {hand.name} has {hand.joint_names}"
            )


# ---------------------------------------------------------------------------------------
# data


def sample_human_poses(hand: HumanHand, n: int, generator: torch.Generator, noise_deg: float) -> torch.Tensor:
    """Human poses (n, 24) around the taxonomy's synergies, inside the limits.

    Steps: pick a grasp type uniformly; per digit draw ``s ~ U(-0.5, 1)`` and take
    ``preshape + s (closed - preshape)`` on that digit's DoFs (each digit at its own stage of
    closing, negative ``s`` opening past the pre-shape); add Gaussian noise of ``noise_deg``;
    clamp into the limits.
    """
    types = list(GRASP_TYPES.values())
    pre = torch.tensor(np.stack([t.preshape for t in types]), dtype=torch.float32)  # (T, D)
    closed = torch.tensor(np.stack([t.closed for t in types]), dtype=torch.float32)  # (T, D)
    k = torch.randint(len(types), (n,), generator=generator)
    s = torch.zeros(n, hand.num_dofs)
    for dofs in DOF_GROUPS.values():
        s_d = -0.5 + 1.5 * torch.rand(n, 1, generator=generator)
        s[:, list(dofs)] = s_d
    pose = pre[k] + s * (closed[k] - pre[k])
    pose = pose + math.radians(noise_deg) * torch.randn(n, hand.num_dofs, generator=generator)
    lo, hi = hand.limits()
    return torch.maximum(torch.minimum(pose, hi), lo)


def sample_human_shapes(hand: HumanHand, n: int, generator: torch.Generator) -> torch.Tensor:
    """Shapes (n, 31): overall size std 0.06 (log), digit lengths std 0.05, bones 0."""
    shape = hand.zero_shape(n)
    shape[:, 0] = 0.06 * torch.randn(n, generator=generator)
    shape[:, 1:6] = 0.05 * torch.randn(n, 5, generator=generator)
    return shape


def robot_cloud(hand: HandModel, corr: Correspondence, n: int, generator: torch.Generator) -> torch.Tensor:
    """(F, n, 3) fingertip positions (wrist frame, m) of ``n`` uniform in-limit configurations."""
    q = hand.sample_q(n, generator, dtype=torch.float32)
    kp = hand.forward_kinematics(q).keypoints  # (n, N, 3)
    return kp[:, corr.tip_robot].transpose(0, 1).contiguous()


def robot_palm_rotation(hand: HandModel, corr: Correspondence) -> torch.Tensor:
    """(3, 3) ``R_wrist_palm`` of the robot at its open pose (float32)."""
    kp = hand.forward_kinematics(hand.q_open[None]).keypoints  # (1, N, 3)
    side: Side = "left" if hand.side == "left" else "right"
    return palm_frame(kp[:, corr.palm_robot], side)[0, :3, :3].to(torch.float32)


# ---------------------------------------------------------------------------------------
# training


class TrainResult(NamedTuple):
    """A trained map and its loss curve (total and per term, every 50 steps)."""

    map: GeoRTMap
    history: tuple[dict[str, float], ...]
    seconds: float


def _terms(
    gmap: GeoRTMap,
    hand: HandModel,
    corr: Correspondence,
    R_wrist_palm: torch.Tensor,
    cloud_cm: torch.Tensor,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor],
    cfg: GeoRTConfig,
) -> dict[str, torch.Tensor]:
    """All GeoRT terms on one batch.

    ``batch`` = (x_mid, x_plus, x_minus) normalised synthetic keypoints (Bs, 21, 3) each, the
    real frames' normalised keypoints (Br, 21, 3) and all fingertips in metres (Bs + Br, F, 3).
    """
    x_mid, x_plus, x_minus, x_real, tips_h = batch
    Bs = x_mid.shape[0]
    x = torch.cat([x_mid, x_plus, x_minus, x_real])  # (3 Bs + Br, 21, 3)
    q = gmap.joints_from_normalised(x)  # (., J)
    fk = hand.forward_kinematics(q, limits="ignore")
    tips = fk.keypoints[:, corr.tip_robot] * 100.0  # (., F, 3) cm, robot wrist frame
    t_mid, t_plus, t_minus = tips[:Bs], tips[Bs : 2 * Bs], tips[2 * Bs : 3 * Bs]
    t_main = torch.cat([t_mid, tips[3 * Bs :]])  # (Bs + Br, F, 3)
    # human displacement of each fingertip, palm axes -> robot wrist axes
    delta = (x_plus - x_mid)[:, corr.tip_human] @ R_wrist_palm.T  # (Bs, F, 3)
    # self-collision on a subset of the un-perturbed rows (the capsule-pair query dominates the cost)
    rows = torch.cat([torch.arange(Bs), torch.arange(3 * Bs, x.shape[0])])
    rows = rows[torch.linspace(0, rows.numel() - 1, min(cfg.self_batch, rows.numel())).long()]
    pair_d = hand.self_collision_distance(HandFK(fk.T_world_link[rows], fk.keypoints[rows]))  # (., S)
    return {
        "dir": losses.direction_loss(t_plus - t_mid, delta),
        "cov": losses.chamfer_loss(t_main, cloud_cm),
        "flat": losses.flatness_loss(t_plus, t_mid, t_minus),
        "pinch": losses.pinch_loss(tips_h, t_main / 100.0, corr.pinch_pairs, cfg.tau_human_m, cfg.tau_robot_m)
        * 1e4,
        "self": losses.self_collision_loss(pair_d, cfg.self_margin_m) * 1e4,
    }


def _weighted(terms: dict[str, torch.Tensor], cfg: GeoRTConfig) -> torch.Tensor:
    return (
        cfg.w_dir * terms["dir"]
        + cfg.w_cov * terms["cov"]
        + cfg.w_flat * terms["flat"]
        + cfg.w_pinch * terms["pinch"]
        + cfg.w_self * terms["self"]
    )


def train_geort(
    hand: HandModel,
    config: GeoRTConfig | None = None,
    real_frames: torch.Tensor | None = None,
    progress: Callable[[int, int, float], None] | None = None,
) -> TrainResult:
    """Train ``g_psi`` for ``hand`` (eq. ``geort_train``); seeded, CPU float32.

    Steps:
      1. Draw ``human_samples`` HumanHand poses and shapes of the hand's side
         (:func:`sample_human_poses`), the reachable fingertip cloud (``cloud_points`` uniform
         joint samples) and normalise the real frames (mirrored for a left hand).
      2. Each step: ``batch_size`` synthetic poses, each perturbed by ``+-delta`` (Gaussian,
         ``delta_deg`` standard deviation per DoF), plus ``batch_size`` real frames when
         given; one FK pass through the map's outputs for all of them; the five terms; Adam
         with cosine learning-rate decay.

    Args:
        hand: the robot hand.
        config: settings (defaults: :class:`GeoRTConfig`).
        real_frames: optional (N, 21, 3) right-hand human frames (MediaPipe order, any frame).
        progress: called as ``progress(step, steps, loss)`` every 50 steps.

    Returns:
        :class:`TrainResult`.
    """
    cfg = config or GeoRTConfig()
    t0 = time.perf_counter()
    side: Side = "left" if hand.side == "left" else "right"
    corr = correspondence(hand)
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    human = HumanHand(side)
    pose = sample_human_poses(human, cfg.human_samples, gen, cfg.pose_noise_deg)  # (Ns, D)
    shape = sample_human_shapes(human, cfg.human_samples, gen)  # (Ns, S)
    lo_h, hi_h = human.limits()
    cloud_cm = robot_cloud(hand, corr, cfg.cloud_points, gen) * 100.0  # (F, P, 3)
    R_wrist_palm = robot_palm_rotation(hand, corr)
    real_x: torch.Tensor | None = None
    real_tips: torch.Tensor | None = None
    if real_frames is not None:
        check_keypoints(real_frames, "real_frames")
        frames = real_frames.to(torch.float32)
        if side == "left":
            frames = frames * torch.tensor([1.0, -1.0, 1.0])  # mirror a right hand's frames
        real_x = normalise_keypoints(frames, side)
        real_tips = frames[:, list(corr.tip_human)]
    net = GeoRTNet(hand.num_joints, cfg.hidden, cfg.layers)
    gmap = GeoRTMap(
        hand.name,
        side,
        tuple(hand.joint_names),
        net,
        hand.lower.to(torch.float32),
        hand.upper.to(torch.float32),
        {},
    )
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.steps, eta_min=cfg.lr * 0.05)
    history: list[dict[str, float]] = []
    delta = math.radians(cfg.delta_deg)
    for step in range(cfg.steps):
        idx = torch.randint(cfg.human_samples, (cfg.batch_size,), generator=gen)
        p, s = pose[idx], shape[idx]
        dp = delta * torch.randn(cfg.batch_size, human.num_dofs, generator=gen)
        p_plus = torch.maximum(torch.minimum(p + dp, hi_h), lo_h)
        p_minus = torch.maximum(torch.minimum(p - dp, hi_h), lo_h)
        with torch.no_grad():
            kp = human.forward(torch.cat([p, p_plus, p_minus]), torch.cat([s, s, s])).keypoints
            xs = normalise_keypoints(kp, side)  # (3 Bs, 21, 3)
        x_mid, x_plus, x_minus = torch.split(xs, cfg.batch_size)
        tips_h = kp[: cfg.batch_size, list(corr.tip_human)]
        if real_x is not None and real_tips is not None:
            ridx = torch.randint(real_x.shape[0], (cfg.batch_size,), generator=gen)
            x_real, tips_h = real_x[ridx], torch.cat([tips_h, real_tips[ridx]])
        else:
            x_real = xs.new_zeros(0, 21, 3)
        terms = _terms(
            gmap, hand, corr, R_wrist_palm, cloud_cm, (x_mid, x_plus, x_minus, x_real, tips_h), cfg
        )
        loss = _weighted(terms, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        sched.step()
        if step % 50 == 0 or step == cfg.steps - 1:
            history.append(
                {"step": step, "loss": float(loss.detach())}
                | {k: float(v.detach()) for k, v in terms.items()}
            )
            if progress is not None:
                progress(step, cfg.steps, float(loss))
    seconds = time.perf_counter() - t0
    gmap.meta = {
        "version": CHECKPOINT_VERSION,
        "config": cfg.to_dict(),
        "seconds": round(seconds, 2),
        "n_real_frames": 0 if real_x is None else int(real_x.shape[0]),
        "final": history[-1],
        "torch": torch.__version__,
    }
    net.eval()
    return TrainResult(gmap, tuple(history), seconds)


def evaluate_terms(
    gmap: GeoRTMap, hand: HandModel, config: GeoRTConfig, n: int = 256, seed: int = 123
) -> dict[str, float]:
    """The unweighted GeoRT terms of ``gmap`` on a fresh seeded synthetic batch (no gradients)."""
    cfg = dataclasses.replace(config, batch_size=n, human_samples=n, seed=seed)
    corr = correspondence(hand)
    gen = torch.Generator().manual_seed(seed)
    human = HumanHand(gmap.side)
    pose = sample_human_poses(human, n, gen, cfg.pose_noise_deg)
    shape = sample_human_shapes(human, n, gen)
    dp = math.radians(cfg.delta_deg) * torch.randn(n, human.num_dofs, generator=gen)
    lo, hi = human.limits()
    kp = human.forward(
        torch.cat([pose, (pose + dp).clamp(lo, hi), (pose - dp).clamp(lo, hi)]), torch.cat([shape] * 3)
    ).keypoints
    xs = normalise_keypoints(kp, gmap.side)
    cloud = robot_cloud(hand, corr, cfg.cloud_points, gen) * 100.0
    with torch.no_grad():
        terms = _terms(
            gmap,
            hand,
            corr,
            robot_palm_rotation(hand, corr),
            cloud,
            (xs[:n], xs[n : 2 * n], xs[2 * n :], xs.new_zeros(0, 21, 3), kp[:n, list(corr.tip_human)]),
            cfg,
        )
    return {k: float(v) for k, v in terms.items()}


# ---------------------------------------------------------------------------------------
# checkpoints


def save_geort(gmap: GeoRTMap, path: str | Path) -> Path:
    """Write ``gmap`` to ``path`` (.pt) atomically."""
    path = Path(path)
    header = {
        "hand_name": gmap.hand_name,
        "side": gmap.side,
        "joint_names": list(gmap.joint_names),
        "hidden": gmap.net.mlp[0].out_features,
        "layers": sum(isinstance(m, nn.Linear) for m in gmap.net.mlp) - 1,
        "meta": gmap.meta,
    }
    payload = {
        "header": json.dumps(header),
        "state_dict": {k: v.detach().clone() for k, v in gmap.net.state_dict().items()},
        "lower": gmap.lower.clone(),
        "upper": gmap.upper.clone(),
    }

    def _write(tmp: Path) -> None:
        torch.save(payload, tmp)
        tmp.chmod(0o644)  # mkstemp makes it private; a checkpoint is package data

    atomic_write(path, _write)
    return path


def load_geort(path: str | Path) -> GeoRTMap:
    """Read a checkpoint written by :func:`save_geort`.

    Raises:
        DatasetError: missing, unreadable or of another format version.
    """
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        header = json.loads(payload["header"])
        if header["meta"].get("version") != CHECKPOINT_VERSION:
            raise DatasetError(
                f"{path}: GeoRT checkpoint version {header['meta'].get('version')!r}, "
                f"expected {CHECKPOINT_VERSION}"
            )
        names = tuple(header["joint_names"])
        net = GeoRTNet(len(names), int(header["hidden"]), int(header["layers"]))
        net.load_state_dict(payload["state_dict"])
        net.eval()
        return GeoRTMap(
            header["hand_name"],
            header["side"],
            names,
            net,
            payload["lower"],
            payload["upper"],
            header["meta"],
        )
    except (OSError, RuntimeError, KeyError, ValueError, TypeError, pickle.UnpicklingError) as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"cannot read GeoRT checkpoint {path}: {exc}") from exc


def shipped_checkpoints() -> list[str]:
    """Names of the hands with a checkpoint inside the package."""
    root = resources.files(_CKPT_PACKAGE).joinpath(_CKPT_DIR)
    if not root.is_dir():
        return []
    return sorted(p.name[:-3] for p in root.iterdir() if p.name.endswith(".pt"))


def shipped_checkpoint_path(hand_name: str) -> Path:
    """Path of the packaged checkpoint of ``hand_name``; unknown names list the shipped ones."""
    known = shipped_checkpoints()
    if hand_name not in known:
        raise UnknownNameError("GeoRT checkpoint", hand_name, known)
    return Path(str(resources.files(_CKPT_PACKAGE).joinpath(_CKPT_DIR, f"{hand_name}.pt")))


def load_shipped_geort(hand: HandModel) -> GeoRTMap:
    """The packaged map of ``hand`` (checked against its joints)."""
    gmap = load_geort(shipped_checkpoint_path(hand.name))
    gmap.check_hand(hand)
    return gmap
