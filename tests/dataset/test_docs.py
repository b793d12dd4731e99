"""The "reading the dataset from Python" example in docs/dataset.md runs on a written dataset."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from synmandex.dataset import DatasetWriter

from .synthetic import make_entry

DOC = Path(__file__).parents[2] / "docs" / "dataset.md"


def test_documented_reading_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = DOC.read_text()
    section = text.split("## Reading the dataset from Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    with DatasetWriter(
        tmp_path, {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human"}
    ) as w:
        w.write_object(make_entry("mug"))
    scope: dict[str, object] = {"RUN_DIR": tmp_path}
    exec(compile(code.group(1), str(DOC), "exec"), scope)
    out = capsys.readouterr().out
    assert "['xhand_right', 'xhand_left'] bimanual human ('mug',)" in out
    assert "mug 5 candidates, 2 admitted" in out
    assert scope["T_world_wrist"].shape == (2, 4, 4)  # type: ignore[attr-defined]
    assert scope["z"].shape == (1,)  # type: ignore[attr-defined]
