"""Human grasp synthesis: per-type validity, determinism, pre-grasps, records, PriorData, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from synmandex.cli import main
from synmandex.errors import AssetNotFoundError, DatasetError, ShapeError, UnknownNameError
from synmandex.human.hand_model import HumanHand
from synmandex.human.synthesis import (
    CONTACT_NAMES,
    HumanGraspSet,
    SynthConfig,
    contact_rule,
    load_grasp_set,
    save_grasp_set,
    synthesize_grasps,
    table_frame,
    thumb_opposition,
    to_prior_data,
)
from synmandex.human.taxonomy import (
    DOF_GROUPS,
    GRASP_TYPES,
    MIN_OPPOSITION,
    TYPE_NAMES,
    choose_types,
    grasp_type,
)
from synmandex.objects import ConvexConfig, ObjectPrepConfig, PreparedObject, prepare


@pytest.fixture(scope="module")
def objects(tmp_path_factory: pytest.TempPathFactory) -> dict[str, PreparedObject]:
    cfg = ObjectPrepConfig(convex=ConvexConfig(method="hull"), n_surface_samples=2048, n_check_points=100)
    cache = tmp_path_factory.mktemp("human-synth-cache")
    return {
        n: prepare(n, cfg, cache_dir=cache) for n in ("mug", "bottle", "box", "apple", "teapot", "banana")
    }


def _skin_above_table(hand: HumanHand, g: HumanGraspSet, rows: list[int], obj: PreparedObject) -> None:
    """Every skin sample of the grasp and the pre-grasp lies above the table of the stable pose."""
    up, h0 = table_frame(obj)
    for T, q in ((g.T_object_wrist, g.pose), (g.T_object_wrist_pre, g.pose_pre)):
        fk = hand.forward(torch.as_tensor(q[rows]), torch.as_tensor(g.shape[rows]), torch.as_tensor(T[rows]))
        pts, _ = hand.skin_points(fk)
        assert float((pts @ up + h0).min()) >= -0.002  # the synthesiser's 2 mm tolerance


def _closed_by_contact(hand: HumanHand, g: HumanGraspSet, rows: list[int], obj: PreparedObject) -> None:
    """Each digit the type does not leave free touches the object or the table (capsule skin
    within 4 mm, + 1 mm for float rounding), has closed past its type's closed target, or (a
    finger stopped by the table) has its PIP and DIP at their limits: no digit stops short of
    contact in the air."""
    up, h0 = table_frame(obj)
    fk = hand.forward(
        torch.as_tensor(g.pose[rows]), torch.as_tensor(g.shape[rows]), torch.as_tensor(g.T_object_wrist[rows])
    )
    caps = hand.capsules(fk)
    t = torch.linspace(0, 1, 9)
    c = caps.a[:, :, None] + t[None, None, :, None] * (caps.b - caps.a)[:, :, None]  # (B, C, 9, 3)
    d_obj = obj.sdf.query(c.reshape(len(rows), -1, 3)).sdf.reshape(c.shape[:3])
    d = torch.minimum(d_obj, c @ up + h0).amin(-1) - caps.radius  # (B, C)
    from synmandex.human.taxonomy import FINGER_GROUPS

    for k, i in enumerate(rows):
        spec = GRASP_TYPES[g.grasp_type[i]]
        for digit, dofs in DOF_GROUPS.items():
            if digit in spec.free:
                continue
            touching = float(d[k, list(FINGER_GROUPS[digit])].min()) <= 0.005
            flex = [j for j in dofs if "flex" in hand.dof_names[j]]
            past = g.pose[i, flex].sum() >= spec.closed[flex].sum() - 1e-3
            # a finger stopped by the table may then curl its distal joints fully (away from it)
            distal = [j for j in flex if hand.dof_names[j].endswith(("pip_flex", "dip_flex"))]
            curled = bool(distal) and bool((g.pose[i, distal] >= hand.upper.numpy()[distal] - 1e-3).all())
            assert touching or past or curled, (g.grasp_type[i], digit)


def _check(g: HumanGraspSet, obj: PreparedObject) -> None:
    """Independent re-check: FK of the stored pose/shape/wrist gives the stored keypoints, the
    skin penetrates <= 2 mm and stays above the table, digits close by contact, every type's
    contact and thumb-opposition rule holds."""
    assert len(g) > 0
    c = list(CONTACT_NAMES)
    for side in ("right", "left"):
        rows = [i for i, s in enumerate(g.side) if s == side]
        if not rows:
            continue
        hand = HumanHand(side)  # type: ignore[arg-type]
        fk = hand.forward(
            torch.as_tensor(g.pose[rows]),
            torch.as_tensor(g.shape[rows]),
            torch.as_tensor(g.T_object_wrist[rows]),
        )
        assert torch.allclose(fk.keypoints, torch.as_tensor(g.keypoints[rows]), atol=1e-5)
        depth = hand.penetration(fk, lambda p: obj.sdf.query(p).sdf)
        assert float(depth.max()) <= 0.002 + 1e-6
        assert hand.in_limits(torch.as_tensor(g.pose[rows]), tol=1e-5).all()
        _skin_above_table(hand, g, rows, obj)
        _closed_by_contact(hand, g, rows, obj)
    for i, t in enumerate(g.grasp_type):
        k = g.contacts[i]
        spec = GRASP_TYPES[t]
        assert contact_rule(spec, k.tolist())
        assert int(k[1:5].sum()) >= spec.min_fingers
        assert all(k[c.index(a)] for a in spec.active)
        if spec.thumb_or_palm:  # wrap types: fingers plus thumb or palm
            assert k[c.index("thumb")] or k[c.index("palm")]
    rules = [GRASP_TYPES[t].opposition for t in g.grasp_type]
    pads = [i for i, r in enumerate(rules) if r == "pads"]
    if pads:  # the pad rule re-measured from the stored keypoints and contacts
        opp = thumb_opposition(
            obj,
            torch.as_tensor(g.keypoints[pads]),
            torch.as_tensor(g.contacts[pads]),
            [rules[i] for i in pads],
        )
        assert (opp >= MIN_OPPOSITION["pads"] - 1e-4).all()


@pytest.mark.parametrize(
    ("name", "types", "least"),
    [
        ("mug", ("large_diameter", "hook", "power_sphere"), 4),
        ("bottle", ("small_diameter", "tripod", "palmar_pinch"), 4),
        ("box", ("precision_disk", "power_sphere"), 2),
        ("apple", ("power_sphere",), 4),
        ("banana", ("tripod",), 1),  # lies on its side (stable pose), pinched from above
    ],
)
def test_types_are_valid(
    objects: dict[str, PreparedObject], name: str, types: tuple[str, ...], least: int
) -> None:
    g = synthesize_grasps(objects[name], 8, SynthConfig(types=types, oversample=4, seed=1))
    assert set(g.grasp_type) <= set(types)
    assert len(g) >= least  # yields measured in BENCHMARKS.md; these are floors
    _check(g, objects[name])


def test_wrap_fingers_curl_onto_the_object(objects: dict[str, PreparedObject]) -> None:
    """A wrap holds with curled fingers: at least three of the four touch, every touching
    finger is flexed by at least ``min_wrap_flex_deg`` (MCP + PIP + DIP), the rest closed past
    their target, and the thumb lies across the object from the palm (``across`` rule)."""
    cfg = SynthConfig(types=("power_sphere",), oversample=4, seed=1)
    g = synthesize_grasps(objects["apple"], 8, cfg)
    assert len(g) >= 4
    _check(g, objects["apple"])
    for i in range(len(g)):
        fingers = g.contacts[i, 1:5]
        assert fingers.sum() >= 3
        for j, f in enumerate(("index", "middle", "ring", "pinky")):
            flex = [g.dof_names.index(f"{f}_{x}_flex") for x in ("mcp", "pip", "dip")]
            if fingers[j]:
                assert np.degrees(g.pose[i, flex].sum()) >= cfg.min_wrap_flex_deg - 1e-3


def test_thumb_opposition_measure(objects: dict[str, PreparedObject]) -> None:
    """On the box: a thumb tip on the face opposite the index tip gives 1 (pads), on the same
    face -1; a thumb off the object gives -1; ``across`` uses the palm's approach normal."""
    box = objects["box"]
    lo, hi = (torch.tensor(np.array(b), dtype=torch.float32) for b in box.mesh.bounds)
    mid = (lo + hi) / 2
    kp = mid.repeat(3, 21, 1)  # (3, 21, 3)
    kp[0, 4, 0], kp[0, 8, 0] = lo[0] + 0.002, hi[0] - 0.002  # thumb and index on opposite x faces
    kp[1, 4, 0], kp[1, 8, 0] = hi[0] - 0.002, hi[0] - 0.002  # both on the +x face
    kp[1, 4, 1] += 0.01
    kp[2], kp[2, 4, 0] = kp[0], hi[0] + 0.2  # thumb far away (not in contact)
    contacts = torch.tensor([[1, 1, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0]], dtype=torch.bool)
    opp = thumb_opposition(box, kp, contacts, ["pads"] * 3)
    np.testing.assert_allclose(opp.numpy(), [1.0, -1.0, -1.0], atol=0.05)
    n_palm = torch.tensor([[1.0, 0.0, 0.0]]).repeat(3, 1)  # palm on the +x face
    across = thumb_opposition(box, kp, contacts, ["across"] * 3, n_palm)
    np.testing.assert_allclose(across.numpy(), [1.0, -1.0, -1.0], atol=0.05)


def test_pinch_thumbs_oppose(objects: dict[str, PreparedObject]) -> None:
    g = synthesize_grasps(objects["bottle"], 8, SynthConfig(types=("palmar_pinch",), oversample=4, seed=2))
    assert len(g) >= 4
    opp = thumb_opposition(
        objects["bottle"], torch.as_tensor(g.keypoints), torch.as_tensor(g.contacts), ["pads"] * len(g)
    )
    assert (opp >= MIN_OPPOSITION["pads"] - 1e-4).all()  # thumb pad at least 120 deg from the index's


def test_no_skin_below_the_table_in_the_stable_pose(objects: dict[str, PreparedObject]) -> None:
    """The banana rests on its side (stable pose 0 is not the frame's z up): the table of the
    stable pose is the one the grasps respect, and the arm comes from above it."""
    obj = objects["banana"]
    up, h0 = table_frame(obj)
    assert float(up[2]) < 0.99  # not the frame's z
    cfg = SynthConfig(types=("tripod", "small_diameter"), oversample=4, seed=0)
    g = synthesize_grasps(obj, 6, cfg)
    assert len(g) >= 1
    _skin_above_table(HumanHand("right"), g, list(range(len(g))), obj)
    for T in (g.T_object_wrist, g.T_object_wrist_pre):
        wrist = torch.as_tensor(T[:, :3, 3])
        elbow = wrist - cfg.forearm_m * torch.as_tensor(T[:, :3, 0])
        assert float((wrist @ up + h0).min()) >= cfg.wrist_clear_m - 1e-6
        assert float((elbow @ up + h0).min()) >= cfg.wrist_clear_m - 1e-6
    upright = table_frame(obj, "frame")
    np.testing.assert_allclose(upright[0].numpy(), [0.0, 0.0, 1.0])


def test_deterministic_and_seed_matters(objects: dict[str, PreparedObject]) -> None:
    cfg = SynthConfig(types=("hook", "power_sphere"), seed=3)
    a = synthesize_grasps(objects["mug"], 5, cfg)
    b = synthesize_grasps(objects["mug"], 5, cfg)
    c = synthesize_grasps(objects["mug"], 5, SynthConfig(types=cfg.types, seed=4))
    assert np.array_equal(a.T_object_wrist, b.T_object_wrist)
    assert np.array_equal(a.pose, b.pose)
    assert a.grasp_type == b.grasp_type
    assert not np.array_equal(a.T_object_wrist[:1], c.T_object_wrist[:1])


@pytest.mark.slow
def test_default_mix_with_bimanual(objects: dict[str, PreparedObject]) -> None:
    g = synthesize_grasps(objects["teapot"], 12, SynthConfig(seed=0, bimanual_fraction=0.5, oversample=10))
    _check(g, objects["teapot"])
    from synmandex.human.candidates import bimanual_specs

    spec = bimanual_specs(objects["teapot"])
    assert spec is not None
    assert spec[0] == "hold_and_stabilise"  # the teapot (handle + lid) allows it
    bim = [i for i, p in enumerate(g.pattern) if p != "single"]  # few pairs survive (BENCHMARKS.md)
    for i in bim:
        j = int(g.pair[i])
        assert g.pair[j] == i
        assert {g.side[i], g.side[j]} == {"right", "left"}
        assert {g.role[i], g.role[j]} == {"hold", "stabilise"}
    assert all(g.role[i] == "none" and g.pair[i] == -1 for i, p in enumerate(g.pattern) if p == "single")


def test_pregrasp_backed_off_and_more_open(objects: dict[str, PreparedObject]) -> None:
    cfg = SynthConfig(types=("hook", "power_sphere"), seed=2)
    g = synthesize_grasps(objects["mug"], 6, cfg)
    R = g.T_object_wrist[:, :3, :3]
    np.testing.assert_allclose(g.T_object_wrist_pre[:, :3, :3], R, atol=1e-6)
    back = g.T_object_wrist_pre[:, :3, 3] - g.T_object_wrist[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), cfg.backoff_m, atol=1e-5)
    # backed off against the palm normal (the approach), away from the object
    np.testing.assert_allclose(np.einsum("bi,bi->b", back, R[:, :, 2]), -cfg.backoff_m, atol=1e-5)
    sdf = objects["mug"].sdf
    d_grasp = sdf.query(torch.as_tensor(g.keypoints)).sdf.min(1).values
    d_pre = sdf.query(torch.as_tensor(g.keypoints_pre)).sdf.min(1).values
    assert (d_pre > d_grasp + 0.01).all()  # every keypoint clear of the object by more
    flex = [
        i
        for i, n in enumerate(g.dof_names)
        if n.endswith(("mcp_flex", "pip_flex", "dip_flex")) and "thumb" not in n
    ]
    assert (g.pose_pre[:, flex].sum(1) < g.pose[:, flex].sum(1)).all()


def test_round_trip_and_prior_data(objects: dict[str, PreparedObject], tmp_path: Path) -> None:
    g = synthesize_grasps(objects["mug"], 4, SynthConfig(types=("hook", "small_diameter"), seed=5))
    npz, js = save_grasp_set(g, tmp_path / "mug")
    back = load_grasp_set(npz)
    for f in (
        "T_object_wrist",
        "pose",
        "shape",
        "keypoints",
        "pose_pre",
        "keypoints_pre",
        "pair",
        "contacts",
    ):
        assert np.array_equal(getattr(g, f), getattr(back, f)), f
    assert back.grasp_type == g.grasp_type
    assert back.side == g.side
    assert back.role == g.role
    assert json.loads(js.read_text())["type_counts"] == g.type_counts()
    data = to_prior_data([g], [objects["mug"]], n_points=128)
    D = 3 + 6 + len(g.dof_names) + len(g.shape_names)
    assert data.features.shape == (len(g), D)
    assert len(data.feature_names) == D
    assert data.object_points.shape == (1, 128, 3)
    assert (data.object_index == 0).all()
    np.testing.assert_allclose(data.features[:, :3], g.T_object_wrist_pre[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(data.features[:, 9 : 9 + len(g.dof_names)], g.pose_pre, atol=1e-6)


def test_typed_errors(objects: dict[str, PreparedObject], tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError, match="large_diameter"):
        SynthConfig(types=("big_wrap",))
    with pytest.raises(UnknownNameError, match="tripod"):
        grasp_type("pinch")
    with pytest.raises(ShapeError):
        synthesize_grasps(objects["mug"], 0)
    with pytest.raises(DatasetError):
        load_grasp_set(tmp_path / "missing")
    with pytest.raises(ShapeError):
        to_prior_data([], [objects["mug"]])
    with pytest.raises(AssetNotFoundError):
        prepare(str(tmp_path / "nope.obj"))


def test_cli_bad_manifest_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["human", "synthesize", "--manifest", str(tmp_path / "nope.json"), "--out", str(tmp_path)]) == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("error: manifest not found")
    assert "Traceback" not in err
    manifest = tmp_path / "m.json"
    assert main(["objects", "manifest", "--demo", "--out", str(manifest)]) == 0
    capsys.readouterr()
    assert (
        main(["human", "synthesize", "--manifest", str(manifest), "--types", "x", "--out", str(tmp_path)])
        == 2
    )
    err = capsys.readouterr().err
    assert "unknown grasp type 'x'" in err
    assert "large_diameter" in err


def test_choose_types_rules() -> None:
    assert choose_types("handle", (0.01, 0.006, 0.03)) == ("hook", "small_diameter")
    assert "lateral_pinch" in choose_types("grip", (0.075, 0.035, 0.004))  # flat: a phone
    assert choose_types("grip", (0.01, 0.01, 0.1))[0] == "small_diameter"  # thin and long
    assert choose_types("grip", (0.04, 0.04, 0.12))[0] == "large_diameter"
    assert choose_types("lens", (0.02, 0.02, 0.02)) == ()  # left free
    assert len(TYPE_NAMES) >= 8


@pytest.mark.slow
def test_cli_same_result_for_any_worker_count(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manifest = tmp_path / "m.json"
    assert main(["objects", "manifest", "--demo", "--out", str(manifest)]) == 0
    data = json.loads(manifest.read_text())
    data["objects"] = [o for o in data["objects"] if o["name"] in ("mug", "box")]
    manifest.write_text(json.dumps(data))
    for w in (1, 2):
        args = ["human", "synthesize", "--manifest", str(manifest), "--per-object", "3", "--json"]
        assert main([*args, "--workers", str(w), "--out", str(tmp_path / f"w{w}")]) == 0
    capsys.readouterr()
    for w in (1, 2):
        summary = json.loads((tmp_path / f"w{w}" / "summary.json").read_text())
        assert summary["n_objects"] == 2
    sizes = []
    for stem in ("mug", "box"):
        a, b = load_grasp_set(tmp_path / "w1" / stem), load_grasp_set(tmp_path / "w2" / stem)
        sizes.append(len(a))
        assert np.array_equal(a.T_object_wrist, b.T_object_wrist)
        assert np.array_equal(a.pose, b.pose)
        assert a.grasp_type == b.grasp_type
    assert sum(sizes) > 0
