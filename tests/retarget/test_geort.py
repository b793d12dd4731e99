"""GeoRT map training (loss decreases, seeded determinism), checkpoints, bad inputs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from synmandex.errors import ConfigError, DatasetError, NonFiniteError, ShapeError, UnknownNameError
from synmandex.hands.model import HandModel
from synmandex.human.hand_model import HumanHand
from synmandex.retarget.geort import (
    GeoRTConfig,
    GeoRTMap,
    evaluate_terms,
    load_geort,
    load_shipped_geort,
    normalise_keypoints,
    sample_human_poses,
    save_geort,
    shipped_checkpoint_path,
    shipped_checkpoints,
    train_geort,
)

from .conftest import TINY


def _weighted(terms: dict[str, float], cfg: GeoRTConfig) -> float:
    return (
        cfg.w_dir * terms["dir"]
        + cfg.w_cov * terms["cov"]
        + cfg.w_flat * terms["flat"]
        + cfg.w_pinch * terms["pinch"]
        + cfg.w_self * terms["self"]
    )


def test_training_decreases_the_loss(xhand: HandModel) -> None:
    cfg = dataclasses.replace(TINY, steps=60)
    untrained = train_geort(xhand, dataclasses.replace(cfg, steps=1, lr=1e-12)).map
    trained = train_geort(xhand, cfg).map
    before = _weighted(evaluate_terms(untrained, xhand, cfg, n=64), cfg)
    after = _weighted(evaluate_terms(trained, xhand, cfg, n=64), cfg)
    assert after < 0.8 * before


def test_training_is_seeded_and_deterministic(xhand: HandModel) -> None:
    cfg = dataclasses.replace(TINY, steps=5)
    a, b = train_geort(xhand, cfg).map, train_geort(xhand, cfg).map
    for (ka, va), (kb, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items(), strict=True):
        assert ka == kb
        assert torch.equal(va, vb)
    c = train_geort(xhand, dataclasses.replace(cfg, seed=1)).map
    assert not torch.equal(a.net.state_dict()["mlp.0.weight"], c.net.state_dict()["mlp.0.weight"])


def test_real_frames_are_used(xhand_left: HandModel) -> None:
    frames = HumanHand("right").forward(HumanHand("right").closed_pose(torch.rand(10) * 0.5)).keypoints
    res = train_geort(xhand_left, dataclasses.replace(TINY, steps=2), frames)
    assert res.map.meta["n_real_frames"] == 10
    assert res.map.side == "left"


def test_map_output_in_limits_and_frame_invariant(tiny_map: GeoRTMap, xhand: HandModel, gen) -> None:  # type: ignore[no-untyped-def]
    human = HumanHand("right")
    kp = human.forward(sample_human_poses(human, 16, gen, 8.0)).keypoints
    q = tiny_map(kp)
    assert q.shape == (16, xhand.num_joints)
    assert bool(((q >= xhand.lower.float() - 1e-6) & (q <= xhand.upper.float() + 1e-6)).all())
    # a rigid motion and a scaling of the input change nothing (palm frame, hand length)
    from synmandex.geometry import random_rotation_matrix

    R = random_rotation_matrix(16, generator=gen)
    kp2 = 1.3 * kp @ R.transpose(1, 2) + torch.randn(16, 1, 3, generator=gen)
    torch.testing.assert_close(tiny_map(kp2), q, atol=1e-4, rtol=0)
    torch.testing.assert_close(
        normalise_keypoints(kp2, "right"), normalise_keypoints(kp, "right"), atol=1e-5, rtol=0
    )


def test_checkpoint_round_trip(tiny_map: GeoRTMap, tmp_path: Path, gen: torch.Generator) -> None:
    path = save_geort(tiny_map, tmp_path / "m.pt")
    back = load_geort(path)
    kp = HumanHand("right").rest_keypoints().expand(3, 21, 3) + 0.001 * torch.randn(3, 21, 3, generator=gen)
    torch.testing.assert_close(back(kp), tiny_map(kp))
    assert back.joint_names == tiny_map.joint_names
    assert back.meta["config"]["steps"] == TINY.steps


@pytest.mark.parametrize("name", ["xhand_right", "xhand_left"])
def test_shipped_checkpoints(name: str, xhand: HandModel, xhand_left: HandModel) -> None:
    hand = xhand if name == "xhand_right" else xhand_left
    assert name in shipped_checkpoints()
    path = shipped_checkpoint_path(name)
    assert path.stat().st_size < 1_000_000
    gmap = load_shipped_geort(hand)
    assert gmap.meta["config"] == GeoRTConfig().to_dict()  # made by `retarget train` defaults
    kp = HumanHand(hand.side).rest_keypoints()  # type: ignore[arg-type]
    assert gmap(kp).shape == (1, hand.num_joints)


def test_bad_inputs(tiny_map: GeoRTMap, xhand_left: HandModel, tmp_path: Path) -> None:
    with pytest.raises(ShapeError, match=r"\(N, 21, 3\)"):
        tiny_map(torch.zeros(2, 20, 3))
    bad = HumanHand("right").rest_keypoints().clone()
    bad[0, 5, 1] = float("nan")
    with pytest.raises(NonFiniteError):
        tiny_map(bad)
    with pytest.raises(ConfigError, match="joints"):
        tiny_map.check_hand(xhand_left)
    with pytest.raises(UnknownNameError, match="xhand_right"):
        shipped_checkpoint_path("xhnd")
    (tmp_path / "junk.pt").write_text("not a checkpoint")
    with pytest.raises(DatasetError, match="cannot read"):
        load_geort(tmp_path / "junk.pt")
    with pytest.raises(ConfigError, match="steps"):
        GeoRTConfig(steps=0)
    with pytest.raises(ConfigError, match="lr"):
        GeoRTConfig(lr=-1.0)
