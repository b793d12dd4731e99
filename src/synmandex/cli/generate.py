"""``synmandex generate``: the end-to-end generation job (admission funnel, dataset, report)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import typer

from synmandex.cli._options import ObjectsOption


def register(app: typer.Typer) -> None:
    """Add the ``generate`` command to ``app``."""

    @app.command("generate")
    def generate_cmd(
        objects: ObjectsOption,
        out: Annotated[
            Path, typer.Option("--out", help="Run folder (dataset.zarr, report.json, report.html).")
        ],
        hand: Annotated[
            str, typer.Option("--hand", help="Hand family: uses HAND_right and/or HAND_left.")
        ] = "xhand",
        mode: Annotated[str, typer.Option("--mode", help="bimanual, right or left.")] = "bimanual",
        seeds: Annotated[int, typer.Option("--seeds", min=1, help="Candidates per object.")] = 240,
        prior: Annotated[str, typer.Option("--prior", help="human, random or retarget-only.")] = "human",
        seed: Annotated[
            int, typer.Option("--seed", help="Run seed (each object's RNG derives from it).")
        ] = 0,
        iterations: Annotated[
            int | None, typer.Option("--iterations", min=1, help="Force-closure optimiser iterations.")
        ] = None,
        config: Annotated[
            Path | None, typer.Option("--config", help="A GenerateConfig YAML; the flags override it.")
        ] = None,
        sim_preset: Annotated[
            str | None,
            typer.Option(
                "--sim-preset",
                help="Six-direction validation protocol: synmandex or dexgraspbench (the config's "
                "pre-grasp derivation is kept).",
            ),
        ] = None,
        resume: Annotated[
            bool, typer.Option("--resume", help="Continue a run: skip objects already committed.")
        ] = False,
        workers: Annotated[
            int | None, typer.Option("--workers", min=1, help="Processes (default: one per core).")
        ] = None,
        ray: Annotated[
            str | None,
            typer.Option("--ray", help="Run objects as Ray tasks at ADDRESS ('local': a local instance)."),
        ] = None,
        html: Annotated[
            bool, typer.Option("--html/--no-html", help="Write report.html with renders.")
        ] = True,
        as_json: Annotated[
            bool, typer.Option("--json", help="Print the summary as one JSON object.")
        ] = False,
    ) -> None:
        """Generate grasp-and-lift data: proposals, retargeting, force-closure optimisation, gates,
        floating-hand validation, arm IK and the lift rollout, admitting what passes them all.

        Every object is checked before the first starts; an object that cannot be prepared is
        listed as failed (report.json "failed") and the others go on; the exit status is then 1.

        JSON keys: run_dir, objects, generated, skipped, failed, funnel, seconds, report_json,
        report_html.
        """
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")  # the report's renders are offscreen
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        from synmandex.errors import check_choice
        from synmandex.pipeline.config import MODES, PRIORS, GenerateConfig
        from synmandex.pipeline.run import ObjectFailure, generate

        check_choice("mode", mode, list(MODES))
        check_choice("prior", prior, list(PRIORS))
        base = GenerateConfig.load(config) if config is not None else GenerateConfig()
        arm = base.arm if base.arm is not None and base.arm.layout.name == mode else None
        cfg = dataclasses.replace(base, mode=mode, hand=hand, seeds=seeds, prior=prior, seed=seed, arm=arm)  # type: ignore[arg-type]
        if sim_preset is not None:
            from synmandex.sim.config import SimConfig

            # the protocol is the preset's; how pre-grasps are derived stays the run's
            preset = dataclasses.replace(SimConfig.preset(sim_preset), derive=cfg.sim.derive)
            cfg = dataclasses.replace(cfg, sim=preset)
        if iterations is not None:
            g = cfg.grasp
            cfg = dataclasses.replace(
                cfg,
                grasp=dataclasses.replace(
                    g, optimizer=dataclasses.replace(g.optimizer, iterations=iterations)
                ),
            )
        columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        with Progress(*columns, transient=True, disable=as_json) as bar:
            n_obj = bar.add_task("objects", total=None)
            stage = bar.add_task("", total=1, visible=False)

            def on_stage(name: str, done: int, total: int) -> None:
                bar.update(stage, description=f"  {name}", completed=done, total=max(total, 1), visible=True)

            def on_object(name: str, entry: object, done: int, total: int) -> None:
                failed = isinstance(entry, ObjectFailure)
                word = "resumed" if entry is None else "failed" if failed else "done"
                bar.update(n_obj, description=f"objects ({name} {word})", completed=done, total=total)

            summary = generate(
                objects, cfg, out, resume=resume, workers=workers, ray_address=ray,
                progress=on_stage, on_object=on_object, html=html,
            )  # fmt: skip
        if as_json:
            payload = {
                "run_dir": str(summary.run_dir),
                "objects": list(summary.objects),
                "generated": list(summary.generated),
                "skipped": list(summary.skipped),
                "failed": {f.name: f.to_dict() for f in summary.failed},
                "funnel": summary.funnel,
                "seconds": round(summary.seconds, 3),
                "report_json": str(summary.report_json),
                "report_html": None if summary.report_html is None else str(summary.report_html),
            }
            typer.echo(json.dumps(payload, indent=2))
        else:
            typer.echo(summary.line())
        for f in summary.failed:
            typer.echo(f"failed: {f.name} ({f.source}) at {f.stage}: {f.error}: {f.reason}", err=True)
        if summary.failed:
            raise typer.Exit(1)
