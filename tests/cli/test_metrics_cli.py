"""``synmandex metrics humanlike``: the run's keypoint human-likeness, as JSON and as text."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from metrics.helpers import CACHED, cached_run  # tests/metrics (pytest puts tests/ on sys.path)
from synmandex.cli import main
from synmandex.hands import get_hand


def test_humanlike_json_and_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, cache, refs = cached_run(get_hand("xhand_right"), tmp_path)
    args = [
        "metrics",
        "humanlike",
        str(run),
        "--k",
        str(CACHED.k),
        "--scale",
        CACHED.scale,
        "--cache",
        str(cache),
    ]
    assert main([*args, "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["admitted"] == {"n": 2, "n_scored": 2, "mean_mm": 2.0, "median_mm": 2.0}
    assert s["objects"]["mug-7"]["reference_hash"] == refs.content_hash
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "admitted" in out
    assert "mean 2.0" in out


def test_humanlike_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["metrics", "humanlike", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.startswith("error: ")
    run, cache, _ = cached_run(get_hand("xhand_right"), tmp_path)
    assert main(["metrics", "humanlike", str(run), "--stage", "closed", "--cache", str(cache)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert "stage" in err
