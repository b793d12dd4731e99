"""``synmandex prior train/sample/info/split``: seeded runs, checkpoint checks, records, bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.cli import main
from synmandex.human.hand_model import HumanHand
from synmandex.human.prior.dataset import default_checkpoint, load_training_data
from synmandex.human.prior.model import load_checkpoint
from synmandex.human.synthesis import load_grasp_set
from synmandex.objects.manifest import Manifest, build_manifest

from .conftest import BoxData

TINY = [
    "--steps", "6", "--batch-size", "16", "--hidden", "16", "--blocks", "1", "--point-dims", "8,16",
    "--points", "32", "--diffusion-steps", "50",
]  # fmt: skip


def _train(box: BoxData, out: Path, *extra: str) -> int:
    args = ["prior", "train", "--data", str(box.data_dir), "--out", str(out), "--cache-dir", str(box.cache)]
    return main([*args, *TINY, "--json", *extra])


def _sample(box: BoxData, ckpt: Path, out: Path, *extra: str) -> int:
    args = ["prior", "sample", "--object", str(box.mesh), "--checkpoint", str(ckpt), "--out", str(out)]
    return main([*args, "--cache-dir", str(box.cache), "-n", "12", "--steps", "4", "--json", *extra])


@pytest.fixture(scope="module")
def ckpt(box_data: BoxData, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("prior-ckpt") / "p.pt"
    assert _train(box_data, out) == 0
    return out


def test_train_is_seeded_and_stores_config_and_data_hash(
    box_data: BoxData, ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert _train(box_data, tmp_path / "again.pt") == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["steps"] == 6
    assert rep["n_objects"] == 1
    assert rep["n_vectors"] == len(box_data.grasps)
    a, b = load_checkpoint(ckpt), load_checkpoint(tmp_path / "again.pt")
    for (k, wa), wb in zip(a.denoiser.state_dict().items(), b.denoiser.state_dict().values(), strict=True):
        assert torch.equal(wa, wb), k
    data = load_training_data(box_data.data_dir, cache_dir=box_data.cache)
    assert a.data_hash == data.content_hash() == rep["data_hash"]
    assert a.config.train.steps == 6
    assert a.config.network.hidden == 16
    assert a.config.schedule.num_steps == 50
    assert set(a.label_names) == set(box_data.grasps.grasp_type)
    assert _train(box_data, tmp_path / "seed1.pt", "--seed", "1") == 0
    c = load_checkpoint(tmp_path / "seed1.pt")
    assert not torch.equal(a.denoiser.inp.weight, c.denoiser.inp.weight)


def test_existing_checkpoint_up_to_date_or_refused(
    box_data: BoxData, ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = ckpt.read_bytes()
    assert _train(box_data, ckpt) == 0
    assert "up to date" in capsys.readouterr().err
    assert ckpt.read_bytes() == before
    assert _train(box_data, ckpt, "--seed", "5") == 2
    assert "other settings" in capsys.readouterr().err
    other = tmp_path / "other"
    g = load_grasp_set(box_data.data_dir / "box")
    from synmandex.human.synthesis import save_grasp_set

    save_grasp_set(g, other / "box")
    (other / "box.json").write_text((box_data.data_dir / "box.json").read_text())
    sub = g.__class__(**{**g.__dict__, "T_object_wrist_pre": g.T_object_wrist_pre * 1.0 + 0.001})
    save_grasp_set(sub, other / "box")
    args = ["prior", "train", "--data", str(other), "--out", str(ckpt), "--cache-dir", str(box_data.cache)]
    assert main([*args, *TINY, "--json"]) == 2
    assert "other data" in capsys.readouterr().err
    info = ["prior", "info", str(ckpt), "--cache-dir", str(box_data.cache)]
    assert main([*info, "--data", str(other)]) == 2
    assert "expected" in capsys.readouterr().err
    assert main([*info, "--data", str(box_data.data_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["data_hash"] == load_checkpoint(ckpt).data_hash


def test_sample_records_and_determinism(
    box_data: BoxData, ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert _sample(box_data, ckpt, tmp_path / "a") == 0
    rep = json.loads(capsys.readouterr().out)
    assert {"n", "seconds", "pen_le_5mm_frac", "within_3cm_frac", "type_counts"} <= set(rep)
    assert rep["n"] == 12
    assert sum(rep["type_counts"].values()) == 12
    g = load_grasp_set(tmp_path / "a")
    assert len(g) == 12
    assert g.object_name == str(box_data.mesh)
    assert g.T_object_wrist.shape == (12, 4, 4)
    assert g.pose.shape == (12, 24)
    assert g.shape.shape == (12, 31)
    assert g.keypoints_pre.shape == (12, 21, 3)
    hand = HumanHand("right")
    R = torch.as_tensor(g.T_object_wrist_pre[:, :3, :3], dtype=torch.float64)
    torch.testing.assert_close(
        R.transpose(1, 2) @ R, torch.eye(3, dtype=torch.float64).expand(12, 3, 3), atol=1e-5, rtol=0
    )
    assert hand.in_limits(torch.as_tensor(g.pose_pre), tol=1e-6).all()
    fk = hand.forward(
        torch.as_tensor(g.pose_pre), torch.as_tensor(g.shape), torch.as_tensor(g.T_object_wrist_pre)
    )
    torch.testing.assert_close(fk.keypoints, torch.as_tensor(g.keypoints_pre), atol=1e-5, rtol=0)
    # The stored penetration is the capsule-axis bound: never below the depth of sparse skin points.
    depth = hand.penetration(fk, lambda p: box_data.obj.sdf.query(p).sdf).numpy()
    assert (g.penetration_m >= depth - 1e-5).all()
    assert rep["pen_le_5mm_frac"] == pytest.approx(float((g.penetration_m <= 0.005).mean()), abs=1e-4)
    assert set(g.grasp_type) <= set(load_checkpoint(ckpt).label_names)
    assert _sample(box_data, ckpt, tmp_path / "b") == 0
    assert _sample(box_data, ckpt, tmp_path / "c", "--seed", "3") == 0
    capsys.readouterr()
    a, b, c = (np.load(tmp_path / f"{k}.npz") for k in "abc")
    for key in ("T_object_wrist_pre", "pose_pre", "keypoints_pre"):
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["pose_pre"], c["pose_pre"])


def test_bimanual_without_bimanual_labels_is_refused(
    box_data: BoxData, ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _sample(box_data, ckpt, tmp_path / "x", "--bimanual") == 2
    assert "without bimanual" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing_data", "not found"),
        ("empty_data", "no grasp sets"),
        ("bad_checkpoint", "not a readable prior checkpoint"),
        ("missing_checkpoint", "not found"),
        ("unknown_object", "unknown"),
        ("bad_n", "-n"),
    ],
)
def test_bad_inputs_are_one_line_errors(
    box_data: BoxData, ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, message: str
) -> None:
    if case in ("missing_data", "empty_data"):
        d = tmp_path / "d"
        if case == "empty_data":
            d.mkdir()
        code = main(["prior", "train", "--data", str(d), "--out", str(tmp_path / "o.pt")])
    else:
        ck, obj, extra = str(ckpt), str(box_data.mesh), []
        if case == "bad_checkpoint":
            ck = str(tmp_path / "junk.pt")
            Path(ck).write_text("not a checkpoint")
        elif case == "missing_checkpoint":
            ck = str(tmp_path / "none.pt")
        elif case == "unknown_object":
            obj = "no_such_class"
        else:
            extra = ["-n", "0"]
        code = main(
            [
                "prior",
                "sample",
                "--object",
                obj,
                "--checkpoint",
                ck,
                "--cache-dir",
                str(box_data.cache),
                *extra,
            ]
        )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error:")
    assert message in err
    assert "Traceback" not in err


def test_split_by_instance(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = build_manifest(50, seed=0)
    m.save(tmp_path / "m.json")
    split = ["prior", "split", "--manifest", str(tmp_path / "m.json"), "--out-dir", str(tmp_path)]
    assert main([*split, "--train-per-class", "1"]) == 0
    tr, ho = Manifest.load(tmp_path / "train.json"), Manifest.load(tmp_path / "heldout.json")
    assert len(tr.entries) == 25
    assert len(ho.entries) == 25
    assert not {e.name for e in tr.entries} & {e.name for e in ho.entries}
    for cls in m.counts():
        seeds = [e.seed for e in m.entries if e.class_name == cls]
        assert [e.seed for e in tr.entries if e.class_name == cls] == seeds[:1]
        assert [e.seed for e in ho.entries if e.class_name == cls] == seeds[-1:]
    code = main(
        [
            "prior",
            "split",
            "--manifest",
            str(tmp_path / "m.json"),
            "--out-dir",
            str(tmp_path),
            "--train-per-class",
            "2",
        ]
    )
    assert code == 2
    assert "fewer than" in capsys.readouterr().err


def test_shipped_checkpoint_loads() -> None:
    model = load_checkpoint(default_checkpoint())
    assert model.label_names
    assert model.dim == 128
    assert any(":" in lab for lab in model.label_names)  # bimanual patterns were trained too
