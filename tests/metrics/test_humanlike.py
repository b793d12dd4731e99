"""The keypoint human-likeness score: hand-computed cases, invariance, determinism, bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from metrics.helpers import CACHED, cached_run, entry_of, grasps, human_of, refs_of  # tests/metrics
from synmandex.errors import (
    ConfigError,
    DatasetError,
    NonFiniteError,
    ShapeError,
    SynmandexError,
    UnknownNameError,
)
from synmandex.hands import get_hand
from synmandex.hands.model import HandModel
from synmandex.human.synthesis import SynthConfig, synthesize_grasps
from synmandex.metrics.humanlike import (
    HumanlikeConfig,
    ReferenceConfig,
    keypoint_distances,
    load_reference_set,
    mirror_object,
    nearest_mean,
    paired_comparison,
    reached,
    reference_object_seed,
    reference_set,
    robot_keypoints,
    save_reference_set,
    score_entry,
    score_grasps,
    score_run,
    synthesise_references,
)

NONE = HumanlikeConfig(scale="none")


@pytest.fixture(scope="module")
def right() -> HandModel:
    return get_hand("xhand_right")


@pytest.fixture(scope="module")
def left() -> HandModel:
    return get_hand("xhand_left")


def test_identical_keypoints_score_zero_and_a_translation_scores_its_length(right: HandModel) -> None:
    T, q = grasps(right, 1, 0)
    kp = human_of(right, T, q)  # (1, 21, 3)
    refs = refs_of(kp, ["right"])
    got = score_grasps([right], T[:, None], q[:, None], refs, NONE)
    assert got.hand_mm.shape == (1, 1)
    assert got.grasp_mm.shape == (1,)
    assert got.grasp_mm[0] == pytest.approx(0.0, abs=1e-9)
    # references shifted by 5 mm (3, 4, 0), 13 mm (5, 12, 0) and 100 mm: k = 2 averages 5 and 13
    shifts = np.array([[3.0, 4.0, 0.0], [5.0, 12.0, 0.0], [0.0, 0.0, 100.0]]) * 1e-3
    refs = refs_of(np.concatenate([kp + s for s in shifts]), ["right"] * 3)
    cfg = dataclasses.replace(NONE, k=2)
    assert score_grasps([right], T[:, None], q[:, None], refs, cfg).grasp_mm[0] == pytest.approx(9.0)
    cfg = dataclasses.replace(NONE, k=1)
    assert score_grasps([right], T[:, None], q[:, None], refs, cfg).grasp_mm[0] == pytest.approx(5.0)
    cfg = dataclasses.replace(NONE, k=10)  # more than G: the mean over all three
    assert score_grasps([right], T[:, None], q[:, None], refs, cfg).grasp_mm[0] == pytest.approx(118 / 3)


def test_robot_scale_removes_the_hand_size_difference(right: HandModel) -> None:
    T, q = grasps(right, 3, 1)
    kp = human_of(right, T, q)  # (3, 21, 3), the robot's hand length
    c = kp.mean(axis=1, keepdims=True)
    small = c + (kp - c) / 1.25  # a human hand 1.25 x smaller, about the same centroid
    refs = refs_of(small, ["right"] * 3)
    robot = score_grasps([right], T[:, None], q[:, None], refs, HumanlikeConfig(k=1))
    np.testing.assert_allclose(robot.grasp_mm, 0.0, atol=1e-6)
    raw = score_grasps([right], T[:, None], q[:, None], refs, dataclasses.replace(NONE, k=1))
    assert (raw.grasp_mm > 5.0).all()  # unscaled, the size difference counts


def test_each_hand_is_matched_to_references_of_its_side(right: HandModel, left: HandModel) -> None:
    Tr, qr = grasps(right, 2, 2)
    Tl, ql = grasps(left, 2, 3)
    kr, kl = human_of(right, Tr, qr), human_of(left, Tl, ql)
    shift = np.array([0.0, 0.0, 0.01])  # the left references 10 mm off
    refs = refs_of(np.concatenate([kr, kl + shift]), ["right", "right", "left", "left"])
    T = np.stack([Tr, Tl], axis=1)  # (2, 2, 4, 4)
    q = np.stack([qr, ql], axis=1)  # (2, 2, J)
    got = score_grasps([right, left], T, q, refs, dataclasses.replace(NONE, k=1))
    np.testing.assert_allclose(got.hand_mm, [[0.0, 10.0], [0.0, 10.0]], atol=1e-6)
    np.testing.assert_allclose(got.grasp_mm, [5.0, 5.0], atol=1e-6)
    assert got.n_references == (2, 2)
    only_right = refs_of(kr, ["right", "right"])
    got = score_grasps([right, left], T, q, only_right, NONE)
    assert np.isnan(got.hand_mm[:, 1]).all()
    assert np.isnan(got.grasp_mm).all()
    assert got.n_references == (2, 0)


def test_score_is_invariant_to_the_object_frame(right: HandModel) -> None:
    T, q = grasps(right, 4, 4)
    Tr, qr = grasps(right, 6, 5)
    refs = refs_of(human_of(right, Tr, qr) * 0.9, ["right"] * 6)  # scaled: the robot scale matters
    base = score_grasps([right], T[:, None], q[:, None], refs)
    T_new_object = np.eye(4)
    T_new_object[:3, :3] = Rotation.from_rotvec([0.3, -1.1, 2.0]).as_matrix()
    T_new_object[:3, 3] = [0.2, -0.5, 0.1]
    T_moved = np.einsum("ij,bjk->bik", T_new_object, T)
    moved = score_grasps([right], T_moved[:, None], q[:, None], refs.transformed(T_new_object))
    np.testing.assert_allclose(moved.grasp_mm, base.grasp_mm, rtol=1e-9, atol=1e-9)
    assert (base.grasp_mm > 1.0).all()
    stage = score_grasps(
        [right], T[:, None], q[:, None], refs, HumanlikeConfig(stage="pregrasp")
    )  # keypoints_pre == keypoints here
    np.testing.assert_allclose(stage.grasp_mm, base.grasp_mm)


def test_kernels_against_brute_force() -> None:
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(3, 5, 3, generator=g), torch.randn(4, 5, 3, generator=g)
    d = keypoint_distances(x, y)
    want = [[float(np.mean(np.linalg.norm(x[b] - y[r], axis=-1))) for r in range(4)] for b in range(3)]
    np.testing.assert_allclose(d.numpy(), want, rtol=1e-6)
    np.testing.assert_allclose(nearest_mean(d, 2).numpy(), np.sort(want, axis=1)[:, :2].mean(1), rtol=1e-6)
    assert torch.isnan(nearest_mean(d[:, :0], 3)).all()


def test_reached_follows_the_funnel() -> None:
    labels = np.array(["", "fc", "stable", "wrist_unreachable", "slip_or_object_loss", "retarget"])
    assert reached(labels, "proposals").tolist() == [True] * 6
    assert reached(labels, "grounded").tolist() == [True, False, True, True, True, False]
    assert reached(labels, "lift_admitted").tolist() == [True, False, False, False, False, False]
    with pytest.raises(UnknownNameError, match="grounded"):
        reached(labels, "grounding")


def test_bad_inputs_raise_typed_errors(right: HandModel) -> None:
    T, q = grasps(right, 2, 6)
    with pytest.raises(ShapeError, match=r"q \(B, 12\)"):
        robot_keypoints(right, T, q[:, :5])
    bad = q.copy()
    bad[0, 0] = np.nan
    with pytest.raises(NonFiniteError):
        robot_keypoints(right, T, bad)
    with pytest.raises(ShapeError, match="same N"):
        keypoint_distances(torch.zeros(2, 17, 3), torch.zeros(3, 21, 3))
    with pytest.raises(ConfigError, match="k must be"):
        HumanlikeConfig(k=0)
    with pytest.raises(ConfigError, match="stage"):
        HumanlikeConfig(stage="closed")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        HumanlikeConfig.from_dict({"scale": "mano"})
    with pytest.raises(ConfigError, match="grasps_per_object"):
        ReferenceConfig(grasps_per_object=0)
    kp = human_of(right, T, q)
    with pytest.raises(ShapeError, match=r"expected shape \(2, 21, 3\)"):
        refs_of(kp[:, :17], ["right", "right"])
    with pytest.raises(ShapeError, match="unknown sides"):
        refs_of(kp, ["right", "middle"])
    nan = kp.copy()
    nan[1, 3, 0] = np.inf
    with pytest.raises(NonFiniteError):
        refs_of(nan, ["right", "right"])
    refs = refs_of(kp, ["right", "right"])
    with pytest.raises(ShapeError, match=r"\(B, 1, 4, 4\)"):
        score_grasps([right], T, q, refs)
    for err in (ShapeError, NonFiniteError, ConfigError):
        assert issubclass(err, SynmandexError)


def test_score_entry_checks_its_object_and_joints(right: HandModel) -> None:
    e = entry_of(right, ("", "fc", ""))
    refs = refs_of(human_of(right, e.T_object_wrist_grasp[:, 0], e.q_grasp[:, 0]), ["right"] * 3)
    got = score_entry(e, refs, dataclasses.replace(NONE, k=1))
    np.testing.assert_allclose(got.grasp_mm, 0.0, atol=1e-9)
    with pytest.raises(DatasetError, match="references of 'box/1'"):
        score_entry(e, dataclasses.replace(refs, object_name="box/1"))
    renamed = dataclasses.replace(e, joint_names=(tuple(f"j{i}" for i in range(12)),))
    with pytest.raises(DatasetError, match="joints"):
        score_entry(renamed, refs)


def test_score_run_reads_cached_references_and_summarises(right: HandModel, tmp_path: Path) -> None:
    run, cache, refs = cached_run(right, tmp_path)
    assert reference_set("mug/7", CACHED.references, cache).content_hash == refs.content_hash
    s = score_run(run, CACHED, cache).summary()
    assert s["admitted"] == {"n": 2, "n_scored": 2, "mean_mm": 2.0, "median_mm": 2.0}
    assert s["grounded"]["n"] == 3
    assert s["proposals"]["n"] == 4
    assert s["objects"] == {
        "mug-7": {
            "reference_hash": refs.content_hash,
            "reference_rows": 4,
            "admitted_mean_mm": 2.0,
            "grounded_mean_mm": 2.0,
        }
    }
    other = {"objects": {"mug-7": {**s["objects"]["mug-7"], "admitted_mean_mm": 5.0}, "box-1": {}}}
    assert paired_comparison(s, other) == {
        "group": "admitted", "objects": 1, "a_mean_mm": 2.0, "b_mean_mm": 5.0, "a_lower_on": 1,
    }  # fmt: skip


def test_reference_file_round_trip_and_corruption(tmp_path: Path) -> None:
    kp = np.random.default_rng(0).normal(size=(3, 21, 3))
    refs = refs_of(kp, ["right", "left", "right"])
    path = save_reference_set(refs, tmp_path / "r.npz")
    got = load_reference_set(path)
    assert got.content_hash == refs.content_hash
    assert got.side == refs.side
    np.testing.assert_array_equal(got.keypoints, kp)
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    with pytest.raises(DatasetError, match="cannot read"):
        load_reference_set(tmp_path / "bad.npz")
    with pytest.raises(DatasetError, match="cannot read"):
        load_reference_set(tmp_path / "missing.npz")


def test_seed_rule_is_the_synthesize_commands() -> None:
    from synmandex.cli.human import _object_seed

    for seed, name in ((0, "mug/7"), (1, "bottle/58568"), (5, "mug/7#mirror_y")):
        assert reference_object_seed(seed, name) == _object_seed(seed, name)


@pytest.fixture(scope="module")
def mug():  # type: ignore[no-untyped-def]
    from synmandex.objects import prepare

    return prepare("mug/7")


def test_mirrored_object_is_the_mirror_image(mug) -> None:  # type: ignore[no-untyped-def]
    m = mirror_object(mug)
    assert m.name == "mug/7#mirror_y"
    assert m.mesh.is_watertight
    np.testing.assert_allclose(m.mesh.vertices, np.asarray(mug.mesh.vertices) * [1, -1, 1])
    assert m.mass.volume_m3 == pytest.approx(mug.mass.volume_m3, rel=1e-9)
    np.testing.assert_allclose(m.mass.com_object, mug.mass.com_object * np.array([1, -1, 1]), atol=1e-9)
    p0, p1 = mug.metadata.part("handle"), m.metadata.part("handle")
    assert p1.origin == pytest.approx((p0.origin[0], -p0.origin[1], p0.origin[2]))
    # the mirrored SDF is the SDF at mirrored points
    pts = torch.tensor(np.asarray(mug.surface_points[:50]) + 0.01, dtype=torch.float32)
    d0, _ = mug.sdf.query(pts[None])
    d1, _ = m.sdf.query((pts * torch.tensor([1.0, -1.0, 1.0]))[None])
    np.testing.assert_allclose(d1.numpy(), d0.numpy(), atol=2e-3)


def test_synthesised_references_are_seeded_and_mirrored(mug) -> None:  # type: ignore[no-untyped-def]
    cfg = ReferenceConfig(grasps_per_object=3, synth=SynthConfig(oversample=8, rounds=1, seed=1))
    a, b = synthesise_references(mug, cfg), synthesise_references(mug, cfg)
    assert len(a) > 0
    assert a.content_hash == b.content_hash
    np.testing.assert_array_equal(a.keypoints, b.keypoints)
    assert a.config_hash == cfg.config_hash()
    # the mirrored half holds the left hands (single-hand grasps are right-handed)
    assert "right" in np.array(a.side)[~a.mirrored]
    assert "left" in np.array(a.side)[a.mirrored]
    other = dataclasses.replace(cfg, synth=dataclasses.replace(cfg.synth, seed=2))
    c = synthesise_references(mug, other)
    assert c.content_hash != a.content_hash
    assert other.config_hash() != cfg.config_hash()
    # the mirrored half is the synthesiser's output on the mirrored object, mirrored back

    m = mirror_object(mug)
    seed = reference_object_seed(1, m.name)
    g = synthesize_grasps(m, 3, dataclasses.replace(cfg.synth, seed=seed))
    np.testing.assert_allclose(a.keypoints[a.mirrored], g.keypoints * [1.0, -1.0, 1.0], atol=1e-6)
    # both halves hold hands outside the object (keypoints are joint centres, inside the skin)
    d, _ = mug.sdf.query(torch.tensor(a.keypoints.reshape(1, -1, 3), dtype=torch.float32))
    assert float(d.min()) > 0.0
