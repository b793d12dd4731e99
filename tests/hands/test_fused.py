"""The fused numba self-collision kernels against the torch kernels and finite differences."""

from __future__ import annotations

import pytest
import torch

from synmandex.errors import ConfigError
from synmandex.hands import HandConfig, fused, get_hand
from synmandex.hands import collision as col

pytestmark = pytest.mark.skipif(not fused.available(), reason="numba is not importable here")


def _random_problem(
    gen: torch.Generator, B: int, C: int, degenerate: bool = True
) -> tuple[torch.Tensor, ...]:
    """Random capsules (C, 3, B) with overlaps, every pair i < j; with ``degenerate`` also two
    spheres and a capsule parallel to the next (where the distance is not differentiable in
    the axes, so not for finite differences)."""
    dtype = torch.float64
    a = torch.randn(C, 3, B, generator=gen, dtype=dtype) * 0.03 + 0.5
    d = torch.randn(C, 3, B, generator=gen, dtype=dtype) * 0.03
    if degenerate:
        d[:2] = 0.0  # two spheres
        d[2] = 0.5 * d[3]  # parallel to the next capsule
    r = torch.rand(C, generator=gen, dtype=dtype) * 0.01 + 0.004
    i, j = torch.triu_indices(C, C, offset=1)
    link = torch.randint(0, 5, (i.shape[0],), generator=gen)
    link[:5] = torch.arange(5)  # every row has at least one pair
    return a, d, i, j, r[i] + r[j], link


def _torch_reference(
    a: torch.Tensor,
    d: torch.Tensor,
    i: torch.Tensor,
    j: torch.Tensor,
    pr: torch.Tensor,
    link: torch.Tensor,
    rows: int,
) -> torch.Tensor:
    """Row minimum of col.capsule_capsule_distance on the same pairs: (rows, B)."""
    A, Bend = a.permute(2, 0, 1), (a + d).permute(2, 0, 1)  # (B, C, 3)
    r_i = torch.zeros_like(pr)  # radii enter through pr only
    dist = col.capsule_capsule_distance(A[:, i], Bend[:, i], r_i, A[:, j], Bend[:, j], r_i) - pr  # (B, Pp)
    out = dist.new_full((dist.shape[0], rows), torch.inf)
    out = out.scatter_reduce(1, link.expand_as(dist), dist, reduce="amin")
    return out.T  # (rows, B)


def test_fused_matches_reference_values_and_gradients(gen: torch.Generator) -> None:
    """Values and gradients equal the reference capsule-capsule kernel (float64)."""
    a, d, i, j, pr, link = _random_problem(gen, B=9, C=10)
    a.requires_grad_(True)
    d.requires_grad_(True)
    out = fused.self_collision_min(a, d, i, j, pr, link, 5)
    ref = _torch_reference(a, d, i, j, pr, link, 5)
    assert (ref < 0).any()
    assert (ref > 0).any()
    torch.testing.assert_close(out, ref, atol=1e-12, rtol=0)
    w = torch.linspace(0.5, 1.5, out.numel(), dtype=out.dtype).reshape(out.shape)
    g = torch.autograd.grad((out * w).sum(), (a, d))
    g_ref = torch.autograd.grad((ref * w).sum(), (a, d))
    for x, y in zip(g, g_ref, strict=True):
        torch.testing.assert_close(x, y, atol=1e-10, rtol=0)


def test_fused_gradient_against_finite_differences(gen: torch.Generator) -> None:
    """torch.autograd.gradcheck (central differences) of the fused forward/backward pair."""
    a, d, i, j, pr, link = _random_problem(gen, B=3, C=6, degenerate=False)
    a.requires_grad_(True)
    d.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda a_, d_: fused.self_collision_min(a_, d_, i, j, pr, link, 5), (a, d), eps=1e-7, atol=1e-6
    )


@pytest.mark.parametrize("name", ["xhand_right", "xhand_left"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_hand_fused_path_equals_torch_path(name: str, dtype: torch.dtype, gen: torch.Generator) -> None:
    """HandModel.self_collision_distance: kernels='auto' (numba) vs 'torch', values and joint gradients."""
    fast, slow = get_hand(name), get_hand(name, HandConfig(kernels="torch"))
    q = fast.sample_q(33, gen, dtype=dtype)
    q[:3] = fast.q_open.to(dtype)  # the open pose: every pair separated
    T = torch.eye(4, dtype=dtype).repeat(33, 1, 1)
    T[:, :3, 3] = torch.tensor([0.4, 0.1, 0.9], dtype=dtype)
    outs = []
    for hand in (fast, slow):
        qq = q.clone().requires_grad_(True)
        dist = hand.self_collision_distance(hand.forward_kinematics(qq, T))
        (dist.clamp(max=0.01) ** 2).sum().backward()
        assert qq.grad is not None
        outs.append((dist.detach(), qq.grad))
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(outs[0][0], outs[1][0], atol=tol, rtol=0)
    torch.testing.assert_close(outs[0][1], outs[1][1], atol=100 * tol, rtol=0)
    assert outs[0][0].dtype == dtype
    assert outs[0][0].shape == (33, len(fast.self_collision_pairs))


def test_hand_fused_inference_mode_and_empty_batch(gen: torch.Generator) -> None:
    """Under inference_mode the fused path returns the same values; B = 0 gives (0, pairs)."""
    hand = get_hand("xhand_right")
    q = hand.sample_q(5, gen, dtype=torch.float32)
    d = hand.self_collision_distance(hand.forward_kinematics(q))
    with torch.inference_mode():
        d_inf = hand.self_collision_distance(hand.forward_kinematics(q))
        empty = hand.self_collision_distance(hand.forward_kinematics(q[:0]))
    torch.testing.assert_close(d_inf, d, atol=0, rtol=0)
    assert empty.shape == (0, len(hand.self_collision_pairs))


def test_unavailable_numba_falls_back_to_torch(gen: torch.Generator, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where numba does not import, the same query runs the torch kernels."""
    hand = get_hand("xhand_right")
    q = hand.sample_q(4, gen)
    d = hand.self_collision_distance(hand.forward_kinematics(q))
    monkeypatch.setattr(fused, "available", lambda: False)
    monkeypatch.setattr(fused, "self_collision_min", lambda *a: pytest.fail("fused kernel called"))
    torch.testing.assert_close(
        hand.self_collision_distance(hand.forward_kinematics(q)), d, atol=1e-12, rtol=0
    )


def test_kernels_config_validated() -> None:
    with pytest.raises(ConfigError, match="kernels must be 'auto' or 'torch'"):
        HandConfig(kernels="numba")  # type: ignore[arg-type]
