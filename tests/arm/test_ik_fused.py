"""The fused numba kernels of GeoRT-IK (synmandex.arm.fused) against the torch reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from synmandex.arm import ArmConfig, IKConfig, SceneGeometry, build_arms, build_ik_problem, fused, solve_ik
from synmandex.arm.handmade import box_side_grasps, table_pose
from synmandex.arm.ik_pairs import _arm_arm_capsules, _pair_clearance
from synmandex.arm.ik_records import _expand
from synmandex.arm.ik_residuals import _evaluate, _evaluate_fused, _evaluate_torch, _use_fused
from synmandex.errors import UnknownNameError
from synmandex.objects import prepare

F64 = torch.float64
pytestmark = pytest.mark.skipif(not fused.available(), reason="numba is not installed")


@pytest.fixture(scope="module")
def bimanual() -> tuple[ArmConfig, list, list, list, torch.Tensor, object]:  # type: ignore[type-arg]
    """Eight bimanual box squeezes with the box shifted and turned, as bench_arm's tasks."""
    cfg = ArmConfig()
    lay = cfg.layout
    arms = build_arms(lay)
    box = prepare("box")
    rng = np.random.default_rng(0)
    T_nom = table_pose(box.stable_poses[0].T_table_object, lay.table_height, lay.object_xy, math.pi / 2)
    half = np.abs(T_nom[:3, :3]) @ (box.frame.dims_m / 2)
    Ts: list[list[np.ndarray]] = [[], []]
    qs: list[list[np.ndarray]] = [[], []]
    Two = []
    for _ in range(8):
        T, q = box_side_grasps(
            arms, half, T_nom, table_height=lay.table_height, depth_m=rng.uniform(-0.02, 0.0)
        )
        for h in range(2):
            Ts[h].append(T[h])
            qs[h].append(q[h])
        xy = (lay.object_xy[0] + rng.uniform(-0.03, 0.03), lay.object_xy[1] + rng.uniform(-0.03, 0.03))
        Two.append(table_pose(box.stable_poses[0].T_table_object, lay.table_height, xy, math.pi / 2 + 0.3))
    t = [torch.as_tensor(np.stack(x)) for x in Ts]
    q = [torch.as_tensor(np.stack(x)) for x in qs]
    return cfg, arms, t, q, torch.as_tensor(np.stack(Two)), box


def _states(arm, tg, n: int, seed: int) -> torch.Tensor:  # type: ignore[no-untyped-def]
    """Half the rows at a closed-form branch (clearances active near the box and table), half random."""
    g = torch.Generator().manual_seed(seed)
    B = tg.T_world_wrist.shape[0]
    q = arm.lower + torch.rand(B, 6, generator=g, dtype=F64) * (arm.upper - arm.lower)
    ana = arm.analytic_ik(tg.T_world_wrist)
    q[: B // 2] = torch.where(ana.valid[: B // 2, 0, None], ana.q[: B // 2, 0], q[: B // 2])
    q[: B // 2] += 0.02 * torch.randn(B // 2, 6, generator=g, dtype=F64)
    return torch.cat([q, 0.1 * torch.randn(B, n - 6, generator=g, dtype=F64)], 1)


@pytest.mark.parametrize("mode", ["geort", "wrist"])
@pytest.mark.parametrize("objects", ["per_row", "shared", "none"])
def test_fused_evaluation_equals_the_torch_path(bimanual, mode: str, objects: str) -> None:  # type: ignore[no-untyped-def]
    cfg, arms, T, q, Two, box = bimanual
    # many clearance rows active, the hand's with a margin of its own
    ik = dataclasses.replace(cfg.ik, mode=mode, collision_margin=0.05, hand_table_margin=0.03)
    h = cfg.layout.table_height
    scene = {
        "per_row": SceneGeometry(h, box.sdf, Two),
        "shared": SceneGeometry(h, box.sdf, Two[0]),
        "none": SceneGeometry(h),
    }[objects]
    prob = build_ik_problem(arms, T, q, scene, ik)
    active = 0
    for k, (arm, tg) in enumerate(zip(arms, prob.targets, strict=True)):
        n = 6 + (arm.hand.num_joints if mode == "geort" else 0)
        x = _states(arm, tg, n, k)
        ref = _evaluate_torch(arm, tg, scene, ik, x)
        got = _evaluate_fused(arm, tg, scene, ik, x)
        for f in dataclasses.fields(ref):
            a, b = getattr(ref, f.name), getattr(got, f.name)
            assert a.shape == b.shape, f.name
            if objects == "none" and f.name == "obj":
                assert bool(torch.isinf(b).all())
                continue
            torch.testing.assert_close(b, a, rtol=1e-10, atol=1e-12, msg=f.name)
        active += int((ref.residual[:, 6:] > 0).sum())
    assert active > 20  # the clearance rows were exercised, not only zeros


def test_fused_jacobian_matches_finite_differences(bimanual) -> None:  # type: ignore[no-untyped-def]
    cfg, arms, T, q, Two, box = bimanual
    ik = dataclasses.replace(cfg.ik, collision_margin=0.05, hand_table_margin=0.03)
    scene = SceneGeometry(cfg.layout.table_height, box.sdf, Two)
    arm = arms[1]
    tg = build_ik_problem([arm], [T[1]], [q[1]], scene, ik).targets[0]
    x = _states(arm, tg, 18, 3)
    ev = _evaluate_fused(arm, _expand(tg, 1), scene, ik, x)
    eps = 1e-7
    cols = []
    for k in range(x.shape[1]):
        xp, xm = x.clone(), x.clone()
        xp[:, k] += eps
        xm[:, k] -= eps
        rp = _evaluate_fused(arm, tg, scene, ik, xp).residual
        rm = _evaluate_fused(arm, tg, scene, ik, xm).residual
        cols.append((rp - rm) / (2 * eps))
    J = torch.stack(cols, 2)  # (B, m, n)
    # the rotation rows use -z_k (exact at zero rotation error): compare them at the solution only
    rot = slice(3, 6)
    J[:, rot] = 0.0
    res = ev.residual.clone()
    res[:, rot] = 0.0
    ev_no_rot = dataclasses.replace(ik, lambda_rot=0.0)
    ev0 = _evaluate_fused(arm, tg, scene, ev_no_rot, x)
    torch.testing.assert_close(ev0.JtJ, J.transpose(1, 2) @ J, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(ev0.Jtr, (J.transpose(1, 2) @ res[..., None])[..., 0], rtol=1e-4, atol=1e-5)
    assert float(ev.JtJ.abs().max()) > 0.0


def test_fused_pair_clearance_equals_the_torch_path(bimanual) -> None:  # type: ignore[no-untyped-def]
    cfg, arms, T, q, _, _ = bimanual
    prob = build_ik_problem(arms, T, q, SceneGeometry(cfg.layout.table_height), cfg.ik)
    g = torch.Generator().manual_seed(1)
    xs = []
    for k, (arm, tg) in enumerate(zip(arms, prob.targets, strict=True)):
        x = torch.stack([_states(arm, tg, 18, 10 * k + s) for s in range(5)], 1)  # (B, 5, n)
        xs.append(x)
    c0, c1 = (_arm_arm_capsules(a, tg, x) for a, tg, x in zip(arms, prob.targets, xs, strict=True))
    i0 = torch.randint(0, 5, (8, 7), generator=g)
    i1 = torch.randint(0, 5, (8, 7), generator=g)
    ref = _pair_clearance(c0, c1, i0, i1, "torch")
    got = _pair_clearance(c0, c1, i0, i1, "auto")
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-12)
    assert bool((ref < 0.1).any())  # some pairs close, so the minimum is not trivial


def test_solve_ik_is_the_same_with_either_kernels(bimanual) -> None:  # type: ignore[no-untyped-def]
    cfg, arms, T, q, Two, box = bimanual
    scene = SceneGeometry(cfg.layout.table_height, box.sdf, Two)
    out = []
    for kernels in ("auto", "torch"):
        ik = dataclasses.replace(cfg.ik, kernels=kernels)
        out.append(solve_ik(build_ik_problem(arms, T, q, scene, ik), torch.Generator().manual_seed(0)))
    a, b = out
    assert torch.equal(a.valid, b.valid)
    assert int(a.valid.sum()) >= 4
    for ra, rb in zip(a.arms, b.arms, strict=True):
        torch.testing.assert_close(ra.q_arm, rb.q_arm, rtol=0, atol=1e-9)
        torch.testing.assert_close(ra.q_hand, rb.q_hand, rtol=0, atol=1e-9)


def test_dispatch_and_config(bimanual) -> None:  # type: ignore[no-untyped-def]
    cfg = IKConfig()
    x = torch.zeros(2, 6, dtype=F64)
    assert _use_fused(cfg, x)
    assert not _use_fused(IKConfig(kernels="torch"), x)
    assert not _use_fused(cfg, x.float())  # float32 goes through torch
    assert not _use_fused(cfg, x.clone().requires_grad_())  # autograd needs the torch path
    with torch.no_grad():
        assert _use_fused(cfg, x.clone().requires_grad_())
    with pytest.raises(UnknownNameError, match="kernels"):
        IKConfig(kernels="numba")  # type: ignore[arg-type]
    # the float32 torch path still runs through _evaluate
    c, arms, T, q, _, _ = bimanual
    arm = arms[0]
    tg = build_ik_problem([arm], [T[0]], [q[0]], SceneGeometry(c.layout.table_height), c.ik).targets[0]
    tg32 = type(tg)(**{f.name: getattr(tg, f.name).float() for f in dataclasses.fields(tg)})
    ev = _evaluate(arm, tg32, SceneGeometry(c.layout.table_height), c.ik, _states(arm, tg, 18, 0).float())
    assert ev.JtJ.dtype == torch.float32
