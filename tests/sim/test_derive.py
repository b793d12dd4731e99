"""Contact-derived pre-grasps and squeezes (``synmandex.sim.derive``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from synmandex.errors import ConfigError, ShapeError
from synmandex.hands import HandModel, get_hand
from synmandex.sim.config import DeriveConfig
from synmandex.sim.derive import clear_pregrasps, contact_jacobians, derive_contact_grasps, torque_squeeze
from synmandex.sim.record import derive_hand_grasp

CONTACT = DeriveConfig(method="contact")


def _tip_point(hand: HandModel, q: np.ndarray, link: int, offset: np.ndarray) -> np.ndarray:
    """(B, 3) a point fixed in ``link`` at ``offset`` (link frame), wrist frame."""
    T = hand.forward_kinematics(torch.as_tensor(q), None, limits="ignore").T_world_link[:, link].numpy()
    return np.asarray(np.einsum("bij,j->bi", T[:, :3, :3], offset) + T[:, :3, 3])


def _grasp(hand: HandModel, B: int, seed: int = 0) -> np.ndarray:
    gen = torch.Generator().manual_seed(seed)
    mid = 0.5 * (hand.lower + hand.upper).double()
    span = (hand.upper - hand.lower).double()
    return (
        mid + 0.3 * span * (torch.rand(B, hand.num_joints, generator=gen, dtype=torch.float64) - 0.5)
    ).numpy()


def test_jacobians_match_autograd(hand: HandModel) -> None:
    """Finite differences against torch.autograd through the hand's forward kinematics."""
    q = _grasp(hand, 3)
    links = [hand.link_index(n) for n in hand.link_names[-3:]]
    offset = torch.tensor([0.004, -0.002, 0.01], dtype=torch.float64)
    link = torch.tensor([links] * 3)
    p = torch.as_tensor(np.stack([_tip_point(hand, q, li, offset.numpy()) for li in links], axis=1))
    J = contact_jacobians(hand, torch.as_tensor(q), link, p)  # (B, K, 3, J)
    for b in range(3):
        for k, li in enumerate(links):

            def point(qb: torch.Tensor, li: int = li) -> torch.Tensor:
                T = hand.forward_kinematics(qb[None], None, limits="ignore").T_world_link[0, li]
                return T[:3, :3] @ offset + T[:3, 3]

            ref = torch.autograd.functional.jacobian(point, torch.as_tensor(q[b]))
            assert torch.allclose(J[b, k], ref, atol=1e-7), (b, k)


def test_pregrasp_moves_contacts_out_along_normals_and_squeeze_in(hand: HandModel) -> None:
    """A contact on a fingertip with a normal its finger can follow: with little damping the
    pre-grasp moves the point about ``contact_clearance_m`` out along it and the squeeze about
    ``contact_squeeze_m`` in; the default damping moves it less, never the wrong way; the
    wrist backs off along the palm normal only."""
    B = 4
    q = _grasp(hand, B, seed=1)
    tip = hand.fingertip_index[1]
    offset = np.array([0.0, 0.005, 0.0])
    p_w = _tip_point(hand, q, tip, offset)  # (B, 3) wrist frame
    J = contact_jacobians(
        hand, torch.as_tensor(q), torch.full((B, 1), tip), torch.as_tensor(p_w[:, None])
    ).numpy()[:, 0]  # (B, 3, J)
    col = np.linalg.norm(J, axis=1).argmax(-1)  # (B,) the joint that moves the tip most
    n = J[np.arange(B), :, col]  # (B, 3) the direction that joint moves it
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    T = np.tile(np.eye(4), (B, 1, 1))
    T[:, :3, 3] = [0.1, -0.2, 0.8]
    link, p_c, n_c = np.full((B, 1), tip), p_w[:, None] + T[:, None, :3, 3], n[:, None]
    sharp = DeriveConfig(method="contact", contact_damping=1e-9)
    along = {}
    for name, cfg in (("sharp", sharp), ("default", CONTACT)):
        d = derive_contact_grasps(hand, T, q, link, p_c, n_c, cfg)
        moved_pre = _tip_point(hand, d.q_pregrasp, tip, offset) - p_w
        moved_sq = _tip_point(hand, d.q_squeeze, tip, offset) - p_w
        along[name] = (np.einsum("bi,bi->b", moved_pre, n), np.einsum("bi,bi->b", moved_sq, n))
    assert np.allclose(along["sharp"][0], CONTACT.contact_clearance_m, rtol=0.2)
    assert np.allclose(along["sharp"][1], -CONTACT.contact_squeeze_m, rtol=0.2)
    assert (along["default"][0] > 0).all()
    assert (along["default"][0] <= along["sharp"][0] + 1e-4).all()
    assert (along["default"][1] < 0).all()
    assert (along["default"][1] >= along["sharp"][1] - 1e-4).all()
    palm = np.array([0.0, 1.0, 0.0])  # XHand right: +y of the palm frame
    assert np.allclose(d.T_world_wrist_pregrasp[:, :3, 3], T[:, :3, 3] - CONTACT.contact_backoff_m * palm)
    assert np.allclose(d.T_world_wrist_pregrasp[:, :3, :3], T[:, :3, :3])
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    assert ((d.q_pregrasp >= lo) & (d.q_pregrasp <= hi)).all()


def test_no_moving_contact_falls_back_to_the_palm_rule(hand: HandModel) -> None:
    """Padding only, or contacts on the palm (root link): the joints follow the palm rule."""
    B = 2
    q = _grasp(hand, B, seed=2)
    T = np.tile(np.eye(4), (B, 1, 1))
    pad = np.full((B, 2), -1)
    pts = np.zeros((B, 2, 3))
    normals = np.tile([0.0, 1.0, 0.0], (B, 2, 1))
    palm_link = np.zeros((B, 2), dtype=np.int64)
    for link in (pad, palm_link):
        d = derive_contact_grasps(hand, T, q, link, pts, normals, CONTACT)
        for b in range(B):
            ref = derive_hand_grasp(hand, T[b], q[b], CONTACT)
            assert np.allclose(d.q_pregrasp[b], ref.q_pregrasp)
            assert np.allclose(d.q_squeeze[b], ref.q_squeeze)


def test_bad_shapes_and_settings(hand: HandModel) -> None:
    q = _grasp(hand, 2)
    T = np.tile(np.eye(4), (2, 1, 1))
    with pytest.raises(ShapeError, match="contact_link"):
        derive_contact_grasps(hand, T, q, np.zeros((2, 3), int), np.zeros((2, 2, 3)), np.zeros((2, 2, 3)))
    with pytest.raises(ShapeError, match="q_grasp"):
        derive_contact_grasps(
            hand, T, q[:, :3], np.zeros((2, 1), int), np.zeros((2, 1, 3)), np.zeros((2, 1, 3))
        )
    with pytest.raises(ConfigError, match="method"):
        DeriveConfig(method="fingers")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="contact_damping"):
        DeriveConfig(contact_damping=0.0)
    with pytest.raises(ConfigError, match="pregrasp_wrist_damping"):
        DeriveConfig(pregrasp_wrist_damping=0.0)


def test_torque_squeeze_scales_the_peak_and_clamps(hand: HandModel) -> None:
    """Targets q + s tau with one s per grasp shared by its hands: the largest offset over both
    hands is ``peak_rad``, offsets keep the torques' proportions, limits clamp, a grasp with no
    torque is reported and left at q."""
    q = _grasp(hand, 3, seed=4)
    J = hand.num_joints
    rng = np.random.default_rng(0)
    tau_a, tau_b = rng.normal(size=(3, J)), 0.1 * rng.normal(size=(3, J))
    tau_a[2], tau_b[2] = 0.0, 0.0
    (qa, qb), ok = torque_squeeze((hand, hand), (q, q), (tau_a, tau_b), 0.2)
    assert ok.tolist() == [True, True, False]
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    for b in range(2):
        s = 0.2 / max(np.abs(tau_a[b]).max(), np.abs(tau_b[b]).max())
        assert np.allclose(qa[b], np.clip(q[b] + s * tau_a[b], lo, hi))
        assert np.allclose(qb[b], np.clip(q[b] + s * tau_b[b], lo, hi))
    assert np.allclose(qa[2], q[2])
    assert np.allclose(qb[2], q[2])
    with pytest.raises(ShapeError, match="one q and one tau per hand"):
        torque_squeeze((hand,), (q, q), (tau_a,), 0.2)
    with pytest.raises(ConfigError, match="squeeze_rule"):
        DeriveConfig(squeeze_rule="hard")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="balanced_peak_rad"):
        DeriveConfig(balanced_peak_rad=0.0)


def _self_min(hand: HandModel, q: np.ndarray) -> np.ndarray:
    """(B,) the smallest self-collision pair distance of joints ``q (B, J)``."""
    fk = hand.forward_kinematics(torch.as_tensor(q), None, limits="ignore")
    return hand.self_collision_distance(fk).min(dim=1).values.numpy()


def _curled(hand: HandModel) -> np.ndarray:
    """(J,) the open hand with the four fingers curled (their flexion joints at 1.6 rad)."""
    q = hand.q_open.numpy().copy()
    for j, name in enumerate(hand.joint_names):
        if "thumb" not in name and name.endswith(("joint1", "joint2")):
            q[j] = 1.6
    return q


def test_clear_pregrasps_pulls_a_finger_back_from_its_neighbour(hand: HandModel) -> None:
    """A pre-grasp that swings the index finger into the middle finger (abduction at its limit:
    the capsules overlap 15 mm) is pulled back towards the grasp to the largest tried fraction
    whose overlap is no worse than the grasp's plus the tolerance; a clean pre-grasp is kept."""
    J = hand.num_joints
    q_grasp = np.stack([hand.q_open.numpy()] * 2)
    q_pre = q_grasp.copy()
    q_pre[0, hand.joint_names.index("right_hand_index_bend_joint")] = float(hand.upper[3])
    q_pre[1, hand.joint_names.index("right_hand_index_joint1")] = 0.5  # flexion: no overlap
    assert _self_min(hand, q_pre)[0] < -0.01
    assert _self_min(hand, q_grasp).min() > 0
    T = np.tile(np.eye(4), (2, 1, 1))
    tol = 0.001
    (q,), keep = clear_pregrasps((hand,), (T,), (q_grasp,), (q_pre,), tol, steps=8)
    assert q.shape == (2, J)
    assert keep[1] == 1.0
    np.testing.assert_allclose(q[1], q_pre[1])
    assert 0.0 < keep[0] < 1.0
    np.testing.assert_allclose(q[0], q_grasp[0] + keep[0] * (q_pre[0] - q_grasp[0]))
    assert _self_min(hand, q[:1])[0] >= -tol
    bigger = q_grasp[:1] + (keep[0] + 1 / 8) * (q_pre[:1] - q_grasp[:1])
    assert _self_min(hand, bigger)[0] < -tol  # the next fraction up overlaps: keep is the largest


def test_clear_pregrasps_keeps_two_hands_apart() -> None:
    """Two hands fingertip to fingertip: curled at the grasp they are 15 cm apart, opened at
    the pre-grasp their fingers overlap 12 mm; the pre-grasp of both is pulled back together
    until they clear; a grasp that already overlaps may keep that overlap."""
    right, left = get_hand("xhand_right"), get_hand("xhand_left")
    T_r = np.eye(4)[None]
    T_l = np.eye(4)[None].copy()
    T_l[0, :3, :3] = np.diag([1.0, -1.0, -1.0])  # fingers up, towards the right hand's
    T_l[0, 2, 3] = -0.40

    def apart(q_r: np.ndarray, q_l: np.ndarray) -> float:
        f_r = right.forward_kinematics(torch.as_tensor(q_r), torch.as_tensor(T_r), limits="ignore")
        f_l = left.forward_kinematics(torch.as_tensor(q_l), torch.as_tensor(T_l), limits="ignore")
        return float(right.hand_hand_distance(f_r, left, f_l).min())

    g_r, g_l = _curled(right)[None], _curled(left)[None]
    p_r, p_l = right.q_open.numpy()[None], left.q_open.numpy()[None]
    assert apart(g_r, g_l) > 0.1
    assert apart(p_r, p_l) < -0.01
    (q_r, q_l), keep = clear_pregrasps((right, left), (T_r, T_l), (g_r, g_l), (p_r, p_l), 0.001)
    assert 0.0 < keep[0] < 1.0
    assert apart(q_r, q_l) >= -0.001
    np.testing.assert_allclose(q_l, g_l + keep[0] * (p_l - g_l))  # one fraction for both hands
    # the same overlap at the grasp itself is allowed: nothing to pull back
    (q_r2, _), keep2 = clear_pregrasps((right, left), (T_r, T_l), (p_r, p_l), (p_r, p_l), 0.001)
    assert keep2[0] == 1.0
    np.testing.assert_allclose(q_r2, p_r)


def test_clear_pregrasps_bad_input(hand: HandModel) -> None:
    q = hand.q_open.numpy()[None]
    T = np.eye(4)[None]
    with pytest.raises(ShapeError, match="one or two hands"):
        clear_pregrasps((hand,) * 3, (T,) * 3, (q,) * 3, (q,) * 3, 0.001)
    with pytest.raises(ShapeError, match="q_grasp and q_pregrasp"):
        clear_pregrasps((hand,), (T,), (q,), (q[:, :4],), 0.001)
    with pytest.raises(ShapeError, match="steps"):
        clear_pregrasps((hand,), (T,), (q,), (q,), 0.001, steps=0)
    with pytest.raises(ConfigError, match="pregrasp_overlap_tol_m"):
        DeriveConfig(pregrasp_overlap_tol_m=-0.001)
    (out,), keep = clear_pregrasps((hand,), (T[:0],), (q[:0],), (q[:0],), 0.001)
    assert out.shape == (0, hand.num_joints)
    assert keep.shape == (0,)


def test_clear_pregrasps_keeps_fingers_off_the_table(hand: HandModel) -> None:
    """Curled at the grasp the fingers clear a table 18 cm below the wrist (fingers pointing
    down); opened at the pre-grasp they reach through it. The pre-grasp is pulled back until
    every capsule keeps the clearance (or its grasp distance, if smaller); without the table
    it is kept."""
    T = np.eye(4)[None]
    q_grasp, q_pre = _curled(hand)[None], hand.q_open.numpy()[None]
    table = ((0.0, 0.0, 1.0), -0.18)

    def lowest(q: np.ndarray) -> float:
        fk = hand.forward_kinematics(torch.as_tensor(q), torch.as_tensor(T), limits="ignore")
        return float(hand.plane_distance(fk, torch.tensor(table[0], dtype=torch.float64), table[1]).min())

    assert lowest(q_grasp) > 0.002
    assert lowest(q_pre) < -0.01
    (q,), keep = clear_pregrasps((hand,), (T,), (q_grasp,), (q_pre,), 0.001, table=table)
    assert 0.0 < keep[0] < 1.0
    assert lowest(q) >= 0.002 - 1e-9
    (_,), keep_free = clear_pregrasps((hand,), (T,), (q_grasp,), (q_pre,), 0.001)
    assert keep_free[0] == 1.0


WRIST = DeriveConfig(method="contact", pregrasp_wrist_damping=0.1)


def test_palm_contact_backs_the_wrist_off_in_closed_form(hand: HandModel) -> None:
    """A contact on the palm only (no joint moves it): the wrist step ``d`` minimises
    ``|d - c n|^2 + lambda |d - d_0|^2``, i.e. ``d = (c n + lambda d_0) / (1 + lambda)`` with
    ``d_0`` the palm rule's back-off; the joints keep the palm rule."""
    B = 3
    q = _grasp(hand, B, seed=3)
    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    T = np.tile(np.eye(4), (B, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = [0.2, 0.0, 0.5]
    n_wrist = np.array([0.3, 0.9, -0.3]) / np.linalg.norm([0.3, 0.9, -0.3])
    n_world = np.tile(R @ n_wrist, (B, 1, 1))
    d = derive_contact_grasps(hand, T, q, np.zeros((B, 1), np.int64), T[:, None, :3, 3], n_world, WRIST)
    lam, c = WRIST.pregrasp_wrist_damping, WRIST.contact_clearance_m
    d0 = -WRIST.contact_backoff_m * np.asarray(hand.palm_normal_wrist, np.float64)
    step = (c * n_wrist + lam * d0) / (1.0 + lam)  # wrist frame
    assert np.allclose(d.T_world_wrist_pregrasp[:, :3, 3], T[:, :3, 3] + step @ R.T, atol=1e-9)
    assert np.allclose(d.T_world_wrist_pregrasp[:, :3, :3], T[:, :3, :3])
    for b in range(B):
        assert np.allclose(d.q_pregrasp[b], derive_hand_grasp(hand, T[b], q[b], WRIST).q_pregrasp)


def test_wrist_clears_a_contact_its_finger_cannot(hand: HandModel) -> None:
    """Every joint at its lower limit and a fingertip contact whose normal asks the finger to
    open further: the joints-only rule leaves the contact where it is (clamped), the
    joints-and-wrist rule backs it off most of the clearance, inside the limits."""
    B = 2
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    q = np.tile(lo, (B, 1))
    tip = hand.fingertip_index[1]
    offset = np.array([0.0, 0.005, 0.0])
    p_w = _tip_point(hand, q, tip, offset)
    J = contact_jacobians(
        hand, torch.as_tensor(q), torch.full((B, 1), tip), torch.as_tensor(p_w[:, None])
    ).numpy()[:, 0]  # (B, 3, J)
    up = J @ (hi - lo > 0).astype(np.float64)  # (B, 3): where raising every joint moves it
    n = -up / np.linalg.norm(up, axis=-1, keepdims=True)  # backing off needs lowering them
    T = np.tile(np.eye(4), (B, 1, 1))
    link, p_c, n_c = np.full((B, 1), tip), p_w[:, None], n[:, None]
    moved = {}
    for name, cfg in (("joints", CONTACT), ("wrist", WRIST)):
        d = derive_contact_grasps(hand, T, q, link, p_c, n_c, cfg)
        assert ((d.q_pregrasp >= lo - 1e-12) & (d.q_pregrasp <= hi + 1e-12)).all()
        Tp = d.T_world_wrist_pregrasp
        fk = hand.forward_kinematics(torch.as_tensor(d.q_pregrasp), torch.as_tensor(Tp), limits="ignore")
        Tt = fk.T_world_link[:, tip].numpy()
        p_pre = np.einsum("bij,j->bi", Tt[:, :3, :3], offset) + Tt[:, :3, 3]
        moved[name] = np.einsum("bi,bi->b", p_pre - p_w, n)
    assert (moved["wrist"] > 0.6 * WRIST.contact_clearance_m).all()
    assert (moved["wrist"] > moved["joints"] + 0.005).all()


def test_clearance_solve_is_near_the_bounded_least_squares_optimum(hand: HandModel) -> None:
    """The batched active-set solve against scipy's bounded least squares (BVLS) on the same
    objective: random contacts on random links, joints near their lower limits; the objective
    it reaches is within 2 % of the optimum and its joints are inside the limits."""
    from scipy.optimize import lsq_linear

    from synmandex.sim.derive import _clearance_solve

    rng = np.random.default_rng(0)
    B, K, Jn = 12, 4, hand.num_joints
    lo, hi = hand.lower.double().numpy(), hand.upper.double().numpy()
    q = lo + (hi - lo) * rng.uniform(0, 1, (B, Jn)) ** 3
    link = rng.integers(1, len(hand.link_names), (B, K))
    T = hand.forward_kinematics(torch.as_tensor(q), None, limits="ignore").T_world_link.numpy()
    p = T[np.arange(B)[:, None], link][..., :3, 3] + rng.normal(0, 0.005, (B, K, 3))
    n = rng.normal(size=(B, K, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    jac = contact_jacobians(hand, torch.as_tensor(q), torch.as_tensor(link), torch.as_tensor(p)).numpy()
    palm = np.asarray(hand.palm_normal_wrist, np.float64)
    dq, d = _clearance_solve(jac, np.ones((B, K), bool), n, q, lo, hi, palm, WRIST)
    assert ((q + dq >= lo - 1e-12) & (q + dq <= hi + 1e-12)).all()
    A = np.concatenate([jac, np.broadcast_to(np.eye(3), (B, K, 3, 3))], axis=3).reshape(B, 3 * K, Jn + 3)
    b = (WRIST.contact_clearance_m * n).reshape(B, 3 * K)
    reg = np.concatenate([np.full(Jn, WRIST.contact_damping), np.full(3, WRIST.pregrasp_wrist_damping)])
    prior = np.concatenate([np.zeros(Jn), -WRIST.contact_backoff_m * palm])
    for i in range(B):
        M = np.vstack([A[i], np.diag(np.sqrt(reg))])
        y = np.concatenate([b[i], np.sqrt(reg) * prior])
        free = np.full(3, np.inf)
        bounds = (np.concatenate([lo - q[i], -free]), np.concatenate([hi - q[i], free]))
        ref = lsq_linear(M, y, bounds=bounds, method="bvls").x
        ours = np.concatenate([dq[i], d[i]])
        assert np.sum((M @ ours - y) ** 2) <= 1.02 * np.sum((M @ ref - y) ** 2) + 1e-12, i
