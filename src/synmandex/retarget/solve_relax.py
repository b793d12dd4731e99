"""Toward the open hand: the relaxation of step 4 and the opening fallback of step 3 of
:mod:`synmandex.retarget.solve`.

:func:`relax_open` moves the closing joints a fraction of the way to the hand's open pose;
``_relax_collision_free`` takes the first of ``relax``, ``relax / 2`` and 0 that keeps a frame
free of self-collision (``RetargetResult.q_open``); ``_open_until_free`` opens the frames that
the self-collision passes left overlapping just enough to be free, over the rungs of
:data:`OPEN_LADDER` (``RetargetResult.opened``). Self-collision is judged over the solver's
capsule pairs (``_self_distances`` of :mod:`synmandex.retarget.solve_residuals`).
``synmandex.retarget.solve`` re-exports the public names here.
"""

from __future__ import annotations

import torch

from synmandex.hands.model import HandModel
from synmandex.retarget.jacobian import link_poses
from synmandex.retarget.solve_records import _Problem
from synmandex.retarget.solve_residuals import _self_distances


def relax_open(hand: HandModel, q: torch.Tensor, amount: float) -> torch.Tensor:
    """``q + amount (q_open - q)`` on the closing joints; (N, J) in, (N, J) out, in limits."""
    closing = (hand.closing_direction != 0).to(q.dtype).to(q.device)  # (J,)
    q_open = hand.q_open.to(q.dtype).to(q.device)
    return q + amount * closing * (q_open - q)


def _relax_collision_free(pb: _Problem, hand: HandModel, q: torch.Tensor, amount: float) -> torch.Tensor:
    """:func:`relax_open` by ``amount``, else ``amount / 2``, else 0, whichever first keeps the
    frame free of self-collision over the solver's pairs (distance >= 0)."""
    out = q.clone()
    todo = torch.ones(q.shape[0], dtype=torch.bool, device=q.device)
    eye = torch.eye(3, dtype=q.dtype, device=q.device)
    for a in (amount, amount / 2, 0.0):
        rows = torch.nonzero(todo).flatten()
        if rows.numel() == 0:
            break
        q_a = relax_open(hand, q[rows], a)
        if a == 0.0:
            take = torch.ones_like(rows, dtype=torch.bool)
        else:
            T = link_poses(pb.buf, q_a, eye.expand(rows.numel(), 3, 3), q_a.new_zeros(rows.numel(), 3))
            take = _self_distances(pb, T).amin(0) >= 0
        out[rows[take]] = q_a[take]
        todo[rows[take]] = False
    return out


#: Fractions of the way to the open hand tried, smallest first, on frames that still
#: self-collide after the self-collision passes (:func:`_open_until_free`).
OPEN_LADDER = (0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0)


def _open_until_free(pb: _Problem, hand: HandModel, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Open the hands ``q (n, J)`` that still self-collide (over the solver's pairs) just
    enough to be free: the first rung that clears a frame among :func:`relax_open` by each
    :data:`OPEN_LADDER` fraction (closing joints only), then ``q + a (q_open - q)`` on every
    joint by each fraction (the last rung is ``q_open`` itself). All rungs are checked in one
    batch. A frame that no rung clears keeps ``q``. Returns ``(q', opened (n,) bool)``."""
    n, J = q.shape
    amounts = q.new_tensor(OPEN_LADDER)  # (A,)
    closing = (hand.closing_direction != 0).to(q.dtype).to(q.device)  # (J,)
    q_open = hand.q_open.to(q.dtype).to(q.device)
    step = (q_open - q)[None] * amounts[:, None, None]  # (A, n, J)
    q_a = torch.cat([q[None] + closing * step, q[None] + step])  # (2A, n, J)
    A2 = q_a.shape[0]
    eye = torch.eye(3, dtype=q.dtype, device=q.device).expand(A2 * n, 3, 3)
    T = link_poses(pb.buf, q_a.reshape(A2 * n, J), eye, q.new_zeros(A2 * n, 3))
    free = (_self_distances(pb, T).amin(0) >= 0).view(A2, n)  # (2A, n)
    opened = free.any(0)  # (n,)
    first = free.to(torch.int8).argmax(0)  # (n,) first freeing rung (0 where none)
    out = torch.where(opened[:, None], q_a[first, torch.arange(n, device=q.device)], q)
    return out, opened
