"""The dataset viewer: candidate rows and filters, bad input, and the page in a real headless
browser (Debian's chromium driven by selenium)."""

from __future__ import annotations

import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from synmandex.dataset import FAILURE_LABELS, FUNNEL_STAGES, funnel_counts, open_dataset
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError, ServerError
from synmandex.viz.viewer import ADMITTED, candidate_rows, contact_segments, filter_rows, last_stage

from .runs import write_run

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(tmp_path_factory.mktemp("run"))


def test_rows_give_each_candidate_its_last_stage_and_label(run: Path) -> None:
    e = open_dataset(run).entry("mug")  # labels "", fc, slip_or_object_loss, "", stable
    rows = candidate_rows(e)
    assert [r.label for r in rows] == [ADMITTED, "fc", "slip_or_object_loss", ADMITTED, "stable"]
    assert [r.stage for r in rows] == ["lift_admitted", "retargeted", "ik_valid", "lift_admitted", "grounded"]
    assert [r.rollout for r in rows] == [0, -1, -1, 1, -1]  # rollouts of the admitted ones
    # a row's stage is the last stage the funnel counts it at
    counts = funnel_counts(e.first_failed)
    for k, stage in enumerate(FUNNEL_STAGES):
        assert counts[stage] == sum(FUNNEL_STAGES.index(r.stage) >= k for r in rows)
    assert rows[1].title == "mug #1 (seed 4): retargeted, fc"


def test_filters_by_object_stage_and_label(run: Path) -> None:
    ds = open_dataset(run)
    rows = [r for name in ds.objects for r in candidate_rows(ds.entry(name))]
    assert len(filter_rows(rows)) == 8
    assert [(r.object, r.index) for r in filter_rows(rows, label=ADMITTED)] == [
        ("cup", 1),
        ("mug", 0),
        ("mug", 3),
    ]
    assert [(r.object, r.index) for r in filter_rows(rows, object="cup", label="fc")] == [("cup", 2)]
    assert [r.label for r in filter_rows(rows, stage="retargeted")] == ["contact", "fc", "fc"]
    assert filter_rows(rows, object="mug", stage="ik_valid", label="fc") == []
    with pytest.raises(ConfigError, match="unknown funnel stage 'lifted'"):
        filter_rows(rows, stage="lifted")
    with pytest.raises(ConfigError, match="unknown failure label 'slip'"):
        filter_rows(rows, label="slip")
    assert last_stage("wrist_unreachable") == "stable"
    assert {last_stage(lab) for lab in FAILURE_LABELS} <= set(FUNNEL_STAGES)


def test_contact_segments_are_the_stored_contacts_and_normals(run: Path) -> None:
    e = open_dataset(run).entry("mug")
    p, seg = contact_segments(e, 2, length=0.01)
    mask = e.contact_links[2]
    assert p.shape == (int(mask.sum()), 3)
    assert seg.shape == (p.shape[0], 2, 3)
    np.testing.assert_array_equal(seg[:, 0], e.contact_points[2][mask])
    np.testing.assert_allclose(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=-1), 0.01)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_bad_input_gives_typed_errors(run: Path, tmp_path: Path) -> None:
    pytest.importorskip("viser")
    from synmandex.viz.viewer import DatasetViewer

    with pytest.raises(DatasetError, match="no dataset"):
        DatasetViewer(tmp_path, port=0)
    with pytest.raises(AssetNotFoundError, match="run folder not found"):
        DatasetViewer(tmp_path / "missing", port=0)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ServerError, match=f"port {port} on 127.0.0.1 is in use"):
            DatasetViewer(run, port=port)
    with pytest.raises(ConfigError, match="the run's hands are"):
        DatasetViewer(run, port=0, vendor={"shadow_right": tmp_path / "x.urdf"})


def test_cli_view_reports_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("viser")
    from synmandex.cli import main

    assert main(["view", str(tmp_path), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert "no dataset" in err
    assert "Traceback" not in err
    assert main(["view", str(tmp_path), "--vendor", "xhand_right"]) == 2
    assert "--vendor expects HAND=PATH" in capsys.readouterr().err


def test_selection_and_scrubbing_pose_the_served_scene(run: Path) -> None:
    pytest.importorskip("viser")
    from synmandex.viz.viewer import DatasetViewer

    with DatasetViewer(run, port=0) as v:
        v.wait_ready(600)
        assert v.url.startswith("http://127.0.0.1:")
        assert v.selected is not None
        assert (v.selected.object, v.selected.index) == ("cup", 0)
        v.select("mug", 3)  # admitted, rollout 1: the arm scene at the keyframe
        es = v._scene("mug")
        frames = v._nodes[("mug", True)]
        for t in (0, 3):
            v.set_step(t)
            pos, _ = es.pose_step(1, t).body_poses()
            for b, f in frames.items():
                np.testing.assert_allclose(f.position, pos[b], atol=1e-6)
                assert all(f.visible for f in frames.values())
        assert not any(f.visible for f in v._nodes.get(("cup", False), {}).values())
        v.select("mug", 1)  # no rollout
        with pytest.raises(ConfigError, match="no rollout"):
            v.set_step(0)
        with pytest.raises(IndexError, match="candidate 9 out of range"):
            v.select("mug", 9)


def _browser(downloads: Path) -> object:
    if not (Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()):
        pytest.skip(f"no {CHROMIUM} / {CHROMEDRIVER} (Debian's chromium and chromium-driver)")
    pytest.importorskip("selenium")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in (
        "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--window-size=1280,800", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
    ):  # fmt: skip
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    opts.add_experimental_option("prefs", {"download.default_directory": str(downloads)})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.execute_cdp_cmd("Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    return driver


def _hand_pixels(shot: Path) -> tuple[np.ndarray, np.ndarray]:
    """(H, W') bool masks of the two hands' colours (HAND_RGBA, shaded) in the scene part of a
    screenshot (left of the control panel): blue-grey, blue well above red; orange, the
    reverse."""
    from PIL import Image

    image = np.asarray(Image.open(shot).convert("RGB"), dtype=np.int64)  # (H, W, 3)
    scene = image[:, : image.shape[1] * 2 // 3]
    blue = (scene[..., 2] - scene[..., 0] > 60) & (scene[..., 2] > 120)
    orange = (scene[..., 0] - scene[..., 2] > 80) & (scene[..., 0] > 150)
    return blue, orange


@pytest.mark.slow
def test_the_page_lists_the_objects_and_renders_the_scene_in_a_browser(run: Path, tmp_path: Path) -> None:
    pytest.importorskip("viser")
    from PIL import Image

    from synmandex.viz.viewer import DatasetViewer

    with DatasetViewer(run, port=_free_port()) as v:
        v.wait_ready(600)
        v.select("mug", 1)  # fc: both hands float at the grasp around the mug
        driver = _browser(tmp_path / "downloads")
        try:
            driver.get(v.url)  # type: ignore[attr-defined]
            text = ""
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                text = driver.execute_script("return document.body.innerText")  # type: ignore[attr-defined]
                if "mug #1" in text and "cup" in text:
                    break
                time.sleep(0.5)
            for word in ("candidates", "cup", "mug"):
                assert word in text, text[:2000]
            assert "mug #1 (seed 4)\nstage retargeted, label fc" in text
            assert driver.execute_script("return document.querySelectorAll('canvas').length") >= 1  # type: ignore[attr-defined]
            assert len(v.server.get_clients()) == 1
            shot = tmp_path / "viewer.png"
            deadline = time.monotonic() + 90  # the meshes arrive and draw (seconds on a busy CPU)
            while True:
                time.sleep(2.0)
                driver.save_screenshot(str(shot))  # type: ignore[attr-defined]
                blue, orange = _hand_pixels(shot)
                if (blue.mean() > 0.002 and orange.mean() > 0.002) or time.monotonic() > deadline:
                    break
            if os.environ.get("SYNMANDEX_KEEP_SCREENSHOT"):  # docs/viewer.md's picture
                shutil.copy(shot, os.environ["SYNMANDEX_KEEP_SCREENSHOT"])
            # Save PNG: the browser renders the view and downloads it
            from selenium.webdriver.common.by import By

            driver.find_element(By.XPATH, "//button[contains(., 'Save PNG')]").click()  # type: ignore[attr-defined]
            saved = tmp_path / "downloads" / "mug-1.png"
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not saved.is_file():
                time.sleep(0.5)
            logs = driver.get_log("browser")  # type: ignore[attr-defined]
        finally:
            driver.quit()  # type: ignore[attr-defined]
    assert Image.open(saved).size == (960, 720)
    errors = [x for x in logs if x["level"] == "SEVERE"]
    assert errors == [], errors
    blue, orange = _hand_pixels(shot)
    assert blue.mean() > 0.002, blue.mean()
    assert orange.mean() > 0.002, orange.mean()


def test_friction_cone_edges_make_the_cone_angle_with_the_normal() -> None:
    from synmandex.viz.viewer import friction_cone_segments

    rng = np.random.default_rng(0)
    n = rng.normal(size=(5, 3))
    n[0] = [1.0, 0.0, 0.0]  # the other helper axis
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    p = rng.normal(size=(5, 3))
    seg = friction_cone_segments(p, n, mu=0.5, length=0.02, edges=6)  # (30, 2, 3)
    assert seg.shape == (30, 2, 3)
    np.testing.assert_allclose(seg[:, 0], np.repeat(p, 6, axis=0))
    d = seg[:, 1] - seg[:, 0]
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 0.02)
    cos = np.sum(d / 0.02 * np.repeat(n, 6, axis=0), axis=-1)
    np.testing.assert_allclose(np.arccos(cos), np.arctan(0.5), atol=1e-9)
    # the edges of one cone go all round it: they sum to the normal direction
    np.testing.assert_allclose(
        d.reshape(5, 6, 3).sum(1) / np.linalg.norm(d.reshape(5, 6, 3).sum(1), axis=-1, keepdims=True),
        n,
        atol=1e-9,
    )
    assert friction_cone_segments(p[:1], np.zeros((1, 3)), 0.5).shape == (0, 2, 3)
    with pytest.raises(ConfigError, match="mu >= 0"):
        friction_cone_segments(p, n, mu=-1.0)


def test_without_viser_the_error_names_the_extra(run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from synmandex.errors import OptionalDependencyError
    from synmandex.viz.viewer import DatasetViewer

    monkeypatch.setitem(sys.modules, "viser", None)  # import viser now raises ImportError
    with pytest.raises(OptionalDependencyError, match=r"pip install 'synmandex\[viewer\]'"):
        DatasetViewer(run, port=0)
