"""Bad paths, configs and devices give the documented ``error: ...`` line, exit 2, no traceback
(issue 22, item 7)."""

from __future__ import annotations

from pathlib import Path

import pytest

from synmandex.cli import main


def _fails_cleanly(argv: list[str], capsys: pytest.CaptureFixture[str], match: str) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert match in lines[0], lines[0]
    return lines[0]


def test_generate_out_under_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    argv = ["generate", "--objects", "box", "--seeds", "2", "--no-html", "--out", str(blocker / "run")]
    _fails_cleanly(argv, capsys, str(blocker))
    assert blocker.read_text() == "x"


def test_generate_out_on_proc(capsys: pytest.CaptureFixture[str]) -> None:
    if not Path("/proc/self").is_dir():
        pytest.skip("no /proc here")
    argv = ["generate", "--objects", "box", "--seeds", "2", "--no-html", "--out", "/proc/synmandex-run"]
    _fails_cleanly(argv, capsys, "/proc/synmandex-run")


def test_objects_manifest_missing_parent(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    _fails_cleanly(
        ["objects", "manifest", "--instances", "2", "--out", str(blocker / "m.json")], capsys, "a_file"
    )


def test_generate_missing_or_binary_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["generate", "--objects", "box", "--seeds", "2", "--no-html", "--out", str(tmp_path / "run")]
    _fails_cleanly([*base, "--config", str(tmp_path / "nope.yaml")], capsys, "config file not found")
    binary = tmp_path / "cfg.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    _fails_cleanly([*base, "--config", str(binary)], capsys, "is not a UTF-8 text file")
    _fails_cleanly([*base, "--config", str(tmp_path)], capsys, "is a directory")
    assert not (tmp_path / "run").exists()


def test_unusable_torch_device(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import torch

    if torch.cuda.is_available() and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    argv = ["grasp", "optimize", "--object", "box", "--seeds", "2", "--out", str(tmp_path / "g")]
    _fails_cleanly([*argv, "--device", "cuda:7"], capsys, "device 'cuda:7'")
    _fails_cleanly([*argv, "--device", "gpu"], capsys, "is not a torch device")
    assert not (tmp_path / "g").exists()


def test_binary_urdf_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A URDF of random bytes used to raise UnicodeDecodeError."""
    urdf = tmp_path / "noise.urdf"
    urdf.write_bytes(bytes(range(256)) * 8)
    out = str(tmp_path / "o.yaml")
    _fails_cleanly(["hands", "fit-primitives", str(urdf), "--out", out], capsys, "not well-formed XML")
    _fails_cleanly(
        ["hands", "export-kinematics", str(urdf), "--out", out, "--root", "base"],
        capsys,
        "not well-formed XML",
    )


def test_urdf_mesh_of_random_bytes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A link mesh of random bytes used to raise ValueError (zero-size array)."""
    (tmp_path / "m.stl").write_bytes(bytes(range(256)) * 12)
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="r"><link name="base"><collision><geometry><mesh filename="m.stl"/></geometry>'
        "</collision></link></robot>"
    )
    line = _fails_cleanly(
        ["hands", "fit-primitives", str(urdf), "--out", str(tmp_path / "o.yaml")],
        capsys,
        "holds no finite triangles",
    )
    assert "link 'base'" in line


def test_max_capsules_zero_names_the_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 22, item 9: ``--max-capsules 0`` named min_capsules."""
    urdf = tmp_path / "r.urdf"
    urdf.write_text('<robot name="r"><link name="base"/></robot>')
    argv = ["hands", "fit-primitives", str(urdf), "--out", str(tmp_path / "o.yaml"), "--max-capsules", "0"]
    assert _fails_cleanly(argv, capsys, "max_capsules=0").startswith("error: max_capsules must be")


def test_a_directory_passed_as_a_mesh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 22, item 9: a directory was reported as "not found"."""
    folder = tmp_path / "scan.obj"
    folder.mkdir()
    line = _fails_cleanly(
        ["objects", "prepare", str(folder), "--out", str(tmp_path / "o")], capsys, "is a directory"
    )
    assert "not found" not in line
