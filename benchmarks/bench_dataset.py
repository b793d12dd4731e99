"""Dataset store and report renders: commit/read time and size of a realistic object entry,
and offscreen render time per grasp.

Entry: N = 240 bimanual candidates (H = 2, J = 12, R = 11), 40 admitted with a rollout of
1000 steps each (T = 40000), synthetic values (tests/dataset/synthetic.py).

    OMP_NUM_THREADS=1 MUJOCO_GL=egl .venv/bin/python benchmarks/bench_dataset.py
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from _common import best_of, emit


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    import torch

    from dataset.synthetic import make_entry, make_posed_entry
    from synmandex.dataset import DatasetWriter, open_dataset
    from synmandex.viz.robot import GraspRenderer

    torch.set_num_threads(1)
    labels = ["", *(["fc"] * 3), "stable", "slip_or_object_loss"] * 40  # 240, 40 admitted
    e = make_entry("mug", labels=labels, lengths=[1000] * 40)
    root = Path(tempfile.mkdtemp())
    results: dict[str, object] = {"n": e.n, "steps": int(e.traj_t.shape[0])}
    try:
        for fsync in (True, False):
            run = root / f"fsync_{fsync}"
            with DatasetWriter(run, {"hands": list(e.hands)}, fsync=fsync) as w:
                commit = lambda w=w: w.write_object(e, replace=True)  # noqa: E731
                results[f"write_s_fsync_{fsync}"] = best_of(commit, repeats=3)
        run = root / "fsync_True"
        results["store_mb"] = _size(run / "dataset.zarr") / 1e6
        ds = open_dataset(run)
        results["read_s"] = best_of(lambda: ds.entry("mug"), repeats=3)
        posed = make_posed_entry()
        t0 = time.perf_counter()
        with GraspRenderer(posed, 160, 120) as r:
            results["renderer_setup_s"] = time.perf_counter() - t0
            results["render_160x120_s"] = best_of(lambda: r.render(0), repeats=5)
    finally:
        shutil.rmtree(root)
    results["load"] = os.getloadavg()[0]
    emit("dataset", results)


if __name__ == "__main__":
    main()
