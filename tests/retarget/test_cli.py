"""``synmandex retarget train / run / bench`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synmandex.cli import main
from synmandex.human.synthesis import save_grasp_set
from synmandex.retarget.pregrasps import load_pregrasps

from .conftest import make_grasp_set


def test_bench_json_on_a_few_real_frames(
    assets_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = np.load(assets_dir / "human" / "human_joint_right.npy")[:12]
    np.save(tmp_path / "f.npy", frames)
    rc = main(["retarget", "bench", "--frames", str(tmp_path / "f.npy"), "--hand", "xhand_right", "--json"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    for key in ("n", "fingertip_err_mm", "pinch_ok_frac", "self_collision_frac", "frames_per_second"):
        assert key in rep
    assert rep["n"] == 12
    assert 0.0 <= rep["pinch_ok_frac"] <= 1.0
    assert rep["fingertip_err_mm"] < 40.0


def test_train_then_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ckpt = tmp_path / "m.pt"
    rc = main(
        [
            "retarget",
            "train",
            "--hand",
            "xhand_right",
            "--steps",
            "2",
            "--no-frames",
            "--out",
            str(ckpt),
            "--json",
        ]
    )
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_real_frames"] == 0
    assert ckpt.is_file()
    stem = tmp_path / "human"
    save_grasp_set(make_grasp_set(), stem)
    out = tmp_path / "robot"
    rc = main(
        [
            "retarget",
            "run",
            str(stem) + ".npz",
            "--hand",
            "xhand_right",
            "--checkpoint",
            str(ckpt),
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["per_hand"] == {"xhand_right": 2}
    pre = load_pregrasps(out)
    assert len(pre) == 2
    # both sides with the shipped maps
    rc = main(["retarget", "run", str(stem), "--out", str(tmp_path / "both"), "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["pairs"] == 1


def test_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["retarget", "bench", "--frames", str(tmp_path / "none.npy"), "--json"]) == 2
    assert "not found" in capsys.readouterr().err
    np.save(tmp_path / "bad.npy", np.zeros((3, 20, 3)))
    assert main(["retarget", "bench", "--frames", str(tmp_path / "bad.npy")]) == 2
    assert "(N, 21, 3)" in capsys.readouterr().err
    np.save(tmp_path / "ok.npy", np.zeros((3, 21, 3)))
    assert main(["retarget", "bench", "--frames", str(tmp_path / "ok.npy"), "--hand", "xhnd"]) == 2
    assert "xhand_right" in capsys.readouterr().err
