"""``synmandex doctor``: report what this machine offers synmandex."""

from __future__ import annotations

import json

import typer

from synmandex.environment import doctor as collect


def register(app: typer.Typer) -> None:
    """Add the ``doctor`` command to ``app``."""

    @app.command("doctor")
    def doctor_cmd(
        as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
        no_render: bool = typer.Option(False, "--no-render", help="Skip the offscreen rendering probe."),
    ) -> None:
        """Report versions, torch device, the offscreen render backend and the assets folder.

        JSON keys: versions, torch_device, render_backend ("egl", "osmesa" or null),
        render_errors, assets_dir.
        """
        report = collect(check_render=not no_render)
        if as_json:
            typer.echo(json.dumps(report.to_json_dict(), indent=2))
            return
        typer.echo("synmandex doctor")
        for name, ver in report.versions.items():
            typer.echo(f"  {name:<10} {ver}")
        dev = report.torch_device
        cuda = f"cuda devices: {dev.cuda_device_count}"
        typer.echo(f"  torch device  {dev.default} ({cuda}, threads: {dev.num_threads})")
        if no_render:
            typer.echo("  rendering     not checked (--no-render)")
        elif report.render_backend:
            typer.echo(f"  rendering     MUJOCO_GL={report.render_backend} works")
        else:
            typer.echo("  rendering     no offscreen backend works:")
            for b, err in report.render_errors.items():
                typer.echo(f"    {b}: {err}")
            typer.echo(
                "    install Mesa: apt-get install libegl1 libgl1-mesa-dri (egl) or libosmesa6 (osmesa)"
            )
        typer.echo(f"  assets        {report.assets_dir or 'not found (set $SYNMANDEX_ASSETS)'}")
        typer.echo(f"  allocator     {report.allocator} (synmandex.allocator)")
