"""Built-in XHands against the vendor URDFs (development assets; skipped without them)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from synmandex.hands import get_hand

pk = pytest.importorskip("pytorch_kinematics")

SIDES = ["right", "left"]


def _vendor_fk_mm_error(
    hand_name: str, urdf: Path, root: str, n: int, gen: torch.Generator, flip: set[str]
) -> float:
    """Max distance (mm) of every shared link origin, ours vs pytorch_kinematics on the vendor file."""
    hand = get_hand(hand_name)
    chain = pk.build_chain_from_urdf(urdf.read_bytes()).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    q = hand.sample_q(n, gen)
    qv = torch.zeros(n, len(names), dtype=torch.float64)
    for k, jn in enumerate(names):
        if jn in hand.joint_names:
            qv[:, k] = q[:, hand.joint_names.index(jn)] * (-1.0 if jn in flip else 1.0)
    out = chain.forward_kinematics(qv)
    T_root = out[root].get_matrix()  # (n, 4, 4), arm joints at zero
    ours = hand.forward_kinematics(q).T_world_link
    worst = 0.0
    shared = [ln for ln in hand.link_names if ln in out]
    assert len(shared) == hand.num_links
    for i, ln in enumerate(hand.link_names):
        T_v = torch.linalg.solve(T_root, out[ln].get_matrix())
        worst = max(worst, float((T_v[:, :3, 3] - ours[:, i, :3, 3]).norm(dim=-1).max()) * 1e3)
    return worst


@pytest.mark.assets
@pytest.mark.parametrize("side", SIDES)
def test_fk_matches_standalone_vendor_urdf(side: str, assets_dir: Path, gen: torch.Generator) -> None:
    err = _vendor_fk_mm_error(
        f"xhand_{side}", assets_dir / "xhand" / f"xhand_{side}.urdf", f"{side}_hand_link", 1000, gen, set()
    )
    assert err < 0.5


@pytest.mark.assets
@pytest.mark.parametrize("side", SIDES)
def test_fk_matches_ur5e_xhand_urdf(side: str, assets_dir: Path, gen: torch.Generator) -> None:
    """The arm+hand copy differs only in index_bend's axis sign and sub-mm fingertip offsets."""
    err = _vendor_fk_mm_error(
        f"xhand_{side}",
        assets_dir / "ur5e_xhand" / f"ur5e_with_xhand_{side}.urdf",
        f"{side}_hand_link",
        1000,
        gen,
        {f"{side}_hand_index_bend_joint"},
    )
    assert err < 0.5


@pytest.mark.assets
@pytest.mark.slow
@pytest.mark.parametrize("side", SIDES)
def test_compare_reports_fit_within_targets(side: str, assets_dir: Path) -> None:
    from synmandex.hands.vendor import compare_to_vendor

    rep = compare_to_vendor(
        get_hand(f"xhand_{side}"), assets_dir / "xhand" / f"xhand_{side}.urdf", samples=200
    )
    assert rep.fk_max_err_mm < 0.5
    assert rep.joint_sign_flips == []
    assert rep.coverage_frac_within_2mm >= 0.95
    assert rep.protrusion_p95_mm <= 3.0
    # the acceptance thresholds hold for every collision body on its own, the palm included
    for link in get_hand(f"xhand_{side}").collision_links:
        lc = rep.links[link]
        assert lc.coverage_frac_within_2mm is not None, link
        assert lc.coverage_frac_within_2mm >= 0.95, (link, lc)
        assert lc.protrusion_p95_mm is not None, link
        assert lc.protrusion_p95_mm <= 3.0, (link, lc)
