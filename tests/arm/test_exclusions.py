"""Hand link pairs left out of the arm scene's collision detection: they never touch, the
MuJoCo geoms are the capsules of that bound, and the rollouts are unchanged by leaving them out."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch

from synmandex.arm import ArmConfig, RolloutConfig, build_arms, exclusions
from synmandex.arm.exclusions import CLEARANCE_M, PAD_RAD, apart_link_pairs, min_pair_distances
from synmandex.arm.handmade import box_side_grasps, table_pose
from synmandex.arm.rollout import execute_rollout, plan_rollouts
from synmandex.arm.scene import ArmScene, arm_scene_xml
from synmandex.arm.simulate import ARM_HIT, HELD, TABLE_HIT
from synmandex.cache import read_npz
from synmandex.errors import ConfigError
from synmandex.hands import get_hand
from synmandex.hands.collision import Capsules, capsule_capsule_distance
from synmandex.hands.model import HandModel
from synmandex.objects import PreparedObject, prepare


@pytest.fixture(scope="module")
def box() -> PreparedObject:
    return prepare("box")


def _link_distance(hand: HandModel, caps: Capsules, a: str, b: str) -> torch.Tensor:
    """(S,) the smallest distance between every capsule of link a and every capsule of link b."""
    li = hand.capsule_link_index
    ia = torch.nonzero(li == hand.link_index(a))[:, 0]
    ib = torch.nonzero(li == hand.link_index(b))[:, 0]
    d = capsule_capsule_distance(
        caps.a[:, ia, None], caps.b[:, ia, None], caps.radius[ia, None],
        caps.a[:, None, ib], caps.b[:, None, ib], caps.radius[None, ib],
    )  # fmt: skip
    return d.amin((1, 2))


def _caps(hand: HandModel, q: torch.Tensor) -> Capsules:
    return hand.capsules(hand.forward_kinematics(q, limits="ignore"))


@pytest.mark.parametrize("name", ["xhand_right", "xhand_left"])
def test_apart_pairs_never_touch_over_the_widened_joint_ranges(name: str) -> None:
    hand = get_hand(name)
    apart = apart_link_pairs(hand)
    side = "right" if name.endswith("right") else "left"
    # the parallel fingers: a proximal link and the neighbour's distal link stay apart
    for a, b in (("mid_link1", "ring_link2"), ("ring_link2", "pinky_link1")):
        assert (f"{side}_hand_{a}", f"{side}_hand_{b}") in apart
    assert set(apart) <= set(hand.self_collision_pairs)
    # fresh draws (another seed) over the joint ranges widened by PAD_RAD, and the limits' corners
    g = torch.Generator().manual_seed(123)
    lo, hi = hand.lower - PAD_RAD, hand.upper + PAD_RAD
    q = lo + torch.rand(3000, hand.num_joints, generator=g, dtype=torch.float64) * (hi - lo)
    q = torch.cat([q, hand.lower[None], hand.upper[None], hand.q_open[None]])
    caps = _caps(hand, q)
    for a, b in apart:
        assert float(_link_distance(hand, caps, a, b).min()) > CLEARANCE_M, (a, b)
    # and the pairs kept in the scene include ones that do touch (the thumb against the palm)
    kept = [p for p in hand.self_collision_pairs if p not in apart]
    touching = [p for p in kept if float(_link_distance(hand, caps, *p).min()) <= 0]
    assert (f"{side}_hand_link", f"{side}_hand_thumb_rota_link2") in touching


def test_apart_pairs_are_cached_on_disk_to_the_bit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second process (here: the memory cache cleared) reads the searched pairs back, the same
    pairs, without searching; the stored mask is the searched one."""
    monkeypatch.setenv("SYNMANDEX_CACHE", str(tmp_path))
    hand = get_hand("xhand_right")
    exclusions._apart_cached.cache_clear()
    try:
        cold = apart_link_pairs(hand)
        (entry,) = (tmp_path / "arm").rglob("*.npz")
        stored = read_npz(entry)
        assert stored is not None
        searched = np.array([p in cold for p in hand.self_collision_pairs])
        assert stored["value"].dtype == searched.dtype
        assert stored["value"].tobytes() == searched.tobytes()

        def boom(*args: object, **kwargs: object) -> None:
            raise AssertionError("the pair search ran again instead of reading the cache")

        monkeypatch.setattr(exclusions, "min_pair_distances", boom)
        exclusions._apart_cached.cache_clear()
        assert apart_link_pairs(hand) == cold
        with pytest.raises(AssertionError, match="ran again"):  # other settings: another key
            apart_link_pairs(hand, clearance_m=CLEARANCE_M * 2)
    finally:
        exclusions._apart_cached.cache_clear()


def test_min_pair_distances_rejects_bad_arguments() -> None:
    hand = get_hand("xhand_right")
    with pytest.raises(ConfigError):
        min_pair_distances(hand, pad_rad=-0.1)
    with pytest.raises(ConfigError):
        min_pair_distances(hand, samples=0)
    with pytest.raises(ConfigError):
        apart_link_pairs(hand, clearance_m=-1.0)
    with pytest.raises(ConfigError):
        RolloutConfig(exclude_apart_pairs="yes")  # type: ignore[arg-type]


def test_scene_geoms_are_the_capsules_of_the_bound(box: PreparedObject) -> None:
    """MuJoCo's own distance between the geoms of an excluded pair equals our capsule distance,
    so the bound holds for the simulated hand; the pairs are excluded in the compiled model."""
    cfg = ArmConfig()
    arms = build_arms(cfg.layout)
    xml = arm_scene_xml(arms, cfg.layout, box.convex_parts, box.mass, cfg.rollout)
    scene = ArmScene(xml, arms)
    off = ArmScene(
        arm_scene_xml(
            arms, cfg.layout, box.convex_parts, box.mass,
            dataclasses.replace(cfg.rollout, exclude_apart_pairs=False),
        ),
        arms,
    )  # fmt: skip
    m, d = scene.model, scene.data
    pairs = [p for arm in arms for p in apart_link_pairs(arm.hand)]
    assert m.nexclude == off.model.nexclude + len(pairs)
    excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in m.exclude_signature}
    g = torch.Generator().manual_seed(5)
    qh = [a.hand.sample_q(1, g) for a in arms]
    pose = np.array([0.55, 0, 0.8, 1, 0, 0, 0])
    scene.reset([a.q_home.numpy() for a in arms], [q[0].numpy() for q in qh], pose)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    for arm, q in zip(arms, qh, strict=True):
        for a, b in apart_link_pairs(arm.hand):
            ba, bb = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in (a, b))
            assert (min(ba, bb), max(ba, bb)) in excluded
            ga, gb = (np.nonzero(m.geom_bodyid == x)[0] for x in (ba, bb))
            fromto = np.zeros(6)
            d_mj = min(mujoco.mj_geomDistance(m, d, int(i), int(j), 1.0, fromto) for i in ga for j in gb)
            d_ours = float(_link_distance(arm.hand, _caps(arm.hand, q), a, b)[0])
            assert abs(d_mj - d_ours) < 1e-6, (a, b, d_mj, d_ours)


def _reference_flags(scene: ArmScene) -> tuple[bool, bool, bool]:
    """The contact flags by a plain loop over the contacts."""
    d = scene.data
    arm_hit = table_hit = held = False
    for g1, g2 in d.contact.geom[: d.ncon]:
        for x, y in ((g1, g2), (g2, g1)):
            if scene._arm_geom[x] and (scene._table_geom[y] or scene._object_geom[y] or scene._robot_geom[y]):
                arm_hit = True
            if scene._robot_geom[x] and scene._table_geom[y]:
                table_hit = True
            if scene._hand_geom[x] and scene._object_geom[y]:
                held = True
    return arm_hit, table_hit, held


def test_exclusions_leave_the_rollout_unchanged(box: PreparedObject) -> None:
    cfg = ArmConfig()
    lay = cfg.layout
    arms = build_arms(lay)
    T_wo = table_pose(box.stable_poses[0].T_table_object, lay.table_height, lay.object_xy, np.pi / 2)
    half = np.abs(T_wo[:3, :3]) @ (box.frame.dims_m / 2)
    Ts, qs = box_side_grasps(arms, half, T_wo, table_height=lay.table_height, flex=0.3)
    plan = plan_rollouts(arms, [T[None] for T in Ts], [q[None] for q in qs], T_wo, box.sdf, cfg,
                         torch.Generator().manual_seed(0))  # fmt: skip
    assert plan.label == (None,)
    out = []
    for on in (True, False):
        rc = dataclasses.replace(cfg.rollout, exclude_apart_pairs=on)
        scene = ArmScene(arm_scene_xml(arms, lay, box.convex_parts, box.mass, rc), arms)
        out.append(execute_rollout(scene, plan, 0, dataclasses.replace(cfg, rollout=rc)))
        # the contact bits agree with a plain loop over the contacts (the box held at the end)
        code = scene.contact_code()
        flags = (bool(code & ARM_HIT), bool(code & TABLE_HIT), bool(code & HELD))
        assert flags == _reference_flags(scene) == scene.contact_flags()
        assert flags[2]
    a, b = out
    assert a.label == b.label == "success"
    np.testing.assert_array_equal(a.q_arm, b.q_arm)
    np.testing.assert_array_equal(a.q_hand, b.q_hand)
    np.testing.assert_array_equal(a.object_pose7, b.object_pose7)
