"""The generation job: object lists, config, placement headings, the funnel of one object,
resume after SIGKILL, process pool and Ray giving the same dataset."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from synmandex.dataset import open_dataset, validate_dataset
from synmandex.dataset.schema import (
    FAILURE_STAGE,
    FUNNEL_STAGES,
    ObjectEntry,
    funnel_counts,
    yaw_about_object,
)
from synmandex.environment import probe_render_backend
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError
from synmandex.pipeline.config import GenerateConfig, object_seed
from synmandex.pipeline.funnel import entry_name, generate_object
from synmandex.pipeline.run import generate, resolve_objects


def tiny(prior: str = "random", mode: str = "right", seeds: int = 6, iterations: int = 12) -> GenerateConfig:
    cfg = GenerateConfig(mode=mode, prior=prior, seeds=seeds)  # type: ignore[arg-type]
    g = cfg.grasp
    return dataclasses.replace(
        cfg, grasp=dataclasses.replace(g, optimizer=dataclasses.replace(g.optimizer, iterations=iterations))
    )


def test_entry_names() -> None:
    assert entry_name("mug") == "mug"
    assert entry_name("mug/7") == "mug-7"
    assert entry_name("/data/my teapot.obj") == "my-teapot"


def test_resolve_objects(tmp_path: Path) -> None:
    m = tmp_path / "set.json"
    m.write_text(json.dumps({"objects": ["mug", "box/3"]}))
    assert resolve_objects(["apple,bowl", str(m)]) == ["apple", "bowl", "mug", "box/3"]
    m.write_text(json.dumps(["teapot"]))
    assert resolve_objects([str(m)]) == ["teapot"]
    with pytest.raises(ConfigError, match="share the entry name"):
        resolve_objects(["mug/7", "mug-7"])
    with pytest.raises(ConfigError, match="no objects"):
        resolve_objects([" , "])
    with pytest.raises(AssetNotFoundError):
        resolve_objects([str(tmp_path / "missing.json")])
    m.write_text(json.dumps({"objects": [1, 2]}))
    with pytest.raises(DatasetError, match="list of object names"):
        resolve_objects([str(m)])


def test_config_validates_and_round_trips() -> None:
    cfg = tiny()
    assert GenerateConfig.from_yaml(cfg.to_yaml()) == cfg
    assert cfg.hand_names == ("xhand_right",)
    assert GenerateConfig().hand_names == ("xhand_right", "xhand_left")
    assert cfg.arm_config.layout.name == "right"
    # the approach: preshaped and object-checked in both modes, or held
    for mode_cfg in (cfg, GenerateConfig()):
        ro = mode_cfg.arm_config.rollout
        assert ro.approach_preshape
        assert ro.approach_object_clearance_m == 0.0
        assert ro.arm_clearance_m == 0.0  # the arms keep off the other arm and hand (two arms)
    held = dataclasses.replace(cfg, arm_approach="held").arm_config.rollout
    assert not held.approach_preshape
    assert held.approach_object_clearance_m is None
    given = dataclasses.replace(cfg, arm=cfg.arm_config, arm_approach="held")
    assert given.arm_config.rollout.approach_preshape  # a given arm is used as it is
    bads = (
        {"mode": "both"}, {"prior": "mano"}, {"seeds": 0}, {"placement_yaws": 0}, {"heading_retries": -1},
        {"arm_approach": "open"},
    )  # fmt: skip
    for bad in bads:
        with pytest.raises(ConfigError):
            dataclasses.replace(cfg, **bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="layout"):
        dataclasses.replace(GenerateConfig(), arm=tiny().arm_config)
    assert cfg.config_hash() != dataclasses.replace(cfg, seed=1).config_hash()
    # An object's seed depends on the run seed and its name only.
    assert object_seed(0, "mug") == object_seed(0, "mug") != object_seed(1, "mug") != object_seed(0, "box")


def test_yaw_about_object_keeps_the_resting_pose() -> None:
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=1).as_matrix()
    T[:3, 3] = [0.55, 0.0, 0.75]
    yaw = rng.uniform(0, 2 * np.pi, 5)
    out = yaw_about_object(T, yaw)
    assert np.allclose(out[:, :3, 3], T[:3, 3])  # same place
    # The object's height above the table of every body point is unchanged (a turn about z).
    p = rng.normal(size=(7, 3))
    z0 = (T[:3, :3] @ p.T)[2]
    for k in range(5):
        assert np.allclose((out[k, :3, :3] @ p.T)[2], z0)
        ang = np.arctan2(out[k, 1, 0], out[k, 0, 0]) - np.arctan2(T[1, 0], T[0, 0])
        assert np.isclose(np.cos(ang), np.cos(yaw[k]))


def _check_labels(e: ObjectEntry) -> None:
    e.check()
    f = funnel_counts(e.first_failed)
    counts = [f[k] for k in FUNNEL_STAGES]
    assert counts == sorted(counts, reverse=True)
    assert f["proposals"] == e.n
    pen, g1, links = e.metrics["pen_mm"], e.metrics["g1"], e.metrics["n_contact_links"]
    for i, lab in enumerate(e.first_failed):
        assert (lab == "") == (e.reason[i] == "")
        if lab == "penetration":
            assert pen[i] > 1.0
        elif lab in FAILURE_STAGE and FUNNEL_STAGES.index(FAILURE_STAGE[lab]) > FUNNEL_STAGES.index(
            "grounded"
        ):
            assert pen[i] <= 1.0
            assert links[i] >= 3
            assert g1[i] > 0
        if lab == "fc":
            assert g1[i] <= 0
    # Every simulated rollout belongs to a candidate that reached the arms.
    for k, i in enumerate(e.traj_candidate):
        assert e.first_failed[i] in ("", "slip_or_object_loss", "arm_collision", "approach_collision")
        tr = e.trajectory(k)
        assert tr["t"].shape[0] == tr["q_arm"].shape[0] > 0
    for i in np.flatnonzero(e.admitted):
        assert i in e.traj_candidate


@pytest.mark.slow
def test_generate_object_human_prior_bimanual() -> None:
    e = generate_object("box", tiny(prior="human", mode="bimanual", seeds=4, iterations=10))
    assert e.hands == ("xhand_right", "xhand_left")
    assert e.provenance["prior"] == "human"
    assert np.isfinite(e.metrics["retarget_fingertip_err_mm"]).any()
    _check_labels(e)


def _entries(run: Path) -> dict[str, ObjectEntry]:
    ds = open_dataset(run)
    return {n: ds.entry(n) for n in ds.objects}


def _same(a: ObjectEntry, b: ObjectEntry) -> None:
    for f in dataclasses.fields(ObjectEntry):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "provenance":
            assert {k: v for k, v in x.items() if k != "seconds"} == {
                k: v for k, v in y.items() if k != "seconds"
            }
        elif f.name == "metrics":
            assert x.keys() == y.keys()
            for k in x:
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


@pytest.mark.slow
def test_sigkill_then_resume_equals_an_uninterrupted_pooled_run(tmp_path: Path) -> None:
    cfg = tiny()
    objects = ["box", "apple"]
    # Uninterrupted, two objects in a process pool of two.
    full = tmp_path / "full"
    s = generate(objects, cfg, full, workers=2, html=False)
    assert s.generated
    assert not s.skipped
    assert not validate_dataset(full)
    report = json.loads((full / "report.json").read_text())
    assert report["funnel"] == s.funnel
    assert report["funnel"]["proposals"] == 2 * cfg.seeds
    for e in _entries(full).values():
        _check_labels(e)
    # The same job from the CLI in one process, killed once the first object is committed.
    run = tmp_path / "killed"
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text(cfg.to_yaml())
    cmd = [
        sys.executable, "-m", "synmandex", "generate", "--objects", ",".join(objects),
        "--config", str(cfg_file), "--mode", cfg.mode, "--prior", cfg.prior, "--seeds", str(cfg.seeds),
        "--iterations", "12",
        "--workers", "1", "--no-html", "--out", str(run),
    ]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    log = (tmp_path / "killed.log").open("w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    objs = run / "dataset.zarr" / "objects"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        if objs.is_dir() and any(p.is_dir() and not p.name.startswith(".") for p in objs.iterdir()):
            break
        time.sleep(0.2)
    assert proc.poll() is None, (tmp_path / "killed.log").read_text()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    log.close()
    first = {p.name for p in objs.iterdir() if p.is_dir() and not p.name.startswith(".")}
    assert len(first) == 1
    with pytest.raises(ConfigError, match="--resume"):
        generate(objects, cfg, run, workers=1, html=False)
    s2 = generate(objects, cfg, run, resume=True, workers=1, html=False)
    assert set(s2.skipped) == first
    assert len(s2.generated) == 1
    a, b = _entries(full), _entries(run)
    assert a.keys() == b.keys() == set(objects)
    for n in objects:
        _same(a[n], b[n])
    assert json.loads((run / "report.json").read_text())["funnel"] == report["funnel"]
    # Resuming with other settings is refused.
    with pytest.raises(DatasetError):
        generate(objects, dataclasses.replace(cfg, seed=5), run, resume=True, workers=1, html=False)


@pytest.mark.slow
def test_ray_local_gives_the_same_dataset(tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the ray extra is not installed")
    cfg = tiny(seeds=4, iterations=8)
    a = generate(["box"], cfg, tmp_path / "pool", workers=1, html=False)
    b = generate(["box"], cfg, tmp_path / "ray", ray_address="local", html=False)
    assert a.funnel == b.funnel
    _same(_entries(tmp_path / "pool")["box"], _entries(tmp_path / "ray")["box"])


def test_cli_report_renders_without_mujoco_gl_set(tmp_path: Path) -> None:
    """``synmandex generate`` outside ``make`` (no MUJOCO_GL in the environment) still renders
    the report's admitted grasps offscreen."""
    if probe_render_backend("egl") is not None:
        pytest.skip("MUJOCO_GL=egl does not render on this machine")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    argv = ["generate", "--objects", "box", "--mode", "right", "--prior", "random", "--seeds", "4",
            "--out", str(tmp_path / "run"), "--json"]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "synmandex.cli", *argv], capture_output=True, text=True, env=env, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "renders of" not in proc.stderr, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert summary["funnel"]["lift_admitted"] >= 1  # there is an admitted grasp to render
    assert "data:image/png;base64," in Path(summary["report_html"]).read_text()


@pytest.mark.slow
def test_report_json_has_the_rates_and_the_cost_of_the_job(tmp_path: Path) -> None:
    s = generate(["box"], tiny(seeds=4, iterations=8), tmp_path, workers=1, html=False)
    rep = json.loads((tmp_path / "report.json").read_text())
    entry = open_dataset(tmp_path).entry("box")
    adm = rep["admission"]
    assert {k: adm["counts"][k] for k in FUNNEL_STAGES} == s.funnel
    optimised = entry.first_failed != "retarget"
    assert np.isfinite(entry.metrics["g1"][optimised]).all()  # g1 is measured for every optimised one
    assert adm["counts"]["fc"] == int(np.sum(entry.metrics["g1"][optimised] > 0))
    cost = rep["cost"]
    assert (cost["mode"], cost["prior"], cost["admitted"]) == ("right", "random", s.funnel["lift_admitted"])
    assert cost["object_seconds"] == entry.provenance["seconds"]["total"]
    assert cost["run_seconds"] == pytest.approx(s.seconds, abs=1e-3)
    assert 0 < cost["cpu_seconds"] < 4 * s.seconds  # this process, one torch thread, plus workers


def _tree(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes() for p in sorted(root.rglob("*"))}


def test_resume_without_root_zarr_json_touches_nothing(tmp_path: Path) -> None:
    """Issue 22, item 2a: --resume on a run whose dataset.zarr/zarr.json is missing is refused
    (it used to open the store with mode "w", deleting every committed object)."""
    box = tmp_path / "dataset.zarr" / "objects" / "box"
    box.mkdir(parents=True)
    (box / "zarr.json").write_text('{"zarr_format": 3, "node_type": "group", "attributes": {}}')
    before = _tree(tmp_path)
    with pytest.raises(
        DatasetError, match=r"no root zarr\.json but holds 1 object folder.*cannot be resumed"
    ):
        generate(["box"], tiny(seeds=2, iterations=2), tmp_path, resume=True, workers=1, html=False)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("name", ["report.json", "report.html"])
def test_foreign_reports_in_out_are_refused_before_any_work(tmp_path: Path, name: str) -> None:
    """Issue 22, item 2c: a user's report.json / report.html in --out is not overwritten."""
    (tmp_path / name).write_text("my own notes")
    before = _tree(tmp_path)
    with pytest.raises(DatasetError, match=f"{name} exists and .*refusing to overwrite"):
        generate(["box"], tiny(seeds=2, iterations=2), tmp_path, workers=1, html=True)
    assert _tree(tmp_path) == before  # no dataset.zarr, no lock: refused before anything


def test_resume_refuses_a_damaged_committed_object(tmp_path: Path) -> None:
    """Issue 22, item 3: --resume checks the committed objects' seals before building on them
    (a deleted chunk used to read back as the fill value and stay in the run)."""
    from dataset.synthetic import make_entry  # tests/dataset (pytest puts tests/ on sys.path)
    from synmandex.dataset import DatasetWriter
    from synmandex.errors import DatasetCorruptError
    from synmandex.pipeline.run import run_meta

    cfg = tiny(seeds=2, iterations=2)
    with DatasetWriter(tmp_path, run_meta(cfg), fsync=False) as w:
        w.write_object(make_entry("box", hands=cfg.hand_names))
    (tmp_path / "dataset.zarr" / "objects" / "box" / "q_grasp" / "c" / "0" / "0" / "0").unlink()
    before = _tree(tmp_path)
    with pytest.raises(DatasetCorruptError, match=r"box: array 'q_grasp' chunk c/0/0/0 is missing"):
        generate(["box", "mug"], cfg, tmp_path, resume=True, workers=1, html=False)
    assert _tree(tmp_path) == before  # refused before any object was made


def test_resume_does_not_check_the_sources_of_committed_objects(tmp_path: Path) -> None:
    """A mesh moved after its object was committed used to block ``--resume`` (check_sources
    looked at every source, though committed objects are not recomputed)."""
    from dataset.synthetic import make_entry
    from synmandex.dataset import DatasetWriter
    from synmandex.pipeline.run import run_meta

    cfg = tiny(seeds=2, iterations=2)
    moved = tmp_path / "meshes" / "teapot.obj"  # never written: it was moved away
    run = tmp_path / "run"
    with DatasetWriter(run, run_meta(cfg), fsync=False) as w:
        w.write_object(make_entry("teapot", hands=cfg.hand_names, source=str(moved)))
    s = generate([str(moved)], cfg, run, resume=True, workers=1, html=False)
    assert (s.skipped, s.generated, s.failed) == (("teapot",), (), ())
    assert json.loads((run / "report.json").read_text())["per_object"]["teapot"]["funnel"]["proposals"] == 5
    # a source still to be made is checked as before, and nothing starts
    with pytest.raises(ConfigError, match=r"(?s)1 of 1 objects cannot be run.*kettle\.obj"):
        generate([str(moved), str(tmp_path / "kettle.obj")], cfg, run, resume=True, workers=1, html=False)


# ------------------------------------------------- issue 22, items 6 and 8: up front, isolated


def test_unknown_names_and_unusable_files_are_refused_before_any_work(tmp_path: Path) -> None:
    """Item 8: ``box,spaceship`` used to be found out only after box was computed."""
    (tmp_path / "a_folder.obj").mkdir()
    (tmp_path / "empty.stl").write_bytes(b"")
    out = tmp_path / "run"
    sources = ["box", "spaceship", str(tmp_path / "missing.obj"), str(tmp_path / "a_folder.obj")]
    with pytest.raises(ConfigError) as exc:
        generate([*sources, str(tmp_path / "empty.stl")], tiny(seeds=2, iterations=2), out, workers=1)
    lines = str(exc.value).splitlines()
    assert lines[0] == "4 of 5 objects cannot be run (nothing was started)"
    assert "unknown object class 'spaceship'; known: " in lines[1]
    assert lines[2].strip() == f"mesh file not found: {tmp_path / 'missing.obj'}"
    assert "a_folder.obj is a directory, not a mesh file" in lines[3]
    assert lines[4].strip() == f"mesh file is empty: {tmp_path / 'empty.stl'}"
    assert not out.exists()


@pytest.mark.parametrize("seeds", ["100000000", "99999999999999999999"])
def test_too_many_seeds_are_refused_up_front(
    tmp_path: Path, seeds: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 6: 1e8 seeds died in the allocator after 32 s; 1e20 raised an overflow traceback
    and left an empty store."""
    from synmandex.cli import main

    rc = main(["generate", "--objects", "box", "--seeds", seeds, "--no-html", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith(f"error: seeds={seeds} candidates per object is more than the limit of 100000")
    assert not (tmp_path / "run").exists()


def test_an_object_that_cannot_be_prepared_is_recorded_and_the_others_go_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 8: ``--objects BAD.obj,box`` used to stop at BAD's error (which did not name it)
    and never made box."""
    from synmandex.cli import main

    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n")  # a flat sheet
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text(tiny(seeds=2, iterations=2).to_yaml())
    run = tmp_path / "run"
    argv = ["generate", "--objects", f"{bad},box", "--config", str(cfg_file), "--mode", "right",
            "--prior", "random", "--seeds", "2", "--workers", "1", "--no-html",
            "--out", str(run)]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"failed: bad ({bad}) at prepare: MeshError: {bad}: mesh is flat" in err
    assert "Traceback" not in err
    assert list(open_dataset(run).objects) == ["box"]
    report = json.loads((run / "report.json").read_text())
    assert report["failed"]["bad"]["source"] == str(bad)
    assert report["failed"]["bad"]["reason"].startswith(f"{bad}: mesh is flat")
    assert set(report["per_object"]) == {"box"}
    assert not validate_dataset(run)
    assert main(["dataset", "info", str(run), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["failed"] == report["failed"]
    assert main(["dataset", "info", str(run)]) == 0
    assert "bad                      failed at prepare: MeshError:" in capsys.readouterr().out
