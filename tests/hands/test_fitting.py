"""Capsule fitting (``synmandex.hands.fitting``) on meshes with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from synmandex.errors import ConfigError
from synmandex.hands.fitting import (
    FitConfig,
    _add_capsule,
    build_mesh_sdf,
    fit_link_capsules,
    mesh_signed_distance,
    mesh_surface_samples,
)


def test_capsule_mesh_is_fitted_by_one_capsule() -> None:
    """A capsule mesh (8 mm radius, 30 mm axis) comes back as itself."""
    mesh = trimesh.creation.capsule(height=0.03, radius=0.008, count=[24, 24])
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    cfg = FitConfig(max_capsules=3, iterations=60, surface_samples=800)
    caps, stats = fit_link_capsules("c", v, f, cfg)
    assert len(caps) == 1
    assert stats.coverage_frac_within_2mm >= 0.99
    # the loss tolerates protrusion up to protrusion_margin_mm (1.6 mm) before penalising it
    assert stats.protrusion_p95_mm <= cfg.protrusion_margin_mm
    (c,) = caps
    assert abs(c.radius - 0.008) < 1.5e-3
    length = float(np.linalg.norm(np.subtract(c.b, c.a)))
    assert abs(length - 0.03) < 2e-3


@pytest.mark.slow
def test_box_needs_and_gets_more_capsules() -> None:
    """A flat box (50 x 14 x 40 mm) is not one capsule; growing the fit meets the targets."""
    mesh = trimesh.creation.box(extents=(0.05, 0.014, 0.04))
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    cfg = FitConfig(max_capsules=10, iterations=100, surface_samples=1000)
    caps, stats = fit_link_capsules("box", v, f, cfg)
    assert len(caps) > 1
    assert stats.coverage_frac_within_2mm >= 0.95
    assert stats.protrusion_p95_mm <= 3.0
    # independent check of coverage: exact distances of fresh surface points to the capsules
    pts = mesh_surface_samples(v, f, 2000, np.random.default_rng(5))
    a = np.array([c.a for c in caps])
    b = np.array([c.b for c in caps])
    r = np.array([c.radius for c in caps])
    ab = b - a
    t = np.clip(((pts[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0, 1)
    d = np.linalg.norm(pts[:, None] - a - t[..., None] * ab, axis=-1) - r
    assert (d.min(1) <= 2e-3).mean() >= 0.94


def test_added_capsule_sits_inside_the_mesh_over_the_worst_points() -> None:
    mesh = trimesh.creation.box(extents=(0.05, 0.014, 0.04))
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    sdf = build_mesh_sdf(v, f, 1.5e-3)
    pts = mesh_surface_samples(v, f, 1500, np.random.default_rng(0))
    one = np.array([[-0.02, 0.0, 0.0, -0.01, 0.0, 0.0, 0.006]])  # covers the -x end only
    grown = _add_capsule(one, pts, sdf, torch.as_tensor(sdf.values), 0.01)
    assert grown.shape == (2, 7)
    np.testing.assert_array_equal(grown[0], one[0])
    new = grown[1]
    centre = (new[0:3] + new[3:6]) / 2
    assert mesh_signed_distance(centre[None], v, f)[0] < -new[6] + 1e-3  # inside, by its radius
    assert centre[0] > 0.0  # over the uncovered +x half


@pytest.mark.parametrize(
    "kw",
    [
        {"min_capsules": 0},
        {"max_capsules": 40},
        {"min_capsules": 5, "max_capsules": 4},
        {"learning_rate": -1.0},
    ],
)
def test_bad_fit_config_raises(kw: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        FitConfig(**kw)  # type: ignore[arg-type]


def test_capsule_count_errors_name_the_field_given() -> None:
    """Issue 22, item 9: ``--max-capsules 0`` was reported as a bad min_capsules."""
    with pytest.raises(
        ConfigError, match=r"^max_capsules must be an integer in \[1, 32\], got max_capsules=0$"
    ):
        FitConfig(max_capsules=0)
    with pytest.raises(ConfigError, match=r"min_capsules must .*max_capsules=3\], got min_capsules=4"):
        FitConfig(min_capsules=4, max_capsules=3)
