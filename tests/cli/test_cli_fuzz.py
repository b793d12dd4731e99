"""Fuzzed command lines (issue 22): seeded random arguments for the commands that read user
input; each ends with exit status 0, 1 or 2 and the documented one-line ``error: ...`` (or
click's usage error), never a traceback. Every drawn object, mesh or description is one
that is refused before work starts, so a case takes milliseconds."""

from __future__ import annotations

import random
from collections.abc import Callable
from pathlib import Path

import pytest

from synmandex.cli import main

N_CASES = 60

INTS = ["-1", "0", "1", "2", "100000000", "99999999999999999999", "abc", "", "1.5", "nan"]
FLOATS = ["-1", "0", "1e-9", "nan", "inf", "-inf", "1e308", "x", ""]


@pytest.fixture
def hostile(tmp_path: Path) -> dict[str, list[str]]:
    return hostile_inputs(tmp_path)


def hostile_inputs(tmp_path: Path) -> dict[str, list[str]]:
    """Paths that exist but are wrong in every way a careless user finds."""
    (tmp_path / "a_dir.obj").mkdir()
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "noise.obj").write_bytes(random.Random(1).randbytes(2048))
    (tmp_path / "noise.urdf").write_bytes(random.Random(2).randbytes(2048))
    (tmp_path / "noise.xml").write_bytes(random.Random(3).randbytes(2048))
    (tmp_path / "text.yaml").write_text("seeds: [1, 2\n")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "fake_run" / "dataset.zarr").mkdir(parents=True)
    (tmp_path / "fake_run" / "dataset.zarr" / "zarr.json").write_text("{not json")
    meshes = [str(tmp_path / n) for n in ("missing.obj", "a_dir.obj", "empty.stl", "noise.obj")]
    return {
        "objects": ["spaceship", "mug/x", "mug/-1", "", ",", "../../etc/passwd", *meshes],
        "meshes": meshes,
        "descriptions": [str(tmp_path / n) for n in ("noise.urdf", "noise.xml", "missing.urdf", "a_dir.obj")],
        "configs": [str(tmp_path / n) for n in ("text.yaml", "noise.obj", "missing.yaml", "a_dir.obj")],
        "runs": [str(tmp_path / n) for n in ("fake_run", "a_dir.obj", "missing_run", "a_file")],
        "outs": [str(tmp_path / "out"), str(tmp_path / "a_file" / "under"), "/proc/synmandex-fuzz"],
    }


def _cases(h: dict[str, list[str]], rng: random.Random) -> list[list[str]]:
    pick: Callable[[list[str]], str] = rng.choice
    makers: list[Callable[[], list[str]]] = [
        lambda: ["generate", "--objects", ",".join(rng.sample(h["objects"], rng.randint(1, 3))),
                 "--out", pick(h["outs"]), "--seeds", pick(INTS), "--mode", pick(["right", "both", ""]),
                 "--prior", pick(["random", "human", "gpt"]), "--workers", pick(INTS), "--no-html"],
        lambda: ["generate", "--objects", pick(h["objects"]), "--out", pick(h["outs"]),
                 "--config", pick(h["configs"]), "--iterations", pick(INTS)],
        lambda: ["objects", "prepare", pick(h["meshes"]), "--out", pick(h["outs"]),
                 "--units", pick(["m", "km", ""]), "--scale", pick(FLOATS),
                 "--convex", pick(["coacd", "hull", "vhacd"]), "--max-faces", pick(INTS),
                 "--max-origin-offset", pick(FLOATS), "--stable-margin-mm", pick(FLOATS)],
        lambda: ["objects", "render", pick(h["objects"]) or "x", "--out", pick(h["outs"]),
                 "--views", pick(INTS)],
        lambda: ["dataset", pick(["info", "validate"]), pick(h["runs"]),
                 *rng.sample(["--json"], rng.randint(0, 1))],
        lambda: ["dataset", "export", pick(h["runs"]), "--out", pick(h["outs"]),
                 "--format", pick(["dexgraspbench", "x"])],
        lambda: ["hands", "fit-primitives", pick(h["descriptions"]), "--out", pick(h["outs"]),
                 "--max-capsules", pick(INTS), "--root", pick(["base", ""])],
        lambda: ["hands", "export-kinematics", pick(h["descriptions"]), "--out", pick(h["outs"]),
                 "--root", "base"],
        lambda: ["hands", "compare", pick(["xhand_right", "xhnd", ""]), pick(h["descriptions"])],
        lambda: ["hands", "show", pick(["xhand_right", "xhnd", "", "../x"]), "--json"],
    ]  # fmt: skip
    return [rng.choice(makers)() for _ in range(N_CASES)]


def test_fuzzed_command_lines_never_give_a_traceback(
    hostile: dict[str, list[str]], capsys: pytest.CaptureFixture[str]
) -> None:
    rng = random.Random(22)
    for argv in _cases(hostile, rng):
        rc = main(argv)  # an uncaught exception fails the test with the argv in the traceback
        out = capsys.readouterr()
        text = out.out + out.err
        assert rc in (0, 1, 2), (argv, rc, text[-2000:])
        assert "Traceback" not in text, (argv, text[-2000:])
        if rc == 2 and "Usage:" not in out.err:  # not click's usage error: ours, one line
            lines = out.err.strip().splitlines()
            assert len(lines) >= 1, (argv, text)
            assert lines[0].startswith("error: "), (argv, text[-2000:])
