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

This module is also the ``rps-pivot sweep`` command (:func:`add_arguments`, :func:`run`).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.config import (
    ControllerParams,
    ScenarioConfig,
    scenario_from_mapping,
    to_mapping,
)
from rps_pivot.model.metrics import _atomic_write, _jsonable

logger = logging.getLogger(__name__)

HELP = "run a parameter sweep (grid x seeds) in parallel and aggregate its metrics"

#: Summary fields that measure the machine, not the run; excluded when comparing runs.
WALL_CLOCK_FIELDS = ("wall_seconds", "steps_per_second", "qp_seconds_per_step")
#: Iterations between two samples of the stored area curve.
AREA_EVERY = 10
#: Version of the run-record format; part of every job id.
RECORD_VERSION = 1

_SPEC_KEYS = {"sweep", "grid"}
_SWEEP_KEYS = {"scenario", "seeds", "base"}
_CONFIG_FIELDS = {f.name for f in dataclasses.fields(ScenarioConfig)}
_CONTROLLER_FIELDS = {f.name for f in dataclasses.fields(ControllerParams)}
#: a grid key "a+b" sets every named field to each of its values (linked axes)
LINK = "+"
_RESERVED = {"seed": "seeds are set by [sweep] seeds", "controller": "use controller.<field>"}


# ---------------------------------------------------------------------------------------------
# Spec


@dataclass(frozen=True)
class Job:
    """One run of a sweep: a grid cell and a seed, with its full config mapping."""

    id: str
    cell: tuple[tuple[str, Any], ...]
    seed: int
    config: dict[str, Any]
    scenario: ScenarioConfig = dataclasses.field(repr=False, compare=False)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: scenario preset, seeds, base overrides and grid.

    Build it with :func:`parse_spec` or :func:`load_spec`; :meth:`jobs` lists every run.
    """

    scenario: str
    seeds: tuple[int, ...]
    base: dict[str, Any]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    name: str = "sweep"

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    def cells(self) -> list[tuple[tuple[str, Any], ...]]:
        """The grid cells in row-major order of the spec's keys."""
        values = [v for _, v in self.grid]
        return [
            tuple(zip(self.grid_keys, combo, strict=True)) for combo in itertools.product(*values)
        ]

    def cell_mapping(self, cell: Sequence[tuple[str, Any]], seed: int) -> dict[str, Any]:
        """The ScenarioConfig mapping of one cell and seed (preset, base, cell values, seed)."""
        from .scenarios import PRESETS

        mapping: dict[str, Any] = _deepcopy(PRESETS[self.scenario])
        base = _deepcopy(self.base)
        if isinstance(mapping.get("controller"), Mapping) and isinstance(
            base.get("controller"), Mapping
        ):
            base["controller"] = {**mapping["controller"], **base["controller"]}
        mapping.update(base)
        for linked, value in cell:
            for key in linked.split(LINK):  # "a+b" sets both fields to the value
                if key.startswith("controller."):
                    controller = mapping.setdefault("controller", {})
                    if not isinstance(controller, Mapping):
                        raise ValueError(
                            f"[sweep] base controller must be a table, got {controller!r}"
                        )
                    controller[key.split(".", 1)[1]] = value
                else:
                    mapping[key] = value
        mapping["seed"] = seed
        return mapping

    def jobs(self) -> list[Job]:
        """Every (cell, seed) job; builds each config, so a bad value raises ``ValueError``."""
        jobs = []
        for cell in self.cells():
            for seed in self.seeds:
                config = build_config(self.cell_mapping(cell, seed), _describe(cell))
                mapping = _jsonable(to_mapping(config))
                jid = job_id(self.scenario, cell, seed, mapping)
                jobs.append(Job(jid, cell, seed, mapping, config))
        return jobs


def _deepcopy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {k: _deepcopy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deepcopy(v) for v in data]
    return data


def _describe(cell: Sequence[tuple[str, Any]]) -> str:
    return "grid cell " + (", ".join(f"{k}={v!r}" for k, v in cell) or "(base)")


def build_config(mapping: Mapping[str, Any], where: str) -> ScenarioConfig:
    """Build a ScenarioConfig from ``mapping``; any failure is a ``ValueError`` naming ``where``."""
    try:
        return scenario_from_mapping(mapping, where=where)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def job_id(scenario: str, cell: Sequence[tuple[str, Any]], seed: int, mapping: Mapping) -> str:
    """Readable prefix (scenario, cell values, seed) plus a hash of the canonical config."""
    canonical = json.dumps(
        {"v": RECORD_VERSION, "config": mapping}, sort_keys=True, separators=(",", ":")
    )
    digest = hashlib.sha256(canonical.encode()).hexdigest()[:12]
    names = ["+".join(p.split(".")[-1] for p in k.split(LINK)) for k, _ in cell]
    parts = [scenario] + [f"{k}={v}" for k, (_, v) in zip(names, cell, strict=True)] + [f"s{seed}"]
    prefix = re.sub(r"[^A-Za-z0-9.=+-]+", "_", "_".join(parts))[:80]
    return f"{prefix}_{digest}"


def parse_spec(data: Mapping[str, Any], name: str = "sweep") -> SweepSpec:
    """Validate a spec mapping (parsed TOML) into a :class:`SweepSpec`.

    Raises ``ValueError`` naming the key or value for unknown keys, a missing or unknown scenario,
    bad seeds, empty grid lists, grid keys that are not config fields, or a grid cell whose
    ScenarioConfig does not validate (every cell is built here, before any run).
    """
    from .scenarios import PRESETS

    _no_unknown(data, _SPEC_KEYS, "the spec")
    if "sweep" not in data:
        raise ValueError("the spec needs a [sweep] table with at least scenario = ...")
    sweep = data["sweep"]
    if not isinstance(sweep, Mapping):
        raise ValueError(f"[sweep] must be a table, got {sweep!r}")
    _no_unknown(sweep, _SWEEP_KEYS, "[sweep]")
    scenario = sweep.get("scenario")
    if scenario not in PRESETS:
        raise ValueError(f"[sweep] scenario must be one of {sorted(PRESETS)}, got {scenario!r}")
    seeds = _parse_seeds(sweep.get("seeds", 1))
    base = sweep.get("base", {})
    if not isinstance(base, Mapping):
        raise ValueError(f"[sweep] base must be a table of ScenarioConfig overrides, got {base!r}")
    if "seed" in base:
        raise ValueError("[sweep] base must not set seed; seeds are set by [sweep] seeds")
    grid_table = data.get("grid", {})
    if not isinstance(grid_table, Mapping):
        raise ValueError(f"[grid] must be a table of key = [values], got {grid_table!r}")
    grid = []
    for key, values in grid_table.items():
        _check_grid_key(key)
        if not isinstance(values, list):
            raise ValueError(f"[grid] {key} must be a list of values, got {values!r}")
        if not values:
            raise ValueError(f"[grid] {key} is an empty list; give at least one value")
        if len(set(map(_canon, values))) != len(values):
            raise ValueError(f"[grid] {key} has repeated values: {values!r}")
        grid.append((key, tuple(values)))
    spec = SweepSpec(scenario, seeds, _deepcopy(base), tuple(grid), name)
    build_config(spec.cell_mapping((), seeds[0]), "[sweep] base")
    spec.jobs()
    return spec


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def _no_unknown(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where}; expected some of {sorted(allowed)}")


def _check_grid_key(linked: str) -> None:
    keys = linked.split(LINK)
    if len(set(keys)) != len(keys):
        raise ValueError(f"[grid] key {linked!r} names a field twice")
    for key in keys:
        _check_one_grid_key(key)


def _check_one_grid_key(key: str) -> None:
    if key in _RESERVED:
        raise ValueError(f"[grid] key {key!r} cannot be swept: {_RESERVED[key]}")
    if key.startswith("controller."):
        sub = key.split(".", 1)[1]
        if sub not in _CONTROLLER_FIELDS:
            raise ValueError(
                f"[grid] key {key!r}: {sub!r} is not a ControllerParams field; expected one of "
                f"{sorted(_CONTROLLER_FIELDS)}"
            )
    elif key not in _CONFIG_FIELDS:
        raise ValueError(
            f"[grid] key {key!r} is not a ScenarioConfig field; expected one of "
            f"{sorted(_CONFIG_FIELDS - set(_RESERVED))} or controller.<field>"
        )


def _parse_seeds(seeds: Any) -> tuple[int, ...]:
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if is_int(seeds):
        if seeds < 1:
            raise ValueError(f"[sweep] seeds must be a count >= 1 or a list, got {seeds!r}")
        return tuple(range(seeds))
    if isinstance(seeds, list) and seeds and all(is_int(s) and s >= 0 for s in seeds):
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"[sweep] seeds has repeated values: {seeds!r}")
        return tuple(seeds)
    raise ValueError(
        f"[sweep] seeds must be a count >= 1 or a non-empty list of integers >= 0, got {seeds!r}"
    )


def resolve_spec_path(spec: str | Path) -> Path:
    """``spec`` as a path; a bare name like ``table1_sweep`` also finds the packaged example."""
    path = Path(spec)
    if path.exists():
        return path
    packaged = Path(__file__).parent.parent / "configs" / f"{path.stem}.toml"
    if path.suffix in ("", ".toml") and path.parent == Path(".") and packaged.exists():
        return packaged
    raise ValueError(f"sweep spec {str(spec)!r} does not exist")


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec from a TOML file (see :func:`parse_spec`)."""
    from rps_pivot.model.config import read_toml

    path = resolve_spec_path(path)
    data = read_toml(path, "sweep spec")
    try:
        return parse_spec(data, name=path.stem)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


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
    return _jsonable(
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
# Store


def runs_dir(out: Path) -> Path:
    return Path(out) / "runs"


def read_record(path: Path, job_id_: str | None = None) -> dict[str, Any] | None:
    """The record at ``path`` if it exists, parses and is complete; otherwise ``None``."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("summary"), dict):
        return None
    if job_id_ is not None and doc.get("id") != job_id_:
        return None
    return doc


def write_record(out: Path, record: Mapping[str, Any]) -> Path:
    """Write one run record atomically to ``out/runs/<id>.json``."""
    path = runs_dir(out) / f"{record['id']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(record, indent=1, sort_keys=True, allow_nan=False)
    _atomic_write(path, lambda f: f.write(text.encode()))
    return path


def _clean_temporaries(folder: Path) -> None:
    for tmp in folder.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------
# Backends: each yields (job id, record or None, error or None) as jobs complete


def _local_backend(jobs: Sequence[Job], n_jobs: int) -> Iterator[tuple]:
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
    progress : show a tqdm bar with ETA on stderr.
    on_record : called in the driver with each new record after it is written.
    """
    from tqdm import tqdm

    if scheduler is not None and dask_local is not None:
        raise ValueError("give either scheduler or dask_local, not both")
    if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    out = Path(out)
    folder = runs_dir(out)  # made with the first record, so a failed start leaves nothing
    _clean_temporaries(out)
    _clean_temporaries(folder)
    all_jobs = spec.jobs()
    pending = [j for j in all_jobs if read_record(folder / f"{j.id}.json", j.id) is None]
    skipped = len(all_jobs) - len(pending)
    logger.info("sweep %s: %d jobs, %d already stored", spec.name, len(all_jobs), skipped)

    failed: dict[str, str] = {}
    if pending:
        if scheduler is not None or dask_local is not None:
            results = _dask_backend(pending, scheduler, dask_local)
        else:
            results = _local_backend(pending, min(jobs or os.cpu_count() or 1, len(pending)))
        bar = tqdm(
            total=len(pending), desc=spec.name, unit="run", file=sys.stderr, disable=not progress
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
# Aggregation


def load_records(spec: SweepSpec, out: str | Path) -> list[dict[str, Any]]:
    """The stored records of ``spec``'s jobs, in job order (missing or corrupt ones left out)."""
    folder = runs_dir(Path(out))
    records = []
    for job in spec.jobs():
        record = read_record(folder / f"{job.id}.json", job.id)
        if record is not None:
            records.append(record)
    return records


def numeric_metrics(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """Summary keys holding a number or None in every record, config echoes left out.

    A key that is None everywhere (``k_stop`` when no run reached 1%) stays, with ``n = 0``.
    """
    keys: set[str] = set()
    for record in records:
        for key, value in record["summary"].items():
            if key in _CONFIG_FIELDS:
                continue
            if value is None or (isinstance(value, (int, float))):
                keys.add(key)
    return [
        key
        for key in sorted(keys)
        if all((v := r["summary"].get(key)) is None or isinstance(v, (int, float)) for r in records)
    ]


def describe(values: Sequence[float]) -> dict[str, float]:
    """n, mean, sample std and the 95% t-interval of the mean (NaN where undefined)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = x.size
    nan = math.nan
    if n == 0:
        return {"n": 0, "mean": nan, "std": nan, "ci95_low": nan, "ci95_high": nan}
    mean = float(x.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": nan, "ci95_low": nan, "ci95_high": nan}
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half}


STAT_NAMES = ("n", "mean", "std", "ci95_low", "ci95_high")


def aggregate_rows(
    spec: SweepSpec, records: Sequence[Mapping[str, Any]]
) -> tuple[list[str], list[dict[str, Any]]]:
    """Header and one row per grid cell with at least one record (grid values, n_runs, stats).

    A metric's ``<m>_n`` counts the runs where it is defined (``k_stop`` is None for a run that
    did not reach 1%); booleans count as 0/1, so ``completed_mean`` is the completion rate.
    """
    metrics = numeric_metrics(records)
    header = [*spec.grid_keys, "n_runs"] + [f"{m}_{s}" for m in metrics for s in STAT_NAMES]
    by_cell: dict[str, list[Mapping[str, Any]]] = {}
    for record in records:
        by_cell.setdefault(_canon(record["cell"]), []).append(record)
    rows = []
    for cell in spec.cells():
        group = by_cell.get(_canon(dict(cell)), [])
        if not group:
            continue
        row: dict[str, Any] = {**dict(cell), "n_runs": len(group)}
        for m in metrics:
            values = [float(r["summary"][m]) for r in group if r["summary"].get(m) is not None]
            for s, v in describe(values).items():
                row[f"{m}_{s}"] = v
        rows.append(row)
    return header, rows


def aggregate(spec: SweepSpec, out: str | Path) -> Path | None:
    """Rebuild ``out/results.csv`` atomically from the stored runs (``None`` if there are none)."""
    out = Path(out)
    records = load_records(spec, out)
    if not records:
        return None
    header, rows = aggregate_rows(spec, records)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    path = out / "results.csv"
    _atomic_write(path, lambda f: f.write(buf.getvalue().encode()))
    return path


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


# ---------------------------------------------------------------------------------------------
# Command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot sweep``."""
    from .compare import positive_int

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
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the ``sweep`` command: 0 on success, 1 if a run failed; bad input raises ValueError."""
    from rps_pivot.cli import check_writable, show_progress

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("sweeps") / spec.name
    if out.exists() and not out.is_dir():
        raise ValueError(f"sweep output {str(out)!r} exists and is not a folder")
    check_writable(out, "sweep output", inside=True)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sweep`` as a standalone command (``python -m rps_pivot.studies.sweep``)."""
    from rps_pivot.cli import main as cli_main

    return cli_main(["sweep", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
