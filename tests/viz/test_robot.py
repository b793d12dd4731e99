"""Offscreen renders of dataset grasps: the hands are where MuJoCo puts them, and renders repeat."""

from __future__ import annotations

import numpy as np
import pytest

from dataset.synthetic import make_posed_entry
from synmandex.environment import probe_render_backend


@pytest.fixture(scope="module", autouse=True)
def _egl() -> None:
    import os

    if os.environ.get("MUJOCO_GL") != "egl" or probe_render_backend("egl") is not None:
        pytest.skip("MUJOCO_GL=egl does not render here")


def test_hands_are_visible_where_mujoco_puts_them() -> None:
    from synmandex.viz.robot import GraspRenderer

    with GraspRenderer(make_posed_entry(), 160, 120) as r:
        seg = r.render(0, segmentation=True)
        rgb = r.render(0)
        hand_geoms = r.hand_geoms
        object_geoms = r.object_geoms
        r.scene.model.geom_rgba[np.concatenate(hand_geoms), 3] = 0.0  # the same view, hands hidden
        empty = r.render(0)
    assert rgb.shape == (120, 160, 3)
    assert rgb.dtype == np.uint8
    for geoms in hand_geoms:  # each hand covers part of the image ...
        assert np.isin(seg, geoms).mean() > 0.01
    assert np.isin(seg, object_geoms).mean() > 0.01
    hand = np.isin(seg, np.concatenate(hand_geoms))
    # ... and there the image differs from the same view with the hands hidden
    diff = np.abs(rgb.astype(int) - empty.astype(int)).sum(-1)  # (H, W)
    assert np.mean(diff[hand] > 30) > 0.9
    assert np.mean(diff[~hand] > 30) < 0.2  # elsewhere mostly the same (shadows aside)


def test_render_grasp_is_deterministic_and_checks_its_index() -> None:
    from synmandex.viz.robot import render_grasp

    e = make_posed_entry(hands=("xhand_right",))
    a = render_grasp(e, 3, 96, 72)
    b = render_grasp(e, 3, 96, 72)
    assert a.shape == (72, 96, 3)
    np.testing.assert_array_equal(a, b)
    pre = render_grasp(e, 3, 96, 72, which="pregrasp")
    assert not np.array_equal(a, pre)  # the pre-grasp pose is another image
    with pytest.raises(IndexError, match="candidate 5 out of range"):
        render_grasp(e, 5)
