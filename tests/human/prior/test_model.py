"""Prior training, sampling and checkpoints: determinism, round trips and bad inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.errors import AssetNotFoundError, DatasetError, ShapeError
from synmandex.human.prior.ddpm import ScheduleConfig
from synmandex.human.prior.model import (
    PriorConfig,
    PriorData,
    TrainConfig,
    load_checkpoint,
    save_checkpoint,
    train_prior,
)
from synmandex.human.prior.network import NetworkConfig

TINY = PriorConfig(
    network=NetworkConfig(point_dims=(8, 16), hidden=32, num_blocks=1, time_dim=8),
    schedule=ScheduleConfig(num_steps=50),
    train=TrainConfig(steps=20, batch_size=16, num_points=32, seed=3),
)


def _data(seed: int = 0) -> PriorData:
    rng = np.random.default_rng(seed)
    return PriorData(
        features=rng.normal(size=(40, 5)).astype(np.float32) * [1, 2, 3, 0.1, 0.01] + [0, 1, 2, 3, 4],
        object_index=rng.integers(0, 2, size=40),
        object_points=rng.normal(size=(2, 64, 3)).astype(np.float32) * 0.05,
        feature_names=("a", "b", "c", "d", "e"),
        object_names=("o1", "o2"),
    )


def test_training_is_seeded_and_checkpoint_round_trips(tmp_path: Path) -> None:
    data = _data()
    m1, r1 = train_prior(data, TINY)
    m2, _ = train_prior(data, TINY)
    for (k, a), b in zip(m1.denoiser.state_dict().items(), m2.denoiser.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    assert r1.steps == 20
    assert r1.data_hash == data.content_hash()
    pts = torch.as_tensor(data.object_points[0])
    s1 = m1.sample(pts, 8, torch.Generator().manual_seed(0), num_steps=10).h
    assert s1.shape == (8, 5)
    assert torch.isfinite(s1).all()
    save_checkpoint(m1, tmp_path / "ckpt" / "prior.pt")
    m3 = load_checkpoint(tmp_path / "ckpt" / "prior.pt")
    assert m3.feature_names == data.feature_names
    assert m3.config == TINY
    assert m3.data_hash == data.content_hash()
    s3 = m3.sample(pts, 8, torch.Generator().manual_seed(0), num_steps=10).h
    torch.testing.assert_close(s1, s3)
    assert not list((tmp_path / "ckpt").glob("*.tmp"))


def test_sample_is_unnormalised() -> None:
    data = _data()
    model, _ = train_prior(data, TINY)
    feats = torch.as_tensor(data.features, dtype=torch.float32)
    torch.testing.assert_close(model.mean, feats.mean(0))
    x = model.sample(torch.as_tensor(data.object_points[0]), 200, torch.Generator().manual_seed(1), 10).h
    # Columns come back in data units: their spreads are ordered like the data's (3 > 2 > 1 > .1 > .01).
    assert torch.equal(x.std(0).argsort(), feats.std(0).argsort())
    assert ((x.mean(0) - feats.mean(0)).abs() < 3 * feats.std(0)).all()
    with pytest.raises(ShapeError):
        model.sample(torch.zeros(5, 2), 4)


def test_data_hash_identifies_data() -> None:
    assert _data(0).content_hash() == _data(0).content_hash()
    assert _data(0).content_hash() != _data(1).content_hash()


def test_bad_data() -> None:
    d = _data()
    with pytest.raises(ShapeError):
        PriorData(d.features, d.object_index[:3], d.object_points, d.feature_names, d.object_names)
    with pytest.raises(ShapeError):
        PriorData(d.features, d.object_index, d.object_points, d.feature_names[:2], d.object_names)
    bad = d.features.copy()
    bad[0, 0] = np.nan
    with pytest.raises(DatasetError, match="NaN"):
        PriorData(bad, d.object_index, d.object_points, d.feature_names, d.object_names)
    with pytest.raises(DatasetError, match="out of range"):
        PriorData(d.features, d.object_index + 5, d.object_points, d.feature_names, d.object_names)


def test_bad_checkpoints(tmp_path: Path) -> None:
    with pytest.raises(AssetNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DatasetError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"version": 99}, tmp_path / "old.pt")
    with pytest.raises(DatasetError, match="version"):
        load_checkpoint(tmp_path / "old.pt")


def _labelled(seed: int = 0) -> PriorData:
    """Label 0 uses columns 0-2 (mean near 0); label 1 uses all five (columns 3-4 near 5)."""
    rng = np.random.default_rng(seed)
    lab = rng.integers(0, 2, size=60)
    f = rng.normal(size=(60, 5)).astype(np.float32) * 0.1
    f[lab == 1, 3:] += 5.0
    f[lab == 0, 3:] = 0.0
    masks = np.array([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=bool)
    return PriorData(
        features=f,
        object_index=np.zeros(60, dtype=np.int64),
        object_points=rng.normal(size=(1, 64, 3)).astype(np.float32) * 0.05,
        feature_names=("a", "b", "c", "d", "e"),
        object_names=("o",),
        labels=lab,
        label_names=("one", "two"),
        label_masks=masks,
    )


def test_labelled_prior_masks_columns_and_draws_allowed_labels(tmp_path: Path) -> None:
    data = _labelled()
    model, _ = train_prior(data, TINY)
    assert model.label_names == ("one", "two")
    # The normaliser of a masked column only sees the rows that use it.
    assert abs(float(model.mean[3]) - 5.0) < 0.1
    pts = torch.as_tensor(data.object_points[0])
    probs = model.label_probs(pts)
    assert probs.shape == (2,)
    assert float(probs.sum()) == pytest.approx(1.0, abs=1e-6)
    out = model.sample(pts, 32, torch.Generator().manual_seed(0), 5, allowed=torch.tensor([True, False]))
    assert (out.label == 0).all()
    torch.testing.assert_close(out.h[:, 3:], model.mean[3:].expand(32, 2))  # unused columns hold the mean
    fixed = model.sample(pts, 4, torch.Generator().manual_seed(0), 5, labels=torch.tensor([1, 1, 0, 1]))
    assert fixed.label.tolist() == [1, 1, 0, 1]
    with pytest.raises(ShapeError):
        model.sample(pts, 4, labels=torch.tensor([0, 2, 0, 0]))
    save_checkpoint(model, tmp_path / "l.pt")
    again = load_checkpoint(tmp_path / "l.pt", expected_data_hash=data.content_hash(), strict=True)
    assert torch.equal(again.label_masks, model.label_masks)
    assert data.content_hash() != _data().content_hash()


def test_data_hash_mismatch_warns_or_raises(tmp_path: Path) -> None:
    from synmandex.human.prior.model import DataHashWarning

    model, _ = train_prior(_data(), TINY)
    save_checkpoint(model, tmp_path / "p.pt")
    other = _data(seed=1).content_hash()
    with pytest.warns(DataHashWarning, match="trained on data with hash"):
        load_checkpoint(tmp_path / "p.pt", expected_data_hash=other)
    with pytest.raises(DatasetError, match="expected"):
        load_checkpoint(tmp_path / "p.pt", expected_data_hash=other, strict=True)
