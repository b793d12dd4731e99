"""The batched grasp optimiser (eq. ``opt``): Adam with projection onto the joint limits."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import torch

from synmandex.grasp.energy import lowest_directions, separating_directions, worst_directions
from synmandex.grasp.evaluate import evaluate_grasps
from synmandex.grasp.objective import EnergyTerms, evaluate_energy, evaluate_energy_and_wrenches
from synmandex.grasp.problem import GraspProblem
from synmandex.grasp.state import GraspState, HandState


@dataclasses.dataclass(frozen=True)
class OptimizeResult:
    """Final variables, the initial ones, their energy terms, and timing.

    ``iteration`` (B,) is the iteration each candidate's returned variables come from: the
    number of iterations for the last iterate, less where an earlier iterate passed every
    gate with a larger ``Q_FC`` (``OptimizerConfig.keep_valid_every``).
    """

    state: GraspState
    init: GraspState
    energy: EnergyTerms
    history: tuple[float, ...]  # mean total energy every 10 iterations
    seconds: float
    iteration: torch.Tensor


def _track_worst(
    problem: GraspProblem,
    wrenches: torch.Tensor,
    weights: torch.Tensor,
    worst: torch.Tensor | None,
    it: int,
) -> torch.Tensor | None:
    """Update each candidate's worst wrench directions (none when the feature is off).

    ``K - 1`` directions are started, and every ``fc_worst_reseed`` iterations refreshed, from
    the lowest-support directions of the fixed set (the tracked ones are kept when they are
    still lower); in between, a few descent steps per iteration follow the moving wrenches. The
    K-th is the separating direction (Gilbert) of the wrenches of the regions in contact,
    recomputed every ``fc_separating_every`` iterations.
    """
    ec = problem.config.energy
    k = ec.fc_worst_directions
    if k == 0:
        return None
    if worst is None or (ec.fc_worst_reseed > 0 and it % ec.fc_worst_reseed == 0):
        fresh = lowest_directions(wrenches, problem.fc_directions, k - 1, weights, ec.fc_weight_scale)
        if worst is not None:
            both = torch.cat([worst[:, :-1], fresh], dim=1)  # (B, 2K - 2, 6)
            bias = ec.fc_weight_scale * torch.log(weights.clamp(min=1e-12)).unsqueeze(1)
            h = (both @ wrenches.transpose(1, 2) + bias).max(dim=-1).values  # (B, 2K - 2)
            idx = h.topk(k - 1, dim=1, largest=False).indices
            fresh = torch.gather(both, 1, idx.unsqueeze(-1).expand(-1, -1, 6))
        tracked, steps = fresh, ec.fc_worst_steps * 4
    else:
        tracked, steps = worst[:, :-1], ec.fc_worst_steps
    tracked = worst_directions(wrenches, tracked, weights, steps, ec.fc_worst_tau, ec.fc_weight_scale)
    # plus the exact failing direction of the regions in contact by the gate's tolerance,
    # recomputed every `fc_separating_every` iterations (kept in between: wrenches move slowly)
    if worst is None or it % ec.fc_separating_every == 0:
        soft, tol = ec.fc_contact_soft_m, problem.config.gates.contact_tol_m
        w_tol = 1.0 / (1.0 + math.exp(-(soft - tol) / (0.4 * soft)))  # the weight of a gap of `tol`
        sep = separating_directions(wrenches, weights >= w_tol)[0].unsqueeze(1)
    else:
        sep = worst[:, -1:]
    return torch.cat([tracked, sep], dim=1)


def optimize(
    problem: GraspProblem,
    init: GraspState,
    progress: Callable[[int, int], None] | None = None,
) -> OptimizeResult:
    """Minimise the grasp energy from ``init`` for ``config.optimizer.iterations`` steps.

    Steps: Adam on (wrist translation, 6D rotation, joints) per hand with a cosine-decayed
    learning rate per group; after each step the joints are clamped into their limits, so
    the limits hold exactly at the end. With ``keep_valid_every`` k > 0 the gates
    (:func:`~synmandex.grasp.evaluate.evaluate_grasps`) are evaluated at the start, every k
    iterations and at the end, and each candidate returns, of its iterates that passed every
    gate, the one of largest force-closure margin ``Q_FC`` (the last iterate when none
    passed): a grasp can pass the gates mid-run and lose force closure as the contact and
    penetration terms trade against it, and a larger margin predicts the simulator
    (docs/grasp.md, "Keeping the best gate-passing iterate").
    Deterministic for a given device.

    Args:
        problem: the grasp problem.
        init: initial variables (random or retargeted seeds); also the regulariser's target.
        progress: called as ``progress(iteration, total)`` every 10 iterations.

    Returns:
        The result; ``state`` is detached.
    """
    oc = problem.config.optimizer
    t0 = time.perf_counter()
    init = init.detach()
    params: list[dict[str, object]] = []
    leaves: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
    for hs in init.hands:
        t = hs.t_object_wrist.clone().requires_grad_(True)
        r = hs.rot6d_object_wrist.clone().requires_grad_(True)
        q = hs.q.clone().requires_grad_(True)
        leaves.append((t, r, q))
        params += [
            {"params": [t], "lr": oc.lr_translation},
            {"params": [r], "lr": oc.lr_rotation},
            {"params": [q], "lr": oc.lr_joints},
        ]
    opt = torch.optim.Adam(params)
    base_lrs = [g["lr"] for g in opt.param_groups]
    bounds = [
        (h.lower.to(problem.device, problem.dtype), h.upper.to(problem.device, problem.dtype))
        for h in problem.hands
    ]

    def current() -> GraspState:
        return GraspState(
            tuple(
                HandState(t, r, q, hs.active_regions)
                for (t, r, q), hs in zip(leaves, init.hands, strict=True)
            )
        )

    history: list[float] = []
    n_it = oc.iterations
    worst: torch.Tensor | None = None  # (B, K, 6) per-candidate worst wrench directions
    kept = _KeptIterates(init.detach(), init.batch_size, oc.keep_valid_every, n_it)
    kept.offer(problem, current, 0)
    for it in range(n_it):
        frac = 0.5 * (1 + math.cos(math.pi * it / max(n_it, 1)))
        for g, lr0 in zip(opt.param_groups, base_lrs, strict=True):
            g["lr"] = lr0 * (oc.final_lr_frac + (1 - oc.final_lr_frac) * frac)
        terms, probe = evaluate_energy_and_wrenches(problem, current(), init, worst)
        opt.zero_grad(set_to_none=True)
        terms.total.sum().backward()  # type: ignore[no-untyped-call]
        opt.step()
        with torch.no_grad():
            for (_, _, q), (lo, hi) in zip(leaves, bounds, strict=True):
                q.copy_(torch.maximum(torch.minimum(q, hi), lo))
            worst = _track_worst(problem, probe.wrenches, probe.weights, worst, it)
            kept.offer(problem, current, it + 1)
        if it % 10 == 0:
            history.append(float(terms.total.detach().mean()))
            if progress is not None:
                progress(it, n_it)
    with torch.no_grad():
        final_state, iteration = kept.final(problem, current().detach())
        final = evaluate_energy(problem, final_state, init, worst)
    if progress is not None:
        progress(n_it, n_it)
    return OptimizeResult(final_state, init, final, tuple(history), time.perf_counter() - t0, iteration)


class _KeptIterates:
    """Each candidate's gate-passing iterate of largest ``Q_FC`` (checked every ``every`` steps)."""

    def __init__(self, init: GraspState, batch_size: int, every: int, n_it: int) -> None:
        self.every, self.n_it = every, n_it
        self.state = init
        self.q_fc = torch.full((batch_size,), -math.inf, dtype=torch.float64)  # -inf: none kept
        self.iteration = torch.full((batch_size,), n_it, dtype=torch.long)

    def offer(self, problem: GraspProblem, current: Callable[[], GraspState], it: int) -> None:
        """Evaluate the gates after ``it`` iterations; keep the passing iterates that beat the kept."""
        if self.every == 0 or it % self.every or it == self.n_it:
            return
        state = current().detach()
        better = self._better(problem, state)  # (B,)
        self.state = _where(better.to(problem.device), state, self.state)
        self.iteration = torch.where(better, it, self.iteration)

    def final(self, problem: GraspProblem, last: GraspState) -> tuple[GraspState, torch.Tensor]:
        """The last iterate, or the kept one where that passes the gates with a larger margin."""
        if self.every == 0:
            return last, self.iteration
        use_last = self._better(problem, last) | torch.isinf(self.q_fc)  # (B,)
        it = torch.where(use_last, self.n_it, self.iteration)
        return _where(use_last.to(problem.device), last, self.state), it

    def _better(self, problem: GraspProblem, state: GraspState) -> torch.Tensor:
        """(B,) bool: ``state`` passes every gate with a larger ``Q_FC`` than the kept; records it."""
        ev = evaluate_grasps(problem, state)
        g1 = torch.as_tensor(ev.g1, dtype=torch.float64)
        better = torch.as_tensor(ev.valid) & (g1 > self.q_fc)
        self.q_fc = torch.where(better, g1, self.q_fc)
        return better


def _where(mask: torch.Tensor, a: GraspState, b: GraspState) -> GraspState:
    """Per candidate (mask (B,)), the variables of ``a`` where True, else of ``b``."""

    def pick(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return torch.where(mask.view(-1, *([1] * (x.ndim - 1))), x, y)

    return GraspState(
        tuple(
            HandState(
                pick(ha.t_object_wrist, hb.t_object_wrist),
                pick(ha.rot6d_object_wrist, hb.rot6d_object_wrist),
                pick(ha.q, hb.q),
                hb.active_regions,
            )
            for ha, hb in zip(a.hands, b.hands, strict=True)
        )
    )
