"""Parameter sweeps: a TOML grid of configurations x seeds, run in parallel, aggregated.

A sweep spec (see ``docs/sweeps.md``)::

    [sweep]
    scenario = "sc2"            # a preset of rps_pivot.studies.scenarios
    seeds = 10                  # seeds 0..9, or an explicit list [0, 5, 7]
    [sweep.base]                # optional ScenarioConfig overrides for every run
    max_iterations = 6000
    [sweep.base.controller]
    pivot_range_noise = 0.01
    [grid]                      # the cartesian product of these lists
    n_robots = [2, 6, 11, 16]
    "controller.pivot_bearing_noise" = [0.0, 0.05]

Every (grid cell, seed) is an independent job whose id is a readable prefix plus a hash of its full
canonical config, so a changed default never reuses a stale result. Each finished job is written
atomically to ``OUT/runs/<id>.json`` by the driver as it completes; re-running skips runs whose
JSON parses, so a killed sweep loses only the jobs in flight. ``OUT/results.csv`` holds, per grid
cell, the mean, standard deviation and 95% t-interval of every numeric summary metric.

The spec is :mod:`rps_pivot.studies.sweep_spec`'s, the stored runs and their aggregation
:mod:`rps_pivot.studies.sweep_records`'; this module runs the jobs (:func:`run_sweep`) and is
the ``rps-pivot sweep`` command (:func:`add_arguments`, :func:`run`).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.metrics import jsonable

from .sweep_records import (
    aggregate,
    clean_temporaries,
    load_records,
    read_record,
    runs_dir,
    write_record,
)
from .sweep_spec import RECORD_VERSION, Job, SweepSpec, load_spec

logger = logging.getLogger(__name__)

HELP = "run a parameter sweep (grid x seeds) in parallel and aggregate its metrics"

#: Summary fields that measure the machine, not the run; excluded when comparing runs.
WALL_CLOCK_FIELDS = ("wall_seconds", "steps_per_second", "qp_seconds_per_step")
#: Series that measure the machine (RunResult.series), likewise excluded.
WALL_CLOCK_SERIES = ("qp_seconds",)
#: Iterations between two samples of the stored area curve.
AREA_EVERY = 10


# ---------------------------------------------------------------------------------------------
# Running one job (in a worker process)


def execute(job: Job) -> dict[str, Any]:
    """Run one job and return its JSON-able record (config, summary, downsampled area curve)."""
    from .scenarios import run_local

    result = run_local(job.scenario)
    area = np.asarray(result.series["area"], dtype=float)
    ks = np.arange(0, area.size, AREA_EVERY)
    if area.size and ks[-1] != area.size - 1:
        ks = np.append(ks, area.size - 1)
    return jsonable(
        {
            "id": job.id,
            "version": RECORD_VERSION,
            "cell": dict(job.cell),
            "seed": job.seed,
            "config": job.config,
            "summary": result.summary,
            "area_curve": {"k": ks.tolist(), "area": area[ks].tolist()},
        }
    )


def _execute_safe(job: Job) -> tuple[str, dict[str, Any] | None, str | None]:
    """``execute`` that returns an error string instead of raising, so one bad run is isolated."""
    try:
        return job.id, execute(job), None
    except Exception as exc:  # a failed run is reported, and retried by the next invocation
        return job.id, None, f"{type(exc).__name__}: {exc}"


# ---------------------------------------------------------------------------------------------
# Backends: each yields (job id, record or None, error or None) as jobs complete


def local_backend(jobs: Sequence[Job], n_jobs: int) -> Iterator[tuple]:
    """Run ``jobs`` on ``n_jobs`` loky workers (1: in-process), yielding ``(id, record, error)``
    as each completes; a job that raises gives ``record`` None and the error's text."""
    from joblib import Parallel, delayed

    if n_jobs == 1:  # in-process: no worker start-up, the reference for speed-ups
        for job in jobs:
            yield _execute_safe(job)
        return
    parallel = Parallel(n_jobs=n_jobs, backend="loky", return_as="generator_unordered")
    yield from parallel(delayed(_execute_safe)(job) for job in jobs)


def _dask_backend(
    jobs: Sequence[Job], scheduler: str | None, local_workers: int | None
) -> Iterator[tuple]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ValueError(
            "the Dask backend needs dask[distributed]: pip install 'rps-pivot[dask]'"
        ) from None
    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"cannot connect to Dask scheduler {scheduler!r}: {exc}") from None
        else:
            cluster = LocalCluster(
                n_workers=local_workers or os.cpu_count() or 1,
                threads_per_worker=1,  # one run per process: the shim holds process state
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        try:
            futures = [client.submit(_execute_safe, job, pure=False) for job in jobs]
            for future in as_completed(futures):
                yield future.result()
                future.release()
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------------------------
# Driver


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did: counts of jobs and where the table went."""

    total: int
    skipped: int
    computed: int
    failed: dict[str, str]
    table: Path | None

    def line(self) -> str:
        where = f" -> {self.table}" if self.table is not None else ""
        return (
            f"sweep: {self.total} runs: {self.skipped} skipped, {self.computed} computed, "
            f"{len(self.failed)} failed{where}"
        )


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    progress: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> SweepReport:
    """Run every job of ``spec`` not yet stored under ``out``, then aggregate.

    Parameters
    ----------
    jobs : local worker processes (default: all cores); ignored with a Dask backend.
    scheduler : address of a running Dask scheduler.
    dask_local : start a Dask LocalCluster with this many workers (0: all cores).
    progress : show a tqdm bar with ETA on stderr, when stderr is a terminal (never into a
        pipe or a log file).
    on_record : called in the driver with each new record after it is written.

    Examples
    --------
    >>> import tempfile
    >>> from rps_pivot.studies.sweep import run_sweep
    >>> from rps_pivot.studies.sweep_spec import parse_spec
    >>> spec = parse_spec(
    ...     {
    ...         "sweep": {"scenario": "sc2", "base": {"n_robots": 3, "max_iterations": 20}},
    ...         "grid": {"safety": ["apf", "cbf"]},
    ...     }
    ... )
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     first = run_sweep(spec, folder, jobs=1, progress=False)
    ...     again = run_sweep(spec, folder, jobs=1, progress=False)  # stored runs are kept
    >>> (first.total, first.computed, first.failed), (again.skipped, again.computed)
    ((2, 2, {}), (2, 0))
    """
    from tqdm import tqdm

    if scheduler is not None and dask_local is not None:
        raise ValueError("give either scheduler or dask_local, not both")
    if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    out = Path(out)
    folder = runs_dir(out)  # made with the first record, so a failed start leaves nothing
    clean_temporaries(out)
    clean_temporaries(folder)
    all_jobs = spec.jobs()
    pending = [j for j in all_jobs if read_record(folder / f"{j.id}.json", j.id) is None]
    skipped = len(all_jobs) - len(pending)
    logger.info("sweep %s: %d jobs, %d already stored", spec.name, len(all_jobs), skipped)

    failed: dict[str, str] = {}
    if pending:
        if scheduler is not None or dask_local is not None:
            results = _dask_backend(pending, scheduler, dask_local)
        else:
            results = local_backend(pending, min(jobs or os.cpu_count() or 1, len(pending)))
        bar = tqdm(
            total=len(pending),
            desc=spec.name,
            unit="run",
            file=sys.stderr,
            disable=not (progress and sys.stderr.isatty()),
        )
        try:
            for jid, record, error in results:
                if record is None:
                    failed[jid] = error or "unknown error"
                    logger.error("run %s failed: %s", jid, error)
                else:
                    write_record(out, record)
                    if on_record is not None:
                        on_record(record)
                bar.update(1)
        finally:
            bar.close()
    table = aggregate(spec, out)
    return SweepReport(len(all_jobs), skipped, len(pending) - len(failed), failed, table)


# ---------------------------------------------------------------------------------------------
# Command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot sweep``."""
    from .cmdline import positive_int

    parser.add_argument("spec", help="sweep spec TOML (or the name of a packaged example)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default: sweeps/<spec name>)")
    backend = parser.add_mutually_exclusive_group()
    backend.add_argument(
        "--jobs", type=positive_int, metavar="N", help="local worker processes (default: all cores)"
    )
    backend.add_argument("--scheduler", metavar="ADDR", help="address of a Dask scheduler")
    backend.add_argument(
        "--dask-local",
        type=positive_int,
        nargs="?",
        const=0,
        metavar="N",
        help="start a Dask LocalCluster with N workers (no N: all cores)",
    )
    parser.add_argument(
        "--aggregate-only", action="store_true", help="rebuild results.csv from stored runs"
    )
    parser.add_argument("--plots", action="store_true", help="write PNG plots into the folder")
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into a non-empty folder that does not hold this sweep's outputs",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


#: what a sweep folder holds: its records, its table and its plots
SWEEP_ENTRIES = ("runs", "results.csv")


def foreign_entries(out: Path) -> list[str]:
    """Names in ``out`` that no sweep writes (its ``runs/``, ``results.csv``, ``*.png``)."""
    if not out.is_dir():
        return []
    return sorted(
        p.name
        for p in out.iterdir()
        if p.name not in SWEEP_ENTRIES and p.suffix != ".png" and not p.name.startswith(".")
    )


def run(args: argparse.Namespace) -> int:
    """Run the ``sweep`` command: 0 on success, 1 if a run failed; bad input raises ValueError."""
    from .cmdline import check_path, check_writable, show_progress

    spec = load_spec(args.spec)
    out = check_path(args.out, "sweep output") if args.out is not None else None
    out = out if out is not None else Path("sweeps") / spec.name
    if out.exists() and not out.is_dir():
        raise ValueError(f"sweep output {str(out)!r} exists and is not a folder")
    check_writable(out, "sweep output", inside=True)
    foreign = foreign_entries(out)
    if foreign and not args.force:
        raise ValueError(
            f"sweep output {str(out)!r} holds files that are not a sweep's (e.g. "
            f"{foreign[0]!r}); pass --force to write beside them"
        )
    if args.aggregate_only:
        table = aggregate(spec, out)
        if table is None:
            raise ValueError(f"no finished runs of {spec.name!r} in {str(out)!r}")
        n = len(load_records(spec, out))
        print(f"sweep: aggregated {n} of {len(spec.jobs())} runs -> {table}")
        failed = 0
    else:
        report = run_sweep(
            spec,
            out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            dask_local=args.dask_local,
            progress=show_progress(args.quiet),
        )
        print(report.line())
        for jid, error in report.failed.items():
            print(f"failed: {jid}: {error}", file=sys.stderr)
        failed = len(report.failed)
    if args.plots:
        from .sweep_plots import write_plots

        for path in write_plots(spec, out):
            print(f"plot: {path}")
    return 1 if failed else 0
