"""Scene-aware selection of human proposals: table, forearm and reach costs against hand-made
poses and the closed-form IK, seeded selection, row subsets, the funnel hook and its config."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from synmandex.arm.config import default_layout
from synmandex.arm.robot import build_arms
from synmandex.errors import ConfigError
from synmandex.pipeline import scene
from synmandex.pipeline.config import GenerateConfig, ProposalConfig
from synmandex.pipeline.funnel import ranked_yaws

LAYOUT = default_layout("right")
ARMS = build_arms(LAYOUT)
TABLE = LAYOUT.table_height


def _T_world_object() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [*LAYOUT.object_xy, TABLE]  # object frame origin on the table top, z up
    return T


def _pose(p_object: list[float], R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p_object
    return T


def _keypoints(T_object_wrist: np.ndarray) -> np.ndarray:
    """(21, 3) stand-in keypoints: the wrist and points 3-9 cm along the fingers (wrist -z)."""
    d = np.linspace(0.0, 0.09, 21)
    return np.asarray(T_object_wrist[:3, 3] - d[:, None] * T_object_wrist[:3, 2])


# forearm (wrist +z) up, fingers pointing down at the object; forearm down; forearm level toward the arm
R_UP = np.eye(3)
R_DOWN = Rotation.from_euler("x", np.pi).as_matrix()
R_LEVEL = Rotation.from_euler("y", -np.pi / 2).as_matrix()  # +z -> world -x (toward the robot)


def _scores(Ts: list[np.ndarray]) -> scene.SceneScore:
    T = np.stack(Ts)[:, None]  # (B, 1, 4, 4)
    kp = np.stack([_keypoints(t) for t in Ts])[:, None]  # (B, 1, 21, 3)
    return scene.scene_scores(kp, T, _T_world_object(), TABLE, ARMS, [0], 12, 0.015)


def test_a_hand_under_the_table_is_rejected() -> None:
    s = _scores([_pose([0, 0, 0.2], R_UP), _pose([0, 0, 0.05], R_UP), _pose([0, 0, -0.03], R_LEVEL)])
    # fingers reach 9 cm below the wrist: 11 cm, -4 cm and -3 cm above the table
    np.testing.assert_allclose(s.min_height_m, [0.11, -0.04, -0.03], atol=1e-12)
    assert s.rejected.tolist() == [False, True, True]
    assert s.score[0] > 0
    assert (s.score[1:] < s.score[0] - scene.REJECT_PENALTY / 2).all()


def test_a_forearm_pointing_down_scores_worse() -> None:
    up, down = _pose([0, 0, 0.3], R_UP), _pose([0, 0, 0.3], R_DOWN)
    down[:3, 3] = [0, 0, 0.4]  # keep its fingers above the table
    s = _scores([up, down])
    np.testing.assert_allclose(s.forearm_z[:, 0], [1.0, -1.0], atol=1e-12)
    assert not s.rejected.any()
    assert s.score[0] > s.score[1]


def _closed_form_feasible(T_world_wrist: np.ndarray) -> np.ndarray:
    """(B,) any closed-form branch inside the limits, checked by FK back to the target."""
    a = ARMS[0]
    ik = a.analytic_ik(torch.as_tensor(T_world_wrist))
    ok = np.zeros(len(T_world_wrist), dtype=bool)
    for b in range(len(T_world_wrist)):
        for k in range(8):
            q = ik.q[b, k]
            if bool(ik.valid[b, k]) and bool(((q >= a.lower) & (q <= a.upper)).all()):
                W = a.wrist_pose(q[None])[0].numpy()
                assert np.allclose(W, T_world_wrist[b], atol=1e-6)
                ok[b] = True
    return ok


def test_reach_matches_the_closed_form_ik() -> None:
    near = _pose([-0.1, 0.0, 0.15], R_LEVEL)  # 15 cm above the table, forearm toward the arm
    far = _pose([0.0, 0.0, 1.6], R_LEVEL)  # 1.6 m above the table: out of the arm's reach
    T = np.stack([near, far])
    yaws = 2 * np.pi * np.arange(12) / 12
    per = scene.heading_scores(ARMS, [0], _T_world_object(), T[:, None], yaws)  # (2, 12)
    from synmandex.dataset.schema import yaw_about_object

    T_wo = yaw_about_object(_T_world_object(), yaws)  # (12, 4, 4)
    for b in range(2):
        W = T_wo @ T[b]  # (12, 4, 4)
        feasible = _closed_form_feasible(W)
        assert (np.floor(per[b] / scene.FEASIBLE_POINTS + 0.5) == feasible).all()
    assert per[0].max() >= scene.FEASIBLE_POINTS - 1
    assert per[1].max() <= 2.0  # no feasible heading: the cosine (and the rounding of it) only
    s = _scores([near, far])
    assert s.score[0] > s.score[1] + 5
    np.testing.assert_allclose(s.reach, per.max(1))


def test_ranked_yaws_order_the_heading_scores() -> None:
    rng = np.random.default_rng(0)
    T = np.stack(
        [
            _pose([*rng.uniform(-0.1, 0.1, 2), 0.2], Rotation.random(random_state=i).as_matrix())
            for i in range(6)
        ]
    )[:, None]
    yaws = 2 * np.pi * np.arange(8) / 8
    per = scene.heading_scores(ARMS, [0], _T_world_object(), T, yaws)
    ranked = ranked_yaws(ARMS, [0], _T_world_object(), T, 8)  # (6, 8) best first
    np.testing.assert_array_equal(ranked[:, 0], yaws[per.argmax(1)])
    np.testing.assert_array_equal(np.sort(ranked, axis=1), np.tile(yaws, (6, 1)))
    order = np.rint(ranked / (2 * np.pi / 8)).astype(int) % 8
    assert (np.diff(np.take_along_axis(per, order, axis=1), axis=1) <= 0).all()


def test_pairs_are_scored_at_one_heading() -> None:
    lay = default_layout("bimanual")
    arms = build_arms(lay)
    T = np.stack([_pose([0, -0.08, 0.2], R_UP), _pose([0, 0.08, 0.2], R_UP)])[None]  # (1, 2, 4, 4)
    yaws = 2 * np.pi * np.arange(12) / 12
    per = scene.heading_scores(arms, [0, 1], _T_world_object(), T, yaws)  # (1, 12)
    one = [
        scene.heading_scores([a], [h], _T_world_object(), T, yaws) for a, h in zip(arms, [0, 1], strict=True)
    ]
    np.testing.assert_allclose(per, one[0] + one[1])  # the sum at the same heading, not two maxima


def test_keypoint_frame_follows_the_human_wrist_frame() -> None:
    from synmandex.human.hand_model import HumanHand

    for side in ("right", "left"):
        kp = HumanHand(side).rest_keypoints().double().numpy().reshape(1, 21, 3)  # type: ignore[arg-type]
        F = scene.keypoint_frame(kp, side)[0]
        assert np.allclose(F[:3, :3].T @ F[:3, :3], np.eye(3), atol=1e-9)
        assert np.linalg.det(F[:3, :3]) > 0
        assert (np.diag(F[:3, :3]) > 0.9).all()  # close to the wrist frame itself (docs/human.md)


def test_select_proposals_is_seeded_and_keeps_the_best() -> None:
    score = np.array([1.0, 5.0, -99.0, 5.0, 5.0, 2.0, 5.0, 0.0])
    a = scene.select_proposals(score, 3, torch.Generator().manual_seed(0))
    b = scene.select_proposals(score, 3, torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(a, b)
    assert set(a) <= {1, 3, 4, 6}
    assert (np.diff(a) > 0).all()
    picks = {tuple(scene.select_proposals(score, 3, torch.Generator().manual_seed(s))) for s in range(20)}
    assert len(picks) > 1  # ties go by the seed, not by position
    assert set(scene.select_proposals(score, 7, torch.Generator().manual_seed(0))) == set(range(8)) - {2}
    g = torch.Generator().manual_seed(3)
    state = g.get_state()
    np.testing.assert_array_equal(scene.select_proposals(score, 8, g), np.arange(8))
    assert torch.equal(g.get_state(), state)  # keeping everything draws nothing


def test_config_validates_oversample_and_margin() -> None:
    assert ProposalConfig().oversample == 4
    for bad in (
        {"oversample": 0},
        {"oversample": 1.5},
        {"table_margin_m": -0.01},
        {"table_margin_m": float("nan")},
        {"approach_gap_m": -0.01},
        {"approach_max_m": -1.0},
    ):
        with pytest.raises(ConfigError):
            ProposalConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="arm_pregrasp"):
        GenerateConfig(arm_pregrasp="closed")  # type: ignore[arg-type]
    cfg = GenerateConfig(proposals=ProposalConfig(oversample=2, table_margin_m=0.02))
    assert GenerateConfig.from_json(cfg.to_json()) == cfg


@pytest.fixture(scope="module")
def box_scene() -> tuple[object, np.ndarray]:
    from synmandex.arm.handmade import table_pose
    from synmandex.objects import prepare

    obj = prepare("box")
    return obj, table_pose(obj.stable_poses[0].T_table_object, TABLE, LAYOUT.object_xy)


def test_take_rows_renumbers_pairs(box_scene: tuple[object, np.ndarray]) -> None:
    from synmandex.human.prior.pregrasp import sample_pregrasps
    from synmandex.pipeline.funnel import _prior

    obj, _ = box_scene
    g = sample_pregrasps(_prior(None), obj, 3, torch.Generator().manual_seed(0), bimanual=True).grasps  # type: ignore[arg-type]
    rows = scene.human_seed_rows(g, ("right", "left"))  # (3, 2)
    assert rows.shape == (3, 2)
    keep = np.unique(rows[[0, 2]].ravel())
    sub = scene.take_rows(g, keep)
    assert len(sub) == 4
    sub_rows = scene.human_seed_rows(sub, ("right", "left"))
    np.testing.assert_array_equal(sub.keypoints_pre[sub_rows], g.keypoints_pre[rows[[0, 2]]])
    assert sub.dof_names == g.dof_names
    lone = scene.take_rows(g, np.array([rows[1, 0]]))
    assert lone.pair.tolist() == [-1]


def _old_human_proposals(obj: object, cfg: GenerateConfig, hands: tuple, gen: torch.Generator) -> tuple:
    """The proposals of generate before scene selection (the code as it was, sampling only)."""
    from synmandex.human.prior.pregrasp import ProjectConfig, sample_pregrasps
    from synmandex.pipeline.funnel import _geort, _prior
    from synmandex.retarget.pregrasps import retarget_grasp_set, seed_rows

    N, names, maps, pc = (
        cfg.seeds,
        tuple(h.name for h in hands),
        _geort(tuple(h.name for h in hands)),
        cfg.proposals,
    )
    T_rows, q_rows = [], []
    for _ in range(pc.max_draws):
        sample = sample_pregrasps(
            _prior(None), obj, N, gen, bimanual=len(hands) == 2, num_steps=pc.ddim_steps,  # type: ignore[arg-type]
            project=ProjectConfig(steps=pc.project_steps),
        )  # fmt: skip
        pre = retarget_grasp_set(
            sample.grasps, {h.side: (h, m) for h, m in zip(hands, maps, strict=True)}, cfg.retarget
        )
        rows = seed_rows(pre, names)
        T_rows.append(pre.T_object_wrist[rows])
        q_rows.append(pre.q[rows])
        if sum(len(t) for t in T_rows) >= N:
            break
    return np.concatenate(T_rows)[:N], np.concatenate(q_rows)[:N]


def test_oversample_one_keeps_todays_proposals(box_scene: tuple[object, np.ndarray]) -> None:
    from synmandex.pipeline.funnel import _hands, _human_proposals

    obj, T_wo = box_scene
    cfg = GenerateConfig(
        mode="right", seeds=3, proposals=ProposalConfig(oversample=1, ddim_steps=4, project_steps=4)
    )
    hands = _hands(cfg.hand_names)
    T_old, q_old = _old_human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5))
    c, _ = _human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5), T_wo)  # type: ignore[arg-type]
    np.testing.assert_array_equal(c.T_pre, T_old)
    np.testing.assert_array_equal(c.q_pre, q_old)
    assert np.isfinite(c.metric("scene_score")).all()
    assert c.first_failed == [""] * 3  # nothing rejected: oversample = 1 only records the score


def test_oversampled_proposals_are_seeded_and_above_the_table(box_scene: tuple[object, np.ndarray]) -> None:
    from synmandex.pipeline.funnel import _hands, _human_proposals

    obj, T_wo = box_scene
    cfg = GenerateConfig(
        mode="right", seeds=3, proposals=ProposalConfig(oversample=4, ddim_steps=4, project_steps=4)
    )
    hands = _hands(cfg.hand_names)
    a, _ = _human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5), T_wo)  # type: ignore[arg-type]
    b, _ = _human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5), T_wo)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.T_pre, b.T_pre)
    s = a.metric("scene_score")
    assert (s > 0).all()  # three of twelve: none below the table margin
    assert all(f == "" or f == "retarget" for f in a.first_failed)


def test_prior_pairs_keep_todays_bimanual_proposals(box_scene: tuple[object, np.ndarray]) -> None:
    from synmandex.pipeline.funnel import _hands, _human_proposals

    obj, T_wo = box_scene
    pc = ProposalConfig(oversample=1, ddim_steps=4, project_steps=4, pairs="prior")
    cfg = GenerateConfig(mode="bimanual", seeds=2, proposals=pc)
    hands = _hands(cfg.hand_names)
    T_old, q_old = _old_human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5))
    c, _ = _human_proposals(obj, cfg, hands, torch.Generator().manual_seed(5), T_wo)  # type: ignore[arg-type]
    np.testing.assert_array_equal(c.T_pre, T_old)
    np.testing.assert_array_equal(c.q_pre, q_old)


def test_prior_draws_again_until_enough_proposals_clear_the_table(
    box_scene: tuple[object, np.ndarray],
) -> None:
    """With scene selection the prior draws again (at most ``max_draws`` times) while fewer
    than ``seeds`` of its rows clear the table margin; the scores cover every drawn row."""
    from synmandex.pipeline.funnel import _draw_prior, _hands, _prior

    obj, T_wo = box_scene
    hands = _hands(("xhand_right",))
    got = {}
    for margin in (0.0, 0.19):  # 19 cm: no grasp of a 5 cm box clears it
        pc = ProposalConfig(oversample=2, max_draws=3, table_margin_m=margin)
        cfg = GenerateConfig(mode="right", seeds=3, proposals=pc)
        seconds = {"prior": 0.0, "scene": 0.0}
        draws, score, why = _draw_prior(
            _prior(None),
            obj,
            cfg,
            hands,
            torch.Generator().manual_seed(0),
            T_wo,
            seconds,  # type: ignore[arg-type]
        )
        assert score.shape == (len(why),) == (sum(len(r) for _, r in draws),)
        assert seconds["prior"] > 0
        assert seconds["scene"] > 0
        got[margin] = (len(draws), sum(w == "" for w in why))
    assert got[0.0][0] < 3
    assert got[0.0][1] >= 3
    assert got[0.19] == (3, 0)  # none clears: every draw was spent
