"""``HandConfig``: the build settings of a :class:`~synmandex.hands.model.HandModel`."""

from __future__ import annotations

import dataclasses
from typing import Literal

from synmandex.config import Config
from synmandex.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class HandConfig(Config):
    """Build settings of a :class:`~synmandex.hands.model.HandModel`.

    ``num_surface_points`` points are spread over the capsules (placed with ``seed``).
    Self-collision checks keep only capsule pairs that come within ``pair_margin`` (m) of
    each other in at least one of ``pair_samples`` random in-limit configurations (plus the
    open pose), each pair's closest sample then refined by projected gradient descent on its
    own distance (only pairs between one and three margins apart at their closest sample: the
    rest are decided by the samples); ``pair_samples = 0`` keeps every pair of non-adjacent
    links.
    ``kernels = "auto"`` runs the FK, surface points, contact candidates and the
    self-collision query on CPU tensors through the fused numba kernels of
    :mod:`synmandex.hands.fused` (forward and backward; same values as the torch path up to
    float rounding), other devices through torch; ``"torch"`` always uses the eager torch
    kernels.
    """

    num_surface_points: int = 1024
    seed: int = 0
    pair_samples: int = 2048
    pair_margin: float = 0.01
    kernels: Literal["auto", "torch"] = "auto"

    def __post_init__(self) -> None:
        if self.kernels not in ("auto", "torch"):
            raise ConfigError(f"kernels must be 'auto' or 'torch', got kernels={self.kernels!r}")
        if not (isinstance(self.pair_samples, int) and self.pair_samples >= 0):
            raise ConfigError(f"pair_samples must be an integer >= 0, got pair_samples={self.pair_samples!r}")
        if not (isinstance(self.pair_margin, int | float) and self.pair_margin > 0):
            raise ConfigError(f"pair_margin must be a number > 0, got pair_margin={self.pair_margin!r}")
        if not (isinstance(self.num_surface_points, int) and 16 <= self.num_surface_points <= 100_000):
            raise ConfigError(
                "num_surface_points must be an integer in [16, 100000], "
                f"got num_surface_points={self.num_surface_points!r}"
            )
