"""The statistics contract: a stored reference of per-run summaries over seeds, and re-running it.

A multi-robot run is chaotic (a 1e-7 m/s change of one command moves k_stop by tens of steps), so
the project judges behaviour by statistics over seeds, not by a run's floats. The reference is
the Table I runs (``sc2``, N in 2, 6, 11, 16, 10 seeds) and every other preset (5 seeds; ``sc1``
in each packing shape), each in both profiles, on the paper arena with the cbf certificate and
the preset's defaults, as ``rps-pivot run PRESET --seed S`` runs them (:data:`GROUPS`). Each run
is kept as one row of :data:`ROW_FIELDS` (:func:`row_of`) in a small JSON file
(:func:`write_reference`, :func:`read_reference`); :mod:`rps_pivot.studies.statistics_compare`
compares a new set of rows with it. ``benchmarks/statistics.py`` is the command.
"""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rps_pivot.model.config import PROFILES
from rps_pivot.model.geometry import SHAPES
from rps_pivot.model.metrics import atomic_write

from .sweep_spec import Job, SweepSpec

#: The stored reference (in the repository, beside the command that records it).
REFERENCE = Path(__file__).resolve().parents[2] / "benchmarks" / "reference" / "statistics.json"
#: Version of the reference file's format.
FORMAT = 1

#: Summary fields kept per run (``operator_actions`` is the per-kind breakdown, a mapping).
ROW_FIELDS = (
    "completed",
    "too_close_steps",
    "k_stop",
    "k_converge",
    "iterations",
    "distance_to_k_stop",
    "distance_total",
    "covered_fraction",
    "final_area",
    "min_distance",
    "out_of_bounds_steps",
    "qp_failures",
    "rounds",
    "tiles_covered",
    "operator_action_count",
    "operator_actions",
    "end_reason",
    "verdict",
    "message_count",
    "mode_changes_after_k_stop",
    "gathered_at_end",
)

#: What identifies a group of runs that differ only in their seed.
KEY_FIELDS = ("preset", "shape", "n", "profile")


@dataclass(frozen=True)
class Group:
    """A preset's runs in the reference: a grid over config fields (always ``profile``) x seeds."""

    preset: str
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    seeds: int


def _groups() -> tuple[Group, ...]:
    from .scenarios import PRESETS

    profiles = ("profile", PROFILES)
    table1 = Group("sc2", (("n_robots", (2, 6, 11, 16)), profiles), 10)
    shapes = Group("sc1", (("shape", tuple(SHAPES)), profiles), 5)
    rest = tuple(Group(p, (profiles,), 5) for p in PRESETS if p not in ("sc1", "sc2"))
    return (table1, shapes, *rest)


#: The reference's groups: Table I (10 seeds) and every other preset (5 seeds), both profiles.
GROUPS: tuple[Group, ...] = _groups()


def reference_jobs(
    seeds: int | None = None,
    only: Sequence[str] | None = None,
    profiles: Sequence[str] | None = None,
) -> list[tuple[str, Job]]:
    """The reference's runs as (preset, sweep job) pairs: the first ``seeds`` seeds of each
    group (default all), of the presets ``only`` (default every preset), in ``profiles``
    (default both).

    Raises ``ValueError`` naming an unknown preset or profile.
    """
    presets = [g.preset for g in GROUPS]
    for name in only or ():
        if name not in presets:
            raise ValueError(f"unknown preset {name!r}; expected some of {presets}")
    for name in profiles or ():
        if name not in PROFILES:
            raise ValueError(f"unknown profile {name!r}; expected some of {list(PROFILES)}")
    if seeds is not None and (not isinstance(seeds, int) or seeds < 1):
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    jobs = []
    for group in GROUPS:
        if only and group.preset not in only:
            continue
        grid = tuple(
            (k, tuple(v for v in values if k != "profile" or not profiles or v in profiles))
            for k, values in group.grid
        )
        count = group.seeds if seeds is None else min(seeds, group.seeds)
        spec = SweepSpec(group.preset, tuple(range(count)), {}, grid, group.preset)
        jobs += [(group.preset, job) for job in spec.jobs()]
    # the longest runs first, so the last ones to finish are short and both workers stay busy
    return sorted(
        jobs, key=lambda pj: -pj[1].scenario.max_iterations / pj[1].scenario.n_robots ** 0.5
    )


def job_key(preset: str, job: Job) -> tuple[Any, ...]:
    """The group key (preset, shape, n, profile) of a reference job."""
    config = job.scenario
    return (preset, config.shape, config.n_robots, config.profile)


def row_of(preset: str, job: Job, summary: Mapping[str, Any]) -> dict[str, Any]:
    """One run's row: the group key, the seed and :data:`ROW_FIELDS` of its summary."""
    key = dict(zip(KEY_FIELDS, job_key(preset, job), strict=True))
    return {**key, "seed": job.seed, **{f: summary.get(f) for f in ROW_FIELDS}}


def key_of(row: Mapping[str, Any]) -> tuple[Any, ...]:
    """The group key (preset, shape, n, profile) of a row."""
    return tuple(row[f] for f in KEY_FIELDS)


def check_covered(reference: Sequence[Mapping[str, Any]], jobs: Sequence[tuple[str, Job]]) -> None:
    """Raise ``ValueError`` naming the first job whose group and seed the reference lacks."""
    have = {(*key_of(r), r["seed"]) for r in reference}
    for preset, job in jobs:
        if (*job_key(preset, job), job.seed) not in have:
            named = ", ".join(
                f"{f}={v}" for f, v in zip(KEY_FIELDS, job_key(preset, job), strict=True)
            )
            raise ValueError(f"the reference has no run of {named} with seed {job.seed}")


def run_rows(
    jobs: Sequence[tuple[str, Job]], n_jobs: int = 2, progress: Callable[[], None] | None = None
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """Run ``jobs`` (:func:`reference_jobs`) on ``n_jobs`` workers (the sweep's backend); return
    the rows, sorted by group and seed, and ``{job id: error}`` for runs that raised."""
    from .sweep import local_backend

    by_id = {job.id: (preset, job) for preset, job in jobs}
    rows, failed = [], {}
    plain = [job for _, job in jobs]
    for jid, record, error in local_backend(plain, min(n_jobs, max(len(jobs), 1))):
        if record is None:
            failed[jid] = error or "unknown error"
        else:
            rows.append(row_of(*by_id[jid], record["summary"]))
        if progress is not None:
            progress()
    return sort_rows(rows), failed


def sort_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows in the order of :data:`GROUPS`, then shape, N, profile and seed."""
    order = {g.preset: i for i, g in enumerate(GROUPS)}
    return sorted(
        (dict(r) for r in rows),
        key=lambda r: (
            order.get(r["preset"], len(order)),
            r["shape"],
            r["n"],
            r["profile"],
            r["seed"],
        ),
    )


def environment() -> dict[str, Any]:
    """Where rows were made: commit (``+dirty`` when the tree has changes), versions, machine."""
    import numpy
    import scipy

    here = Path(__file__).resolve().parent

    def git(*args: str) -> str:
        try:
            done = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True)
        except OSError:
            return ""
        return done.stdout.strip() if done.returncode == 0 else ""

    commit = git("rev-parse", "HEAD") or "unknown"
    if git("status", "--porcelain", "--untracked-files=no"):
        commit += "+dirty"
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = None
    return {
        "commit": commit,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba_version,
        "machine": f"{platform.system()} {platform.machine()} {platform.processor()}".strip(),
    }


def write_reference(
    path: str | Path, rows: Sequence[Mapping[str, Any]], metadata: Mapping[str, Any]
) -> Path:
    """Write the reference atomically: the metadata, then one run per line (small, diffable)."""
    from rps_pivot.model.metrics import jsonable

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    dump = lambda obj: json.dumps(jsonable(obj), sort_keys=True, allow_nan=False)  # noqa: E731
    lines = ",\n".join("  " + dump(r) for r in sort_rows(rows))
    text = f'{{"format": {FORMAT},\n "metadata": {dump(metadata)},\n "runs": [\n{lines}\n ]}}\n'
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def read_reference(path: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows and metadata of a reference file; ``ValueError`` if it is missing or malformed."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"cannot read the reference {str(path)!r}: {exc.strerror}") from None
    except ValueError as exc:
        raise ValueError(f"the reference {str(path)!r} is not JSON: {exc}") from None
    if (
        not isinstance(doc, dict)
        or doc.get("format") != FORMAT
        or not isinstance(doc.get("runs"), list)
    ):
        raise ValueError(f"the reference {str(path)!r} is not a format-{FORMAT} statistics file")
    rows = doc["runs"]
    for i, row in enumerate(rows):
        missing = [f for f in (*KEY_FIELDS, "seed", *ROW_FIELDS) if f not in row]
        if missing:
            raise ValueError(f"the reference {str(path)!r}: run {i} lacks {missing}")
    return rows, doc.get("metadata", {})
