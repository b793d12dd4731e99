"""Evaluation of sampled pre-grasps: keypoint MMD, type coverage and a random baseline.

* :func:`keypoint_mmd` -- unbiased squared maximum mean discrepancy (Gretton et al. 2012)
  between two sets of pre-grasps, each a flattened (21 x 3) keypoint vector in the object
  frame, with a Gaussian kernel ``k(x, y) = exp(-|x - y|^2 / (2 s^2))``; ``s`` defaults to the
  median pairwise distance within the reference set (the median heuristic), so the same
  reference gives every candidate the same kernel.
* :func:`type_coverage` -- which of the reference's types a sample set contains.
* :func:`random_pregrasps` -- the uninformed baseline: the wrist at a random surface point
  pushed out along its normal by U(0, 8 cm), a uniformly random rotation, joints uniform in
  the middle half of every range, mean shape.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from synmandex.errors import ShapeError
from synmandex.geometry import quat_to_matrix
from synmandex.human.grasp_set import HumanGraspSet
from synmandex.human.hand_model import HumanHand
from synmandex.human.prior.pregrasp import HandParams, _assemble
from synmandex.objects import PreparedObject


def keypoint_mmd(x: np.ndarray, y: np.ndarray, bandwidth: float | None = None) -> float:
    """Unbiased MMD^2 between (N, 21, 3) and (M, 21, 3) keypoint sets (``y`` the reference).

    ``(1/(N(N-1))) sum_{i!=j} k(x_i, x_j) + (1/(M(M-1))) sum_{i!=j} k(y_i, y_j)
    - (2/(NM)) sum_{i,j} k(x_i, y_j)``; it can be slightly negative for equal distributions.

    Raises:
        ShapeError: fewer than 2 samples in a set, or different point layouts.
    """
    a = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    b = np.asarray(y, dtype=np.float64).reshape(len(y), -1)
    if a.shape[0] < 2 or b.shape[0] < 2 or a.shape[1] != b.shape[1]:
        raise ShapeError(f"need >= 2 samples of the same size in each set, got {a.shape} and {b.shape}")

    def sqd(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.maximum((p * p).sum(1)[:, None] + (q * q).sum(1)[None] - 2 * p @ q.T, 0.0)
        return out

    d_bb = sqd(b, b)
    if bandwidth is None:
        iu = np.triu_indices(len(b), 1)
        bandwidth = float(np.sqrt(np.median(d_bb[iu])))
    s2 = 2 * max(bandwidth, 1e-12) ** 2
    k_aa, k_bb, k_ab = np.exp(-sqd(a, a) / s2), np.exp(-d_bb / s2), np.exp(-sqd(a, b) / s2)
    n, m = len(a), len(b)
    return float(
        (k_aa.sum() - np.trace(k_aa)) / (n * (n - 1))
        + (k_bb.sum() - np.trace(k_bb)) / (m * (m - 1))
        - 2 * k_ab.mean()
    )


class TypeCoverage(NamedTuple):
    """Type coverage of a sample set against a reference set of the same object.

    Attributes:
        covered_frac: share of the reference's types that occur in the samples.
        foreign_frac: share of samples whose type the reference never uses on this object.
        tv_distance: total-variation distance between the two type histograms.
    """

    covered_frac: float
    foreign_frac: float
    tv_distance: float


def type_coverage(samples: dict[str, int], reference: dict[str, int]) -> TypeCoverage:
    """Compare type histograms (``HumanGraspSet.type_counts()``) of samples and reference."""
    ns, nr = sum(samples.values()), sum(reference.values())
    if ns == 0 or nr == 0:
        raise ShapeError(f"need non-empty histograms, got {ns} samples and {nr} references")
    keys = set(samples) | set(reference)
    covered = sum(1 for k in reference if samples.get(k, 0) > 0) / len(reference)
    foreign = sum(v for k, v in samples.items() if k not in reference) / ns
    tv = 0.5 * sum(abs(samples.get(k, 0) / ns - reference.get(k, 0) / nr) for k in keys)
    return TypeCoverage(covered, foreign, tv)


def random_pregrasps(obj: PreparedObject, n: int, generator: torch.Generator) -> HumanGraspSet:
    """``n`` random right-hand placements near the object (module docstring), labelled ``random``."""
    hand = HumanHand("right")
    pts, nrm = obj.surface_points, obj.surface_normals
    i = torch.randint(0, pts.shape[0], (n,), generator=generator)
    off = 0.08 * torch.rand(n, 1, generator=generator)
    q = torch.randn(n, 4, generator=generator)
    R = quat_to_matrix(q / q.norm(dim=-1, keepdim=True))  # (n, 3, 3) uniform on SO(3)
    lower, upper = hand.limits(torch.float32)
    u = 0.25 + 0.5 * torch.rand(n, hand.num_dofs, generator=generator)
    p = HandParams(R, pts[i].float() + off * nrm[i].float(), lower + u * (upper - lower), hand.zero_shape(n))
    return _assemble(obj, ["random"] * n, {"right": p}, {"right": hand})
