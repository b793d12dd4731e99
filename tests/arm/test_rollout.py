"""Grasp-and-lift rollouts: a hand-made bimanual box lift, kinematic failure labels, records."""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.arm import ArmConfig, build_arms, default_layout
from synmandex.arm.handmade import box_side_grasps, table_pose
from synmandex.arm.rollout import (
    RolloutResult,
    concat_plans,
    execute_rollout,
    execute_rollouts,
    load_rollouts,
    plan_rollouts,
    save_rollouts,
    take_plan,
)
from synmandex.arm.scene import ArmScene, arm_scene_xml
from synmandex.errors import ConfigError, ShapeError
from synmandex.objects import PreparedObject, prepare

YAW = np.pi / 2  # the box's long side across the two palms


@pytest.fixture(scope="module")
def box() -> PreparedObject:
    return prepare("box")


def _box_task(box: PreparedObject, layout_name: str) -> tuple[ArmConfig, list, np.ndarray, list, list]:  # type: ignore[type-arg]
    cfg = ArmConfig(layout=default_layout(layout_name))
    lay = cfg.layout
    arms = build_arms(lay)
    T_wo = table_pose(box.stable_poses[0].T_table_object, lay.table_height, lay.object_xy, YAW)
    half = np.abs(T_wo[:3, :3]) @ (box.frame.dims_m / 2)
    Ts, qs = box_side_grasps(arms, half, T_wo, table_height=lay.table_height)
    return cfg, arms, T_wo, Ts, qs


def test_handmade_bimanual_box_is_lifted_and_held(box: PreparedObject, tmp_path: Path) -> None:
    cfg, arms, T_wo, Ts, qs = _box_task(box, "bimanual")
    plan = plan_rollouts(arms, [T[None] for T in Ts], [q[None] for q in qs], T_wo, box.sdf, cfg,
                         torch.Generator().manual_seed(0))  # fmt: skip
    assert plan.label == (None,)
    assert bool(plan.ik_grasp.valid[0])
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    r = execute_rollout(scene, plan, 0, cfg)
    assert r.label == "success", (r.label, r.lift_m, r.final_rise_m, r.held)
    assert r.lift_m > 0.1
    assert r.final_rise_m > 0.1
    # synchronised states at every control step, phases back to back
    T = r.t.shape[0]
    assert r.q_arm.shape == (T, 2, 6)
    assert r.q_hand.shape == (T, 2, 12)
    assert r.object_pose7.shape == (T, 7)
    assert np.all(np.diff(r.t) > 0)
    bounds = [r.phases[p] for p in ("approach", "close", "squeeze", "lift", "hold")]
    assert bounds[0][0] == 0
    assert bounds[-1][1] == T
    assert all(a[1] == b[0] for a, b in itertools.pairwise(bounds))
    # the arms track their keyframes: at the end of the approach the joints sit near the grasp
    # (the palms press 6 mm into the box by design, so the servos hold a small offset)
    k = bounds[0][1] - 1
    assert np.abs(r.q_arm[k, 0] - plan.q_arm_grasp[0][0]).max() < 0.05
    # the object did not rise before the lift began
    z = r.object_pose7[:, 2] - r.object_pose7[0, 2]
    assert z[: bounds[3][0]].max() < 0.02
    # round trip through the records
    save_rollouts(tmp_path / "ro", [r], {"object": "box"})
    meta, back = load_rollouts(tmp_path / "ro")
    assert meta == {"object": "box"}
    assert back[0].label == r.label
    assert back[0].phases == r.phases
    np.testing.assert_array_equal(back[0].q_arm, r.q_arm)


def test_unreachable_and_obstructed_grasps_are_labelled(box: PreparedObject) -> None:
    cfg, arms, T_wo, Ts, qs = _box_task(box, "right")
    T_far = Ts[0].copy()
    T_far[0, 3] += 1.5  # beyond the arm's reach
    # palm up under the box height: the backed-off pre-grasp lies inside the table
    T_up = np.eye(4)
    n_w = np.array([0.0, 1.0, 0.0])  # the right XHand's palm normal in the wrist frame
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # n_w -> +z, fingers -> +y
    assert np.allclose(R @ n_w, [0, 0, 1])
    T_up[:3, :3] = R
    T_up[:3, 3] = [0.45, -0.1, cfg.layout.table_height + 0.06]
    tasks = [Ts[0], T_far, T_up]
    q = np.stack([qs[0]] * 3)
    palm_only = dataclasses.replace(
        cfg, rollout=dataclasses.replace(cfg.rollout, approaches=(("palm", 1.0),))
    )
    gen = torch.Generator().manual_seed(0)
    plan = plan_rollouts(arms, [np.stack(tasks)], [q], T_wo, box.sdf, palm_only, gen)
    assert plan.label[0] is None
    assert plan.label[1] == "wrist_unreachable"
    assert plan.label[2] == "approach_collision"
    # the reason names the keyframe, the arm and the threshold (issue 22, item 9)
    assert plan.unreachable[0] == plan.unreachable[2] == ""
    assert re.fullmatch(
        r"grasp of ur5e_right: wrist position off by \d+\.\d mm \(max 5\).*", plan.unreachable[1]
    ), plan.unreachable[1]
    # the default approaches try again from above: the same grasp is then approached downwards
    # (the blocked one last, past the 16 palm capsules: rows index the per-candidate buffers only)
    tasks_up = [Ts[0], T_far, *[Ts[0]] * 16, T_up]
    q_up = np.stack([qs[0]] * len(tasks_up))
    gen = torch.Generator().manual_seed(0)
    plan_up = plan_rollouts(arms, [np.stack(tasks_up)], [q_up], T_wo, box.sdf, cfg, gen)
    assert plan_up.label == (None, "wrist_unreachable", *[None] * 16, None)
    pre = arms[0].wrist_pose(torch.as_tensor(plan_up.q_arm_pre[0])).numpy()  # (19, 4, 4)
    above = np.array([0.0, 0.0, cfg.rollout.pregrasp_backoff_m])
    np.testing.assert_allclose(pre[-1, :3, 3], T_up[:3, 3] + above, atol=5e-3)
    # a candidate the first approach suits keeps exactly the first approach's pre-grasp
    np.testing.assert_array_equal(plan_up.q_arm_pre[0][0], plan.q_arm_pre[0][0])
    np.testing.assert_array_equal(plan_up.q_arm_grasp[0][0], plan.q_arm_grasp[0][0])
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    r = execute_rollout(scene, plan, 1, cfg)
    assert r.label == "wrist_unreachable"
    assert r.t.shape == (0,)


def test_given_pregrasp_hand_joints_are_the_approach(box: PreparedObject) -> None:
    """``q_hand_pre`` replaces the open hand of the pre-grasp and approach; bad shapes raise."""
    from synmandex.errors import ShapeError

    cfg, arms, T_wo, Ts, qs = _box_task(box, "right")
    q = np.stack([qs[0]] * 2)
    T = np.stack([Ts[0]] * 2)
    q_pre = q + 0.05 * (arms[0].hand.q_open.numpy() - q)  # nearly closed
    gen = torch.Generator().manual_seed(0)
    plan = plan_rollouts(arms, [T], [q], T_wo, box.sdf, cfg, gen, q_hand_pre=[q_pre])
    np.testing.assert_allclose(plan.q_hand_open[0], q_pre)
    default = plan_rollouts(arms, [T], [q], T_wo, box.sdf, cfg, torch.Generator().manual_seed(0))
    np.testing.assert_allclose(default.q_hand_open[0], np.stack([arms[0].hand.q_open.numpy()] * 2))
    with pytest.raises(ShapeError, match="q_hand_pre"):
        plan_rollouts(arms, [T], [q], T_wo, box.sdf, cfg, gen, q_hand_pre=[q_pre[:1]])


def test_rollout_config_validation() -> None:
    from synmandex.arm import RolloutConfig
    from synmandex.errors import ConfigError

    with pytest.raises(ConfigError, match="lift_height_m must exceed lift_threshold_m"):
        RolloutConfig(lift_height_m=0.05)
    with pytest.raises(ConfigError, match="approach_clearance_m"):
        RolloutConfig(approach_clearance_m=-0.001)
    with pytest.raises(ConfigError, match="timestep"):
        RolloutConfig(timestep=0.5)
    with pytest.raises(ConfigError, match="approaches"):
        RolloutConfig(approaches=(("sideways", 1.0),))
    with pytest.raises(ConfigError, match="approaches"):
        RolloutConfig(approaches=(("palm", 0.0),))
    with pytest.raises(ConfigError, match="at least one"):
        RolloutConfig(approaches=())
    cfg = ArmConfig()
    assert ArmConfig.from_yaml(cfg.to_yaml()) == cfg
    assert dataclasses.replace(cfg.rollout, hold_s=0.0).hold_s == 0.0


def _same(a: RolloutResult, b: RolloutResult) -> bool:
    return (
        a.label == b.label
        and a.phases == b.phases
        and a.held == b.held
        and all(
            np.array_equal(getattr(a, k), getattr(b, k)) for k in ("t", "q_arm", "q_hand", "object_pose7")
        )
        and (a.lift_m == b.lift_m or (np.isnan(a.lift_m) and np.isnan(b.lift_m)))
    )


def test_execute_rollouts_is_deterministic_for_any_worker_count(box: PreparedObject) -> None:
    cfg, arms, T_wo, Ts, qs = _box_task(box, "bimanual")
    # three tasks: the hand-made grasp, the box shifted 1 cm (same wrists), and an unreachable one
    T_shift = T_wo.copy()
    T_shift[1, 3] += 0.01
    T_far = [T.copy() for T in Ts]
    T_far[1][0, 3] += 1.5
    tasks_T = [np.stack([Ts[h], Ts[h], T_far[h]]) for h in range(2)]
    tasks_q = [np.stack([qs[h]] * 3) for h in range(2)]
    plan = plan_rollouts(arms, tasks_T, tasks_q, np.stack([T_wo, T_shift, T_wo]), box.sdf, cfg,
                         torch.Generator().manual_seed(0))  # fmt: skip
    assert plan.label == (None, None, "wrist_unreachable")
    one = execute_rollouts(plan, arms, cfg.layout, box, cfg, workers=1)
    two = execute_rollouts(plan, arms, cfg.layout, box, cfg, workers=2, chunks_per_worker=1)
    assert [r.label for r in one] == ["success", "success", "wrist_unreachable"]
    assert all(_same(a, b) for a, b in zip(one, two, strict=True))
    # the batched entry point is execute_rollout over a scene compiled here, rollout by rollout
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    assert all(_same(execute_rollout(scene, plan, b, cfg), one[b]) for b in (1, 0, 2))
    # the two box poses give different trajectories (the check above can fail)
    assert not np.array_equal(one[0].object_pose7, one[1].object_pose7)
    # plans made in chunks join into one, in order
    both = concat_plans([plan, plan])
    assert both.n == 6
    assert both.label == plan.label * 2
    np.testing.assert_array_equal(both.q_arm_grasp[1][3:], plan.q_arm_grasp[1])
    assert torch.equal(both.ik_grasp.valid, torch.cat([plan.ik_grasp.valid] * 2))
    assert torch.equal(both.ik_grasp.arms[0].q_hand[:3], plan.ik_grasp.arms[0].q_hand)
    # rows taken from a joined plan, in any order (how re-planned rows replace failed ones)
    some = take_plan(both, [5, 0, 4])
    assert some.label == ("wrist_unreachable", None, None)
    np.testing.assert_array_equal(some.q_arm_pre[0], both.q_arm_pre[0][[5, 0, 4]])
    np.testing.assert_array_equal(some.T_world_object, both.T_world_object[[5, 0, 4]])
    assert some.unreachable == tuple(both.unreachable[i] for i in (5, 0, 4))
    assert torch.equal(some.ik_grasp.valid, both.ik_grasp.valid[[5, 0, 4]])
    assert all(_same(execute_rollout(scene, some, k, cfg), one[b]) for k, b in ((1, 0), (2, 1)))
    with pytest.raises(ShapeError, match="take_plan"):
        take_plan(both, [6])


def test_rollout_worker_side_imports_no_torch() -> None:
    import subprocess
    import sys

    code = "; ".join(
        [
            "import sys, pickle",
            "import synmandex.arm.simulate as s",
            "from synmandex.arm.config import RolloutConfig",
            "pickle.loads(pickle.dumps((s.run_chunk, RolloutConfig())))",
            "print('torch' in sys.modules)",
        ]
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_approach_paths_that_bring_the_hands_together_are_caught(box: PreparedObject) -> None:
    """The two-arm approach check carries both hands, with their approach joints, along the arm
    paths: a path that starts with the left hand inside the right one fails; resting there (the
    overlap where a path ends is the grasp gate's business) and the planned approach of the
    hand-made box grasp pass."""
    from synmandex.arm.rollout import _hands_apart

    cfg, arms, T_wo, Ts, qs = _box_task(box, "bimanual")
    plan = plan_rollouts(arms, [T[None] for T in Ts], [q[None] for q in qs], T_wo, box.sdf, cfg,
                         torch.Generator().manual_seed(0))  # fmt: skip
    assert plan.label == (None,)
    q_g = [torch.as_tensor(plan.q_arm_grasp[h][0]) for h in range(2)]
    q_hand = [torch.as_tensor(qs[h])[None] for h in range(2)]
    # the left wrist 2 cm from the right one, same orientation: the hands interpenetrate
    W = arms[0].wrist_pose(q_g[0][None])[0].clone()
    W[:3, 3] += torch.tensor([0.0, 0.0, 0.02], dtype=W.dtype)
    sol = arms[1].analytic_ik(W[None])
    branch = int(torch.nonzero(sol.valid[0])[0, 0])
    q_in = sol.q[0, branch]
    f0 = arms[0].forward_kinematics(q_g[0][None], q_hand[0]).hand
    f1 = arms[1].forward_kinematics(q_in[None], q_hand[1]).hand
    assert f0 is not None
    assert f1 is not None
    assert float(arms[0].hand.hand_hand_distance(f0, arms[1].hand, f1).min()) < -0.01

    def path(a: torch.Tensor, b: torch.Tensor, n: int = 8) -> torch.Tensor:
        s = torch.linspace(0.0, 1.0, n, dtype=a.dtype)[:, None]
        return (a[None] + s * (b - a)[None])[None]  # (1, n, 6)

    still = path(q_g[0], q_g[0])
    tol = -cfg.ik.max_penetration_m
    assert not bool(_hands_apart(arms, [still, path(q_in, q_g[1])], q_hand, tol)[0])
    assert bool(_hands_apart(arms, [still, path(q_in, q_in)], q_hand, tol)[0])
    pre = [torch.as_tensor(plan.q_arm_pre[h][0]) for h in range(2)]
    q_open = [torch.as_tensor(plan.q_hand_open[h]) for h in range(2)]
    assert bool(_hands_apart(arms, [path(pre[h], q_g[h]) for h in range(2)], q_open, tol)[0])


def test_an_approach_whose_open_fingers_reach_into_the_table_falls_back() -> None:
    """Fingers pointing down 17 cm above the table: the open hand's fingertips reach 3.6 cm
    into it, curled they clear it by 4 cm. Approaching with the open hand is an
    ``approach_collision`` (the approach is checked with the hand joints it approaches with);
    with the curled joints as the fallback the same task is planned, approaching curled."""
    cfg = ArmConfig(layout=default_layout("right"))
    arms = build_arms(cfg.layout)
    hand = arms[0].hand
    q_open = hand.q_open.numpy()
    q_curl = q_open.copy()
    for j, name in enumerate(hand.joint_names):
        if "thumb" not in name and name.endswith(("joint1", "joint2")):
            q_curl[j] = 1.6
    T = np.eye(4)
    T[:3, :3] = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # fingers down, palm to +x
    T[:3, 3] = [0.45, -0.1, cfg.layout.table_height + 0.17]
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0.45, 0.3, cfg.layout.table_height]  # no object in the way (no SDF)

    def lowest(q: np.ndarray) -> float:
        fk = hand.forward_kinematics(torch.as_tensor(q)[None], torch.as_tensor(T)[None], limits="ignore")
        up = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
        return float(hand.plane_distance(fk, up, cfg.layout.table_height).min())

    assert lowest(q_open) < -0.03
    assert lowest(q_curl) > 0.03
    gen = torch.Generator().manual_seed(0)
    plan = plan_rollouts(arms, [T[None]], [q_curl[None]], T_wo, None, cfg, gen)
    assert plan.label == ("approach_collision",)
    gen = torch.Generator().manual_seed(0)
    back = plan_rollouts(
        arms, [T[None]], [q_curl[None]], T_wo, None, cfg, gen, q_hand_pre_fallback=[q_curl[None]]
    )
    assert back.label == (None,)
    np.testing.assert_allclose(back.q_hand_open[0][0], q_curl)
    with pytest.raises(ShapeError, match="q_hand_pre_fallback"):
        plan_rollouts(arms, [T[None]], [q_curl[None]], T_wo, None, cfg, gen, q_hand_pre_fallback=[q_curl])


def test_a_preshaped_approach_through_the_object_falls_back_to_the_held_one(box: PreparedObject) -> None:
    """A 12 mm ball 5 cm short of a fingertip's grasp position along the palm approach: the
    opening and closing hand sweeps through it on the way and ends clear of it. Without
    ``approach_object_clearance_m`` the preshaped approach is planned (the IK's object term
    covers the arm's capsules only); with it that approach fails and the held one, checked as
    before, is planned instead (its start is the approach joints, not the open hand)."""
    import trimesh

    from synmandex.objects.prepare import prepare_mesh

    cfg, arms, _, Ts, qs = _box_task(box, "right")
    T, q = Ts[0], qs[0]
    hand = arms[0].hand
    fk = hand.forward_kinematics(torch.as_tensor(q)[None], torch.as_tensor(T)[None], limits="ignore")
    kp = fk.keypoints[0].numpy()
    tip = kp[np.argmax(np.linalg.norm(kp - T[:3, 3], axis=1))]
    n_palm = T[:3, :3] @ np.array([0.0, 1.0, 0.0])  # the right XHand's palm normal, world
    T_ball = np.eye(4)
    T_ball[:3, 3] = tip - 0.05 * n_palm
    ball = prepare_mesh(trimesh.creation.icosphere(subdivisions=3, radius=0.012), "ball")
    rc = dataclasses.replace(cfg.rollout, approaches=(("palm", 1.0),), approach_preshape=True)
    starts = {}
    for oc in (None, 0.0):
        c = dataclasses.replace(cfg, rollout=dataclasses.replace(rc, approach_object_clearance_m=oc))
        gen = torch.Generator().manual_seed(0)
        plan = plan_rollouts(arms, [T[None]], [q[None]], T_ball, ball.sdf, c, gen, q_hand_pre=[q[None]])
        assert plan.label == (None,)
        starts[oc] = plan.q_hand_start[0][0]
    np.testing.assert_allclose(starts[None], hand.q_open.numpy())  # preshaped
    np.testing.assert_allclose(starts[0.0], q)  # held
    with pytest.raises(ConfigError, match="approach_object_clearance_m"):
        dataclasses.replace(rc, approach_object_clearance_m=-0.001)


def test_a_preshaped_approach_starts_open(box: PreparedObject) -> None:
    """``approach_preshape``: the hands start the approach open and reach the approach joints
    by its end (plan, keyframes, the simulated joints); concat and take keep the start."""
    from synmandex.arm.rollout import keyframes

    cfg, arms, T_wo, Ts, qs = _box_task(box, "right")
    hand = arms[0].hand
    q = np.stack([qs[0]] * 2)
    q_pre = q + 0.3 * (hand.q_open.numpy() - q)
    pre = dataclasses.replace(cfg, rollout=dataclasses.replace(cfg.rollout, approach_preshape=True))
    gen = torch.Generator().manual_seed(0)
    plan = plan_rollouts(arms, [np.stack([Ts[0]] * 2)], [q], T_wo, box.sdf, pre, gen, q_hand_pre=[q_pre])
    assert plan.label == (None, None)
    np.testing.assert_allclose(plan.q_hand_start[0], np.stack([hand.q_open.numpy()] * 2))
    np.testing.assert_allclose(plan.q_hand_open[0], q_pre)
    np.testing.assert_allclose(keyframes(plan, 1).q_hand_start[0], hand.q_open.numpy())
    both = concat_plans([plan, take_plan(plan, [1])])
    assert both.q_hand_start[0].shape == (3, hand.num_joints)
    plain = plan_rollouts(arms, [np.stack([Ts[0]] * 2)], [q], T_wo, box.sdf, cfg, gen, q_hand_pre=[q_pre])
    assert plain.q_hand_start == ()
    assert keyframes(plain, 0).q_hand_start == ()
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, pre.rollout), arms)
    r = execute_rollout(scene, plan, 0, pre)
    a0, a1 = r.phases["approach"]
    start, end = r.q_hand[a0, 0], r.q_hand[a1 - 1, 0]
    assert np.abs(start - hand.q_open.numpy()).max() < np.abs(start - q_pre[0]).max()
    assert np.abs(end - q_pre[0]).max() < 0.1
    with pytest.raises(ConfigError, match="approach_preshape"):
        dataclasses.replace(cfg.rollout, approach_preshape=1)  # type: ignore[arg-type]


def test_arm_to_other_hand_clearance_matches_mujoco(box: PreparedObject) -> None:
    """``_arm_hand_clearance``: each arm's table-checked links against the other arm's hand,
    equal to MuJoCo's own ``mj_geomDistance`` between the same geoms of the compiled rollout
    scene, at the hand-made bimanual box grasp and at seeded perturbations of it."""
    import mujoco

    from synmandex.arm.rollout import _arm_hand_clearance

    cfg, arms, T_wo, Ts, qs = _box_task(box, "bimanual")
    gen = torch.Generator().manual_seed(0)
    plan = plan_rollouts(arms, [T[None] for T in Ts], [q[None] for q in qs], T_wo, box.sdf, cfg, gen)
    rng = np.random.default_rng(0)
    q_arm = [np.concatenate([a, a + rng.uniform(-0.6, 0.6, (4, 6))]) for a in plan.q_arm_grasp]  # (5, 6)
    q_hand = [np.concatenate([q[None], q + rng.uniform(-0.3, 0.3, (4, q.size))]) for q in qs]
    q_hand = [
        np.clip(q, a.hand.lower.numpy(), a.hand.upper.numpy()) for q, a in zip(q_hand, arms, strict=True)
    ]
    ours = _arm_hand_clearance(
        arms, [torch.as_tensor(q)[:, None] for q in q_arm], [torch.as_tensor(q) for q in q_hand],
        [torch.as_tensor(q) for q in q_hand],
    ).numpy()[:, 0]  # fmt: skip
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    m, d = scene.model, scene.data
    fromto = np.zeros(6)
    for k in range(5):
        scene.reset(
            [q[k] for q in q_arm], [q[k] for q in q_hand], np.array([0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0])
        )
        ref = np.inf
        for h, arm in enumerate(arms):
            links = [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{arm.name}_c{i}") for i in arm.table_capsules
            ]
            for g1 in links:
                for g2 in scene.index[1 - h].hand_geoms:
                    ref = min(ref, mujoco.mj_geomDistance(m, d, g1, int(g2), 10.0, fromto))
        np.testing.assert_allclose(ours[k], ref, atol=1e-6)
    assert ours.min() < 0.1  # some perturbation brings an arm near the other hand
    with pytest.raises(ConfigError, match="arm_clearance_m"):
        dataclasses.replace(cfg.rollout, arm_clearance_m=-0.001)
