"""Networks of the diffusion prior: a PointNet object encoder and a residual-MLP denoiser.

Architecture (cf. the paper's figure "Diffusion model architecture"): the object point cloud
(in the object frame) is encoded by a PointNet (shared per-point MLP, max pool) into a global
feature; the timestep by sinusoidal features and an MLP. The denoiser is a stack of residual
blocks over the noisy pre-grasp vector, each modulated (FiLM: scale and shift) by the joint
object-timestep embedding; it outputs the predicted noise.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import nn

from synmandex.config import Config
from synmandex.errors import ConfigError, ShapeError


@dataclasses.dataclass(frozen=True)
class NetworkConfig(Config):
    """Sizes of the prior's networks.

    Attributes:
        point_dims: widths of the per-point MLP of the PointNet (last = object feature size).
        hidden: width of the denoiser's residual blocks.
        num_blocks: number of residual blocks.
        time_dim: size of the timestep embedding.
        point_scale: points are divided by this (metres) before encoding, so hand-sized
            objects have coordinates of order 1.
        num_labels: number of class labels (grasp types); 0 for an unconditional-type prior.
            With labels the denoiser is also conditioned on a label embedding and has a type
            head ``logits(label | object)`` over the object feature.
    """

    point_dims: tuple[int, ...] = (64, 128, 256)
    hidden: int = 512
    num_blocks: int = 4
    time_dim: int = 128
    point_scale: float = 0.1
    num_labels: int = 0

    def __post_init__(self) -> None:
        if not self.point_dims or min(self.point_dims) < 1:
            raise ConfigError(f"point_dims must be non-empty positive widths, got {self.point_dims=}")
        if self.hidden < 1 or self.num_blocks < 1 or self.time_dim < 2 or self.time_dim % 2:
            raise ConfigError(f"bad sizes: {self.hidden=}, {self.num_blocks=}, {self.time_dim=} (even, >= 2)")
        if self.point_scale <= 0:
            raise ConfigError(f"point_scale must be > 0, got {self.point_scale=}")
        if self.num_labels < 0:
            raise ConfigError(f"num_labels must be >= 0, got {self.num_labels=}")


def timestep_features(t: torch.Tensor, dim: int, max_period: float = 10_000.0) -> torch.Tensor:
    """Sinusoidal timestep features (Vaswani et al.): (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.to(torch.float32)[:, None] * freqs[None]  # (B, half)
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


class PointNetEncoder(nn.Module):
    """Shared per-point MLP then max pooling: (B, P, 3) -> (B, F)."""

    def __init__(self, dims: tuple[int, ...], point_scale: float) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        prev = 3
        for i, d in enumerate(dims):
            layers.append(nn.Linear(prev, d))
            if i < len(dims) - 1:
                layers.append(nn.LayerNorm(d))
                layers.append(nn.SiLU())
            prev = d
        self.mlp = nn.Sequential(*layers)
        self.point_scale = point_scale
        self.out_dim = dims[-1]

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Encode point clouds; invariant to the order of the points."""
        if points.ndim != 3 or points.shape[-1] != 3:
            raise ShapeError(f"points must have shape (B, P, 3), got {tuple(points.shape)}")
        feat = self.mlp(points / self.point_scale)  # (B, P, F)
        out: torch.Tensor = feat.max(dim=1).values  # (B, F)
        return out


class _FiLMBlock(nn.Module):
    def __init__(self, hidden: int, cond_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden)
        self.film = nn.Linear(cond_dim, 2 * hidden)
        self.fc1 = nn.Linear(hidden, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(cond).chunk(2, dim=-1)  # (B, H) each
        h = self.norm(x) * (1 + scale) + shift
        h = self.fc2(torch.nn.functional.silu(self.fc1(torch.nn.functional.silu(h))))
        out: torch.Tensor = x + h
        return out


class Denoiser(nn.Module):
    """``eps_theta(h_t, t, object points[, label])``: (B, D), (B,), (B, P, 3), (B,) -> (B, D).

    With ``cfg.num_labels > 0`` the conditioning adds a label embedding and
    :meth:`type_logits` predicts the label distribution from the object feature alone.

    The object feature can be computed once per object with :meth:`encode` and passed as
    ``obj_feat`` to avoid re-encoding at every sampling step.
    """

    def __init__(self, dim: int, cfg: NetworkConfig) -> None:
        super().__init__()
        if dim < 1:
            raise ConfigError(f"dim must be >= 1, got dim={dim}")
        self.dim = dim
        self.cfg = cfg
        self.encoder = PointNetEncoder(cfg.point_dims, cfg.point_scale)
        cond_dim = cfg.hidden
        self.time_mlp = nn.Sequential(
            nn.Linear(cfg.time_dim, cond_dim), nn.SiLU(), nn.Linear(cond_dim, cond_dim)
        )
        self.obj_mlp = nn.Sequential(nn.Linear(self.encoder.out_dim, cond_dim), nn.SiLU())
        self.inp = nn.Linear(dim, cfg.hidden)
        self.blocks = nn.ModuleList([_FiLMBlock(cfg.hidden, cond_dim) for _ in range(cfg.num_blocks)])
        self.out = nn.Sequential(nn.LayerNorm(cfg.hidden), nn.Linear(cfg.hidden, dim))
        if cfg.num_labels > 0:
            self.label_emb = nn.Embedding(cfg.num_labels, cond_dim)
            self.type_head = nn.Sequential(
                nn.Linear(self.encoder.out_dim, cfg.hidden), nn.SiLU(), nn.Linear(cfg.hidden, cfg.num_labels)
            )

    def encode(self, points: torch.Tensor) -> torch.Tensor:
        """Object feature (B, F) of point clouds (B, P, 3)."""
        out: torch.Tensor = self.encoder(points)
        return out

    def type_logits(self, obj_feat: torch.Tensor) -> torch.Tensor:
        """(B, F) object features -> (B, num_labels) logits of ``p(label | object)``."""
        if self.cfg.num_labels == 0:
            raise ConfigError("this denoiser has no labels (num_labels=0)")
        out: torch.Tensor = self.type_head(obj_feat)
        return out

    def forward(
        self,
        h_t: torch.Tensor,
        t: torch.Tensor,
        points: torch.Tensor | None = None,
        obj_feat: torch.Tensor | None = None,
        label: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predict the noise in ``h_t``; give either ``points`` or a precomputed ``obj_feat``.

        ``label`` (B,) int64 is required when ``cfg.num_labels > 0`` and refused otherwise."""
        if h_t.ndim != 2 or h_t.shape[-1] != self.dim:
            raise ShapeError(f"h_t must have shape (B, {self.dim}), got {tuple(h_t.shape)}")
        if obj_feat is None:
            if points is None:
                raise ShapeError("give the object as points (B, P, 3) or obj_feat (B, F)")
            obj_feat = self.encode(points)
        cond = self.time_mlp(timestep_features(t, self.cfg.time_dim)) + self.obj_mlp(obj_feat)  # (B, C)
        if self.cfg.num_labels > 0:
            if label is None or label.shape != h_t.shape[:1]:
                got = None if label is None else tuple(label.shape)
                raise ShapeError(f"label must be ({h_t.shape[0]},) int64 for a labelled denoiser, got {got}")
            cond = cond + self.label_emb(label)
        elif label is not None:
            raise ShapeError("this denoiser has no labels (num_labels=0) but a label was given")
        x = self.inp(h_t)
        for blk in self.blocks:
            x = blk(x, cond)
        out: torch.Tensor = self.out(x)
        return out
