"""GeoRT-IK: reachable targets, agreement with the closed form, Jacobians, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from synmandex.arm import (
    ArmConfig,
    ArmHand,
    ArmPlacement,
    IKConfig,
    SceneGeometry,
    build_arms,
    build_ik_problem,
    solve_ik,
)
from synmandex.arm.handmade import box_side_grasps
from synmandex.arm.ik_pairs import _arm_arm_terms
from synmandex.arm.ik_records import _expand
from synmandex.arm.ik_residuals import _evaluate
from synmandex.arm.ur5e import wrap_to_pi
from synmandex.errors import ShapeError, UnknownNameError

F64 = torch.float64
FAR = SceneGeometry(table_height=-10.0)  # no table in reach


@pytest.fixture(scope="module")
def arm() -> ArmHand:
    return ArmHand(ArmPlacement(), 0.714)


def _targets(arm: ArmHand, B: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    q = (torch.rand(B, 6, generator=g, dtype=F64) * 2 - 1) * math.pi
    q_hand = arm.hand.sample_q(B, g)
    return q, arm.wrist_pose(q), q_hand


def test_reachable_targets_are_solved(arm: ArmHand) -> None:
    _, T, qh = _targets(arm, 24, 0)
    res = solve_ik(build_ik_problem([arm], [T], [qh], FAR), torch.Generator().manual_seed(1))
    a = res.arms[0]
    assert float(res.valid.float().mean()) >= 0.99
    assert float(a.wrist_pos_err_m.max()) <= 0.005
    assert float(a.wrist_rot_err_deg.max()) <= 2.0
    # the exact hand kinematics at the solution reproduce the grasp's keypoints
    assert float(a.keypoint_err_m.max()) <= 0.005
    assert a.q_arm.shape == (24, 6)
    assert a.q_hand.shape == (24, arm.hand.num_joints)


def test_random_seed_solutions_agree_with_the_closed_form(arm: ArmHand) -> None:
    _, T, qh = _targets(arm, 16, 2)
    cfg = IKConfig(mode="wrist", analytic_seeds=False, random_seeds=8, iterations=40, lambda_reg=0.0)
    res = solve_ik(build_ik_problem([arm], [T], [qh], FAR, cfg), torch.Generator().manual_seed(3))
    a = res.arms[0]
    ana = arm.analytic_ik(T)
    d = wrap_to_pi(ana.q - a.q_arm[:, None]).abs().amax(-1)  # (B, 8)
    d = torch.where(ana.valid, d, torch.inf).min(1).values
    solved = a.reachable
    assert float(solved.float().mean()) >= 0.9
    # a solution found from random seeds is one of the eight closed-form branches
    assert float(d[solved].max()) < 2e-3


def test_jacobian_matches_finite_differences(arm: ArmHand) -> None:
    q, T, qh = _targets(arm, 4, 4)
    cfg = IKConfig(lambda_rot=0.0, collision_margin=0.5)  # table rows active, rotation rows off
    scene = SceneGeometry(table_height=float(T[:, 2, 3].min()) - 0.05)
    tg = build_ik_problem([arm], [T], [qh], scene, cfg).targets[0]
    g = torch.Generator().manual_seed(5)
    x = torch.cat(
        [
            q + 0.05 * torch.randn(4, 6, generator=g, dtype=F64),
            0.02 * torch.randn(4, 12, generator=g, dtype=F64),
        ],
        1,
    )
    ev = _evaluate(arm, _expand(tg, 1), scene, cfg, x)
    h = 1e-6
    cols = []
    for k in range(x.shape[1]):
        xp = x.clone()
        xp[:, k] += h
        cols.append((_evaluate(arm, _expand(tg, 1), scene, cfg, xp).residual - ev.residual) / h)
    J = torch.stack(cols, 2)  # (B, m, n)
    assert torch.allclose(ev.JtJ, J.transpose(1, 2) @ J, atol=1e-4, rtol=1e-4)
    assert torch.allclose(ev.Jtr, (J.transpose(1, 2) @ ev.residual[..., None])[..., 0], atol=1e-5, rtol=1e-4)


def test_seeded_runs_are_identical(arm: ArmHand) -> None:
    _, T, qh = _targets(arm, 6, 6)
    p = build_ik_problem([arm], [T], [qh], FAR, IKConfig(iterations=5))
    a = solve_ik(p, torch.Generator().manual_seed(7)).arms[0].q_arm
    b = solve_ik(p, torch.Generator().manual_seed(7)).arms[0].q_arm
    assert torch.equal(a, b)


def test_unreachable_target_is_rejected(arm: ArmHand) -> None:
    _, T, qh = _targets(arm, 2, 8)
    T = T.clone()
    T[:, 0, 3] += 2.0  # 2 m beyond the reach
    res = solve_ik(build_ik_problem([arm], [T], [qh], FAR, IKConfig(iterations=5)))
    assert not res.valid.any()
    assert not res.arms[0].reachable.any()
    assert float(res.arms[0].wrist_pos_err_m.min()) > 0.3


def test_bad_inputs(arm: ArmHand) -> None:
    _, T, qh = _targets(arm, 2, 9)
    with pytest.raises(ShapeError, match="hand joints"):
        build_ik_problem([arm], [T], [qh[:, :5]], FAR)
    with pytest.raises(ShapeError, match="one target per arm"):
        build_ik_problem([arm], [T, T], [qh], FAR)
    from synmandex.errors import ConfigError

    with pytest.raises(ConfigError, match="needs seeds"):
        solve_ik(build_ik_problem([arm], [T], [qh], FAR, IKConfig(analytic_seeds=False, random_seeds=0)))
    with pytest.raises(ConfigError, match="seed_prune_ratio must exceed 1"):
        IKConfig(seed_prune_ratio=1.0)
    with pytest.raises(UnknownNameError, match="known: geort, wrist"):
        dataclasses.replace(IKConfig(), mode="cuRobo")  # type: ignore[arg-type]


def _close_palms(half_y: float) -> tuple[list[ArmHand], list[torch.Tensor], list[torch.Tensor], ArmConfig]:
    """Both hands' side grasps on a box ``2 half_y`` thick, 10 cm above the table: the thinner
    the box, the closer the two palms (and wrists) come."""
    cfg = ArmConfig()
    arms = build_arms(cfg.layout)
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0.55, 0.0, cfg.layout.table_height + 0.1]
    Ts, qs = box_side_grasps(arms, np.array([0.05, half_y, 0.05]), T_wo, depth_m=0.0)
    return arms, [torch.as_tensor(T)[None] for T in Ts], [torch.as_tensor(q)[None] for q in qs], cfg


def test_arm_arm_jacobian_matches_finite_differences() -> None:
    arms, T, q, cfg = _close_palms(0.026)
    ik = dataclasses.replace(cfg.ik, arm_arm_margin=0.05)  # many pairs active
    prob = build_ik_problem(arms, T, q, SceneGeometry(cfg.layout.table_height), ik)
    g = torch.Generator().manual_seed(0)
    x0 = [a.analytic_ik(t).q[:, 0] for a, t in zip(arms, T, strict=True)]  # (1, 6) each
    xs = [torch.cat([x + 0.02 * torch.randn(x.shape, generator=g, dtype=F64), 0.05 * q_], 1)
          for x, q_ in zip(x0, q, strict=True)]  # fmt: skip
    r, J, _ = _arm_arm_terms(arms, prob.targets, xs, ik)
    active = r[0] > 1e-4
    assert int(active.sum()) >= 5
    n0 = xs[0].shape[1]
    x = torch.cat(xs, 1)
    eps = 1e-6
    fd = torch.zeros_like(J)
    arm_cols = [*range(6), *range(n0, n0 + 6)]
    for k in arm_cols:
        xp, xm = x.clone(), x.clone()
        xp[:, k] += eps
        xm[:, k] -= eps
        rp = _arm_arm_terms(arms, prob.targets, [xp[:, :n0], xp[:, n0:]], ik)[0]
        rm = _arm_arm_terms(arms, prob.targets, [xm[:, :n0], xm[:, n0:]], ik)[0]
        fd[..., k] = (rp - rm) / (2 * eps)
    err = (J - fd)[0][active][:, arm_cols].abs().max()
    assert float(err) < 1e-4 * float(fd[0][active][:, arm_cols].abs().max())
    # hand joints do not move the palm
    assert float(J[0, :, 6:n0].abs().max()) == 0.0


def test_arm_arm_term_rescues_clashing_pairs() -> None:
    arms, T, q, cfg = _close_palms(0.026)
    scene = SceneGeometry(cfg.layout.table_height)
    out = {}
    for on in (False, True):
        ik = dataclasses.replace(cfg.ik, arm_arm_objective=on)
        out[on] = solve_ik(build_ik_problem(arms, T, q, scene, ik), torch.Generator().manual_seed(0))
    off, with_term = out[False], out[True]
    # alone each arm reaches its target, together they overlap: rejected without the term
    assert all(bool(a.reachable[0]) for a in off.arms)
    assert float(off.arm_arm_clearance_m[0]) < -cfg.ik.max_penetration_m
    assert not bool(off.valid[0])
    # the joint refinement moves both wrists a few millimetres apart and the pair is valid
    assert bool(with_term.valid[0])
    assert float(with_term.arm_arm_clearance_m[0]) >= -cfg.ik.max_penetration_m
    for a in with_term.arms:
        assert 0.5e-3 < float(a.wrist_pos_err_m[0]) <= cfg.ik.max_wrist_pos_m
    # pairs that are valid already are left as they are
    arms, T, q, cfg = _close_palms(0.05)
    a = solve_ik(build_ik_problem(arms, T, q, scene, cfg.ik), torch.Generator().manual_seed(0))
    b = solve_ik(build_ik_problem(arms, T, q, scene, dataclasses.replace(cfg.ik, arm_arm_objective=False)),
                 torch.Generator().manual_seed(0))  # fmt: skip
    assert bool(a.valid[0])
    assert torch.equal(a.arms[0].q_arm, b.arms[0].q_arm)


def _count_rows(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Patch the solver's evaluation to record how many rows each call evaluates."""
    import synmandex.arm.ik_solver as ik_solver

    calls: list[int] = []
    inner = ik_solver._evaluate

    def counted(*args: object) -> object:
        calls.append(int(args[-1].shape[0]))  # type: ignore[attr-defined]
        return inner(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(ik_solver, "_evaluate", counted)
    return calls


def test_seed_pruning_keeps_the_best_solution(monkeypatch: pytest.MonkeyPatch) -> None:
    # bimanual side grasps of boxes 8-12 cm thick above the table: per candidate 10 seeds
    # per arm, of which the closed-form branches that hit the table stay far costlier
    cases = [_close_palms(h) for h in (0.04, 0.05, 0.06)]
    arms, cfg = cases[0][0], cases[0][3]
    T = [torch.cat([c[1][h] for c in cases]) for h in range(2)]
    q = [torch.cat([c[2][h] for c in cases]) for h in range(2)]
    scene = SceneGeometry(cfg.layout.table_height)
    rows = _count_rows(monkeypatch)
    out = {}
    for ratio in (math.inf, IKConfig().seed_prune_ratio):
        rows.clear()
        ik = dataclasses.replace(cfg.ik, seed_prune_ratio=ratio)
        res = solve_ik(build_ik_problem(arms, T, q, scene, ik), torch.Generator().manual_seed(0))
        out[ratio] = (res, sum(rows))
    (full, n_full), (pruned, n_pruned) = out[math.inf], out[IKConfig().seed_prune_ratio]
    assert bool(full.valid.all())
    assert torch.equal(full.valid, pruned.valid)
    for a, b in zip(full.arms, pruned.arms, strict=True):
        # the same seed kept, on the same iterates (batched kernels round a little differently
        # for another number of rows)
        assert float((a.q_arm - b.q_arm).abs().max()) < 1e-8
        assert float((a.q_hand - b.q_hand).abs().max()) < 1e-8
    assert n_pruned < 0.6 * n_full  # fewer row evaluations


def test_solver_stops_when_the_projected_step_is_tiny(arm: ArmHand, monkeypatch: pytest.MonkeyPatch) -> None:
    # the pre-grasp case: fingers at the open pose, whose joints sit on their limits, so the
    # raw step keeps pointing out of the limits while the projected one vanishes
    _, T, _ = _targets(arm, 4, 10)
    q_open = arm.hand.q_open[None].expand(4, -1).clone()
    local = IKConfig(analytic_seeds=False, random_seeds=0, lambda_coll=0.0)
    init = arm.analytic_ik(T).q[:, :1]  # (B, 1, 6)
    prob = build_ik_problem([arm], [T], [q_open], FAR, local)
    first = solve_ik(prob, None, [init])
    assert bool(first.valid.all())
    rows = _count_rows(monkeypatch)
    again = solve_ik(prob, None, [first.arms[0].q_arm[:, None]])
    # started at the solution: one evaluation of the start, a few steps, the exact re-evaluation
    assert len(rows) <= 8 < local.iterations
    assert float((again.arms[0].q_arm - first.arms[0].q_arm).abs().max()) < 1e-5


def test_hand_table_margin_does_not_pull_the_wrist_off_its_target(arm: ArmHand) -> None:
    """A grasp whose fingertips are 3 mm above the table (a pinch of a thin object): the IK
    keeps the arm ``collision_margin`` from the table and the hand ``hand_table_margin``, so
    with the default 0 it reaches the wrist exactly, while a 10 mm hand margin would trade
    wrist accuracy for clearance the grasp did not ask for."""
    q = torch.tensor([[0.3, -1.2, 1.6, -2.0, -math.pi / 2, 0.0]], dtype=F64)
    T, qh = arm.wrist_pose(q), arm.hand.q_open[None].double()
    tg = build_ik_problem([arm], [T], [qh], FAR).targets[0]
    z = (T[:, None, :3, :3] @ torch.cat([tg.cap_a, tg.cap_b], 1)[..., None])[..., 2, 0] + T[:, None, 2, 3]
    lowest = float((z - tg.cap_r.repeat(1, 2)).min())
    scene = SceneGeometry(table_height=lowest - 0.003)
    Ca, C = arm.table_capsules.shape[0], tg.cap_r.shape[1]
    rows = {}
    for m in (0.0, 0.01):
        cfg = IKConfig(mode="wrist", hand_table_margin=m)
        tg_m = build_ik_problem([arm], [T], [qh], scene, cfg).targets[0]
        rows[m] = _evaluate(arm, tg_m, scene, cfg, q).residual[0, 6 : 6 + Ca + C]
        res = solve_ik(build_ik_problem([arm], [T], [qh], scene, cfg), torch.Generator().manual_seed(0))
        err = float(res.arms[0].wrist_pos_err_m[0])
        if m == 0.0:
            assert bool(res.valid[0])
            assert err < 1e-3
        else:
            assert err > 3e-3  # pushed up, away from the grasp
    assert float(rows[0.0][Ca:].abs().max()) == 0.0  # the hand is 3 mm above the table
    torch.testing.assert_close(rows[0.01][:Ca], rows[0.0][:Ca])  # the arm's rows do not change
    assert float(rows[0.01][Ca:].max()) == pytest.approx(math.sqrt(100.0) * 0.007, rel=1e-6)
