"""``synmandex grasp``: force-closure grasp optimisation."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

grasp_app = typer.Typer(help="Grasp quality metrics and force-closure optimisation.", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    """Add the ``grasp`` command group to ``app``."""
    app.add_typer(grasp_app, name="grasp")


@grasp_app.command("optimize")
def optimize_cmd(
    object_name: Annotated[str, typer.Option("--object", help="Library object (mug, mug/7) or a mesh path.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder for the record.")],
    hand: Annotated[str, typer.Option("--hand", help="Hand (synmandex hands list).")] = "xhand_right",
    bimanual: Annotated[bool, typer.Option("--bimanual", help="Optimise the hand and its mirror.")] = False,
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="Number of candidates B.")] = 240,
    init: Annotated[str, typer.Option("--init", help="Initialiser: random (optimisation only).")] = "random",
    iterations: Annotated[int | None, typer.Option("--iterations", min=0, help="Optimiser steps.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the initialiser.")] = 0,
    device: Annotated[str, typer.Option("--device", help="torch device, e.g. cpu or cuda.")] = "cpu",
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as one JSON object.")] = False,
) -> None:
    """Optimise B grasps of one object and write them with their metrics and gates.

    JSON keys: n_candidates, fc_rate, contact_rate, valid_rate, g1_mean, pen_max_mm,
    pen_median_mm, seconds, valid_per_second.
    """
    import dataclasses

    import torch
    from rich.progress import Progress

    from synmandex.environment import check_torch_device
    from synmandex.errors import ConfigError, check_choice
    from synmandex.grasp.config import GraspConfig
    from synmandex.grasp.evaluate import evaluate_grasps
    from synmandex.grasp.optimize import optimize
    from synmandex.grasp.problem import build_grasp_problem
    from synmandex.grasp.records import save_grasps
    from synmandex.grasp.state import random_init
    from synmandex.hands import get_hand, list_hands
    from synmandex.objects import prepare

    check_choice("initialiser", init, ["random"])
    check_torch_device(device)
    t0 = time.perf_counter()
    cfg = GraspConfig(seed=seed)
    if iterations is not None:
        cfg = dataclasses.replace(cfg, optimizer=dataclasses.replace(cfg.optimizer, iterations=iterations))
    hands = [get_hand(hand)]
    if bimanual:
        other = (
            hand.replace("_right", "_left") if hand.endswith("_right") else hand.replace("_left", "_right")
        )
        if other == hand or other not in list_hands():
            raise ConfigError(
                f"--bimanual needs a left/right pair; {hand!r} has no mirror among {list_hands()}"
            )
        hands.append(get_hand(other))
    obj = prepare(object_name)
    problem = build_grasp_problem(hands, obj, cfg, device=device)
    state0 = random_init(problem, seeds, torch.Generator().manual_seed(seed))
    with Progress(transient=True, disable=as_json) as bar:
        task = bar.add_task(f"optimising {seeds} grasps of {obj.name}", total=cfg.optimizer.iterations)
        result = optimize(problem, state0, progress=lambda i, _n: bar.update(task, completed=i))
    ev = evaluate_grasps(problem, result.state)
    seconds = time.perf_counter() - t0
    n_valid = int(ev.valid.sum())
    extra = {"seconds": seconds, "valid_per_second": n_valid / seconds, "init": init, "seed": seed}
    summary = save_grasps(out, problem, result, ev, extra)
    keys = [
        "n_candidates",
        "fc_rate",
        "contact_rate",
        "valid_rate",
        "g1_mean",
        "pen_max_mm",
        "pen_median_mm",
        "seconds",
        "valid_per_second",
    ]
    if as_json:
        typer.echo(
            json.dumps({k: summary[k] for k in keys} | {"object": obj.name, "out": str(out)}, indent=2)
        )
        return
    typer.echo(
        f"{obj.name}: {n_valid}/{seeds} valid (contact {ev.gate_contact.mean():.0%}, "
        f"FC {ev.gate_fc.mean():.0%}, penetration {ev.gate_pen.mean():.0%}); G1 mean {ev.g1.mean():.4f}; "
        f"{seconds:.1f} s; wrote {out}"
    )
