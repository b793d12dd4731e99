"""Posture prior: a Gaussian over the ``HumanHand`` joint angles of real hand frames.

The prior is fit to the joint angles that :func:`~synmandex.human.fitting.fit_keypoints`
recovers from real 21-keypoint frames (the 621 development frames of
``$SYNMANDEX_ASSETS/human/human_joint_right.npy``), so "human-like finger posture" has a
measurable meaning: a pose ``q`` (D = 24) is inside the prior's ``level`` region when its
squared Mahalanobis distance ``(q - mu)^T Sigma^-1 (q - mu)`` is at most the ``level`` quantile
of the chi-square distribution with D degrees of freedom (the region that holds ``level`` of
the Gaussian's mass).

Steps of :func:`fit_posture_prior`: mean and covariance of the poses (population, ``1 / N``),
plus ``floor_deg^2`` on the diagonal (a frame set of free hand motion leaves some DoFs almost
still, e.g. a joint that sits at its limit; without a floor every synthesised pose would be
infinitely far away along them).

The shipped statistic (``human/data/posture_prior.json``: mean, covariance, frame count, fit
settings; no frames) is written by ``tools/fit_posture_prior.py`` from the assets path;
:func:`default_posture_prior` loads it, and when it is missing falls back to
:func:`limits_posture_prior` (mean at mid-range, std a quarter of the range: the anatomical
limits only, not data) and says so in ``PosturePrior.source``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from synmandex._io import atomic_write
from synmandex.errors import DatasetError, ShapeError
from synmandex.human import anthropometry as anth

__all__ = [
    "PosturePrior",
    "default_posture_prior",
    "fit_posture_prior",
    "limits_posture_prior",
    "posture_prior_from_keypoints",
]

#: Where :func:`default_posture_prior` looks for the shipped statistic.
DEFAULT_PATH = Path(__file__).parent / "data" / "posture_prior.json"
FORMAT_VERSION = 1


def chi2_quantile(level: float, dof: int) -> float:
    """The ``level`` quantile of the chi-square distribution with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(level, dof))


@dataclasses.dataclass(frozen=True)
class PosturePrior:
    """A Gaussian over joint angles (radians, ``dof_names`` order).

    Attributes:
        mean: (D,) mean pose.
        cov: (D, D) covariance (diagonal floor included).
        dof_names: column names (``anthropometry.DOF_NAMES``).
        n_frames: frames it was fit to (0 for the limits fallback).
        source: where it came from (file, frames, or the limits fallback note).
    """

    mean: np.ndarray
    cov: np.ndarray
    dof_names: tuple[str, ...]
    n_frames: int
    source: str

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    def _check(self, q: torch.Tensor) -> None:
        if q.ndim != 2 or q.shape[1] != self.dim:
            raise ShapeError(f"poses: expected shape (B, {self.dim}), got {tuple(q.shape)}")

    def mahalanobis2(self, q: torch.Tensor) -> torch.Tensor:
        """(B, D) poses -> (B,) squared Mahalanobis distances to the mean."""
        self._check(q)
        mu = torch.as_tensor(self.mean, dtype=q.dtype, device=q.device)
        prec = torch.as_tensor(np.linalg.inv(self.cov), dtype=q.dtype, device=q.device)
        d = q - mu  # (B, D)
        return torch.einsum("bi,ij,bj->b", d, prec, d)

    def log_density(self, q: torch.Tensor) -> torch.Tensor:
        """(B, D) poses -> (B,) Gaussian log density (radians^-D)."""
        _, logdet = np.linalg.slogdet(self.cov)
        const = -0.5 * (self.dim * math.log(2 * math.pi) + float(logdet))
        return const - 0.5 * self.mahalanobis2(q)

    def threshold(self, level: float = 0.95) -> float:
        """Squared Mahalanobis radius of the ``level`` region."""
        return chi2_quantile(level, self.dim)

    def inside(self, q: torch.Tensor, level: float = 0.95) -> torch.Tensor:
        """(B, D) poses -> (B,) bool, inside the ``level`` region."""
        return self.mahalanobis2(q) <= self.threshold(level)

    def project(self, q: torch.Tensor, level: float = 0.95) -> torch.Tensor:
        """(B, D) poses moved onto the ``level`` region's boundary along the ray to the mean
        (poses inside are returned unchanged)."""
        d2 = self.mahalanobis2(q)
        s = torch.sqrt(self.threshold(level) / d2.clamp_min(1e-12)).clamp(max=1.0)  # (B,)
        mu = torch.as_tensor(self.mean, dtype=q.dtype, device=q.device)
        return mu + s[:, None] * (q - mu)

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": FORMAT_VERSION,
            "dof_names": list(self.dof_names),
            "n_frames": self.n_frames,
            "source": self.source,
            "mean": self.mean.tolist(),
            "cov": self.cov.tolist(),
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        text = json.dumps(self.to_dict(), indent=1) + "\n"
        atomic_write(path, lambda p: Path(p).write_text(text))
        return path

    @classmethod
    def load(cls, path: str | Path) -> PosturePrior:
        try:
            d = json.loads(Path(path).read_text())
            if d.get("version") != FORMAT_VERSION:
                raise DatasetError(
                    f"{path}: posture prior version {d.get('version')!r}, expected {FORMAT_VERSION}"
                )
            prior = cls(
                np.asarray(d["mean"], dtype=np.float64),
                np.asarray(d["cov"], dtype=np.float64),
                tuple(d["dof_names"]),
                int(d["n_frames"]),
                str(d["source"]),
            )
        except (OSError, ValueError, KeyError) as exc:
            if isinstance(exc, DatasetError):
                raise
            raise DatasetError(f"cannot read posture prior {path}: {exc}") from exc
        if prior.dof_names != anth.DOF_NAMES or prior.cov.shape != (prior.dim, prior.dim):
            raise DatasetError(f"{path}: posture prior columns do not match HumanHand's DoFs")
        return prior


def fit_posture_prior(poses: np.ndarray, floor_deg: float = 3.0, source: str = "poses") -> PosturePrior:
    """Gaussian fit: mean and population covariance of (N, D) poses plus ``floor_deg^2`` (in
    radians^2) on the diagonal."""
    q = np.asarray(poses, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(anth.DOF_NAMES) or q.shape[0] < 2:
        raise ShapeError(f"poses: expected shape (N >= 2, {len(anth.DOF_NAMES)}), got {q.shape}")
    mean = q.mean(0)
    d = q - mean
    cov = d.T @ d / q.shape[0] + math.radians(floor_deg) ** 2 * np.eye(q.shape[1])
    return PosturePrior(mean, cov, anth.DOF_NAMES, int(q.shape[0]), source)


def limits_posture_prior() -> PosturePrior:
    """Fallback without data: mean at the middle of each joint range, std a quarter of it."""
    lo = np.array([d.lower for d in anth.DOFS])
    up = np.array([d.upper for d in anth.DOFS])
    cov = np.diag(((up - lo) / 4.0) ** 2)
    note = "anatomical limits only (no real frames found): mean mid-range, std = range / 4"
    return PosturePrior((lo + up) / 2.0, cov, anth.DOF_NAMES, 0, note)


def posture_prior_from_keypoints(
    keypoints: np.ndarray, floor_deg: float = 3.0, seed: int = 0, source: str = "keypoints"
) -> PosturePrior:
    """Fit ``HumanHand("right")`` to (N, 21, 3) MediaPipe frames, then the Gaussian to the poses."""
    from synmandex.human.fitting import FitConfig, fit_keypoints
    from synmandex.human.hand_model import HumanHand

    kp = torch.as_tensor(np.asarray(keypoints), dtype=torch.float32)
    fit = fit_keypoints(HumanHand("right"), kp, FitConfig(seed=seed))
    return fit_posture_prior(fit.pose.detach().double().numpy(), floor_deg, source)


def default_posture_prior(path: str | Path | None = None) -> PosturePrior:
    """The shipped posture prior (``tools/fit_posture_prior.py``), else the limits fallback."""
    p = Path(path) if path is not None else DEFAULT_PATH
    if p.is_file():
        return PosturePrior.load(p)
    return limits_posture_prior()
