"""``synmandex hands ...``: list, show and compare robot hands; fit primitives; export kinematics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

JsonFlag = Annotated[bool, typer.Option("--json", help="Print one JSON object.")]


def list_cmd(as_json: JsonFlag = False) -> None:
    """List the built-in hands."""
    from synmandex.hands import get_hand, list_hands

    names = list_hands()
    if as_json:
        typer.echo(json.dumps(names))
        return
    from synmandex.errors import OptionalDependencyError

    for n in names:
        try:
            m = get_hand(n)
        except OptionalDependencyError as exc:
            typer.echo(f"{n:<14} (not available: pip install 'synmandex[{exc.extra}]')")
            continue
        typer.echo(f"{n:<14} {m.side:<6} {m.num_joints} DoF, {m.num_links} links")


def show_cmd(
    name: Annotated[str, typer.Argument(help="Built-in hand name (see `synmandex hands list`).")],
    as_json: JsonFlag = False,
) -> None:
    """Joints with limits, links, DoF, keypoints and collision model of a hand."""
    from synmandex.hands import get_hand

    hand = get_hand(name)
    info = hand.describe()
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    typer.echo(f"{hand.name} ({hand.side}), {hand.num_joints} DoF")
    for n, lo, hi, o in zip(hand.joint_names, hand.lower, hand.upper, hand.q_open, strict=True):
        typer.echo(f"  {n:<36} [{float(lo):+.3f}, {float(hi):+.3f}]  open {float(o):+.3f}")
    typer.echo(f"  links: {', '.join(hand.link_names)}")


def compare_cmd(
    name: Annotated[str, typer.Argument(help="Built-in hand name.")],
    vendor_urdf: Annotated[Path, typer.Argument(help="Vendor URDF (with its meshes).")],
    samples: Annotated[int, typer.Option("--samples", min=1, help="Random in-limit configurations.")] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of configurations and surface samples.")] = 0,
    as_json: JsonFlag = False,
) -> None:
    """FK agreement and collision-primitive fit of a hand against a vendor URDF.

    JSON keys: fk_max_err_mm, fk_mean_err_mm, coverage_frac_within_2mm, protrusion_p95_mm,
    joint_sign_flips, per_link (fk_max_err_mm, coverage_frac_within_2mm, protrusion_p95_mm,
    protrusion_max_mm per link).
    """
    from synmandex.hands import get_hand
    from synmandex.hands.vendor import compare_to_vendor

    rep = compare_to_vendor(get_hand(name), vendor_urdf, samples=samples, seed=seed)
    if as_json:
        typer.echo(json.dumps(rep.to_json_dict(), indent=2))
        return
    typer.echo(f"{rep.hand} vs {rep.vendor} ({rep.samples} configurations)")
    typer.echo(f"  FK error: max {rep.fk_max_err_mm:.4f} mm, mean {rep.fk_mean_err_mm:.4f} mm")
    typer.echo(
        f"  coverage within 2 mm: {rep.coverage_frac_within_2mm:.3f};"
        f" protrusion p95: {rep.protrusion_p95_mm:.2f} mm"
    )
    if rep.joint_sign_flips:
        flips = ", ".join(rep.joint_sign_flips)
        typer.echo(f"  joints with the opposite axis sign in the vendor file: {flips}")
    for link, lc in rep.links.items():
        if lc.coverage_frac_within_2mm is not None:
            cov, prot = lc.coverage_frac_within_2mm, lc.protrusion_p95_mm
            typer.echo(f"  {link:<34} cov {cov:.3f}  prot p95 {prot:.2f} mm")


def fit_cmd(
    vendor_urdf: Annotated[Path, typer.Argument(help="Vendor URDF or MJCF (.xml) with its meshes.")],
    out: Annotated[Path, typer.Option("--out", help="Primitives YAML to write.")],
    root: Annotated[str | None, typer.Option("--root", help="Hand root link (arm+hand URDFs).")] = None,
    max_capsules: Annotated[int, typer.Option("--max-capsules", help="Most capsules per link.")] = 6,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    target_coverage: Annotated[
        float, typer.Option("--target-coverage", help="Per-link coverage (within 2 mm) to stop at.")
    ] = 0.965,
    target_protrusion_mm: Annotated[
        float, typer.Option("--target-protrusion-mm", help="Per-link protrusion p95 (mm) to stop at.")
    ] = 2.6,
    links: Annotated[
        list[str] | None,
        typer.Option(
            "--link",
            help="Refit only this rigid body (repeatable, URDF only); others are kept from the --out file.",
        ),
    ] = None,
) -> None:
    """Fit capsules to each rigid body of a vendor URDF (or MJCF, ``.xml``) and write them as YAML.

    For an MJCF file ``--root`` names the hand's root body; every mesh geom below it is fitted.
    """
    import yaml

    from synmandex.errors import AssetNotFoundError, ConfigError
    from synmandex.hands.fitting import FitConfig, primitives_to_yaml
    from synmandex.hands.vendor import fit_mjcf_primitives, fit_vendor_primitives

    cfg = FitConfig(
        max_capsules=max_capsules,
        seed=seed,
        target_coverage=target_coverage,
        target_protrusion_p95_mm=target_protrusion_mm,
    )
    previous = None
    if links:
        if vendor_urdf.suffix.lower() == ".xml":
            raise ConfigError("--link refits bodies of a URDF; fit an MJCF file whole")
        if not out.is_file():
            raise AssetNotFoundError(f"--link keeps the other links from --out, which does not exist: {out}")
        previous = yaml.safe_load(out.read_text())
    if vendor_urdf.suffix.lower() == ".xml":
        if root is None:
            raise ConfigError("an MJCF description needs --root, the hand's root body")
        fits = fit_mjcf_primitives(vendor_urdf, root, cfg)
    else:
        fits = fit_vendor_primitives(vendor_urdf, root, cfg, links or None)
    text = primitives_to_yaml(fits, vendor_urdf.name, cfg, previous)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(out)
    for body, (caps, st) in fits.items():
        typer.echo(
            f"{body:<34} {len(caps)} capsules  cov {st.coverage_frac_within_2mm:.3f}"
            f"  prot p95 {st.protrusion_p95_mm:.2f} mm"
        )
    typer.echo(f"wrote {out}")


def export_cmd(
    vendor_urdf: Annotated[Path, typer.Argument(help="Vendor URDF to take joints, axes and origins from.")],
    out: Annotated[Path, typer.Option("--out", help="URDF to write (kinematics and inertials, no meshes).")],
    root: Annotated[str, typer.Option("--root", help="Root link of the hand.")],
    limits_from: Annotated[
        Path | None, typer.Option("--limits-from", help="URDF whose joint limits replace the vendor's.")
    ] = None,
) -> None:
    """Write the project's own kinematic URDF of a hand from vendor files (no meshes)."""
    from synmandex.hands.description import vendor_kinematics, write_urdf

    tree, changed = vendor_kinematics(vendor_urdf, root, limits_from)
    note = f"written by synmandex hands export-kinematics from {vendor_urdf.name}"
    if limits_from is not None:
        note += f", joint limits from {limits_from.name}"
    out.write_text(write_urdf(tree, comment=note))
    for j, (old, new) in changed.items():
        typer.echo(f"  {j}: limits [{old[0]}, {old[1]}] -> [{new[0]}, {new[1]}]")
    typer.echo(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add the ``hands`` command group to ``app``."""
    hands = typer.Typer(
        help="Robot hand models: list, show, compare to a vendor URDF, fit primitives.", no_args_is_help=True
    )
    hands.command("list")(list_cmd)
    hands.command("show")(show_cmd)
    hands.command("compare")(compare_cmd)
    hands.command("fit-primitives")(fit_cmd)
    hands.command("export-kinematics")(export_cmd)
    app.add_typer(hands, name="hands")
