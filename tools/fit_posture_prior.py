"""Write src/synmandex/human/data/posture_prior.json: the posture prior fit to the real frames.

Run: ``OMP_NUM_THREADS=1 .venv/bin/python tools/fit_posture_prior.py [KEYPOINTS.npy]`` (default
``$SYNMANDEX_ASSETS/human/human_joint_right.npy``, else ``../shared/assets/...``). Fits
``HumanHand("right")`` to every frame (``fit_keypoints``, default settings, seed 0), then a
Gaussian to the 24 joint angles (mean, covariance + (3 deg)^2 on the diagonal;
``synmandex.human.posture``). Only the mean and covariance are written, no frames.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from synmandex.environment import find_assets_dir
from synmandex.human.posture import DEFAULT_PATH, posture_prior_from_keypoints


def main() -> None:
    if len(sys.argv) > 1:
        path = Path(sys.argv[1])
    else:
        assets = find_assets_dir()
        if assets is None:
            sys.exit("no assets folder: set $SYNMANDEX_ASSETS or pass the keypoints file")
        path = assets / "human" / "human_joint_right.npy"
    t0 = time.perf_counter()
    kp = np.load(path)
    prior = posture_prior_from_keypoints(kp, source=f"fit_keypoints on {path.name} ({kp.shape[0]} frames)")
    DEFAULT_PATH.parent.mkdir(parents=True, exist_ok=True)
    prior.save(DEFAULT_PATH)
    std = np.degrees(np.sqrt(np.diag(prior.cov)))
    print(f"wrote {DEFAULT_PATH} from {kp.shape[0]} frames in {time.perf_counter() - t0:.1f} s")
    for n, m, s in zip(prior.dof_names, np.degrees(prior.mean), std, strict=True):
        print(f"  {n:16s} mean {m:7.1f} deg  std {s:6.1f} deg")


if __name__ == "__main__":
    main()
