"""``synmandex arm``: show, ik and rollout through the CLI entry point."""

from __future__ import annotations

import json

import pytest

from synmandex.cli import main


def test_arm_show_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["arm", "show", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [a["hand"] for a in out["arms"]] == ["xhand_left", "xhand_right"]
    assert out["arms"][0]["dof"] == 18
    assert out["layout"]["table_height"] == pytest.approx(0.714)


def test_arm_ik_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["arm", "ik", "--n", "4", "--mode", "wrist", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"n", "solved_rate", "wrist_err_mm_max", "seconds"}
    assert out["solved_rate"] == 1.0


def test_bad_layout_and_missing_folder(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["arm", "show", "--layout", "tri"]) == 2
    assert "known: bimanual, left, right" in capsys.readouterr().err
    assert main(["arm", "rollout", "/nonexistent/grasps", "--json"]) == 2
    assert "not found" in capsys.readouterr().err
