"""``synmandex metrics``: metrics over a generation run's dataset (docs/metrics.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add the ``metrics`` command group to ``app``."""
    metrics = typer.Typer(help="Metrics over a run's dataset (RUN_DIR/dataset.zarr).", no_args_is_help=True)
    app.add_typer(metrics, name="metrics")

    @metrics.command("humanlike")
    def humanlike_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A generation run folder.")],
        k: int = typer.Option(3, "--k", help="Nearest references averaged per hand."),
        stage: str = typer.Option("grasp", "--stage", help="grasp | pregrasp."),
        scale: str = typer.Option(
            "robot", "--scale", help="robot | none: scale references to the robot hand."
        ),
        cache: Annotated[
            Path | None,
            typer.Option("--cache", help="Cache root (default $SYNMANDEX_CACHE or ~/.cache/synmandex)."),
        ] = None,
        as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    ) -> None:
        """Keypoint distance (mm) of every candidate to held-out synthesised human grasps of its object.

        Prints the mean and median over the admitted, the grounded and all candidates (lower is
        more human-like). The first call per object synthesises its reference set (seconds per
        object) and caches it.
        """
        from synmandex.metrics.humanlike import HumanlikeConfig, score_run

        cfg = HumanlikeConfig.from_dict({"k": k, "stage": stage, "scale": scale})
        summary = score_run(run_dir, cfg, cache).summary()
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        typer.echo(
            f"keypoint distance to held-out human grasps (mm, k={cfg.k}, {cfg.stage}, scale {cfg.scale}; "
            f"references {summary['reference_config_hash']}):"
        )
        for group in ("admitted", "grounded", "proposals"):
            s = summary[group]
            typer.echo(
                f"  {group:10s} n {s['n']:5d}  scored {s['n_scored']:5d}  "
                f"mean {_num(s['mean_mm'])}  median {_num(s['median_mm'])}"
            )


def _num(x: object) -> str:
    return "-" if x is None else f"{x:.1f}"
