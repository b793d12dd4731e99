"""``synmandex dataset``: inspect, validate and export a generation run's dataset."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from synmandex.errors import check_choice

EXPORT_FORMATS = ("dexgraspbench",)


def register(app: typer.Typer) -> None:
    """Add the ``dataset`` command group to ``app``."""
    ds = typer.Typer(
        help="Inspect, validate and export a run's dataset (RUN_DIR/dataset.zarr).", no_args_is_help=True
    )
    app.add_typer(ds, name="dataset")

    @ds.command("info")
    def info_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A generation run folder.")],
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    ) -> None:
        """Objects, candidates, admitted grasps and the funnel; JSON keys: objects, candidates,
        admitted, funnel, per_object, meta, schema_version, stale."""
        from synmandex.dataset import dataset_info, open_dataset

        info = dataset_info(open_dataset(run_dir))
        if as_json:
            typer.echo(json.dumps(info, indent=2))
            return
        meta = info["meta"]
        typer.echo(
            f"{run_dir}: schema {info['schema_version']}, {info['objects']} objects, "
            f"{info['candidates']} candidates, {info['admitted']} admitted "
            f"(hands {meta.get('hands')}, mode {meta.get('mode')}, prior {meta.get('prior')})"
        )
        typer.echo("  funnel: " + ", ".join(f"{k} {v}" for k, v in info["funnel"].items()))
        for name, row in info["per_object"].items():
            typer.echo(f"  {name:<24} {row['admitted']:>5}/{row['n']:<5} failures: {row['failures']}")
        if info["stale"]:
            typer.echo(f"  {len(info['stale'])} half-written group(s) from an interrupted writer (ignored)")

    @ds.command("validate")
    def validate_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A generation run folder.")],
        as_json: Annotated[bool, typer.Option("--json", help="Print {valid, problems} as JSON.")] = False,
    ) -> None:
        """Check the schema, every entry, and report.json's funnel; exit status 1 when invalid."""
        from synmandex.dataset import validate_dataset

        problems = validate_dataset(run_dir)
        if as_json:
            typer.echo(json.dumps({"valid": not problems, "problems": problems}, indent=2))
        elif problems:
            typer.echo(f"{run_dir}: {len(problems)} problem(s)")
            for p in problems:
                typer.echo(f"  {p}")
        else:
            typer.echo(f"{run_dir}: valid")
        if problems:
            raise typer.Exit(1)

    @ds.command("report")
    def report_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A generation run folder.")],
        renders: Annotated[
            int, typer.Option("--renders", min=0, help="Admitted grasps rendered per object.")
        ] = 3,
        width: Annotated[int, typer.Option("--width", min=16)] = 200,
        height: Annotated[int, typer.Option("--height", min=16)] = 150,
    ) -> None:
        """Write RUN_DIR/report.html from report.json (or the dataset) with offscreen renders."""
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")
        from synmandex.dataset.report import write_report_html

        path = write_report_html(
            run_dir, renders_per_object=renders, size=(width, height), renders=renders > 0
        )
        typer.echo(f"wrote {path}")

    @ds.command("export")
    def export_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A generation run folder.")],
        out: Annotated[Path, typer.Option("--out", help="Output folder.")],
        fmt: Annotated[str, typer.Option("--format", help="Export layout: dexgraspbench.")] = "dexgraspbench",
    ) -> None:
        """Write the admitted grasps in another layout (DexGraspBench: one .npy per grasp and hand)."""
        from synmandex.dataset import export_dexgraspbench

        check_choice("export format", fmt, EXPORT_FORMATS)
        paths = export_dexgraspbench(run_dir, out)
        typer.echo(f"wrote {len(paths)} grasp files under {out} (index: {out / 'synmandex_export.json'})")
