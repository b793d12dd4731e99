"""Fused CPU kernels (numba) for GeoRT-IK's evaluation: residuals, ``J^T J`` and ``J^T r``.

The torch path of :func:`synmandex.arm.ik_residuals._evaluate` builds every residual block of every
(candidate, seed) row from about 150 small tensor operations; at the planner's batch sizes
(tens to a few hundred rows) their fixed cost, not arithmetic, sets the time, and one plan of
the rollouts evaluates about 50 times. Here the same evaluation is one loop over the rows:

1. :func:`fk_rows`: the arm's bodies ``T_world_body`` (P, 7, 4, 4) and ``T_world_wrist``
   (P, 4, 4) (``T_k = T_{k-1} F_{k-1} Rz(q_k)``, as :func:`~synmandex.arm.ur5e.ur5e_forward_kinematics`)
   and, with an object, the arm capsules' sample points in the object frame, which the object's
   SDF (:meth:`~synmandex.objects.sdf.SDFGrid.query`, torch) is then asked for;
2. :func:`evaluate_rows`: each residual block of ``_evaluate`` in the same order and with the
   same weights (wrist position, rotation log, keypoints through the first-order hand model,
   table clearance of the lowest capsule ends, arm-object clearance from the SDF, the
   regularisers), its Jacobian row by row (``z_k x (p - o_k)``), accumulated straight into
   ``J^T J`` and ``J^T r``; the rotation log is Shepperd's quaternion then the axis-angle of
   :func:`~synmandex.geometry.so3_log` (the same branches and series);
3. :func:`pair_clearance`: the smallest capsule-capsule distance between the two arms for
   given seed pairs (the arm-arm checks of the seed-pair choice and the path checks), the
   closest points of the hand's self-collision kernel (``closest`` in
   :mod:`synmandex.hands._numba_kernels`).

The kernels themselves are in :mod:`synmandex.arm._numba_kernels`.

Values equal the torch path's to float rounding (tests/arm/test_ik_fused.py). float64 CPU
tensors only; the IK uses the torch path elsewhere (``IKConfig.kernels``). numba compiles the
kernels on first use (about 10 s; cached on disk afterwards, where the package folder is
writable).
"""

from __future__ import annotations

from functools import cache
from typing import Any


@cache
def kernels() -> tuple[Any, Any, Any]:
    """``(fk_rows, evaluate_rows, pair_clearance)``, compiled lazily (importing numba costs ~0.3 s)."""
    from synmandex.arm import _numba_kernels as k

    return k.fk_rows, k.evaluate_rows, k.pair_clearance


def available() -> bool:
    """Whether numba imports here (the fused kernels can run)."""
    try:
        kernels()
    except ImportError:
        return False
    return True
