"""Finite-difference check of an autograd gradient, shared by the energy tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch


def assert_translation_gradient(total: Callable[[torch.Tensor], torch.Tensor], t: torch.Tensor) -> None:
    """Autograd gradient of scalar ``total(t)`` w.r.t. ``t (1, 3)`` against central differences."""
    (g,) = torch.autograd.grad(total(t), t)
    eps = 1e-6
    for k in range(3):
        e = torch.zeros(1, 3, dtype=torch.float64)
        e[0, k] = eps
        fd = (total(t.detach() + e) - total(t.detach() - e)) / (2 * eps)
        assert g[0, k].item() == pytest.approx(fd.item(), rel=1e-3, abs=1e-3)
