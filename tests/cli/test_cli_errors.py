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
