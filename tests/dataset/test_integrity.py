"""Seals written at commit and checked on reading; value checks; refusing damaged data (issue 22, item 3)."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from synmandex.cli import main
from synmandex.dataset import DatasetWriter, check_dataset, dataset_info, export_dexgraspbench, open_dataset
from synmandex.dataset.schema import PHASES
from synmandex.errors import DatasetCorruptError

from .synthetic import make_entry, strip_seals

META = {"hands": ["xhand_right", "xhand_left"], "mode": "bimanual", "prior": "human", "config": {}}


def _write(run: Path, *entries: object) -> Path:
    with DatasetWriter(run, META, fsync=False) as w:
        for e in entries or (make_entry("mug"),):
            w.write_object(e)  # type: ignore[arg-type]
    return run


def _obj(run: Path, name: str = "mug") -> Path:
    return run / "dataset.zarr" / "objects" / name


def _tree(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes() for p in sorted(root.rglob("*"))}


def _flip(path: Path, at: int = 5) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0x10
    path.write_bytes(bytes(data))


def _edit_attrs(node: Path, **attrs: object) -> None:
    doc = json.loads((node / "zarr.json").read_text())
    doc["attributes"].update(attrs)
    (node / "zarr.json").write_text(json.dumps(doc))


def test_a_commit_seals_every_file_of_the_object_and_the_root(tmp_path: Path) -> None:
    run = _write(tmp_path)
    group = _obj(run)
    seal = json.loads((group / "zarr.json").read_text())["attributes"]["checksums"]
    files = {p.relative_to(group).as_posix() for p in group.rglob("*") if p.is_file()} - {"zarr.json"}
    assert seal["algorithm"] == "sha256"
    assert set(seal["files"]) == files
    assert {"q_grasp/zarr.json", "q_grasp/c/0/0/0", "metrics/zarr.json", "metrics/g1/c/0"} <= files
    root = json.loads((run / "dataset.zarr" / "zarr.json").read_text())["attributes"]["checksums"]
    assert set(root["files"]) == {"objects/zarr.json"}
    result = check_dataset(run)
    assert result.valid
    assert not any("before checksums" in n for n in result.notes)


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (
            lambda g: (g / "q_grasp" / "c" / "0" / "0" / "0").unlink(),
            "mug: array 'q_grasp' chunk c/0/0/0 is missing",
        ),
        (
            lambda g: (g / "metrics" / "g1" / "c" / "0").unlink(),
            "mug: array 'metrics/g1' chunk c/0 is missing",
        ),
        (lambda g: (g / "traj_q_hand" / "c" / "0" / "0" / "0").unlink(), "mug: array 'traj_q_hand' chunk"),
        (
            lambda g: (g / "T_world_object" / "c" / "0" / "0").unlink(),
            "mug: array 'T_world_object' chunk c/0/0",
        ),
        (
            lambda g: _flip(g / "contact_points" / "c" / "0" / "0" / "0" / "0"),
            "mug: array 'contact_points' chunk",
        ),
        (lambda g: _flip(g / "seed_index" / "zarr.json", 40), "mug: array 'seed_index' metadata zarr.json"),
        (lambda g: shutil.rmtree(g / "metrics"), "mug: group 'metrics' is missing"),
        (lambda g: _edit_attrs(g, source="box"), "mug: attributes or metadata in zarr.json changed"),
        (
            lambda g: (g / "reason" / "c" / "7").write_bytes(b"x"),
            "mug: array 'reason' chunk c/7 is not part of",
        ),
    ],
    ids=["q_grasp", "g1", "trajectory", "T_world_object", "flip", "metadata", "group", "attribute", "extra"],
)
def test_every_damage_is_reported_with_its_object_and_array(tmp_path: Path, damage, expected: str) -> None:  # type: ignore[no-untyped-def]
    run = _write(tmp_path)
    damage(_obj(run))
    problems = check_dataset(run).problems
    assert any(p.startswith(expected) for p in problems), problems
    with pytest.raises(DatasetCorruptError, match="object 'mug' is damaged") as info:
        open_dataset(run).entry("mug")
    assert any(p.startswith(expected) for p in info.value.problems)


def test_an_edited_commit_summary_is_reported_and_info_refuses_to_print_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _write(tmp_path)
    doc = json.loads((_obj(run) / "zarr.json").read_text())
    _edit_attrs(_obj(run), summary={**doc["attributes"]["summary"], "admitted": 5})
    assert "mug: attributes or metadata in zarr.json changed since commit (SHA-256 mismatch)" in (
        check_dataset(run).problems
    )
    with pytest.raises(DatasetCorruptError, match="mug"):
        dataset_info(open_dataset(run))
    assert main(["dataset", "info", str(run)]) == 2
    assert "the dataset is damaged: mug: attributes or metadata" in capsys.readouterr().err


def test_the_root_meta_is_sealed(tmp_path: Path) -> None:
    run = _write(tmp_path)
    _edit_attrs(run / "dataset.zarr", meta={**META, "prior": "random"})
    problems = check_dataset(run).problems
    assert any("(root): attributes or metadata in zarr.json changed" in p for p in problems)
    assert any("root meta_hash" in p and "is not the hash of its meta" in p for p in problems)


def test_a_store_written_before_seals_still_opens_and_validates(tmp_path: Path) -> None:
    run = _write(tmp_path, make_entry("mug"), make_entry("cup", seed=2))
    strip_seals(run)
    result = check_dataset(run)
    assert result.valid, result.problems
    assert (
        "mug: written before checksums; a deleted or edited chunk file is found only where the values show it"
        in (result.notes)
    )
    assert any("root was written before checksums" in n for n in result.notes)
    assert open_dataset(run).entry("mug").n == 5
    with DatasetWriter(run, META, fsync=False) as w:  # resuming an old run: new objects are sealed
        w.write_object(make_entry("box", seed=3))
    assert check_dataset(run).valid
    # a sealed root demands a seal of every object; a seal key damaged into another name is seen
    _edit_attrs(_obj(run, "box"), checksumz=1)
    assert any("box: attributes or metadata" in p for p in check_dataset(run).problems)
    doc = json.loads((_obj(run, "cup") / "zarr.json").read_text())
    doc["attributes"]["cheksums"] = doc["attributes"].pop("summary")
    (_obj(run, "cup") / "zarr.json").write_text(json.dumps(doc))
    assert any(
        "cup: no 'checksums' attribute but unknown attribute(s) ['cheksums']" in p
        for p in check_dataset(run).problems
    )


def test_a_sealed_store_with_an_unsealed_object_is_damaged(tmp_path: Path) -> None:
    run = _write(tmp_path)
    doc = json.loads((_obj(run) / "zarr.json").read_text())
    del doc["attributes"]["checksums"]
    (_obj(run) / "zarr.json").write_text(json.dumps(doc))
    assert "mug: object group has no 'checksums' attribute, but the store's root is sealed" in (
        check_dataset(run).problems
    )


def test_export_refuses_a_store_whose_labels_were_deleted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 22: a deleted first_failed chunk read back as "" (admitted) and was exported."""
    for sealed in (True, False):
        run = _write(tmp_path / f"run{sealed}")
        if not sealed:
            strip_seals(run)
        (_obj(run) / "first_failed" / "c" / "0").unlink()
        out = tmp_path / f"out{sealed}"
        with pytest.raises(DatasetCorruptError, match="the dataset is damaged, refused") as info:
            export_dexgraspbench(run, out)
        want = "'first_failed' chunk c/0 is missing" if sealed else "have no rollout trajectory"
        assert any(want in p and p.startswith("mug") for p in info.value.problems), info.value.problems
        assert not out.exists()
        assert main(["dataset", "export", str(run), "--out", str(out)]) == 2
        assert "error: " in capsys.readouterr().err
        assert not out.exists()


def test_reopening_a_damaged_store_to_resume_is_refused_and_touches_nothing(tmp_path: Path) -> None:
    run = _write(tmp_path, make_entry("mug"), make_entry("cup", seed=2))
    (_obj(run, "cup") / "q_squeeze" / "c" / "0" / "0" / "0").write_bytes(b"\x28\xb5\x2f\xfd")
    before = _tree(run)
    with pytest.raises(
        DatasetCorruptError, match=r"cup: array 'q_squeeze' chunk c/0/0/0 changed since commit"
    ):
        DatasetWriter(run, META, fsync=False)
    assert _tree(run) == before
    DatasetWriter(run, META, fsync=False, verify=False).close()  # the check can be skipped on purpose
    strip_seals(run)  # an older store: the objects are read and checked instead
    with pytest.raises(DatasetCorruptError, match="array 'q_squeeze' cannot be read"):
        DatasetWriter(run, META, fsync=False)


def _with(e, **arrays):  # type: ignore[no-untyped-def]
    return dataclasses.replace(e, **arrays)


def test_values_no_run_produces_are_problems(tmp_path: Path) -> None:
    """Written through the writer (seals intact): the value checks find them."""
    e = make_entry("mug")
    q = e.q_grasp.copy()
    q[2, 1, 4] = 50.0
    T = e.T_object_wrist_grasp.copy()
    T[1, 0, :3, :3] *= 1.1
    pose7 = e.traj_object_pose7.copy()
    pose7[:, 2] = 0.05  # no rollout rises
    pose7[3, 3:] = [0.5, 0.0, 0.0, 0.0]
    run = _write(tmp_path, _with(e, q_grasp=q, T_object_wrist_grasp=T, traj_object_pose7=pose7))
    problems = check_dataset(run).problems
    assert len(problems) == 4, problems
    assert (
        "mug: q_grasp of hand 'xhand_left' lies far outside its limits at 1 value(s), first [candidate 2]"
        in problems[2]
    )
    assert "xhand_left_j4 = 50 rad" in problems[2]
    assert problems[0].startswith(
        "mug: T_object_wrist_grasp is not a rigid transform at [candidate, hand] [[1, 0]]"
    )
    assert problems[1].startswith("mug: traj_object_pose7 holds 1 quaternion(s) that are not unit (steps [3]")
    assert problems[3].startswith(
        "mug: 2 admitted candidate(s) whose rollout never lifts the object (candidates [0, 3]"
    )


def test_joints_are_checked_against_the_hands_own_limits(tmp_path: Path) -> None:
    from synmandex.hands import get_hand

    hand = get_hand("xhand_right")
    e = make_entry("mug", hands=("xhand_right",), joints=len(hand.joint_names))
    e = dataclasses.replace(e, joint_names=(tuple(hand.joint_names),))
    upper = hand.upper.numpy()
    q = np.clip(e.q_grasp, hand.lower.numpy(), upper)
    sq = q.copy()
    q[0, 0, 3] = upper[3] + 0.1  # inside the slack for MuJoCo's soft limits
    sq[4, 0, 3] = upper[3] + 0.5
    e = _with(e, q_grasp=q, q_squeeze=sq, q_pregrasp=q.copy(), traj_q_hand=np.zeros_like(e.traj_q_hand))
    with DatasetWriter(tmp_path, {**META, "hands": ["xhand_right"]}, fsync=False) as w:
        w.write_object(e)
    result = check_dataset(tmp_path)
    (problem,) = result.problems
    assert problem.startswith(
        "mug: q_squeeze of hand 'xhand_right' lies far outside its limits at 1 value(s)"
    )
    assert f"{hand.joint_names[3]} = {upper[3] + 0.5:.3g} rad" in problem
    assert not any("limits" in n for n in result.notes)


def test_a_lift_threshold_from_the_run_config_is_used(tmp_path: Path) -> None:
    e = make_entry("mug")  # admitted rollouts rise 15 cm
    meta = {**META, "config": {"arm": {"rollout": {"lift_threshold_m": 0.4}}}}
    with DatasetWriter(tmp_path, meta, fsync=False) as w:
        w.write_object(e)
    (problem,) = check_dataset(tmp_path).problems
    assert "expected more than 20.0 cm" in problem
    assert PHASES.index("lift") == 3
