"""``synmandex sim``: MuJoCo floating-hand validation and DexGraspBench interchange."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from synmandex.errors import check_choice


def register(app: typer.Typer) -> None:
    """Add the ``sim`` command group to ``app``."""
    sim = typer.Typer(help="MuJoCo floating-hand validation of grasps.", no_args_is_help=True)
    app.add_typer(sim, name="sim")

    @sim.command("validate")
    def validate_cmd(
        grasp_dir: Annotated[
            Path, typer.Argument(help="A grasp run folder, or a folder of them (one per object).")
        ],
        protocol: Annotated[str, typer.Option("--protocol", help="six-dir or lift.")] = "six-dir",
        preset: Annotated[
            str,
            typer.Option(
                "--preset", help="Validation settings: synmandex (ours) or dexgraspbench (DexGraspBench's)."
            ),
        ] = "synmandex",
        valid_only: Annotated[
            bool, typer.Option("--valid-only", help="Only candidates whose 'valid' gate is true.")
        ] = False,
        workers: Annotated[
            int | None, typer.Option("--workers", min=1, help="Processes (default: one per core).")
        ] = None,
        out: Annotated[
            Path | None, typer.Option("--out", help="Write every verdict to this JSON file.")
        ] = None,
        as_json: Annotated[
            bool, typer.Option("--json", help="Print the summary as one JSON object.")
        ] = False,
    ) -> None:
        """Validate grasps in MuJoCo; JSON keys: n, pass_rate, per_object, seconds, grasps_per_second,
        protocol, preset."""
        from synmandex.sim import (
            PROTOCOL_NAMES,
            SimConfig,
            find_runs,
            load_run,
            table_placement,
            validate_report,
        )

        check_choice("protocol", protocol, PROTOCOL_NAMES)
        config = SimConfig.preset(preset)
        records = []
        for run_dir in find_runs(grasp_dir):
            placement = None
            if protocol == "lift":
                from synmandex.sim.loader import load_run as _peek

                placement = table_placement(_peek(run_dir, valid_only=False).object)
            records += list(load_run(run_dir, valid_only=valid_only, T_world_object=placement).records)
        report = validate_report(records, protocol, config, workers=workers)
        summary = {**report.summary(), "preset": preset}
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps([v.to_dict() for v in report.verdicts], indent=1) + "\n")
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        typer.echo(
            f"{report.n} grasps, {protocol} ({preset}): pass rate {report.pass_rate:.3f} "
            f"({report.seconds:.1f} s, {summary['grasps_per_second']:.1f} grasps/s)"
        )
        for name, row in report.per_object().items():
            typer.echo(f"  {name:<20} {row['passed']}/{row['n']}  failures by phase: {row['failed_phase']}")

    @sim.command("export-dexgraspbench")
    def export_cmd(
        grasp_dir: Annotated[Path, typer.Argument(help="A grasp run folder, or a folder of them.")],
        out: Annotated[Path, typer.Option("--out", help="Output folder (graspdata/, objects/).")],
        valid_only: Annotated[bool, typer.Option("--valid-only", help="Only valid candidates.")] = False,
    ) -> None:
        """Write grasps (with derived pre-grasp and squeeze) in DexGraspBench's .npy layout."""
        from synmandex.sim import export_dexgraspbench, find_runs, load_run, resolve_object

        records = []
        for run_dir in find_runs(grasp_dir):
            records += list(load_run(run_dir, valid_only=valid_only).records)
        objects = {name: resolve_object(name) for name in sorted({r.object for r in records})}
        paths = export_dexgraspbench(records, out, objects)
        typer.echo(f"wrote {len(paths)} grasps of {len(objects)} objects under {out}")
