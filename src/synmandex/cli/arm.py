"""``synmandex arm``: the UR5e + XHand scene, GeoRT-IK and grasp-and-lift rollouts."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer


def _layout(name: str):  # type: ignore[no-untyped-def]
    from synmandex.arm import ArmConfig, default_layout

    return ArmConfig(layout=default_layout(name))


def register(app: typer.Typer) -> None:
    """Add the ``arm`` command group to ``app``."""
    arm = typer.Typer(help="UR5e + XHand arms: layouts, IK, grasp-and-lift rollouts.", no_args_is_help=True)
    app.add_typer(arm, name="arm")

    @arm.command("show")
    def show_cmd(
        layout: Annotated[str, typer.Option("--layout", help="bimanual, right or left.")] = "bimanual",
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    ) -> None:
        """The layout: table, arms (base pose, hand, connector), UR5e parameters and capsules."""
        from synmandex.arm import build_arms, ur5e_spec

        cfg = _layout(layout)
        spec = ur5e_spec()
        out = {
            "layout": cfg.layout.to_dict(),
            "arm": {
                "name": spec.name,
                "dh": {"d": spec.d, "a": spec.a, "alpha": spec.alpha},
                "joints": [
                    {"name": n, "lower": lo, "upper": hi}
                    for n, lo, hi in zip(spec.joint_names, spec.lower, spec.upper, strict=True)
                ],
                "num_capsules": len(spec.capsules),
            },
            "arms": [
                {
                    "name": a.name,
                    "hand": a.hand.name,
                    "dof": a.num_dof,
                    "T_world_base": a.T_world_base.round(6).tolist(),
                    "T_flange_wrist": a.T_flange_wrist.round(6).tolist(),
                }
                for a in build_arms(cfg.layout)
            ],
        }
        if as_json:
            typer.echo(json.dumps(out, indent=2))
            return
        typer.echo(
            f"layout {layout}: table top at {cfg.layout.table_height} m, object near {cfg.layout.object_xy}"
        )
        for a in build_arms(cfg.layout):
            x, y = a.T_world_base[0, 3], a.T_world_base[1, 3]
            typer.echo(f"  {a.name}: {a.hand.name}, {a.num_dof} DoF, base at ({x:.3f}, {y:.3f})")

    @arm.command("ik")
    def ik_cmd(
        n: Annotated[int, typer.Option("--n", min=1, help="Random reachable targets.")] = 240,
        mode: Annotated[str, typer.Option("--mode", help="geort or wrist.")] = "geort",
        seed: Annotated[int, typer.Option("--seed")] = 0,
        as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    ) -> None:
        """Solve IK for wrist targets made from random arm configurations (right arm, no table)."""
        import dataclasses

        import torch

        from synmandex.arm import SceneGeometry, build_arms, build_ik_problem, solve_ik
        from synmandex.errors import check_choice

        check_choice("mode", mode, ("geort", "wrist"))
        cfg = _layout("right")
        a = build_arms(cfg.layout)[0]
        g = torch.Generator().manual_seed(seed)
        q = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
        T = a.wrist_pose(q)
        qh = a.hand.sample_q(n, g)
        ik = dataclasses.replace(cfg.ik, mode=mode)
        res = solve_ik(build_ik_problem([a], [T], [qh], SceneGeometry(-10.0), ik), g)
        r = res.arms[0]
        out = {
            "n": n,
            "mode": mode,
            "solved_rate": float(res.valid.float().mean()),
            "wrist_err_mm_max": float(r.wrist_pos_err_m.max()) * 1e3,
            "wrist_err_deg_max": float(r.wrist_rot_err_deg.max()),
            "keypoint_err_mm_mean": float(r.keypoint_err_m.mean()) * 1e3,
            "seconds": res.seconds,
        }
        typer.echo(json.dumps(out, indent=2) if as_json else " ".join(f"{k}={v}" for k, v in out.items()))

    @arm.command("rollout")
    def rollout_cmd(
        grasp_dir: Annotated[Path, typer.Argument(help="A grasp run folder, or a folder of them.")],
        layout: Annotated[str, typer.Option("--layout", help="bimanual, right or left.")] = "bimanual",
        valid_only: Annotated[
            bool, typer.Option("--valid-only", help="Only candidates whose gate is true.")
        ] = False,
        limit: Annotated[
            int | None, typer.Option("--limit", min=1, help="At most this many per run.")
        ] = None,
        out: Annotated[Path | None, typer.Option("--out", help="Write rollouts.npz/json here.")] = None,
        as_json: Annotated[
            bool, typer.Option("--json", help="Print the summary as one JSON object.")
        ] = False,
    ) -> None:
        """Grasp-and-lift rollouts; JSON keys: n, ik_rate, lift_rate, failures, seconds,
        rollouts_per_second."""
        from synmandex.arm.rollout import save_rollouts
        from synmandex.arm.run import merge_summaries, rollout_runs

        cfg = _layout(layout)
        runs, seconds = rollout_runs(grasp_dir, cfg, valid_only=valid_only, limit=limit)
        summary = merge_summaries(runs, seconds)
        if out is not None:
            for r in runs:
                save_rollouts(out / r.path.name, r.results, {"object": r.object, "source": str(r.path)})
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        typer.echo(
            f"{summary['n']} rollouts: IK {summary['ik_rate']:.3f}, lift {summary['lift_rate']:.3f}, "
            f"failures {summary['failures']} ({seconds:.1f} s)"
        )
