"""DDPM with epsilon prediction: schedule, loss and samplers (Ho et al. 2020; Song et al. 2021).

The forward process is ``h_t = sqrt(abar_t) h_0 + sqrt(1 - abar_t) eps`` with
``abar_t = prod_{s<=t} (1 - beta_s)``; the network ``eps_theta(h_t, t, cond)`` predicts the
noise and is trained with ``|eps - eps_theta|^2`` (paper eq. app_ddpm_loss). Sampling runs
the reverse chain ``p(h_{t-1} | h_t) = N(mu_theta, sigma_t^2 I)`` (eq. app_ddpm_step) with the
posterior variance ``sigma_t^2 = beta_t (1 - abar_{t-1}) / (1 - abar_t)``, or the deterministic
DDIM update on a subsequence of steps (``eta = 0``), which is much faster.

Timesteps are integers in ``[0, T)``; index ``t`` uses ``beta[t]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import torch

from synmandex.config import Config, require_positive
from synmandex.errors import ConfigError, ShapeError

#: An epsilon predictor: ``(h_t (B, D), t (B,) int64) -> eps (B, D)``; conditioning is closed over.
EpsFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclasses.dataclass(frozen=True)
class ScheduleConfig(Config):
    """Noise schedule settings.

    Attributes:
        num_steps: ``T``, the number of diffusion steps used in training.
        kind: ``"cosine"`` (Nichol & Dhariwal 2021) or ``"linear"`` (Ho et al. 2020).
        beta_start: first beta of the linear schedule (for T = 1000; scaled by 1000 / T).
        beta_end: last beta of the linear schedule (for T = 1000; scaled by 1000 / T).
    """

    num_steps: int = 1000
    kind: Literal["cosine", "linear"] = "cosine"
    beta_start: float = 1e-4
    beta_end: float = 0.02

    def __post_init__(self) -> None:
        if self.num_steps < 2:
            raise ConfigError(f"num_steps must be >= 2, got num_steps={self.num_steps}")
        require_positive("beta_start", self.beta_start)
        require_positive("beta_end", self.beta_end)
        if not self.beta_start < self.beta_end < 1:
            raise ConfigError(f"need 0 < beta_start < beta_end < 1, got {self.beta_start=}, {self.beta_end=}")


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Precomputed schedule buffers, each (T,)."""

    betas: torch.Tensor
    alphas: torch.Tensor
    alphas_cumprod: torch.Tensor

    @property
    def num_steps(self) -> int:
        """``T``."""
        return int(self.betas.shape[0])

    def to(self, device: torch.device | str) -> Schedule:
        """The same schedule on ``device``."""
        return Schedule(self.betas.to(device), self.alphas.to(device), self.alphas_cumprod.to(device))


def make_schedule(cfg: ScheduleConfig, dtype: torch.dtype = torch.float32) -> Schedule:
    """Build the beta schedule (computed in float64, returned in ``dtype``)."""
    T = cfg.num_steps
    if cfg.kind == "linear":
        # Scaled to T so that any T ends near pure noise (Nichol & Dhariwal 2021, eq. 17 note).
        scale = 1000.0 / T
        b0, b1 = cfg.beta_start * scale, min(cfg.beta_end * scale, 0.999)
        betas = torch.linspace(b0, b1, T, dtype=torch.float64)
    else:
        s = 0.008
        steps = torch.arange(T + 1, dtype=torch.float64) / T
        f = torch.cos((steps + s) / (1 + s) * math.pi / 2) ** 2
        abar = f / f[0]
        betas = (1 - abar[1:] / abar[:-1]).clamp(max=0.999)
    alphas = 1 - betas
    return Schedule(betas.to(dtype), alphas.to(dtype), torch.cumprod(alphas, 0).to(dtype))


def q_sample(sched: Schedule, h0: torch.Tensor, t: torch.Tensor, eps: torch.Tensor) -> torch.Tensor:
    """Forward process sample ``h_t = sqrt(abar_t) h0 + sqrt(1 - abar_t) eps``.

    Args:
        sched: schedule on the device of ``h0``.
        h0: (B, D) clean samples.
        t: (B,) int64 timesteps.
        eps: (B, D) standard normal noise.

    Returns:
        (B, D).
    """
    if h0.ndim != 2 or eps.shape != h0.shape or t.shape != h0.shape[:1]:
        got = f"{tuple(h0.shape)}, {tuple(eps.shape)}, {tuple(t.shape)}"
        raise ShapeError(f"expected h0 (B, D), eps (B, D), t (B,), got {got}")
    ab = sched.alphas_cumprod[t].unsqueeze(-1)  # (B, 1)
    out: torch.Tensor = ab.sqrt() * h0 + (1 - ab).sqrt() * eps
    return out


def diffusion_loss(
    sched: Schedule,
    eps_fn: EpsFn,
    h0: torch.Tensor,
    generator: torch.Generator | None = None,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Monte-Carlo estimate of eq. app_ddpm_loss: ``E_{t, eps} |eps - eps_theta(h_t, t)|^2``.

    Args:
        sched: schedule.
        eps_fn: the noise predictor (conditioning closed over).
        h0: (B, D) normalised clean samples.
        generator: RNG for ``t`` and ``eps``.
        mask: optional (B, D) 0/1 weights: the columns a row uses (e.g. one hand of a
            two-hand layout). Unused columns are zeroed in ``h_t`` and left out of the loss.

    Returns:
        () the mean squared error over the (used) entries.
    """
    B = h0.shape[0]
    t = torch.randint(0, sched.num_steps, (B,), generator=generator, device=h0.device)
    eps = torch.randn(h0.shape, generator=generator, device=h0.device, dtype=h0.dtype)
    h_t = q_sample(sched, h0, t, eps)
    if mask is None:
        return ((eps_fn(h_t, t) - eps) ** 2).mean()
    if mask.shape != h0.shape:
        raise ShapeError(f"mask must have shape {tuple(h0.shape)}, got {tuple(mask.shape)}")
    err = (eps_fn(h_t * mask, t) - eps) ** 2 * mask
    return err.sum() / mask.sum().clamp(min=1.0)


def ddpm_sample(
    sched: Schedule,
    eps_fn: EpsFn,
    shape: tuple[int, int],
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    clip: float | None = None,
) -> torch.Tensor:
    """Ancestral DDPM sampling over all ``T`` steps (eq. app_ddpm_step).

    ``mu = (h_t - beta_t / sqrt(1 - abar_t) eps) / sqrt(alpha_t)``, ``sigma_t^2`` the posterior
    variance; no noise is added at the last step.

    Args:
        sched: schedule on ``device``.
        eps_fn: noise predictor.
        shape: (B, D).
        generator: RNG (on ``device``).
        device: device of the samples.
        clip: optional bound on the predicted ``h_0`` (in normalised units) for stability.

    Returns:
        (B, D) samples.
    """
    h = torch.randn(shape, generator=generator, device=device, dtype=sched.betas.dtype)
    for i in reversed(range(sched.num_steps)):
        t = torch.full((shape[0],), i, dtype=torch.long, device=device)
        eps = eps_fn(h, t)
        ab, a, b = sched.alphas_cumprod[i], sched.alphas[i], sched.betas[i]
        ab_prev = sched.alphas_cumprod[i - 1] if i > 0 else torch.ones_like(ab)
        if clip is not None:
            h0 = ((h - (1 - ab).sqrt() * eps) / ab.sqrt()).clamp(-clip, clip)
            # Posterior mean from (h0, h_t): the same as the eps form when not clipped.
            mean = (ab_prev.sqrt() * b / (1 - ab)) * h0 + (a.sqrt() * (1 - ab_prev) / (1 - ab)) * h
        else:
            mean = (h - b / (1 - ab).sqrt() * eps) / a.sqrt()
        if i > 0:
            var = b * (1 - ab_prev) / (1 - ab)
            noise = torch.randn(shape, generator=generator, device=device, dtype=h.dtype)
            h = mean + var.sqrt() * noise
        else:
            h = mean
    return h


def ddim_sample(
    sched: Schedule,
    eps_fn: EpsFn,
    shape: tuple[int, int],
    num_steps: int = 50,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    eta: float = 0.0,
    clip: float | None = None,
) -> torch.Tensor:
    """DDIM sampling on an evenly spaced subsequence of ``num_steps`` timesteps.

    ``h_{s} = sqrt(abar_s) h0_hat + sqrt(1 - abar_s - sigma^2) eps + sigma z`` with
    ``sigma = eta sqrt((1 - abar_s)/(1 - abar_t)) sqrt(1 - abar_t/abar_s)``; ``eta = 0`` is
    deterministic given the initial noise.

    Args:
        sched: schedule on ``device``.
        eps_fn: noise predictor.
        shape: (B, D).
        num_steps: number of denoising steps (<= T).
        generator: RNG for the initial noise (and for ``eta > 0``).
        device: device.
        eta: 0 for deterministic DDIM, 1 for DDPM-like stochasticity.
        clip: optional bound on the predicted ``h_0``.

    Returns:
        (B, D) samples.
    """
    T = sched.num_steps
    if not 1 <= num_steps <= T:
        raise ConfigError(f"num_steps must lie in [1, {T}], got num_steps={num_steps}")
    ts = torch.linspace(T - 1, 0, num_steps, dtype=torch.float64).round().long().tolist()
    h = torch.randn(shape, generator=generator, device=device, dtype=sched.betas.dtype)
    for k, i in enumerate(ts):
        t = torch.full((shape[0],), i, dtype=torch.long, device=device)
        eps = eps_fn(h, t)
        ab = sched.alphas_cumprod[i]
        h0 = (h - (1 - ab).sqrt() * eps) / ab.sqrt()
        if clip is not None:
            h0 = h0.clamp(-clip, clip)
            eps = (h - ab.sqrt() * h0) / (1 - ab).sqrt()
        if k == len(ts) - 1:
            h = h0
            break
        ab_s = sched.alphas_cumprod[ts[k + 1]]
        sigma = eta * ((1 - ab_s) / (1 - ab)).sqrt() * (1 - ab / ab_s).sqrt()
        h = ab_s.sqrt() * h0 + (1 - ab_s - sigma**2).clamp(min=0).sqrt() * eps
        if eta > 0:
            h = h + sigma * torch.randn(shape, generator=generator, device=device, dtype=h.dtype)
    return h
