"""The trained prior: denoiser + schedule + data normaliser, with training and checkpoints.

The prior is agnostic of what the vector ``h`` holds; the caller names its fields
(``feature_names``, e.g. ``wrist_t.x ... rot6d.5, joint names, shape``) and the checkpoint
stores them so a sampler can check it is reading the layout it expects.

Training data (:class:`PriorData`): ``N`` pre-grasp vectors, each tagged with the index of
its object, and one surface point cloud per object in the object frame. Each step samples a
batch of vectors, a fresh random subset of the points of each object in the batch (encoded
once per object and step), and minimises the diffusion loss (eq. app_ddpm_loss) with AdamW.

Optionally every vector carries a class **label** (a grasp type) and each label a column
**mask** (the columns it uses, e.g. one hand of a two-hand layout). The denoiser is then
conditioned on the label, unused columns are zeroed and left out of the loss, and a type
head learns ``p(label | object)`` by cross-entropy, so sampling can draw the label first:
``p(h, label | M) = p(label | M) p(h | label, M)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from synmandex._io import atomic_write_bytes
from synmandex.config import Config, require_positive
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError, ShapeError
from synmandex.human.prior.ddpm import Schedule, ScheduleConfig, ddim_sample, diffusion_loss, make_schedule
from synmandex.human.prior.network import Denoiser, NetworkConfig

#: Checkpoint format version; bump when the layout changes.
CHECKPOINT_VERSION = 2


@dataclasses.dataclass(frozen=True)
class TrainConfig(Config):
    """Training settings of the prior.

    Attributes:
        steps: optimiser steps.
        batch_size: pre-grasps per step.
        lr: Adam learning rate (cosine-decayed to 10% over ``steps``).
        weight_decay: AdamW weight decay.
        num_points: object points sampled per pre-grasp per step.
        seed: seed of every random choice in training.
        grad_clip: gradient-norm clip.
        type_loss_weight: weight of the type head's cross-entropy (labelled data only).
    """

    steps: int = 20_000
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    num_points: int = 512
    seed: int = 0
    grad_clip: float = 1.0
    type_loss_weight: float = 0.1

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1 or self.num_points < 1:
            raise ConfigError(
                f"need steps, batch_size, num_points >= 1, got {self.steps=}, {self.batch_size=}"
            )
        require_positive("lr", self.lr)
        require_positive("grad_clip", self.grad_clip)
        if self.type_loss_weight < 0:
            raise ConfigError(f"type_loss_weight must be >= 0, got {self.type_loss_weight=}")


@dataclasses.dataclass(frozen=True)
class PriorConfig(Config):
    """Everything that defines a prior model (stored in its checkpoint)."""

    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)
    schedule: ScheduleConfig = dataclasses.field(default_factory=ScheduleConfig)
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)


@dataclasses.dataclass(frozen=True)
class PriorData:
    """Training data of the prior.

    Attributes:
        features: (N, D) float pre-grasp vectors (unnormalised).
        object_index: (N,) int index into ``object_points``.
        object_points: (O, P, 3) surface points of each object, object frame, metres.
        feature_names: D names of the feature columns.
        object_names: O object names.
        labels: optional (N,) int class label of each vector, into ``label_names``.
        label_names: L label names (empty without labels).
        label_masks: (L, D) bool, the columns each label uses (None: all of them).
    """

    features: np.ndarray
    object_index: np.ndarray
    object_points: np.ndarray
    feature_names: tuple[str, ...]
    object_names: tuple[str, ...]
    labels: np.ndarray | None = None
    label_names: tuple[str, ...] = ()
    label_masks: np.ndarray | None = None

    def __post_init__(self) -> None:
        f, oi, op = self.features, self.object_index, self.object_points
        if f.ndim != 2 or len(self.feature_names) != f.shape[1]:
            raise ShapeError(
                f"features must be (N, D) with D names, got {f.shape} and {len(self.feature_names)}"
            )
        if oi.shape != (f.shape[0],):
            raise ShapeError(f"object_index must be ({f.shape[0]},), got {oi.shape}")
        if op.ndim != 3 or op.shape[-1] != 3 or op.shape[0] != len(self.object_names):
            raise ShapeError(f"object_points must be (O, P, 3) with O names, got {op.shape}")
        if f.shape[0] == 0:
            raise DatasetError("prior training data is empty")
        if not np.isfinite(f).all() or not np.isfinite(op).all():
            raise DatasetError("prior training data holds NaN or infinite values")
        if oi.min() < 0 or oi.max() >= op.shape[0]:
            raise DatasetError(f"object_index out of range [0, {op.shape[0]})")
        if self.labels is None:
            if self.label_names or self.label_masks is not None:
                raise ShapeError("label_names and label_masks need labels")
            return
        L = len(self.label_names)
        if self.labels.shape != (f.shape[0],) or L == 0:
            raise ShapeError(f"labels must be ({f.shape[0]},) with >= 1 label name, got {self.labels.shape}")
        if self.labels.min() < 0 or self.labels.max() >= L:
            raise DatasetError(f"labels out of range [0, {L})")
        if self.label_masks is not None and self.label_masks.shape != (L, f.shape[1]):
            raise ShapeError(f"label_masks must be ({L}, {f.shape[1]}), got {self.label_masks.shape}")

    def masks(self) -> np.ndarray:
        """(L, D) bool column masks of the labels (all True without explicit masks; L = 1 unlabelled)."""
        L = max(1, len(self.label_names))
        if self.label_masks is None:
            return np.ones((L, self.features.shape[1]), dtype=bool)
        return np.asarray(self.label_masks, dtype=bool)

    def content_hash(self) -> str:
        """sha256 (16 hex digits) of the arrays and names: identifies the training data."""
        h = hashlib.sha256()
        arrays = [self.features, self.object_index, self.object_points]
        if self.labels is not None:
            arrays += [self.labels, self.masks()]
        for arr in arrays:
            a = np.ascontiguousarray(arr)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
        h.update("\n".join(self.feature_names + self.object_names + self.label_names).encode())
        return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class TrainReport:
    """What a training run did."""

    steps: int
    final_loss: float
    seconds: float
    data_hash: str


class PriorSamples(NamedTuple):
    """Samples of :meth:`PriorModel.sample`.

    Attributes:
        h: (n, D) unnormalised vectors; columns a sample's label does not use hold the mean.
        label: (n,) int64 label index (all zeros for an unlabelled prior).
    """

    h: torch.Tensor
    label: torch.Tensor


class DataHashWarning(UserWarning):
    """A checkpoint was trained on other data than the caller expects."""


class PriorModel:
    """A denoiser with its schedule and normaliser; samples unnormalised pre-grasp vectors."""

    def __init__(
        self,
        config: PriorConfig,
        feature_names: tuple[str, ...],
        mean: torch.Tensor,
        std: torch.Tensor,
        denoiser: Denoiser | None = None,
        data_hash: str = "",
        label_names: tuple[str, ...] = (),
        label_masks: torch.Tensor | None = None,
    ) -> None:
        dim = len(feature_names)
        if mean.shape != (dim,) or std.shape != (dim,):
            raise ShapeError(f"mean/std must be ({dim},), got {tuple(mean.shape)}, {tuple(std.shape)}")
        if len(label_names) != config.network.num_labels:
            raise ConfigError(
                f"{len(label_names)} label names for a network with num_labels={config.network.num_labels}"
            )
        L = max(1, len(label_names))
        masks = label_masks if label_masks is not None else torch.ones(L, dim, dtype=torch.bool)
        if masks.shape != (L, dim):
            raise ShapeError(f"label_masks must be ({L}, {dim}), got {tuple(masks.shape)}")
        self.config = config
        self.feature_names = feature_names
        self.label_names = label_names
        self.label_masks = masks.bool()
        self.mean = mean.float()
        self.std = std.float()
        self.denoiser = denoiser if denoiser is not None else Denoiser(dim, config.network)
        self.schedule: Schedule = make_schedule(config.schedule)
        self.data_hash = data_hash

    @property
    def dim(self) -> int:
        """``D``."""
        return len(self.feature_names)

    def to(self, device: torch.device | str) -> PriorModel:
        """Move to ``device`` in place; returns self."""
        self.denoiser.to(device)
        self.mean, self.std = self.mean.to(device), self.std.to(device)
        self.label_masks = self.label_masks.to(device)
        self.schedule = self.schedule.to(device)
        return self

    @property
    def device(self) -> torch.device:
        """Device of the weights."""
        return next(self.denoiser.parameters()).device

    def _object_feature(self, object_points: torch.Tensor) -> torch.Tensor:
        if object_points.ndim != 2 or object_points.shape[-1] != 3:
            raise ShapeError(f"object_points must be (P, 3), got {tuple(object_points.shape)}")
        out: torch.Tensor = self.denoiser.encode(object_points.to(self.device, torch.float32)[None])
        return out  # (1, F)

    @torch.no_grad()
    def label_probs(self, object_points: torch.Tensor) -> torch.Tensor:
        """(L,) ``p(label | object)`` of the type head for (P, 3) object points."""
        if not self.label_names:
            raise ConfigError("this prior has no labels")
        self.denoiser.eval()
        return torch.softmax(self.denoiser.type_logits(self._object_feature(object_points))[0], dim=-1)

    @torch.no_grad()
    def sample(
        self,
        object_points: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
        num_steps: int = 50,
        clip: float | None = 4.0,
        labels: torch.Tensor | None = None,
        allowed: torch.Tensor | None = None,
    ) -> PriorSamples:
        """Draw ``n`` pre-grasp vectors for one object with DDIM.

        Steps: (1) labels: given, or drawn from the type head ``p(label | object)`` (restricted
        to ``allowed`` and renormalised); (2) DDIM from seeded noise, conditioned on object
        and label, with each label's unused columns zeroed; (3) unnormalise.

        Args:
            object_points: (P, 3) surface points in the object frame (metres).
            n: number of samples.
            generator: RNG on the model's device (labels, then the initial noise).
            num_steps: DDIM steps.
            clip: bound on the predicted clean sample in normalised units (std devs).
            labels: optional (n,) int64 labels (labelled priors only).
            allowed: optional (L,) bool, the labels the type head may draw.

        Returns:
            :class:`PriorSamples`.
        """
        if not isinstance(n, int) or n < 1:
            raise ShapeError(f"n must be an integer >= 1, got {n!r}")
        self.denoiser.eval()
        dev = self.device
        feat1 = self._object_feature(object_points)  # (1, F)
        feat = feat1.expand(n, -1)  # (n, F)
        L = len(self.label_names)
        if L == 0:
            if labels is not None or allowed is not None:
                raise ConfigError("this prior has no labels; do not pass labels or allowed")
            label = torch.zeros(n, dtype=torch.long, device=dev)
        elif labels is not None:
            if labels.shape != (n,) or int(labels.min()) < 0 or int(labels.max()) >= L:
                raise ShapeError(f"labels must be ({n},) in [0, {L}), got {tuple(labels.shape)}")
            label = labels.to(dev, torch.long)
        else:
            probs = torch.softmax(self.denoiser.type_logits(feat1)[0], dim=-1)  # (L,)
            if allowed is not None:
                if allowed.shape != (L,) or not bool(allowed.any()):
                    raise ShapeError(f"allowed must be ({L},) bool with at least one True")
                probs = probs * allowed.to(dev)
                if float(probs.sum()) <= 0:  # the head gives the allowed labels no mass
                    probs = allowed.to(dev, torch.float32)
            label = torch.multinomial(probs, n, replacement=True, generator=generator)  # (n,)
        mask = self.label_masks[label].to(torch.float32)  # (n, D)
        lab = label if L else None

        def eps_fn(h: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            out: torch.Tensor = self.denoiser(h * mask, t, obj_feat=feat, label=lab)
            return out

        h = ddim_sample(self.schedule, eps_fn, (n, self.dim), num_steps, generator, dev, clip=clip)
        return PriorSamples(h * mask * self.std + self.mean, label)

    def state(self) -> dict[str, Any]:
        """Everything needed to rebuild the model (for :func:`save_checkpoint`)."""
        return {
            "version": CHECKPOINT_VERSION,
            "config": self.config.to_dict(),
            "feature_names": list(self.feature_names),
            "mean": self.mean.cpu(),
            "std": self.std.cpu(),
            "data_hash": self.data_hash,
            "label_names": list(self.label_names),
            "label_masks": self.label_masks.cpu(),
            "weights": {k: v.cpu() for k, v in self.denoiser.state_dict().items()},
        }


def train_prior(
    data: PriorData,
    config: PriorConfig | None = None,
    device: torch.device | str = "cpu",
    progress: Callable[[int, float], None] | None = None,
) -> tuple[PriorModel, TrainReport]:
    """Train a prior on ``data``; deterministic for a seed on a given device.

    Steps: normalise every column by its mean and std over the rows that use it; then per
    step draw ``batch_size`` rows, encode a random ``num_points`` subset of the points of each
    object in the batch, and take an AdamW step on the (masked) diffusion loss plus, for
    labelled data, ``type_loss_weight`` times the type head's cross-entropy.
    ``config.network.num_labels`` is set from the data.

    Args:
        data: training data.
        config: model and training settings.
        device: torch device.
        progress: called as ``progress(step, loss)`` every 50 steps and at the end.

    Returns:
        The trained model and a report.
    """
    cfg = config or PriorConfig()
    cfg = dataclasses.replace(cfg, network=dataclasses.replace(cfg.network, num_labels=len(data.label_names)))
    tc = cfg.train
    torch.manual_seed(tc.seed)  # parameter init of the denoiser
    gen = torch.Generator(device=device).manual_seed(tc.seed)
    feats = torch.as_tensor(data.features, dtype=torch.float32, device=device)  # (N, D)
    masks = torch.as_tensor(data.masks(), device=device)  # (L, D)
    labels = torch.as_tensor(
        data.labels if data.labels is not None else np.zeros(len(feats), dtype=np.int64), device=device
    ).long()  # (N,)
    row_mask = masks[labels].to(torch.float32)  # (N, D)
    count = row_mask.sum(0).clamp(min=1.0)  # (D,)
    mean = (feats * row_mask).sum(0) / count
    var = (((feats - mean) * row_mask) ** 2).sum(0) / (count - 1).clamp(min=1.0)
    std = var.sqrt().clamp(min=1e-4) if feats.shape[0] > 1 else torch.ones_like(mean)
    x_all = (feats - mean) / std * row_mask  # (N, D)
    obj_idx = torch.as_tensor(data.object_index, dtype=torch.long, device=device)
    pts_all = torch.as_tensor(data.object_points, dtype=torch.float32, device=device)  # (O, P, 3)
    model = PriorModel(
        cfg,
        data.feature_names,
        mean,
        std,
        data_hash=data.content_hash(),
        label_names=data.label_names,
        label_masks=masks,
    ).to(device)
    net = model.denoiser
    net.train()
    opt = torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    sched_lr = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=tc.steps, eta_min=0.1 * tc.lr)
    n, p_total = x_all.shape[0], pts_all.shape[1]
    n_pts = min(tc.num_points, p_total)
    labelled = bool(data.label_names)
    t0 = time.perf_counter()
    loss_val = float("nan")
    ema = None
    for step in range(1, tc.steps + 1):
        idx = torch.randint(0, n, (min(tc.batch_size, n),), generator=gen, device=device)
        h0, m, lab = x_all[idx], row_mask[idx], labels[idx]  # (B, D), (B, D), (B,)
        objs, inv = torch.unique(obj_idx[idx], return_inverse=True)  # (U,), (B,)
        cols = torch.rand(objs.shape[0], p_total, generator=gen, device=device).argsort(dim=1)[:, :n_pts]
        pts = torch.gather(pts_all[objs], 1, cols[..., None].expand(-1, -1, 3))  # (U, n_pts, 3)
        feat_u = net.encode(pts)  # (U, F)
        feat = feat_u[inv]  # (B, F)
        lab_in = lab if labelled else None

        def eps_fn(
            h: torch.Tensor, t: torch.Tensor, feat: torch.Tensor = feat, lab_in: torch.Tensor | None = lab_in
        ) -> torch.Tensor:
            out: torch.Tensor = net(h, t, obj_feat=feat, label=lab_in)
            return out

        loss = diffusion_loss(model.schedule, eps_fn, h0, gen, mask=m)
        if labelled and tc.type_loss_weight > 0:
            loss = loss + tc.type_loss_weight * torch.nn.functional.cross_entropy(net.type_logits(feat), lab)
        opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        torch.nn.utils.clip_grad_norm_(net.parameters(), tc.grad_clip)
        opt.step()
        sched_lr.step()
        loss_val = float(loss.detach())
        ema = loss_val if ema is None else 0.98 * ema + 0.02 * loss_val
        if progress is not None and (step % 50 == 0 or step == tc.steps):
            progress(step, ema)
    net.eval()
    report = TrainReport(
        tc.steps, float(ema if ema is not None else loss_val), time.perf_counter() - t0, model.data_hash
    )
    return model, report


def save_checkpoint(model: PriorModel, path: str | Path) -> None:
    """Write the model atomically (temporary file, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(model.state(), buf)
    atomic_write_bytes(p, buf.getvalue())


def load_checkpoint(
    path: str | Path,
    device: torch.device | str = "cpu",
    expected_data_hash: str | None = None,
    strict: bool = False,
) -> PriorModel:
    """Load a model written by :func:`save_checkpoint`.

    Args:
        path: the checkpoint file.
        device: where to put the model.
        expected_data_hash: the :meth:`PriorData.content_hash` the caller expects the model to
            be trained on; a different one warns (:class:`DataHashWarning`) or, with
            ``strict``, raises :class:`DatasetError`.
        strict: raise instead of warning on a data-hash mismatch.

    Raises:
        AssetNotFoundError: the file does not exist.
        DatasetError: the file is not a synmandex prior checkpoint or has another version, or
            (``strict``) its data hash differs from ``expected_data_hash``.
    """
    p = Path(path)
    if not p.is_file():
        raise AssetNotFoundError(f"prior checkpoint not found: {p}")
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise DatasetError(f"{p} is not a readable prior checkpoint: {exc}") from exc
    if not isinstance(state, dict) or state.get("version") != CHECKPOINT_VERSION:
        got = state.get("version") if isinstance(state, dict) else type(state).__name__
        raise DatasetError(f"{p}: expected a prior checkpoint of version {CHECKPOINT_VERSION}, got {got!r}")
    try:
        cfg = PriorConfig.from_dict(state["config"])
        names = tuple(state["feature_names"])
        model = PriorModel(
            cfg,
            names,
            state["mean"],
            state["std"],
            data_hash=str(state["data_hash"]),
            label_names=tuple(state["label_names"]),
            label_masks=state["label_masks"],
        )
        model.denoiser.load_state_dict(state["weights"])
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        raise DatasetError(f"{p}: a damaged prior checkpoint: {exc}") from exc
    model.denoiser.eval()
    if expected_data_hash is not None and model.data_hash != expected_data_hash:
        msg = (
            f"{p} was trained on data with hash {model.data_hash}, expected {expected_data_hash} "
            "(retrain with 'synmandex prior train' or point at the data it was trained on)"
        )
        if strict:
            raise DatasetError(msg)
        warnings.warn(msg, DataHashWarning, stacklevel=2)
    return model.to(device)
