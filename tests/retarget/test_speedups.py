"""The pieces of the faster solve: the cheap wrist-rotation step, the self-collision selection
cached on the state, the pinch rows restricted to pinching frames, and the opening fallback for
frames the self-collision pass leaves overlapping."""

from __future__ import annotations

import pytest
import torch

from synmandex.geometry import so3_exp
from synmandex.hands.model import HandModel
from synmandex.retarget.correspondence import correspondence
from synmandex.retarget.geort import GeoRTMap
from synmandex.retarget.jacobian import link_poses
from synmandex.retarget.solve import (
    OPEN_LADDER,
    RetargetConfig,
    _build_problem,
    relax_open,
    retarget_keypoints,
)
from synmandex.retarget.solve_lm import _rotation_step
from synmandex.retarget.solve_relax import _open_until_free
from synmandex.retarget.solve_residuals import _evaluate, _normal_equations, _self_distances

from .test_solve import _robot_keypoints_as_human


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_rotation_step_matches_so3_exp(dtype: torch.dtype, gen: torch.Generator) -> None:
    w = torch.randn(64, 3, generator=gen, dtype=torch.float64)
    scales = torch.tensor([0.0, 1e-9, 1e-7, 1e-4, 1e-2, 0.3, 1.0, 3.0], dtype=torch.float64)
    w = (w / w.norm(dim=-1, keepdim=True) * scales.repeat(8)[:, None]).to(dtype)
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(_rotation_step(w), so3_exp(w), atol=tol, rtol=0)
    R = _rotation_step(w)
    eye = torch.eye(3, dtype=dtype).expand_as(R)
    torch.testing.assert_close(R @ R.transpose(1, 2), eye, atol=10 * tol, rtol=0)


def _thumb_in_palm(hand: HandModel, B: int) -> torch.Tensor:
    """(B, J) joints with the thumb pressed into the palm (self-colliding)."""
    q = hand.q_open.clone()[None].repeat(B, 1)
    names = hand.joint_names
    q[:, names.index("right_hand_thumb_bend_joint")] = 1.8
    q[:, names.index("right_hand_thumb_rota_joint1")] = 1.7
    q[:, names.index("right_hand_thumb_rota_joint2")] = 1.7
    return q


def _problem(hand: HandModel, q: torch.Tensor, pinch: torch.Tensor, cfg: RetargetConfig):  # type: ignore[no-untyped-def]
    B = q.shape[0]
    corr = correspondence(hand)
    eye = torch.eye(4, dtype=q.dtype).expand(B, 4, 4)
    x = hand.forward_kinematics(hand.q_open.expand(B, -1), eye).keypoints[:, corr.robot_index]
    return _build_problem(hand, x, q, pinch, cfg)


def test_state_caches_the_closest_pairs(xhand: HandModel) -> None:
    """``_evaluate`` keeps each frame's closest capsule pairs, the same as measuring every
    pair of the problem again; ``_State.where`` picks them frame by frame with the rest."""
    q = _thumb_in_palm(xhand, 3)
    q[1] = xhand.q_open  # a free frame beside two colliding ones
    cfg = RetargetConfig()
    S = correspondence(xhand).pinch_pairs.shape[0]
    pb = _problem(xhand, q, torch.zeros(3, S, dtype=q.dtype), cfg)
    R, t = torch.eye(3, dtype=q.dtype).expand(3, 3, 3), q.new_zeros(3, 3)
    st = _evaluate(pb, q, R, t, use_self=True)
    assert st.self_d is not None
    assert st.self_k is not None
    d_all = _self_distances(pb, st.T)  # (P, B)
    ref = torch.topk(d_all, cfg.self_pairs, dim=0, largest=False)
    torch.testing.assert_close(st.self_d, ref.values)
    assert torch.equal(st.self_k, ref.indices)
    assert float(st.self_d[:, 0].min()) < 0
    assert float(st.self_d[:, 1].min()) >= 0
    other = _evaluate(pb, q.flip(0), R, t, use_self=True)
    ok = torch.tensor([True, False, True])
    mixed = st.where(ok, other)
    for name in ("cost", "self_d", "self_k"):
        a, b, m = getattr(st, name), getattr(other, name), getattr(mixed, name)
        assert torch.equal(m[..., 0], a[..., 0]), name
        assert torch.equal(m[..., 1], b[..., 1]), name
    with pytest.raises(ValueError, match="self-collision"):
        _normal_equations(pb, q, t, _evaluate(pb, q, R, t, use_self=False), use_self=True)


def test_gradient_with_pinch_on_some_frames(xhand: HandModel, gen: torch.Generator) -> None:
    """The pinch rows are built only for frames with an active pinch residual; ``g`` stays half
    the autograd gradient of the cost on every frame, pinching or not."""
    B = 4
    J = xhand.num_joints
    q = xhand.q_open + 0.3 * torch.rand(B, J, generator=gen, dtype=torch.float64) * (
        xhand.upper - xhand.lower
    ) * xhand.closing_direction.clamp(0, 1)
    S = correspondence(xhand).pinch_pairs.shape[0]
    pinch = torch.zeros(B, S, dtype=torch.float64)
    pinch[0, 0] = pinch[2] = 1.0  # frames 1 and 3 do not pinch
    cfg = RetargetConfig()
    pb = _problem(xhand, q, pinch, cfg)
    R0 = so3_exp(0.2 * torch.randn(B, 3, generator=gen, dtype=torch.float64))
    t0 = 0.01 * torch.randn(B, 3, generator=gen, dtype=torch.float64)
    st = _evaluate(pb, q, R0, t0, use_self=False)
    _, g = _normal_equations(pb, q, t0, st, use_self=False)
    v = torch.zeros(B, J + 6, dtype=torch.float64, requires_grad=True)
    cost = _evaluate(pb, q + v[:, :J], so3_exp(v[:, J : J + 3]) @ R0, t0 + v[:, J + 3 :], use_self=False).cost
    (grad,) = torch.autograd.grad(cost.sum(), v)
    torch.testing.assert_close(g, 0.5 * grad, atol=1e-6, rtol=1e-6)


def test_open_until_free_takes_the_first_freeing_rung(xhand: HandModel) -> None:
    q = _thumb_in_palm(xhand, 2)
    q[1, xhand.joint_names.index("right_hand_thumb_rota_joint2")] = 0.9
    S = correspondence(xhand).pinch_pairs.shape[0]
    pb = _problem(xhand, q, torch.zeros(2, S, dtype=q.dtype), RetargetConfig())
    eye = torch.eye(3, dtype=q.dtype)

    def free(qq: torch.Tensor) -> torch.Tensor:
        T = link_poses(pb.buf, qq, eye.expand(qq.shape[0], 3, 3), qq.new_zeros(qq.shape[0], 3))
        return _self_distances(pb, T).amin(0) >= 0

    assert not bool(free(q).any())
    out, opened = _open_until_free(pb, xhand, q)
    assert bool(opened.all())
    assert bool(free(out).all())
    hand_d = xhand.self_collision_distance(xhand.forward_kinematics(out)).amin(-1)
    assert bool((hand_d >= 0).all())  # the hand's own pair set agrees
    rungs = [relax_open(xhand, q, a) for a in OPEN_LADDER]
    rungs += [q + a * (xhand.q_open - q) for a in OPEN_LADDER]
    for b in range(2):
        hit = [k for k, r in enumerate(rungs) if torch.allclose(out[b], r[b], atol=1e-12)]
        assert hit, "the output is one of the rungs"
        assert all(not bool(free(r[b : b + 1])[0]) for r in rungs[: hit[0]])  # no earlier rung frees it


def test_opening_fallback_clears_what_the_passes_leave(xhand: HandModel, tiny_map: GeoRTMap) -> None:
    """Without any self-collision LM pass, the opening fallback alone makes every retargeted
    (and relaxed) hand collision-free and flags those frames; with ``lambda_self = 0`` nothing
    is opened and the overlap stays."""
    q = _thumb_in_palm(xhand, 3)
    for f in ("index", "mid", "ring", "pinky"):
        q[:, xhand.joint_names.index(f"right_hand_{f}_joint1")] = 1.2
    kp = _robot_keypoints_as_human(xhand, q, torch.eye(4, dtype=torch.float64).expand(3, 4, 4))
    base = RetargetConfig(scale=1.0, lambda_psi=1e-6)
    off = retarget_keypoints(xhand, tiny_map, kp, RetargetConfig(scale=1.0, lambda_psi=1e-6, lambda_self=0.0))
    assert float(off.self_distance_m.min()) < 0
    assert not bool(off.opened.any())
    only = retarget_keypoints(xhand, tiny_map, kp, RetargetConfig(scale=1.0, lambda_psi=1e-6, self_passes=0))
    assert bool(only.opened.any())
    assert float(only.self_distance_m.min()) >= 0
    assert float(only.self_distance_open_m.min()) >= 0
    full = retarget_keypoints(xhand, tiny_map, kp, base)
    assert float(full.self_distance_m.min()) >= 0
    assert float(full.self_distance_open_m.min()) >= 0
    # a frame that does not collide is never opened
    kp_free = _robot_keypoints_as_human(
        xhand, xhand.q_open[None].clone(), torch.eye(4, dtype=torch.float64)[None]
    )
    assert not bool(retarget_keypoints(xhand, tiny_map, kp_free, base).opened.any())
