"""The prior ablation of ``synmandex generate`` (issue [generate]), printed as JSON.

One instance of each class of the paper's manifest (``build_manifest()``, the first instance
per class: 25 objects), the same budget (seeds, iterations, mode) for ``--prior human``,
``random`` and ``retarget-only``. Per prior: the funnel and, over the candidates that reached
grounding, FC %, contact %, penetration; IK % and lift % over all proposals and over the
stage before; the paper's rates (``paper_rates``, percent: FC among optimised, IK and lift
among grounded, ..., :class:`~synmandex.dataset.rates.FunnelRates`); admitted per object;
wall seconds, and object seconds per admitted demonstration; the keypoint human-likeness
(``humanlike``, docs/metrics.md: mean and median mm to the nearest held-out synthesised human
grasps of the same object, lower is more human-like) of the admitted, the grounded and all
candidates, per object too, and with both ``human`` and ``random`` rows their object-by-object
comparison (``humanlike_human_vs_random``: over the objects where both admit, the mean of the
per-object means and on how many the human prior scores lower); ``--no-humanlike`` skips it
(the reference sets are cached). ``--set PATH=VALUE`` (repeatable) changes one field of every
row's ``GenerateConfig`` by its dotted path, e.g. ``--set arm_approach=held``
for an A/B of one setting in the same session. Runs resume (``--out`` keeps them; a changed
setting changes the config hash, so use another ``--out``), so an interrupted benchmark
continues where it stopped.

    OMP_NUM_THREADS=1 python benchmarks/bench_generate.py --seeds 24 --out bench_out/generate
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import first_instances, machine


def humanlike(run: Path) -> dict[str, Any]:
    """The keypoint human-likeness summary of a run (synmandex.metrics.humanlike)."""
    from synmandex.metrics.humanlike import score_run

    return score_run(run).summary()


def rows(run: Path) -> dict[str, Any]:
    from synmandex.dataset import open_dataset
    from synmandex.dataset.schema import funnel_counts

    ds = open_dataset(run)
    entries = [ds.entry(n) for n in ds.objects]
    labels = np.concatenate([e.first_failed for e in entries])
    f = funnel_counts(labels)
    g1 = np.concatenate([e.metrics["g1"] for e in entries])
    pen = np.concatenate([e.metrics["pen_mm"] for e in entries])
    links = np.concatenate([e.metrics["n_contact_links"] for e in entries])
    ok = np.isfinite(g1)  # candidates that reached grounding

    def pct(a: float, b: float) -> float | None:
        return round(100.0 * a / b, 2) if b else None

    from synmandex.dataset.rates import FunnelRates

    rates = FunnelRates.total(ds.rates(n) for n in ds.objects)
    seconds = sum(float(e.provenance["seconds"]["total"]) for e in entries)
    per_object = {e.name: int((e.first_failed == "").sum()) for e in entries}
    return {
        "paper_rates": {k: None if v is None else round(100.0 * v, 2) for k, v in rates.rates().items()},
        "object_seconds_per_admitted": round(seconds / f["lift_admitted"], 2) if f["lift_admitted"] else None,
        "admitted_per_object": per_object,
        "objects": len(entries),
        "object_seconds_sum": round(sum(float(e.provenance["seconds"]["total"]) for e in entries), 1),
        "funnel": f,
        "fc_pct": pct(float((g1[ok] > 0).sum()), float(ok.sum())),
        "contact_pct": pct(float((links[ok] >= 3).sum()), float(ok.sum())),
        "pen_median_mm": round(float(np.median(pen[ok])), 3) if ok.any() else None,
        "pen_mean_mm": round(float(np.mean(pen[ok])), 3) if ok.any() else None,
        "grounded_pct": pct(f["grounded"], f["proposals"]),
        "stable_pct": pct(f["stable"], f["proposals"]),
        "ik_pct": pct(f["ik_valid"], f["proposals"]),
        "ik_of_stable_pct": pct(f["ik_valid"], f["stable"]),
        "lift_pct": pct(f["lift_admitted"], f["proposals"]),
        "lift_of_ik_pct": pct(f["lift_admitted"], f["ik_valid"]),
    }


def with_overrides(cfg: Any, settings: list[str]) -> Any:
    """``cfg`` with each ``PATH=VALUE`` of ``settings`` set (dotted path, JSON or plain-string value).

    Raises:
        SystemExit: a setting without ``=``; ConfigError: an unknown path or a bad value.
    """
    from synmandex.errors import ConfigError

    if not settings:
        return cfg
    data = cfg.to_dict()
    for item in settings:
        path, eq, text = item.partition("=")
        if not eq:
            raise SystemExit(f"--set expects PATH=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        node = data
        *parents, leaf = path.split(".")
        if parents[:1] == ["arm"] and data.get("arm") is None:  # the mode's default arm layout
            data["arm"] = cfg.arm_config.to_dict()
        for key in parents:
            if not isinstance(node.get(key), dict):
                raise ConfigError(f"--set {path}: {key!r} is not a config section here")
            node = node[key]
        if leaf not in node:
            raise ConfigError(f"--set {path}: no field {leaf!r}; fields: {sorted(node)}")
        node[leaf] = value
    return type(cfg).from_dict(data)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--mode", default="bimanual")
    ap.add_argument("--classes", type=int, default=25)
    ap.add_argument("--only", default=None, help="comma-separated class names among those (mug,phone,...)")
    ap.add_argument("--priors", default="human,random,retarget-only")
    ap.add_argument("--checkpoint", default=None, help="a prior checkpoint instead of the shipped one")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("bench_out/generate"))
    ap.add_argument("--no-humanlike", action="store_true", help="skip the human-likeness scores")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override one GenerateConfig field by its dotted path (JSON value), e.g. grasp.energy.w_fc=300",
    )
    args = ap.parse_args()

    from synmandex.pipeline.config import GenerateConfig
    from synmandex.pipeline.run import generate

    objects = first_instances(args.classes)
    if args.only is not None:
        want = args.only.split(",")
        unknown = sorted(set(want) - {o.split("/")[0] for o in objects})
        if unknown:
            ap.error(f"--only: unknown classes {unknown}; known: {[o.split('/')[0] for o in objects]}")
        objects = [o for o in objects if o.split("/")[0] in want]
    out: dict[str, Any] = {"machine": machine(), "objects": objects, "seeds": args.seeds, "mode": args.mode}
    for prior in args.priors.split(","):
        cfg = GenerateConfig(mode=args.mode, prior=prior, seeds=args.seeds)  # type: ignore[arg-type]
        if args.checkpoint is not None:
            cfg = dataclasses.replace(
                cfg, proposals=dataclasses.replace(cfg.proposals, checkpoint=args.checkpoint)
            )
        if args.iterations is not None:
            g = cfg.grasp
            opt = dataclasses.replace(g.optimizer, iterations=args.iterations)
            cfg = dataclasses.replace(cfg, grasp=dataclasses.replace(g, optimizer=opt))
        cfg = with_overrides(cfg, args.set)
        run = args.out / prior
        t0 = time.perf_counter()
        s = generate(objects, cfg, run, resume=True, workers=args.workers, html=False)
        out[prior] = rows(run) | {"seconds_this_call": round(time.perf_counter() - t0, 1),
                                  "resumed_objects": len(s.skipped)}  # fmt: skip
        if not args.no_humanlike:
            t1 = time.perf_counter()
            out[prior]["humanlike"] = humanlike(run) | {"seconds": round(time.perf_counter() - t1, 1)}
        print(json.dumps({prior: out[prior]}), flush=True)
    if not args.no_humanlike and "human" in out and "random" in out:
        from synmandex.metrics.humanlike import paired_comparison

        a, b = out["human"]["humanlike"], out["random"]["humanlike"]
        out["humanlike_human_vs_random"] = {g: paired_comparison(a, b, g) for g in ("admitted", "grounded")}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
