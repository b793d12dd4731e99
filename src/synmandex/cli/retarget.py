"""``synmandex retarget``: GeoRT maps (train), per-sample retargeting (run) and its figures (bench)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(
    help="Human-to-robot retargeting: GeoRT maps and open robot pre-grasps.", no_args_is_help=True
)

_DEFAULT_FRAMES = "human/human_joint_right.npy"


def _real_frames(frames: Path | None, use_frames: bool) -> tuple[object | None, str]:
    """The training frames: ``frames``, else the development assets' real frames when present."""
    from synmandex.environment import find_assets_dir
    from synmandex.human.keypoints import load_keypoints

    if not use_frames:
        return None, "none"
    if frames is not None:
        return load_keypoints(frames), str(frames)
    root = find_assets_dir()
    if root is not None and (root / _DEFAULT_FRAMES).is_file():
        return load_keypoints(root / _DEFAULT_FRAMES), str(root / _DEFAULT_FRAMES)
    return None, "none (assets not found)"


def _map_for(hand_name: str, checkpoint: Path | None) -> tuple[object, object]:
    from synmandex.hands import get_hand
    from synmandex.retarget.geort import load_geort, load_shipped_geort

    hand = get_hand(hand_name)
    if checkpoint is None:
        return hand, load_shipped_geort(hand)
    gmap = load_geort(checkpoint)
    gmap.check_hand(hand)
    return hand, gmap


@app.command("train")
def train_cmd(
    hand: Annotated[str, typer.Option("--hand", help="Robot hand (synmandex hands list).")] = "xhand_right",
    out: Annotated[Path | None, typer.Option("--out", help="Checkpoint (.pt); default HAND.pt here.")] = None,
    frames: Annotated[
        Path | None,
        typer.Option("--frames", help="Real right-hand frames (N, 21, 3) .npy; default: the assets'."),
    ] = None,
    no_frames: Annotated[bool, typer.Option("--no-frames", help="Train on HumanHand samples only.")] = False,
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="Adam steps.")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the data and the network.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Train the GeoRT map g_psi of one hand (seeded, CPU) and write its checkpoint.

    JSON keys: hand, out, steps, seconds, n_real_frames, frames, final (loss terms).
    """

    from synmandex.hands import get_hand
    from synmandex.retarget.geort import GeoRTConfig, save_geort, train_geort

    model = get_hand(hand)
    real, source = _real_frames(frames, not no_frames)
    cfg = GeoRTConfig(seed=seed) if steps is None else GeoRTConfig(seed=seed, steps=steps)
    res = train_geort(model, cfg, real, progress=None if as_json else _print_progress)  # type: ignore[arg-type]
    path = save_geort(res.map, out if out is not None else Path(f"{hand}.pt"))
    report = {
        "hand": hand,
        "out": str(path),
        "steps": cfg.steps,
        "seconds": round(res.seconds, 2),
        "n_real_frames": res.map.meta["n_real_frames"],
        "frames": source,
        "final": {k: round(v, 5) for k, v in res.history[-1].items()},
    }
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(f"trained {hand} in {report['seconds']} s -> {path}")


def _print_progress(step: int, total: int, loss: float) -> None:
    typer.echo(f"step {step}/{total} loss {loss:.4f}", err=True)


@app.command("run")
def run_cmd(
    pregrasps: Annotated[
        Path, typer.Argument(help="Human grasp set (.npz/.json stem from `human synthesize`).")
    ],
    out: Annotated[Path, typer.Option("--out", help="Output stem: writes OUT.npz and OUT.json.")],
    hand: Annotated[
        str,
        typer.Option("--hand", help="Robot hand(s), comma-separated, one per side (xhand_right,xhand_left)."),
    ] = "xhand_right,xhand_left",
    checkpoint: Annotated[
        Path | None, typer.Option("--checkpoint", help="GeoRT checkpoint (one hand only); default: shipped.")
    ] = None,
    relax: Annotated[
        float | None, typer.Option("--relax", help="Relaxation toward the open hand, 0..1.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Retarget a human grasp set's pre-grasps to open robot pre-grasps (object frame).

    JSON keys: object, n, per_hand (rows), pairs, fingertip_err_mm, self_collision_frac,
    self_collision_open_frac, out.
    """
    from synmandex.errors import ConfigError
    from synmandex.human.synthesis import load_grasp_set
    from synmandex.retarget.pregrasps import retarget_grasp_set, save_pregrasps
    from synmandex.retarget.solve import RetargetConfig

    names = [n.strip() for n in hand.split(",") if n.strip()]
    if checkpoint is not None and len(names) != 1:
        raise ConfigError(f"--checkpoint needs exactly one --hand, got {names}")
    hands = {}
    for name in names:
        model, gmap = _map_for(name, checkpoint)
        if model.side in hands:  # type: ignore[attr-defined]
            raise ConfigError(f"two hands for the {model.side} side: {names}")  # type: ignore[attr-defined]
        hands[model.side] = (model, gmap)  # type: ignore[attr-defined]
    cfg = RetargetConfig() if relax is None else RetargetConfig(relax=relax)
    grasps = load_grasp_set(pregrasps)
    pre = retarget_grasp_set(grasps, hands, cfg)  # type: ignore[arg-type]
    npz, _ = save_pregrasps(pre, out)
    report = {
        "object": pre.object_name,
        "n": len(pre),
        "per_hand": {n: len(pre.rows_of(n)) for n in sorted(set(pre.hand_name))},
        "pairs": int((pre.pair >= 0).sum() // 2),
        "fingertip_err_mm": round(float(pre.fingertip_err_m.mean() * 1000), 3),
        "self_collision_frac": round(float((pre.self_distance_m < 0).mean()), 4),
        "self_collision_open_frac": round(float((pre.self_distance_open_m < 0).mean()), 4),
        "out": str(npz.with_suffix("")),
    }
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(f"retargeted {report['n']} pre-grasps of {report['object']} -> {report['out']}.npz/.json")


@app.command("bench")
def bench_cmd(
    frames: Annotated[
        Path, typer.Option("--frames", help="Human keypoints (N, 21, 3) .npy, MediaPipe order.")
    ],
    hand: Annotated[str, typer.Option("--hand", help="Robot hand of the frames' side.")] = "xhand_right",
    checkpoint: Annotated[
        Path | None, typer.Option("--checkpoint", help="GeoRT checkpoint; default: shipped.")
    ] = None,
    limit: Annotated[int | None, typer.Option("--limit", min=1, help="Use the first N frames only.")] = None,
    repeats: Annotated[int, typer.Option("--repeats", min=1, help="Timed calls; report the fastest.")] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Retarget every frame in one batch and report accuracy, pinch, self-collision and speed.

    JSON keys: n, fingertip_err_mm, fingertip_err_p95_mm, geort_fingertip_err_mm, pinch_pairs,
    pinch_ok_frac, self_collision_frac, self_collision_open_frac, frames_per_second, seconds,
    cpu_seconds, frames_per_second_with_diagnostics, repeats.
    """
    from synmandex.human.keypoints import load_keypoints
    from synmandex.retarget.evaluate import bench_frames

    model, gmap = _map_for(hand, checkpoint)
    data = load_keypoints(frames)
    if limit is not None:
        data = data[:limit]
    rep = dataclasses.asdict(bench_frames(model, gmap, data, repeats=repeats))  # type: ignore[arg-type]
    if as_json:
        typer.echo(json.dumps(rep, indent=2))
        return
    for k, v in rep.items():
        typer.echo(f"{k}: {v}")


def register(root: typer.Typer) -> None:
    """Add the ``retarget`` command group to ``root``."""
    root.add_typer(app, name="retarget")
