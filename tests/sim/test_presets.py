"""The validation presets: ``synmandex`` (the defaults) and ``dexgraspbench`` (DexGraspBench's
force-closure test), and the protocol variants the latter needs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import mujoco
import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from synmandex.cli import build_app, main
from synmandex.errors import ConfigError, UnknownNameError
from synmandex.hands import HandModel
from synmandex.objects import ConvexPart
from synmandex.sim import (
    PRESETS,
    GraspRecord,
    HandGrasp,
    Scene,
    SimConfig,
    SimObject,
    SixDirConfig,
    scene_xml,
)
from synmandex.sim.six_dir import DIRECTIONS, run_six_dir

from .test_io import write_run

DGB = SimConfig.preset("dexgraspbench")


@pytest.fixture(scope="module")
def dgb_scene(hand: HandModel, cylinder: SimObject) -> Scene:
    return Scene(scene_xml(cylinder, [hand], DGB, table=False, gravity=False), [hand])


def test_dexgraspbench_values() -> None:
    """The numbers of DexGraspBench's main branch (docs/sim.md, "Presets", gives each source)."""
    s, c = DGB.solver, DGB.six_dir
    assert s.friction[:2] == (0.6, 0.02)  # config/task/eval.yaml miu_coef
    assert (s.timestep, s.integrator, s.cone, s.impratio, s.condim) == (
        0.004,
        "implicitfast",
        "elliptic",
        10,
        4,
    )
    assert (s.iterations, s.noslip_iterations) == (100, 2)
    assert DGB.hand_solimp == (0.5, 0.99, 0.0001)
    # pre-grasp -> grasp -> squeeze: 10 targets each held 10 steps
    assert round(c.close_s / s.timestep) == round(c.squeeze_s / s.timestep) == 100
    assert c.check_every == 10
    # per direction 10 x 50 steps (2 s) of 10 m/s^2 x obj_mass, checked every 50 steps
    assert round(c.disturb_s / s.timestep) == 500
    assert c.disturb_check_every == 50
    assert (c.accel_m_s2, c.force_mass, DGB.object_mass_kg) == (10.0, "nominal", 0.1)
    assert (c.max_displacement_m, c.max_rotation_deg) == (0.05, 15.0)  # trans_thre, angle_thre
    assert (c.reference, c.check_closing, c.settle_speed_m_s) == ("initial", False, 0.0)
    assert DGB.object_inertia == "convex_parts"
    assert DGB.max_pregrasp_penetration_m == DGB.max_pregrasp_self_penetration_m == 0.01  # max_pene


def test_synmandex_preset_is_the_default() -> None:
    assert SimConfig.preset("synmandex") == SimConfig()
    assert set(PRESETS) == {"synmandex", "dexgraspbench"}
    assert SimConfig.from_yaml(DGB.to_yaml()) == DGB


def test_bad_preset_and_variant_names() -> None:
    with pytest.raises(UnknownNameError, match="unknown sim preset 'dgb'; known: dexgraspbench, synmandex"):
        SimConfig.preset("dgb")
    with pytest.raises(ConfigError, match="reference"):
        SixDirConfig(reference="final")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="force_mass"):
        SixDirConfig(force_mass="heavy")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="disturb_check_every"):
        SixDirConfig(disturb_check_every=0)
    with pytest.raises(ConfigError, match="object_inertia"):
        SimConfig(object_inertia="mesh")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="hand_solimp"):
        SimConfig(hand_solimp=(0.99, 0.5, 0.001))
    with pytest.raises(ConfigError, match="max_pregrasp_self_penetration_m"):
        SimConfig(max_pregrasp_self_penetration_m=-0.01)


def test_power_grasp_passes_open_hand_fails(
    dgb_scene: Scene, power_grasp: GraspRecord, open_hand: GraspRecord, fingertip_touch: GraspRecord
) -> None:
    v = run_six_dir(dgb_scene, power_grasp, DGB)
    assert v.passed, v
    names = [p.name for p in v.phases]
    assert names == ["pregrasp", "pregrasp_self", "grasp", "squeeze", *[d for d, _ in DIRECTIONS]]
    assert v.displacement_m < 0.05
    assert v.rotation_deg < 15.0
    for bad in (open_hand, fingertip_touch):
        w = run_six_dir(dgb_scene, bad, DGB)
        assert not w.passed
        assert w.failed_phase in [d for d, _ in DIRECTIONS]  # nothing is checked while closing
        assert w.phases[-1].displacement_m >= 0.05 or w.phases[-1].rotation_deg >= 15.0


def _carried(record: GraspRecord, dx_m: float) -> GraspRecord:
    """The record with its squeeze wrist pose moved ``dx_m`` along world x: the closed hand
    carries the object that far from its initial pose while squeezing."""
    h = record.hands[0]
    T = h.T_world_wrist_squeeze.copy()
    T[0, 3] += dx_m
    return dataclasses.replace(record, hands=(dataclasses.replace(h, T_world_wrist_squeeze=T),))


def test_reference_pose_initial_vs_squeezed(six_scene: Scene, power_grasp: GraspRecord) -> None:
    """The hand carries the object 6 cm while squeezing, then holds it still under every load:
    measured from the squeezed pose it passes; from the initial pose (DexGraspBench) it fails at
    the first direction; the synmandex default fails already while squeezing."""
    carried = _carried(power_grasp, 0.06)
    base = SimConfig()

    def variant(**kw: Any) -> SimConfig:
        return dataclasses.replace(base, six_dir=dataclasses.replace(base.six_dir, **kw))

    squeezed = run_six_dir(six_scene, carried, variant(check_closing=False, reference="squeezed"))
    initial = run_six_dir(six_scene, carried, variant(check_closing=False, reference="initial"))
    default = run_six_dir(six_scene, carried, base)
    assert squeezed.passed, squeezed
    assert max(p.displacement_m for p in squeezed.phases[3:]) < 0.02  # held under the loads
    squeeze = squeezed.phases[2]
    assert squeeze.name == "squeeze"
    assert squeeze.passed
    assert squeeze.displacement_m >= 0.05  # checked only from the squeezed pose on
    assert not initial.passed
    assert initial.failed_phase == DIRECTIONS[0][0]
    assert initial.phases[-1].displacement_m >= 0.05
    assert not default.passed
    assert default.failed_phase == "squeeze"
    # the same carry by 3 cm stays inside 5 cm from either reference
    short = _carried(power_grasp, 0.03)
    assert run_six_dir(six_scene, short, variant(check_closing=False, reference="initial")).passed


def test_object_mass_from_convex_parts(hand: HandModel, cylinder: SimObject) -> None:
    """Two overlapping copies of the part weigh twice the configured 0.1 kg (density = mass /
    prepared volume, MuJoCo's mass from the parts); the force still uses the nominal 0.1 kg."""
    part = cylinder.parts[0]
    shifted = ConvexPart(np.asarray(part.vertices) + np.array([0.0, 0.0, 0.01]), np.asarray(part.faces))
    doubled = SimObject("cyl2", (part, shifted), cylinder.mass)
    scene = Scene(scene_xml(doubled, [hand], DGB, table=False, gravity=False), [hand])
    v_part = trimesh.Trimesh(part.vertices, part.faces).volume
    assert np.isclose(scene.object_mass, 0.1 * 2 * v_part / cylinder.mass.volume_m3, rtol=1e-6)
    assert scene.object_nominal_mass == 0.1
    com = scene.model.body_ipos[scene.object_body]
    assert np.allclose(com, [0.0, 0.0, 0.005], atol=1e-6)  # between the copies, from the parts
    # nothing touches the object: the first check (50 steps of 4 ms) sees it pushed by the
    # nominal 10 m/s^2 x 0.1 kg = 1 N acting on the simulated 0.2 kg (semi-implicit Euler)
    v = run_six_dir(scene, _far_away(hand), DGB)
    assert v.failed_phase == DIRECTIONS[0][0]
    a, dt, n = 1.0 / scene.object_mass, DGB.solver.timestep, 50
    assert np.isclose(v.phases[-1].displacement_m, a * dt**2 * n * (n + 1) / 2, rtol=1e-3)
    # the default scene gives the body exactly the configured mass
    default = mujoco.MjModel.from_xml_string(
        scene_xml(doubled, [hand], SimConfig(), table=False, gravity=False)
    )
    assert np.isclose(default.body("object").mass[0], 0.1)


def _far_away(hand: HandModel, q: np.ndarray | None = None) -> GraspRecord:
    """The hand 0.5 m from the object along +x, at ``q`` (default: open) throughout."""
    far = np.eye(4)
    far[0, 3] = 0.5
    qq = hand.q_open.numpy().astype(np.float64) if q is None else q
    return GraspRecord("cyl", np.eye(4), (HandGrasp(hand.name, far, far, far, qq, qq, qq),))


def test_pregrasp_self_penetration(hand: HandModel, dgb_scene: Scene, six_scene: Scene) -> None:
    """A pre-grasp with every joint at its upper limit folds the fingers into each other (about
    2.7 cm), far from the object: DexGraspBench rejects it before anything moves."""
    record = _far_away(hand, hand.upper.numpy().astype(np.float64))
    v = run_six_dir(dgb_scene, record, DGB)
    assert v.failed_phase == "pregrasp_self"
    assert v.phases[-1].displacement_m > 0.01
    assert v.displacement_m == 0.0  # nothing moved
    w = run_six_dir(six_scene, record, SimConfig())  # no self check: the free object is pushed away
    assert "pregrasp_self" not in [p.name for p in w.phases]
    assert w.failed_phase == DIRECTIONS[0][0]


def test_cli_validate_preset(tmp_path: Path, hand: HandModel, open_hand: GraspRecord) -> None:
    T = np.stack([open_hand.hands[0].T_world_wrist_grasp])
    q = np.stack([open_hand.hands[0].q_grasp])
    write_run(tmp_path / "runs" / "a", hand, T, q, np.array([True]), obj="cylinder")
    args = ["sim", "validate", str(tmp_path / "runs"), "--json", "--workers", "1"]
    res = CliRunner().invoke(build_app(), [*args, "--preset", "dexgraspbench"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert (out["preset"], out["n"], out["pass_rate"]) == ("dexgraspbench", 1, 0.0)
    assert main([*args, "--preset", "bench"]) == 2


def test_cli_generate_sim_preset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``generate --sim-preset`` puts the preset into the GenerateConfig (and its hash)."""
    import synmandex.pipeline.run as run_module
    from synmandex.pipeline.config import GenerateConfig

    seen: list[GenerateConfig] = []

    def fake_generate(objects: list[str], cfg: GenerateConfig, out: Path, **kw: Any) -> SimpleNamespace:
        seen.append(cfg)
        return SimpleNamespace(line=lambda: "ok", failed=())

    monkeypatch.setattr(run_module, "generate", fake_generate)
    args = ["generate", "--objects", "box", "--mode", "right", "--out", str(tmp_path / "run"), "--no-html"]
    for extra in ([], ["--sim-preset", "dexgraspbench"], ["--sim-preset", "synmandex"]):
        res = CliRunner().invoke(build_app(), [*args, *extra])
        assert res.exit_code == 0, res.output
    plain, dgb, ours = seen
    derive = GenerateConfig().sim.derive  # the preset sets the protocol; the run keeps its derivation
    assert plain.sim == ours.sim == dataclasses.replace(SimConfig(), derive=derive)
    assert dgb.sim == dataclasses.replace(DGB, derive=derive)
    assert dgb.config_hash() != plain.config_hash() == ours.config_hash()
    assert main([*args, "--sim-preset", "fast"]) == 2
