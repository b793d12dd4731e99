"""``synmandex prior ...``: train the human pre-grasp diffusion prior and sample from it."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Annotated, Any

import typer

CACHE_HELP = "Objects cache folder (default $SYNMANDEX_CACHE/objects or ~/.cache/synmandex/objects)."


def _checkpoint(path: Path | None) -> Path:
    from synmandex.human.prior.dataset import default_checkpoint

    return path if path is not None else default_checkpoint()


def _up_to_date(out: Path, cfg: Any, data_hash: str, num_labels: int) -> bool:
    """True if ``out`` was trained with ``cfg`` on ``data_hash``; DatasetError for other data/settings."""
    from synmandex.errors import DatasetError
    from synmandex.human.prior.model import load_checkpoint

    old = load_checkpoint(out)

    def key(c: Any) -> tuple[Any, ...]:
        return (c.train, c.schedule, c.network.point_dims, c.network.hidden, c.network.num_blocks)

    same_cfg = old.config.network.num_labels == num_labels and key(old.config) == key(cfg)
    if old.data_hash != data_hash or not same_cfg:
        what = "other data" if old.data_hash != data_hash else "other settings"
        raise DatasetError(
            f"{out} exists and was trained on {what} (data hash {old.data_hash}, this data "
            f"{data_hash}); pass --overwrite to replace it"
        )
    return True


def register(app: typer.Typer) -> None:
    """Add the ``prior`` command group to ``app``."""
    prior = typer.Typer(
        help="The object-conditioned diffusion prior over human pre-grasps.", no_args_is_help=True
    )
    _add_train_commands(prior)
    _add_sample_commands(prior)
    app.add_typer(prior, name="prior")


def _add_train_commands(prior: typer.Typer) -> None:
    """``prior train`` and ``prior split``."""

    @prior.command("train")
    def train_cmd(
        data: Annotated[
            Path, typer.Option("--data", help="Folder of grasp sets ('synmandex human synthesize').")
        ],
        out: Annotated[Path, typer.Option("--out", help="Checkpoint file to write (.pt).")],
        device: str = typer.Option("cpu", "--device", help="Torch device: cpu, cuda, cuda:1, ..."),
        seed: int = typer.Option(0, "--seed", help="Seed of the initialisation and of every batch."),
        steps: int = typer.Option(0, "--steps", help="Optimiser steps (0: from --epochs)."),
        epochs: float = typer.Option(100.0, "--epochs", help="Passes over the data when --steps is 0."),
        batch_size: int = typer.Option(256, "--batch-size"),
        lr: float = typer.Option(1e-3, "--lr", help="AdamW learning rate (cosine-decayed to 10%)."),
        hidden: int = typer.Option(256, "--hidden", help="Width of the denoiser blocks."),
        blocks: int = typer.Option(4, "--blocks", help="Residual blocks of the denoiser."),
        point_dims: str = typer.Option("32,64,128", "--point-dims", help="PointNet widths."),
        num_points: int = typer.Option(256, "--points", help="Object points per object and step."),
        diffusion_steps: int = typer.Option(1000, "--diffusion-steps", help="T of the noise schedule."),
        overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing checkpoint."),
        cache_dir: Annotated[Path | None, typer.Option("--cache-dir", help=CACHE_HELP)] = None,
        as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    ) -> None:
        """Train the prior on a folder of synthesised (or GRAB-derived) grasp sets.

        The checkpoint stores the config and the hash of the training data. An existing
        checkpoint with the same config and data hash is kept ("up to date"); one trained on
        other data or settings is an error unless --overwrite.
        JSON keys: n_vectors, n_objects, labels, steps, final_loss, seconds, data_hash, out.
        """
        from synmandex.environment import check_torch_device
        from synmandex.errors import ShapeError
        from synmandex.human.prior.dataset import load_training_data
        from synmandex.human.prior.ddpm import ScheduleConfig
        from synmandex.human.prior.model import (
            PriorConfig,
            TrainConfig,
            save_checkpoint,
            train_prior,
        )
        from synmandex.human.prior.network import NetworkConfig

        try:
            dims = tuple(int(x) for x in point_dims.split(",") if x)
        except ValueError as exc:
            raise ShapeError(f"--point-dims must be comma-separated integers, got {point_dims!r}") from exc
        if steps < 0 or epochs <= 0:
            raise ShapeError(f"--steps must be >= 0 and --epochs > 0, got {steps} and {epochs}")
        check_torch_device(device)
        t_load = time.perf_counter()
        prior_data = load_training_data(data, cache_dir=cache_dir)
        load_s = time.perf_counter() - t_load
        n = prior_data.features.shape[0]
        n_steps = steps or max(1, math.ceil(epochs * n / batch_size))
        cfg = PriorConfig(
            network=NetworkConfig(point_dims=dims, hidden=hidden, num_blocks=blocks),
            schedule=ScheduleConfig(num_steps=diffusion_steps),
            train=TrainConfig(steps=n_steps, batch_size=batch_size, lr=lr, num_points=num_points, seed=seed),
        )
        data_hash = prior_data.content_hash()
        if out.exists() and not overwrite and _up_to_date(out, cfg, data_hash, len(prior_data.label_names)):
            typer.echo(f"{out} is up to date (data hash {data_hash}, same settings)", err=as_json)
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn("training prior"),
            BarColumn(),
            TextColumn("{task.completed}/{task.total} loss {task.fields[loss]:.4f}"),
            TimeRemainingColumn(),
            disable=as_json,
        ) as progress:
            task = progress.add_task("train", total=n_steps, loss=float("nan"))

            def tick(step: int, loss: float) -> None:
                progress.update(task, completed=step, loss=loss)

            model, report = train_prior(prior_data, cfg, device=device, progress=tick)
        save_checkpoint(model, out)
        summary: dict[str, Any] = {
            "n_vectors": n,
            "n_objects": len(prior_data.object_names),
            "labels": len(prior_data.label_names),
            "steps": report.steps,
            "final_loss": round(report.final_loss, 5),
            "seconds": round(report.seconds, 1),
            "load_seconds": round(load_s, 1),
            "data_hash": report.data_hash,
            "out": str(out),
        }
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        typer.echo(
            f"trained on {n} pre-grasps of {summary['n_objects']} objects ({summary['labels']} labels): "
            f"{report.steps} steps in {summary['seconds']} s, loss {summary['final_loss']}"
        )
        typer.echo(f"  wrote {out} (data hash {report.data_hash})")

    @prior.command("split")
    def split_cmd(
        manifest: Annotated[Path, typer.Option("--manifest", help="Object manifest JSON.")],
        out_dir: Annotated[Path, typer.Option("--out-dir", help="Writes train.json and heldout.json here.")],
        train_per_class: int = typer.Option(2, "--train-per-class", help="First instances per class."),
        heldout_per_class: int = typer.Option(1, "--heldout-per-class", help="Last instances per class."),
    ) -> None:
        """Split a manifest by instance: per class the first N train, the last M are held out."""
        from synmandex.errors import AssetNotFoundError
        from synmandex.human.prior.dataset import split_by_instance
        from synmandex.objects.manifest import Manifest

        if not manifest.is_file():
            raise AssetNotFoundError(f"manifest not found: {manifest}")
        split = split_by_instance(Manifest.load(manifest), train_per_class, heldout_per_class)
        out_dir.mkdir(parents=True, exist_ok=True)
        split.train.save(out_dir / "train.json")
        split.heldout.save(out_dir / "heldout.json")
        typer.echo(
            f"wrote {out_dir}/train.json ({len(split.train.entries)} objects) and "
            f"heldout.json ({len(split.heldout.entries)} objects)"
        )


def _add_sample_commands(prior: typer.Typer) -> None:
    """``prior sample`` and ``prior info``."""

    @prior.command("sample")
    def sample_cmd(
        obj_name: Annotated[str, typer.Option("--object", help="Library name (mug, mug/7) or a mesh file.")],
        out: Annotated[
            Path | None, typer.Option("--out", help="Write the grasp set to FILE.npz/.json.")
        ] = None,
        n: int = typer.Option(240, "-n", "--n", help="Grasps to draw (bimanual: pairs)."),
        bimanual: bool = typer.Option(False, "--bimanual", help="Draw two-hand grasps."),
        checkpoint: Annotated[
            Path | None, typer.Option("--checkpoint", help="Prior checkpoint (default: the shipped one).")
        ] = None,
        seed: int = typer.Option(0, "--seed", help="Seed of the labels and the initial noise."),
        steps: int = typer.Option(20, "--steps", help="DDIM steps."),
        project_steps: int = typer.Option(40, "--project-steps", help="Skin projection steps (0: off)."),
        device: str = typer.Option("cpu", "--device"),
        cache_dir: Annotated[Path | None, typer.Option("--cache-dir", help=CACHE_HELP)] = None,
        as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    ) -> None:
        """Draw pre-grasps for an object; they are written as a human grasp set.

        JSON keys: n (grasps), n_rows (hands), seconds (sampling incl. projection and
        measurements, after loading), pen_le_5mm_frac, within_3cm_frac, both_frac,
        type_counts, and raw_* (the same before the projection), prepare_seconds.
        """
        import torch

        from synmandex.errors import ShapeError
        from synmandex.human.prior.model import load_checkpoint
        from synmandex.human.prior.pregrasp import ProjectConfig, pregrasp_quality, sample_pregrasps
        from synmandex.human.synthesis import save_grasp_set
        from synmandex.objects import prepare

        if n < 1 or steps < 1 or project_steps < 0:
            raise ShapeError(
                f"need -n >= 1, --steps >= 1, --project-steps >= 0; got {n}, {steps}, {project_steps}"
            )
        from synmandex.environment import check_torch_device

        model = load_checkpoint(_checkpoint(checkpoint), device=check_torch_device(device))
        t0 = time.perf_counter()
        obj = prepare(obj_name, cache_dir=cache_dir)
        prep_s = time.perf_counter() - t0
        torch.set_num_threads(max(1, torch.get_num_threads()))
        t1 = time.perf_counter()
        gen = torch.Generator(device=device).manual_seed(seed)
        res = sample_pregrasps(
            model, obj, n, gen, bimanual=bimanual, num_steps=steps, project=ProjectConfig(steps=project_steps)
        )
        q, q_raw = pregrasp_quality(res.grasps, obj), pregrasp_quality(res.raw, obj)
        seconds = time.perf_counter() - t1
        if out is not None:
            save_grasp_set(res.grasps, out)
        report: dict[str, Any] = {
            "n": n,
            "n_rows": q.n_rows,
            "seconds": round(seconds, 3),
            "pen_le_5mm_frac": round(q.pen_le_5mm_frac, 4),
            "within_3cm_frac": round(q.within_3cm_frac, 4),
            "both_frac": round(q.both_frac, 4),
            "raw_pen_le_5mm_frac": round(q_raw.pen_le_5mm_frac, 4),
            "raw_within_3cm_frac": round(q_raw.within_3cm_frac, 4),
            "raw_both_frac": round(q_raw.both_frac, 4),
            "type_counts": res.grasps.type_counts(),
            "prepare_seconds": round(prep_s, 2),
        }
        if as_json:
            typer.echo(json.dumps(report, indent=2))
            return
        typer.echo(
            f"sampled {n} {'bimanual ' if bimanual else ''}pre-grasps on {obj.name} "
            f"in {report['seconds']} s: "
            f"penetration <= 5 mm {100 * q.pen_le_5mm_frac:.1f}%, within 3 cm {100 * q.within_3cm_frac:.1f}% "
            f"(before projection {100 * q_raw.pen_le_5mm_frac:.1f}%, {100 * q_raw.within_3cm_frac:.1f}%)"
        )
        typer.echo("  " + ", ".join(f"{k} {v}" for k, v in sorted(report["type_counts"].items())))
        if out is not None:
            typer.echo(f"  wrote {out.with_suffix('.npz')} and .json")

    @prior.command("info")
    def info_cmd(
        checkpoint: Annotated[
            Path | None, typer.Argument(help="Checkpoint (default: the shipped one).")
        ] = None,
        data: Annotated[
            Path | None, typer.Option("--data", help="Check the checkpoint was trained on this folder.")
        ] = None,
        cache_dir: Annotated[Path | None, typer.Option("--cache-dir", help=CACHE_HELP)] = None,
        as_json: bool = typer.Option(False, "--json"),
    ) -> None:
        """Print a checkpoint's config, labels and data hash; --data checks the hash (error if it differs)."""
        from synmandex.human.prior.dataset import load_training_data
        from synmandex.human.prior.model import load_checkpoint

        path = _checkpoint(checkpoint)
        expected = load_training_data(data, cache_dir=cache_dir).content_hash() if data is not None else None
        model = load_checkpoint(path, expected_data_hash=expected, strict=True)
        info = {
            "checkpoint": str(path),
            "data_hash": model.data_hash,
            "labels": list(model.label_names),
            "config": model.config.to_dict(),
            "parameters": sum(p.numel() for p in model.denoiser.parameters()),
        }
        if as_json:
            typer.echo(json.dumps(info, indent=2))
            return
        typer.echo(f"{path}: data hash {model.data_hash}, {info['parameters']} parameters")
        typer.echo(f"  labels: {', '.join(model.label_names)}")
        if expected is not None:
            typer.echo(f"  trained on {data} (hash matches)")
