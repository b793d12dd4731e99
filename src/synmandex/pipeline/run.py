"""The generation job over many objects: scheduling, atomic commits, resume, report.

:func:`generate` runs :func:`~synmandex.pipeline.funnel.generate_object` for every object
that is not yet in ``RUN_DIR/dataset.zarr`` (``resume``), in this process, in a local process
pool or as Ray tasks (``ray_address``), and commits each object's entry atomically as soon as
it arrives. Entries are computed in the workers and written only by this process, so a killed
run leaves whole objects or nothing. At the end it writes ``report.json`` (the admission
funnel per object and overall, and the objects that failed) and ``report.html``.

Every source is checked before the first object starts (:func:`check_sources`: library
names known, files present and of a supported format, ``seeds`` within
:data:`MAX_SEEDS`); an object that then cannot be prepared (a mesh that cannot be
repaired, no resting pose, CoACD crashing) is recorded as an :class:`ObjectFailure` and the
others go on. Worker processes die with the job (:func:`die_with_parent`).
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from synmandex._io import atomic_write
from synmandex.cputime import process_tree_cpu_seconds
from synmandex.dataset.schema import FUNNEL_STAGES, ObjectEntry
from synmandex.errors import AssetNotFoundError, ConfigError, DatasetError, SynmandexError
from synmandex.pipeline.config import GenerateConfig
from synmandex.pipeline.funnel import Progress, entry_name, generate_object
from synmandex.processes import die_with_parent

#: The most candidates per object a run accepts: the funnel holds every candidate's arrays in
#: memory at once, and the default run draws 240.
MAX_SEEDS = 100_000


@dataclasses.dataclass(frozen=True)
class ObjectFailure:
    """An object that could not be run: its entry name, source, the stage that failed, the
    error's type and message."""

    name: str
    source: str
    stage: str
    error: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        """The ``report.json`` ``failed`` record (without the name, its key)."""
        return {"source": self.source, "stage": self.stage, "error": self.error, "reason": self.reason}


#: ``on_object(name, entry_or_failure_or_None, done, total)``: called as each object is
#: committed, fails (an :class:`ObjectFailure`) or is skipped by ``resume`` (``None``).
OnObject = Callable[[str, ObjectEntry | ObjectFailure | None, int, int], None]


@dataclasses.dataclass(frozen=True)
class GenerateSummary:
    """What a :func:`generate` call did."""

    run_dir: Path
    objects: tuple[str, ...]  # entry names, in the order given
    generated: tuple[str, ...]  # computed by this call
    skipped: tuple[str, ...]  # already committed (resume)
    failed: tuple[ObjectFailure, ...]  # could not be prepared; not in the store
    funnel: dict[str, int]  # over every object of the run
    seconds: float
    report_json: Path
    report_html: Path | None

    def line(self) -> str:
        """The one-line summary the CLI prints."""
        f = self.funnel
        chain = " -> ".join(f"{k} {f[k]}" for k in FUNNEL_STAGES)
        failed = f", {len(self.failed)} failed" if self.failed else ""
        return (
            f"generate: {len(self.objects)} objects ({len(self.generated)} run, "
            f"{len(self.skipped)} resumed{failed}), "
            f"{chain}; {self.seconds:.1f} s; report: {self.report_html or self.report_json}"
        )


def resolve_objects(specs: Sequence[str]) -> list[str]:
    """Object sources from CLI arguments: library names (``mug``, ``mug/7``), mesh files, a
    manifest ``.json`` (a list of sources, or ``{"objects": [...]}``), or comma-separated
    lists of these. Duplicate entry names are rejected.

    Raises:
        AssetNotFoundError: a manifest that does not exist. DatasetError: a malformed manifest.
        ConfigError: no objects, or two sources with the same entry name.
    """
    out: list[str] = []
    for spec in specs:
        for item in (s.strip() for s in spec.split(",")):
            if not item:
                continue
            if item.endswith(".json"):
                p = Path(item)
                if not p.is_file():
                    raise AssetNotFoundError(f"manifest {p} does not exist")
                try:
                    data = json.loads(p.read_text())
                except json.JSONDecodeError as exc:
                    raise DatasetError(f"manifest {p} is not JSON: {exc}") from exc
                items = data.get("objects") if isinstance(data, dict) else data
                if not isinstance(items, list) or not all(isinstance(x, str) for x in items):
                    raise DatasetError(
                        f"manifest {p}: expected a list of object names or {{'objects': [...]}}"
                    )
                base = p.parent
                out += [str(base / x) if (base / x).suffix and (base / x).is_file() else x for x in items]
            else:
                out.append(item)
    if not out:
        raise ConfigError("no objects given: pass library names (mug,box), mesh files or a manifest.json")
    seen: dict[str, str] = {}
    for s in out:
        n = entry_name(s)
        if n in seen:
            raise ConfigError(f"objects {seen[n]!r} and {s!r} share the entry name {n!r}; rename one")
        seen[n] = s
    return out


def check_sources(sources: Sequence[str], config: GenerateConfig) -> None:
    """Refuse, before any work, what would fail for every object or stop the run part way:
    ``seeds`` above :data:`MAX_SEEDS`, unknown library names or seeds, and mesh files that
    are missing, directories, empty or of an unsupported format (every problem is listed).

    Raises:
        ConfigError: too many seeds, or the sources' problems, one per line.
    """
    from synmandex.objects import is_mesh_path, parse_name
    from synmandex.objects.loading import check_mesh_file

    if config.seeds > MAX_SEEDS:
        raise ConfigError(
            f"seeds={config.seeds} candidates per object is more than the limit of {MAX_SEEDS} "
            "(synmandex.pipeline.run.MAX_SEEDS; every candidate is held in memory); run fewer "
            "--seeds per object, or more objects"
        )
    problems: list[str] = []
    for s in sources:
        try:
            if is_mesh_path(s):
                check_mesh_file(s)
            else:
                parse_name(s)
        except SynmandexError as exc:
            problems.append(str(exc))
    if problems:
        head = f"{len(problems)} of {len(sources)} objects cannot be run (nothing was started)"
        raise ConfigError("\n  ".join([head, *problems]))


def run_meta(cfg: GenerateConfig) -> dict[str, Any]:
    """The run-level attributes of the store (checked on resume)."""
    from synmandex import __version__

    return {
        "config": cfg.to_dict(),
        "config_hash": cfg.config_hash(),
        "mode": cfg.mode,
        "prior": cfg.prior,
        "hands": list(cfg.hand_names),
        "package_version": __version__,
    }


def run_object(
    source: str, cfg: GenerateConfig, workers: int = 1, progress: Progress | None = None
) -> ObjectEntry | ObjectFailure:
    """:func:`~synmandex.pipeline.funnel.generate_object`, or the :class:`ObjectFailure` of an
    object that cannot be prepared (its preparation is cached, so the funnel reuses it).
    Errors of later stages propagate."""
    from synmandex.objects import prepare

    if progress:
        progress("prepare", 0, 1)
    try:
        prepare(source)
    except SynmandexError as exc:
        return ObjectFailure(entry_name(source), source, "prepare", type(exc).__name__, str(exc))
    return generate_object(source, cfg, workers=workers, progress=progress)


def _task(source: str, cfg_json: str, workers: int) -> ObjectEntry | ObjectFailure:
    """One object in a worker process (pool or Ray)."""
    return run_object(source, GenerateConfig.from_json(cfg_json), workers=workers)


def generate(
    objects: Sequence[str],
    config: GenerateConfig,
    out: str | Path,
    resume: bool = False,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: Progress | None = None,
    on_object: OnObject | None = None,
    html: bool = True,
) -> GenerateSummary:
    """Generate the dataset of ``objects`` into ``out`` (module docstring).

    Args:
        objects: object sources (see :func:`resolve_objects`).
        config: the run's settings.
        out: the run folder (created).
        resume: skip objects already committed (their sources are not checked: a mesh file
            moved after its object was committed does not stop the run); without it, a folder
            that already holds entries is refused.
        workers: processes (default: one per usable core). With several objects the objects
            run in parallel, one process each; with one object its simulation stages use them.
        ray_address: run objects as Ray tasks on this cluster (``"local"``: a local instance).
        progress: per-stage callback for objects run in this process.
        on_object: called as each object is committed or skipped.
        html: also write ``report.html`` (renders).

    Raises:
        ConfigError: a run folder with entries and no ``resume``, or one written with other
            settings; sources that cannot be run (:func:`check_sources`).
            DatasetError: a ``dataset.zarr`` in ``out`` that synmandex cannot
            recognise as its own (someone's files, a lost root ``zarr.json``), or a
            ``report.json`` / ``report.html`` it did not write; refused before any work, nothing
            touched. OptionalDependencyError: ``ray_address`` without the ``ray`` extra.
    """
    from synmandex.dataset import DatasetWriter
    from synmandex.dataset.report import REPORT_HTML, REPORT_JSON, check_report_target
    from synmandex.dataset.store import committed_names
    from synmandex.sim.evaluate import default_workers

    t0, cpu0 = time.perf_counter(), process_tree_cpu_seconds()
    sources = resolve_objects(objects)
    run_dir = Path(out)
    # resume: committed objects are not recomputed, so their sources need not exist any more
    # (the writer checks the committed objects themselves against their seals)
    committed = committed_names(run_dir) if resume else set()
    check_sources([s for s in sources if entry_name(s) not in committed], config)
    for report_name in (REPORT_JSON, REPORT_HTML) if html else (REPORT_JSON,):
        check_report_target(run_dir / report_name)  # before any work: refuse a folder with foreign reports
    names = [entry_name(s) for s in sources]
    generated: list[str] = []
    failed: list[ObjectFailure] = []
    with DatasetWriter(run_dir, run_meta(config)) as writer:
        finished = writer.finished()
        if finished and not resume:
            raise ConfigError(
                f"{run_dir} already holds {len(finished)} objects ({', '.join(sorted(finished)[:5])}); "
                "pass --resume to continue that run, or choose a new --out"
            )
        todo = [s for s, n in zip(sources, names, strict=True) if n not in finished]
        skipped = tuple(n for n in names if n in finished)
        total = len(sources)
        done = 0
        for n in skipped:
            done += 1
            if on_object:
                on_object(n, None, done, total)
        n_workers = default_workers() if workers is None else max(1, int(workers))
        cfg_json = config.to_json()

        def commit(result: ObjectEntry | ObjectFailure) -> None:
            nonlocal done
            if isinstance(result, ObjectFailure):
                failed.append(result)
            else:
                writer.write_object(result)
                generated.append(result.name)
            done += 1
            if on_object:
                on_object(result.name, result, done, total)

        if ray_address is not None:
            _run_ray(todo, cfg_json, ray_address, commit)
        elif len(todo) <= 1 or n_workers == 1:
            for s in todo:
                commit(run_object(s, config, workers=n_workers, progress=progress))
        else:
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=min(n_workers, len(todo)), mp_context=ctx, initializer=die_with_parent
            ) as pool:
                pending: set[Future[ObjectEntry | ObjectFailure]] = {
                    pool.submit(_task, s, cfg_json, 1) for s in todo
                }
                while pending:
                    ready, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in ready:
                        commit(f.result())
    seconds = time.perf_counter() - t0
    # CPU of the whole job, unknown for Ray tasks and for objects committed by an earlier invocation
    cpu = None if ray_address is not None or skipped else process_tree_cpu_seconds() - cpu0
    report = write_report(run_dir, config, seconds, cpu, failed)
    html_path = None
    if html:
        from synmandex.dataset.report import write_report_html

        html_path = write_report_html(run_dir)
    return GenerateSummary(
        run_dir=run_dir,
        objects=tuple(names),
        generated=tuple(generated),
        skipped=skipped,
        failed=tuple(failed),
        funnel=dict(report["funnel"]),
        seconds=seconds,
        report_json=run_dir / "report.json",
        report_html=html_path,
    )


def _run_ray(
    todo: Sequence[str], cfg_json: str, address: str, commit: Callable[[ObjectEntry | ObjectFailure], None]
) -> None:
    from synmandex._optional import require

    ray = require("ray", "ray", "running objects as Ray tasks (--ray)")
    started = False
    if not ray.is_initialized():
        ray.init(
            address=None if address == "local" else address, include_dashboard=False, log_to_driver=False
        )
        started = True
    try:
        remote = ray.remote(_task)
        pending = [remote.remote(s, cfg_json, 1) for s in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            commit(ray.get(ready[0]))
    finally:
        if started:
            ray.shutdown()


def write_report(
    run_dir: Path,
    config: GenerateConfig,
    seconds: float,
    cpu_seconds: float | None = None,
    failed: Sequence[ObjectFailure] = (),
) -> dict[str, Any]:
    """Write ``report.json`` from the stored entries and the objects that ``failed``
    (``failed``: entry name -> :meth:`ObjectFailure.to_dict`), atomically; returns it."""
    from synmandex.dataset import open_dataset
    from synmandex.dataset.report import REPORT_JSON, check_report_target, report_json

    cpu = None if cpu_seconds is None else round(cpu_seconds, 3)
    report = report_json(
        open_dataset(run_dir), seconds=round(seconds, 3), config=config.to_dict(), cpu_seconds=cpu
    )
    report["failed"] = {f.name: f.to_dict() for f in failed}
    check_report_target(run_dir / REPORT_JSON)
    atomic_write(run_dir / REPORT_JSON, lambda p: p.write_text(json.dumps(report, indent=2) + "\n"))
    return report
