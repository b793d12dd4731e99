"""The MuJoCo arm scene against our kinematics (MuJoCo's own FK as the independent reference)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import torch

from synmandex.arm import ArmConfig, build_arms
from synmandex.arm.scene import ArmScene, arm_scene_xml
from synmandex.objects import prepare


def test_mujoco_bodies_follow_our_forward_kinematics() -> None:
    cfg = ArmConfig()
    arms = build_arms(cfg.layout)
    box = prepare("box")
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    m, d = scene.model, scene.data
    assert m.nu == 36  # 2 x (6 arm + 12 hand) position servos
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        qa = [(torch.rand(1, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi for _ in arms]
        qh = [a.hand.sample_q(1, g) for a in arms]
        scene.reset(
            [q[0].numpy() for q in qa], [q[0].numpy() for q in qh], np.array([0.55, 0, 0.8, 1, 0, 0, 0])
        )
        mujoco.mj_kinematics(m, d)
        for arm, q_arm, q_hand in zip(arms, qa, qh, strict=True):
            fk = arm.forward_kinematics(q_arm, q_hand)
            for k in range(1, 7):
                b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{arm.name}_link{k}")
                T = fk.arm.T_world_body[0, k].numpy()
                np.testing.assert_allclose(d.xpos[b], T[:3, 3], atol=1e-9)
                np.testing.assert_allclose(d.xmat[b].reshape(3, 3), T[:3, :3], atol=1e-9)
            assert fk.hand is not None
            for i, link in enumerate(arm.hand.link_names):
                b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link)
                T = fk.hand.T_world_link[0, i].numpy()
                np.testing.assert_allclose(d.xpos[b], T[:3, 3], atol=1e-7)
                np.testing.assert_allclose(d.xmat[b].reshape(3, 3), T[:3, :3], atol=1e-7)
            for j, name in enumerate(arm.hand.keypoint_names):
                s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{arm.hand.name}_kp_{name}")
                np.testing.assert_allclose(d.site_xpos[s], fk.hand.keypoints[0, j].numpy(), atol=1e-7)
    # the joint state reads back what was set
    qa_back, qh_back = scene.joint_state()
    np.testing.assert_allclose(qa_back[0], qa[0][0].numpy())
    np.testing.assert_allclose(qh_back[1], qh[1][0].numpy())


def test_servos_hold_a_configuration_against_gravity() -> None:
    cfg = ArmConfig()
    arms = build_arms(cfg.layout)
    box = prepare("box")
    scene = ArmScene(arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout), arms)
    qa = [a.q_home.numpy() for a in arms]
    qh = [a.hand.q_open.numpy() for a in arms]
    scene.reset(qa, qh, np.array([0.55, 0.0, 0.714 + 0.0375, 1, 0, 0, 0]))
    scene.step(250)  # 1 s
    qa_now, _ = scene.joint_state()
    for a, b in zip(qa, qa_now, strict=True):
        assert np.abs(a - b).max() < 1e-3
    # the box rests on the table top
    assert abs(scene.object_pose7()[2] - (0.714 + 0.0375)) < 2e-3
