"""Posture prior: Gaussian density against scipy, the chi-square region, projection, the fit,
the shipped statistic against a fresh fit of the real frames (skipped without the assets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.stats import chi2, multivariate_normal

from synmandex.environment import find_assets_dir
from synmandex.errors import DatasetError, ShapeError
from synmandex.human import anthropometry as anth
from synmandex.human.posture import (
    DEFAULT_PATH,
    PosturePrior,
    default_posture_prior,
    fit_posture_prior,
    limits_posture_prior,
    posture_prior_from_keypoints,
)

D = len(anth.DOF_NAMES)


def _random_prior(seed: int = 0) -> PosturePrior:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(D, D)) * 0.1
    cov = A @ A.T + 0.01 * np.eye(D)
    return PosturePrior(rng.normal(size=D) * 0.3, cov, anth.DOF_NAMES, 10, "test")


def test_density_matches_closed_form_gaussian() -> None:
    prior = _random_prior()
    q = np.random.default_rng(1).normal(size=(50, D)) * 0.3
    ref = multivariate_normal(prior.mean, prior.cov).logpdf(q)
    got = prior.log_density(torch.as_tensor(q)).numpy()
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-8)
    d2 = prior.mahalanobis2(torch.as_tensor(q)).numpy()
    diff = q - prior.mean
    np.testing.assert_allclose(d2, np.einsum("bi,ij,bj->b", diff, np.linalg.inv(prior.cov), diff), rtol=1e-10)


def test_region_holds_its_mass_and_projection_lands_on_its_boundary() -> None:
    prior = _random_prior(2)
    assert prior.threshold(0.95) == pytest.approx(chi2.ppf(0.95, D))
    x = np.random.default_rng(3).multivariate_normal(prior.mean, prior.cov, size=20000)
    frac = float(prior.inside(torch.as_tensor(x)).double().mean())
    assert abs(frac - 0.95) < 0.01  # 20000 draws: std 0.0015
    far = torch.as_tensor(prior.mean + 3.0 * (x[:100] - prior.mean))
    proj = prior.project(far)
    d2 = prior.mahalanobis2(proj)
    outside = prior.mahalanobis2(far) > prior.threshold()
    np.testing.assert_allclose(d2[outside].numpy(), prior.threshold(), rtol=1e-9)
    assert torch.equal(proj[~outside], far[~outside])  # inside: unchanged


def test_fit_recovers_mean_and_covariance() -> None:
    true = _random_prior(4)
    x = np.random.default_rng(5).multivariate_normal(true.mean, true.cov, size=40000)
    fit = fit_posture_prior(x, floor_deg=0.0)
    np.testing.assert_allclose(fit.mean, true.mean, atol=0.01)
    np.testing.assert_allclose(fit.cov, true.cov, atol=0.01)
    floored = fit_posture_prior(x, floor_deg=3.0)
    np.testing.assert_allclose(np.diag(floored.cov - fit.cov), np.radians(3.0) ** 2)
    with pytest.raises(ShapeError):
        fit_posture_prior(x[:, :5])


def test_round_trip_and_fallback(tmp_path: Path) -> None:
    prior = _random_prior(6)
    back = PosturePrior.load(prior.save(tmp_path / "p.json"))
    np.testing.assert_array_equal(back.cov, prior.cov)
    assert back.source == "test"
    fallback = default_posture_prior(tmp_path / "missing.json")
    assert fallback.n_frames == 0
    assert "limits" in fallback.source
    np.testing.assert_allclose(fallback.mean, limits_posture_prior().mean)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(DatasetError):
        PosturePrior.load(tmp_path / "bad.json")


def _frames() -> Path:
    assets = find_assets_dir()
    path = assets / "human" / "human_joint_right.npy" if assets is not None else None
    if path is None or not path.is_file():
        pytest.skip("real human keypoints not found ($SYNMANDEX_ASSETS or ../shared/assets/human)")
    return path


@pytest.mark.slow
def test_shipped_prior_is_the_fit_of_the_real_frames_subset() -> None:
    """The shipped JSON (tools/fit_posture_prior.py) agrees with a fresh fit of 40 real frames
    in the region it defines: most of those frames lie inside its 95 % region."""
    frames = np.load(_frames())
    assert DEFAULT_PATH.is_file(), "run tools/fit_posture_prior.py"
    shipped = default_posture_prior()
    assert shipped.n_frames == frames.shape[0]
    sub = posture_prior_from_keypoints(frames[::16][:40])  # 10-20 s
    inside = shipped.inside(torch.as_tensor(sub.mean[None]))
    assert bool(inside.all())
    fit_poses = torch.as_tensor(np.random.default_rng(0).multivariate_normal(sub.mean, sub.cov, 200))
    assert float(shipped.inside(fit_poses).double().mean()) > 0.5


@pytest.mark.slow
def test_shipped_prior_reproduces() -> None:
    """tools/fit_posture_prior.py's result from the full frame set (about 1-3 min)."""
    frames = np.load(_frames())
    fresh = posture_prior_from_keypoints(frames)
    shipped = default_posture_prior()
    np.testing.assert_allclose(fresh.mean, shipped.mean, atol=1e-4)
    np.testing.assert_allclose(fresh.cov, shipped.cov, atol=1e-5)


def test_pregrasp_postures_projected_into_the_region() -> None:
    """With ``pregrasp_posture="project"`` every pre-grasp pose lies in the 95 % region (to
    rounding) and the grasp itself is the same as without the projection."""
    from synmandex.human.synthesis import SynthConfig, synthesize_grasps
    from synmandex.objects import ConvexConfig, ObjectPrepConfig, prepare

    cfg = ObjectPrepConfig(convex=ConvexConfig(method="hull"), n_surface_samples=2048, n_check_points=100)
    obj = prepare("box", cfg)
    a = synthesize_grasps(obj, 4, SynthConfig(types=("power_sphere",), seed=0))
    b = synthesize_grasps(obj, 4, SynthConfig(types=("power_sphere",), seed=0, pregrasp_posture="off"))
    prior = default_posture_prior()
    d2 = prior.mahalanobis2(torch.as_tensor(a.pose_pre, dtype=torch.float64))
    assert len(a) > 0
    assert bool((d2 <= prior.threshold() * (1 + 1e-4)).all())
    assert not bool(prior.inside(torch.as_tensor(b.pose_pre, dtype=torch.float64)).all())
    common = min(len(a), len(b))
    np.testing.assert_array_equal(a.pose[:common], b.pose[:common])
