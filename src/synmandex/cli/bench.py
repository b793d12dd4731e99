"""``synmandex bench``: the paper's benchmark tables (docs/metrics.md, "The paper's tables")."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from synmandex.cli._lazy import lazy_group
from synmandex.cli._options import ObjectsOption


def register(app: typer.Typer) -> None:
    """Add the ``bench`` command group to ``app``."""
    bench = typer.Typer(
        cls=lazy_group(_define),
        help="Benchmarks that regenerate the paper's tables.",
        no_args_is_help=True,
    )
    app.add_typer(bench, name="bench")


def _csv(value: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in value.split(",") if x.strip())


def _define(bench: typer.Typer) -> None:
    """Add the commands of the ``bench`` group."""
    from synmandex.metrics.paper import IMPLEMENTED, QUICK_OBJECTS, BenchConfig

    default = BenchConfig()
    quick = BenchConfig.quick()

    @bench.command("paper")
    def paper_cmd(
        objects: ObjectsOption,
        out: Annotated[
            Path,
            typer.Option("--out", help="Bench folder: DIR/<mode>/<row> runs, tables.md, tables.json, PNGs."),
        ],
        seeds: int | None = typer.Option(
            None,
            "--seeds",
            min=1,
            help=f"Candidates per object and run (default {default.seeds}; --quick {quick.seeds}).",
        ),
        iterations: int | None = typer.Option(
            None,
            "--iterations",
            min=1,
            help=f"Optimiser iterations (default: the grasp config's; --quick {quick.iterations}).",
        ),
        quick_run: bool = typer.Option(
            False,
            "--quick",
            help=f"First {QUICK_OBJECTS} objects, {quick.seeds} seeds, {quick.iterations} iterations.",
        ),
        modes: str = typer.Option(",".join(default.modes), "--modes", help="Comma-separated modes."),
        rows: str = typer.Option(",".join(IMPLEMENTED), "--rows", help="Comma-separated baseline rows."),
        seed: int = typer.Option(default.seed, "--seed", help="Run seed of every run."),
        hand: str = typer.Option(default.hand, "--hand", help="Hand family."),
        workers: int | None = typer.Option(None, "--workers", min=1, help="Processes per generate run."),
        ray: str | None = typer.Option(None, "--ray", help="Run objects as Ray tasks at ADDRESS."),
        cache: Annotated[
            Path | None, typer.Option("--cache", help="Cache root of the metrics' references and anchors.")
        ] = None,
        vlm_base_url: str | None = typer.Option(
            None, "--vlm-base-url", help="Also score VLM-H against this OpenAI-compatible API."
        ),
        vlm_model: str = typer.Option("", "--vlm-model", help="The served VLM's name."),
        as_json: bool = typer.Option(False, "--json", help="Print the outputs and the runs as JSON."),
    ) -> None:
        """Run every baseline row (human, random, retarget-only) per mode under one budget, score
        the runs with the metrics package and write DIR/tables.md, DIR/tables.json and one PNG
        per table. Resumable: a rerun with the same objects and budget redoes nothing finished.
        """
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")
        from synmandex.metrics.paper import run_bench

        base = quick if quick_run else default
        overrides = {"seeds": seeds, "iterations": iterations}
        cfg = BenchConfig.from_dict(
            base.to_dict()
            | {k: v for k, v in overrides.items() if v is not None}
            | {"modes": list(_csv(modes)), "rows": list(_csv(rows)), "seed": seed, "hand": hand}
        )
        vlm = None
        if vlm_base_url is not None:
            from synmandex.metrics.vlm import VLMConfig

            vlm = VLMConfig.from_dict({"chat": {"base_url": vlm_base_url, "model": vlm_model}})

        def on_row(mode: str, row: str, event: str) -> None:
            if not as_json:
                typer.echo(f"{event}: {mode}/{row}", err=True)

        r = run_bench(
            objects, cfg, out, workers=workers, ray_address=ray, cache_dir=cache, vlm=vlm,
            on_row=on_row, max_objects=QUICK_OBJECTS if quick_run else None,
        )  # fmt: skip
        if as_json:
            payload = {
                "out": str(r.out),
                "objects": list(r.objects),
                "tables_md": str(r.tables_md),
                "tables_json": str(r.tables_json),
                "plots": [str(p) for p in r.plots],
                "generated": {k: list(v) for k, v in r.generated.items()},
                "resumed": {k: list(v) for k, v in r.resumed.items()},
                "failed": r.failed,
                "seconds": round(r.seconds, 1),
            }
            typer.echo(json.dumps(payload, indent=2))
        else:
            typer.echo(r.tables_md.read_text())
            typer.echo(f"wrote {r.tables_md}, {r.tables_json} and {len(r.plots)} plots in {r.seconds:.0f} s")
