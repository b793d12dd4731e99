"""Bimanual proposals composed from single hands: pair scores against the scene terms,
greedy pairing, the composed grasp set and the funnel hook with ``proposals.pairs``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from synmandex.arm.config import default_layout
from synmandex.arm.robot import build_arms
from synmandex.errors import ConfigError
from synmandex.pipeline import pairs, scene
from synmandex.pipeline.config import GenerateConfig, ProposalConfig

LAYOUT = default_layout("bimanual")
ARMS = build_arms(LAYOUT)
SIDES = [a.hand.side for a in ARMS]
TABLE = LAYOUT.table_height


def _T_world_object() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [*LAYOUT.object_xy, TABLE]
    return T


def _hand(p_object: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """A wrist pose (forearm up, fingers down) at ``p_object`` and 21 keypoints below it."""
    T = np.eye(4)
    T[:3, 3] = p_object
    kp = np.asarray(T[:3, 3] - np.linspace(0.0, 0.09, 21)[:, None] * T[:3, 2])
    return T, kp


def _scores(right: list[list[float]], left: list[list[float]]) -> pairs.PairScores:
    Tr, kr = (np.stack(x) for x in zip(*[_hand(p) for p in right], strict=True))
    Tl, kl = (np.stack(x) for x in zip(*[_hand(p) for p in left], strict=True))
    return pairs.pair_scores(kr, kl, Tr, Tl, _T_world_object(), TABLE, ARMS, SIDES, 12, 0.015, np.zeros(3))


def test_pair_scores_reject_overlap_and_the_table_and_prefer_opposite_sides() -> None:
    left = [[0.0, 0.12, 0.2], [0.0, -0.11, 0.2], [0.0, 0.12, 0.05], [0.12, 0.0, 0.2]]
    s = _scores([[0.0, -0.12, 0.2]], left)
    # left 1 is 1 cm from the right hand, left 2 reaches 4 cm below the table top
    np.testing.assert_allclose(s.hand_gap_m[0, 1], 0.01, atol=1e-12)
    np.testing.assert_allclose(s.min_height_m[0], [0.11, 0.11, -0.04, 0.11], atol=1e-12)
    assert s.rejected[0].tolist() == [False, True, True, False]
    assert s.opposite_cos[0, 0] < s.opposite_cos[0, 3]  # left 0 across the object, left 3 beside it


def test_mount_gaps_match_brute_force_and_reject_overlapping_wrist_links() -> None:
    from synmandex.hands.collision import capsules_signed_distance_np, sample_capsule_surface

    right = [[0.0, -0.12, 0.2], [0.0, -0.05, 0.2]]
    left = [[0.0, 0.12, 0.2], [0.03, 0.05, 0.2]]
    Tr, kr = (np.stack(x) for x in zip(*[_hand(p) for p in right], strict=True))
    Tl, kl = (np.stack(x) for x in zip(*[_hand(p) for p in left], strict=True))
    mounts = [next(a for a in ARMS if a.hand.side == side).mount_capsules() for side in ("right", "left")]
    gaps = pairs.mount_gaps(Tr, Tl, kr, kl, mounts)
    rng = np.random.default_rng(0)

    def posed(T: np.ndarray, m: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b, r = (np.asarray(v, dtype=np.float64) for v in (m.a, m.b, m.radius))  # type: ignore[attr-defined]
        return a @ T[:3, :3].T + T[:3, 3], b @ T[:3, :3].T + T[:3, 3], r

    for i in range(2):
        for j in range(2):
            (ar, br, rr), (al, bl, rl) = posed(Tr[i], mounts[0]), posed(Tl[j], mounts[1])
            # brute force: surface samples of one mount against the other's signed distance, and
            # each mount against the other hand's keypoints
            surf = np.concatenate(
                [sample_capsule_surface(a, b, r, 4000, rng)[0] for a, b, r in zip(ar, br, rr, strict=True)]
            )
            d_mm = capsules_signed_distance_np(surf, al, bl, rl).min()
            d_k = min(
                capsules_signed_distance_np(kl[j], ar, br, rr).min(),
                capsules_signed_distance_np(kr[i], al, bl, rl).min(),
            )
            want = min(d_mm, d_k - pairs.KEYPOINT_RADIUS_M)
            assert gaps[i, j] == pytest.approx(want, abs=2e-3)
    assert gaps[0, 0] > 0.05  # 24 cm apart: clear
    assert gaps[1, 1] < 0  # 10 cm apart: the wrist links overlap
    s = pairs.pair_scores(
        kr, kl, Tr, Tl, _T_world_object(), TABLE, ARMS, SIDES, 12, 0.015, np.zeros(3), mounts=mounts
    )
    np.testing.assert_allclose(s.mount_gap_m, gaps)
    assert s.rejected[1, 1]
    assert not s.rejected[0, 0]
    assert np.isinf(_scores(right, left).mount_gap_m).all()  # no mounts given: no check


def _reach(s: pairs.PairScores, i: int, j: int) -> float:
    return float(s.score[i, j] - 2.0 + s.opposite_cos[i, j] + scene.REJECT_PENALTY * s.rejected[i, j])


def test_pair_reach_is_both_arms_at_one_heading() -> None:
    right = [[0.0, -0.12, 0.2], [0.05, -0.1, 0.15]]
    left = [[0.0, 0.12, 0.2], [-0.05, 0.1, 0.25], [0.1, 0.1, 0.1]]
    s = _scores(right, left)
    yaws = 2 * np.pi * np.arange(12) / 12
    order = [0 if side == "right" else 1 for side in SIDES]
    for i, pr in enumerate(right):
        for j, pl in enumerate(left):
            T = np.stack([_hand(pr)[0], _hand(pl)[0]])[None]  # (1, 2, 4, 4)
            both = scene.heading_scores(ARMS, order, _T_world_object(), T, yaws)[0]  # (Y,)
            np.testing.assert_allclose(_reach(s, i, j), both.max(), atol=1e-9)
            np.testing.assert_allclose(s.yaw[i, j], yaws[np.argmax(both)])


def test_choose_pairs_is_greedy_uses_each_sample_once_and_is_seeded() -> None:
    score = np.array([[3.0, 2.0, 0.0], [2.5, 0.0, 1.0]])
    np.testing.assert_array_equal(pairs.choose_pairs(score, 5, torch.Generator()), [[0, 0], [1, 2]])
    rng = np.random.default_rng(0)
    big = rng.integers(0, 4, size=(30, 20)).astype(float)  # many ties
    a = pairs.choose_pairs(big, 12, torch.Generator().manual_seed(1))
    b = pairs.choose_pairs(big, 12, torch.Generator().manual_seed(1))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (12, 2)
    assert len(set(a[:, 0])) == 12
    assert len(set(a[:, 1])) == 12
    assert pairs.choose_pairs(big, 40, torch.Generator()).shape == (20, 2)  # at most min(A, C)


@pytest.fixture(scope="module")
def box_scene() -> tuple[object, np.ndarray]:
    from synmandex.arm.handmade import table_pose
    from synmandex.objects import prepare

    obj = prepare("box")
    return obj, table_pose(obj.stable_poses[0].T_table_object, TABLE, LAYOUT.object_xy)


CFG = GenerateConfig(
    mode="bimanual", seeds=3, proposals=ProposalConfig(oversample=4, ddim_steps=4, project_steps=4)
)


def _composed(box_scene: tuple[object, np.ndarray], seed: int) -> pairs.ComposedProposals:
    from synmandex.pipeline.funnel import _hands, _prior

    obj, T_wo = box_scene
    return pairs.composed_proposals(
        _prior(None), obj, 3, CFG.proposals, _hands(CFG.hand_names), torch.Generator().manual_seed(seed),  # type: ignore[arg-type]
        T_wo, LAYOUT, CFG.placement_yaws,
    )  # fmt: skip


def test_composed_pairs_are_above_the_table_apart_and_seeded(box_scene: tuple[object, np.ndarray]) -> None:
    a, b = _composed(box_scene, 5), _composed(box_scene, 5)
    g = a.grasps
    np.testing.assert_array_equal(g.keypoints_pre, b.grasps.keypoints_pre)
    assert g.side == ("right", "left") * 3
    assert g.pair.tolist() == [1, 0, 3, 2, 5, 4]
    assert set(g.pattern) == {"composed"}
    assert set(g.role) == {"none"}
    assert a.why == [""] * 3
    kp = g.keypoints_pre.reshape(3, 2, 21, 3).astype(np.float64)  # (n, H, N, 3)
    assert (scene.hand_heights(kp, box_scene[1], TABLE) >= 0.015).all()
    gaps = np.diag(pairs.keypoint_gaps(kp[:, 0], kp[:, 1]))
    assert (gaps >= pairs.HAND_GAP_M).all()
    assert len({k.tobytes() for k in kp[:, 0]}) == 3
    assert len({k.tobytes() for k in kp[:, 1]}) == 3
    rows = scene.human_seed_rows(g, ("right", "left"))
    np.testing.assert_array_equal(rows, [[0, 1], [2, 3], [4, 5]])


def test_concat_rows_undoes_a_split(box_scene: tuple[object, np.ndarray]) -> None:
    g = _composed(box_scene, 5).grasps  # 6 rows in 3 pairs
    parts = [scene.take_rows(g, np.arange(0, 2)), scene.take_rows(g, np.arange(2, 6))]
    back = scene.concat_rows(parts)
    np.testing.assert_array_equal(back.keypoints_pre, g.keypoints_pre)
    assert back.pair.tolist() == g.pair.tolist()  # partners kept within each part, shifted
    assert back.side == g.side
    lone = scene.concat_rows([scene.take_rows(g, np.array([0])), scene.take_rows(g, np.array([3]))])
    assert lone.pair.tolist() == [-1, -1]  # partners not kept stay -1


def test_composed_proposals_draw_again_while_too_few_pairs_clear_the_table(
    box_scene: tuple[object, np.ndarray],
) -> None:
    """A margin that few of one draw's hands clear: more draws find more clear pairs, and a
    run whose first draw suffices is unchanged by ``max_draws``."""
    from synmandex.pipeline.funnel import _hands, _prior

    obj, T_wo = box_scene

    def run(margin: float, draws: int) -> pairs.ComposedProposals:
        pc = dataclasses.replace(CFG.proposals, table_margin_m=margin, max_draws=draws)
        return pairs.composed_proposals(
            _prior(None), obj, 3, pc, _hands(CFG.hand_names), torch.Generator().manual_seed(5),  # type: ignore[arg-type]
            T_wo, LAYOUT, CFG.placement_yaws,
        )  # fmt: skip

    hard = 0.07  # 7 cm above the table for every keypoint
    one, four = run(hard, 1), run(hard, 4)
    assert sum(w == "" for w in four.why) > sum(w == "" for w in one.why)
    np.testing.assert_array_equal(
        run(0.015, 4).grasps.keypoints_pre, _composed(box_scene, 5).grasps.keypoints_pre
    )


@pytest.mark.slow  # 16 s on the loaded 2-core machine (GeoRT maps, retargeting)
def test_composed_proposals_in_the_funnel(box_scene: tuple[object, np.ndarray]) -> None:
    from synmandex.pipeline.funnel import _hands, _human_proposals

    obj, T_wo = box_scene
    c, seconds = _human_proposals(obj, CFG, _hands(CFG.hand_names), torch.Generator().manual_seed(5), T_wo)  # type: ignore[arg-type]
    comp = _composed(box_scene, 5)
    np.testing.assert_array_equal(c.metric("scene_score"), comp.score)
    assert c.T_pre.shape == (3, 2, 4, 4)
    assert np.isfinite(c.T_pre).all()
    assert seconds["retarget"] > 0
    assert all(f in ("", "retarget") for f in c.first_failed)


def test_pairs_config() -> None:
    assert ProposalConfig().pairs == "composed"
    with pytest.raises(ConfigError, match="pairs must be one of"):
        ProposalConfig(pairs="mirrored")  # type: ignore[arg-type]
    cfg = GenerateConfig(proposals=ProposalConfig(pairs="prior"))
    assert GenerateConfig.from_json(cfg.to_json()) == cfg
