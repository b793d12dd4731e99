"""Which kernels a hand's queries run: the fused numba kernels on CPU, else torch.

``HandConfig.kernels = "auto"`` sends the FK, surface points, contact candidates and the
self-collision query on float32/float64 CPU tensors through :mod:`synmandex.hands.fused`
when numba imports (:func:`runs_fused`); ``"torch"`` and every other device use the eager
torch kernels. :class:`FusedArrays` are the numpy-side buffers those kernels read, built
once per dtype from the model's :class:`~synmandex.hands.build.HandBuffers`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from synmandex.hands import fused
from synmandex.hands.build import HandBuffers, LinkSlices


class FusedArrays(NamedTuple):
    """The buffers of the fused kernels in one dtype."""

    fk: fused.FKArrays
    surf_rows: np.ndarray  # (S, 3) int64 (link, start, stop)
    cand_rows: np.ndarray
    cap_d: torch.Tensor  # (C, 3) capsule axes b - a in their link's frame


def fused_arrays(b: HandBuffers, surf_slices: LinkSlices, cand_slices: LinkSlices) -> FusedArrays:
    """The fused kernels' buffers of ``b`` (in ``b``'s dtype), as normal tensors even under
    inference mode."""
    with torch.inference_mode(False):
        return FusedArrays(
            fused.fk_arrays(b.kin, b.kp_link, b.kp_offset),
            fused.slice_rows(surf_slices),
            fused.slice_rows(cand_slices),
            (b.cap_b - b.cap_a).contiguous(),
        )


def runs_fused(kernels: str, x: torch.Tensor) -> bool:
    """Whether a query on ``x`` runs the fused numba kernels (``kernels`` is
    ``HandConfig.kernels``; CPU float32/float64 tensors, numba importable)."""
    return (
        kernels == "auto"
        and x.device.type == "cpu"
        and x.dtype in (torch.float32, torch.float64)
        and fused.available()
    )
