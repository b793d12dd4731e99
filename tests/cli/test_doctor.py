"""The CLI entry point and ``synmandex doctor``."""

from __future__ import annotations

import json
import platform
from pathlib import Path

import pytest

from synmandex import __version__
from synmandex.cli import main
from synmandex.environment import find_assets_dir, probe_render_backend


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"synmandex {__version__}"


def test_unknown_command_is_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["frobnicate"]) == 2
    assert "No such command" in capsys.readouterr().err


def test_doctor_json_keys_and_render(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["doctor", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"versions", "torch_device", "render_backend", "assets_dir", "allocator"} <= set(report)
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":  # the CLI configured it
        assert report["allocator"] == "applied"
    assert report["versions"]["numba"] != "missing"
    assert report["versions"]["torch"].startswith("2.13.0")
    assert report["versions"]["synmandex"] == __version__
    assert report["torch_device"]["default"] in ("cpu", "cuda")
    assert report["torch_device"]["num_threads"] >= 1
    # make test installs Mesa; the backend must really render.
    assert report["render_backend"] in ("egl", "osmesa"), report["render_errors"]


def test_doctor_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["doctor", "--no-render"]) == 0
    out = capsys.readouterr().out
    assert "torch device" in out
    assert "not checked" in out


def test_broken_backend_reports_reason() -> None:
    reason = probe_render_backend("osmesa-nonexistent")  # type: ignore[arg-type]
    assert reason is not None
    assert reason


def test_assets_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SYNMANDEX_ASSETS", str(tmp_path))
    assert find_assets_dir() == tmp_path.resolve()
    monkeypatch.setenv("SYNMANDEX_ASSETS", str(tmp_path / "missing"))
    assert find_assets_dir() is None


def test_assets_found_beside_the_checkout_from_any_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import synmandex.environment as env

    monkeypatch.delenv("SYNMANDEX_ASSETS", raising=False)
    repo = tmp_path / "repo"
    (repo / "src" / "synmandex").mkdir(parents=True)
    (tmp_path / "shared" / "assets").mkdir(parents=True)
    monkeypatch.setattr(env, "__file__", str(repo / "src" / "synmandex" / "environment.py"))
    elsewhere = tmp_path / "a" / "b"
    elsewhere.mkdir(parents=True)
    monkeypatch.chdir(elsewhere)  # ../shared/assets does not exist from here
    assert env.find_assets_dir() == (tmp_path / "shared" / "assets").resolve()
