"""APF-only, centralized and decentralized barrier certificates on Sc. 1 and Sc. 2
(``rps-pivot compare-safety``).

Every case (Sc. 1: four packing shapes with N = 8; Sc. 2: N = 2, 6, 11, 16 on the circle) runs
with ``safety="apf"`` (the artificial-potential repulsion of eq. 7 alone), ``safety="cbf"``
(the same controller behind the Robotarium's centralized barrier certificate) and
``safety="cbf-local"`` (each planet behind its own certificate built from its own observation,
:mod:`rps_pivot.model.local_safety`) for K seeds. Per case and mode the output holds mean ± std of
the testbed's too-close pair counts (one per pair and step whose collision centres are within
``COLLISION_DIAMETER``) and too-close steps, the minimum centre distance, the out-of-bounds
steps, the testbed verdicts, k_stop, the distance traveled up to k_stop and the time per step
spent in the safety filter.

Outputs (into ``--out``, staged and renamed into place when complete):
``safety.md`` (table and computed findings), ``safety.csv``, ``min_distance.png`` and one JSON
record per run in ``runs/`` (config and summary).

Runs are independent jobs executed in worker processes with joblib's loky backend, as
:mod:`rps_pivot.studies.sweep` runs its jobs; per-run records are written with
:func:`rps_pivot.studies.sweep_records.write_record`. The cases and run specs are
:mod:`rps_pivot.studies.compare_cases`', the tables, findings and figure
:mod:`rps_pivot.studies.compare_report`'; this module runs the comparison and is the command.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.metrics import jsonable

from .cmdline import default_jobs, positive_int
from .compare_cases import MODES, Case, RunOutcome, RunSpec, collision_offset, default_cases
from .compare_report import collision_distance, write_outputs
from .report import staged_folder

HELP = "compare APF-only, centralized and local barrier certificates on Sc. 1 and Sc. 2"

#: iteration cap of ``--quick`` runs
QUICK_ITERATIONS = 400


# ---------------------------------------------------------------------------------------------
# Running


def execute(spec: RunSpec) -> RunOutcome:
    """Run one :class:`RunSpec` on the local shim (in the calling process).

    With ``spec.hardware`` the run is on that hardware model (draw = the seed). The summary
    gains ``coverage`` (share of the spill cleaned), ``min_collision_distance`` and
    ``min_wall_margin``: the smallest distance between collision centres and the smallest wall
    margin of the true poses, as the shim counted them.
    """
    from robotarium_shim._sim.errors import recording_robotariums
    from robotarium_shim._sim.settings import use_settings
    from robotarium_shim.robotarium import harness

    from .scenarios import run_local

    config = spec.case.config(spec.safety, spec.seed, spec.max_iterations)
    with (
        use_settings(hardware=spec.hardware, hardware_draw=spec.seed),
        recording_robotariums() as built,
    ):
        result = run_local(config, snapshot_every=spec.snapshot_every)
    used = harness(max(built, key=lambda r: r.number_of_robots))
    record = jsonable(
        {
            "id": spec.id,
            "case": spec.case.label,
            "scenario": spec.case.scenario,
            "safety": spec.safety,
            "seed": spec.seed,
            "config": result.config,
            "summary": result.summary,
        }
    )
    # the testbed's too-close count: one per pair and step
    record["summary"]["too_close_pairs"] = int(np.sum(result.series["too_close"]))
    area = np.asarray(result.series["total_area"], dtype=float)
    if area.size and area[0] > 0:  # share of the whole spill cleaned
        record["summary"].setdefault("coverage", float(1.0 - area[-1] / area[0]))
    record["summary"]["min_collision_distance"] = _finite(used.min_pair_distance)
    record["summary"]["min_wall_margin"] = _finite(used.min_wall_margin)
    if spec.hardware is not None:
        record["hardware"] = jsonable(dataclasses.asdict(spec.hardware))
    md = collision_distance(result.series["poses"], collision_offset()).astype(np.float32)
    return RunOutcome(spec, record, md, result if spec.keep else None)


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _execute_safe(spec: RunSpec) -> tuple[RunSpec, RunOutcome | None, str | None]:
    try:
        return spec, execute(spec), None
    except Exception as exc:  # reported by the driver; one bad run does not hide the others
        return spec, None, f"{type(exc).__name__}: {exc}"


def iter_runs(specs: Sequence[RunSpec], jobs: int) -> Iterator[tuple]:
    """Yield ``(spec, outcome or None, error or None)`` as runs finish.

    ``jobs == 1`` runs in this process; otherwise in ``jobs`` loky worker processes (the
    backend :mod:`rps_pivot.studies.sweep` uses; each run owns its process, the shim holds state).
    Longest-expected runs are submitted first so the pool stays busy to the end.
    """
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    if jobs == 1 or len(specs) <= 1:
        for spec in specs:
            yield _execute_safe(spec)
        return
    from joblib import Parallel, delayed

    parallel = Parallel(
        n_jobs=min(jobs, len(specs)), backend="loky", return_as="generator_unordered"
    )
    yield from parallel(delayed(_execute_safe)(s) for s in specs)


class RunFailure(RuntimeError):
    """One or more runs raised; ``errors`` maps run ids to their error."""

    def __init__(self, errors: Mapping[str, str]) -> None:
        self.errors = dict(errors)
        first = next(iter(self.errors.items()))
        super().__init__(f"{len(self.errors)} run(s) failed, first {first[0]}: {first[1]}")


def run_all(
    specs: Sequence[RunSpec],
    jobs: int,
    runs_folder: Path | None = None,
    on_done: Callable[[RunSpec], None] | None = None,
) -> dict[str, RunOutcome]:
    """Run every spec (see :func:`iter_runs`); write each record to ``runs_folder/<id>.json``.

    Raises :class:`RunFailure` after all runs finished if any of them raised.
    """
    from .sweep_records import write_record

    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        raise ValueError("run list has repeated (case, mode, seed) entries")
    if runs_folder is not None:
        (runs_folder / "runs").mkdir(parents=True, exist_ok=True)
    outcomes: dict[str, RunOutcome] = {}
    errors: dict[str, str] = {}
    for spec, outcome, error in iter_runs(_longest_first(specs), jobs):
        if outcome is None:
            errors[spec.id] = error or "unknown error"
        else:
            outcomes[spec.id] = outcome
            if runs_folder is not None:
                write_record(runs_folder, outcome.record)
        if on_done is not None:
            on_done(spec)
    if errors:
        raise RunFailure(errors)
    return {s.id: outcomes[s.id] for s in specs}


def _longest_first(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """Specs by expected cost, largest first: per-step cost grows with the team, APF-only teams
    often never converge (they run to the cap), and kept results also store snapshots.
    """

    def cost(s: RunSpec) -> float:
        cfg = s.case.config(s.safety, s.seed, s.max_iterations)
        return cfg.n_robots * cfg.max_iterations * (1.5 if s.safety == "apf" else 1.0) + s.keep

    return sorted(specs, key=cost, reverse=True)


def comparison_specs(
    cases: Sequence[Case],
    seeds: Sequence[int],
    max_iterations: int | None = None,
    keep: Callable[[Case, str, int], bool] | None = None,
    snapshot_every: int = 0,
    modes: Sequence[str] = MODES,
    hardware: Any = None,
    variant: str = "",
) -> list[RunSpec]:
    """Every (case, mode, seed) run; ``keep(case, mode, seed)`` marks runs returned whole.

    ``hardware``: the shim's hardware model of every run (``variant`` labels it in the ids).
    """
    _check_inputs(cases, seeds, max_iterations, modes)
    specs = []
    for case in cases:
        for mode in modes:
            for seed in seeds:
                k = bool(keep(case, mode, seed)) if keep is not None else False
                specs.append(
                    RunSpec(
                        case,
                        mode,
                        seed,
                        max_iterations,
                        k,
                        snapshot_every if k else 0,
                        hardware,
                        variant,
                    )
                )
    return specs


def _check_inputs(
    cases: Sequence[Case], seeds: Sequence[int], max_iterations, modes: Sequence[str] = MODES
) -> None:
    if len(modes) == 0 or any(m not in MODES for m in modes) or len(set(modes)) != len(modes):
        raise ValueError(f"modes must be distinct values of {MODES}, got {list(modes)}")
    if len(cases) == 0:
        raise ValueError("need at least one case to compare")
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):
        raise ValueError(f"case labels must be unique, got {labels}")
    if len(seeds) == 0:
        raise ValueError("need at least one seed")
    if any(not isinstance(s, int) or isinstance(s, bool) or s < 0 for s in seeds):
        raise ValueError(f"seeds must be integers >= 0, got {list(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must not repeat, got {list(seeds)}")
    if max_iterations is not None and (not isinstance(max_iterations, int) or max_iterations < 2):
        raise ValueError(f"max_iterations must be an integer >= 2, got {max_iterations!r}")
    for case in cases:  # a bad override fails here, before any run
        case.config(modes[0], seeds[0], max_iterations)


def compare_safety(
    out: str | Path,
    cases: Sequence[Case] | None = None,
    seeds: Sequence[int] = tuple(range(10)),
    jobs: int = 1,
    max_iterations: int | None = None,
    force: bool = False,
    progress: bool = False,
    modes: Sequence[str] = MODES,
    hardware: str = "off",
) -> dict[str, Path]:
    """Run the comparison and write its outputs into ``out`` (complete, or absent on failure).

    ``hardware="gternal"`` runs every case on the shim's default GTernal model
    (:func:`study_hardware`; draw = seed). Returns the paths of ``csv``, ``md`` and ``png``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from rps_pivot.studies.compare import compare_safety
    >>> from rps_pivot.studies.compare_cases import Case
    >>> tiny = Case("sc2-n3", "sc2", (("n_robots", 3),))
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = compare_safety(
    ...         Path(folder) / "compare", [tiny], seeds=[0], max_iterations=20, modes=("apf", "cbf")
    ...     )
    ...     names = sorted(p.name for p in paths.values())
    >>> names
    ['min_distance.png', 'safety.csv', 'safety.md']
    """
    from tqdm import tqdm

    cases = default_cases() if cases is None else list(cases)
    seeds = list(seeds)
    model = study_hardware(hardware)
    specs = comparison_specs(cases, seeds, max_iterations, modes=modes, hardware=model)
    with staged_folder(out, force) as tmp:
        with tqdm(total=len(specs), unit="run", file=sys.stderr, disable=not progress) as bar:
            outcomes = run_all(specs, jobs, tmp, on_done=lambda _s: bar.update(1))
        paths = write_outputs(tmp, cases, outcomes, seeds)
    return {k: Path(out) / p.name for k, p in paths.items()}


def study_hardware(name: str):
    """The hardware model of ``compare-safety --hardware NAME`` (None for ``off``).

    The shim's model of that name with ``compute_time=0``: the loop stretch depends on the
    script's computation on the testbed, which ``rps-pivot verify --hardware`` measures per
    script; in a study it would measure this machine's load instead.
    """
    from robotarium_shim._sim.hardware import resolve_hardware

    model = resolve_hardware(name)
    return None if model is None else model.replace(compute_time=0.0)


# ---------------------------------------------------------------------------------------------
# Command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot compare-safety``."""
    parser.add_argument("--seeds", type=positive_int, default=10, metavar="K", help="seeds 0..K-1")
    parser.add_argument("--out", default="runs/compare-safety", metavar="DIR", help="output folder")
    parser.add_argument(
        "--modes",
        type=mode_list,
        default=MODES,
        metavar="M[,M]",
        help=f"safety modes to compare, comma-separated (default: {','.join(MODES)})",
    )
    parser.add_argument(
        "--hardware",
        choices=("off", "gternal"),
        default="off",
        help="run on the shim's GTernal hardware model (docs/hardware.md; draw = seed) or "
        "the exact simulator (off, the default)",
    )
    add_run_options(parser)


def mode_list(text: str) -> tuple[str, ...]:
    """argparse type: distinct comma-separated values of :data:`MODES`."""
    modes = tuple(m.strip() for m in text.split(","))
    if not modes or any(m not in MODES for m in modes) or len(set(modes)) != len(modes):
        raise argparse.ArgumentTypeError(
            f"expected distinct comma-separated modes of {', '.join(MODES)}, got {text!r}"
        )
    return modes


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """The options ``compare-safety`` and ``reproduce`` share: workers, quick, force, quiet."""
    parser.add_argument(
        "--jobs", type=positive_int, default=None, metavar="N", help="worker processes (all cores)"
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"1 seed, {QUICK_ITERATIONS} iterations (smoke test)"
    )
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """``rps-pivot compare-safety``: 0 on success, 1 if a run failed."""
    from .cmdline import check_output_folder, show_progress

    check_output_folder(args.out, args.force)
    seeds = [0] if args.quick else list(range(args.seeds))
    try:
        paths = compare_safety(
            args.out,
            seeds=seeds,
            jobs=args.jobs or default_jobs(),
            max_iterations=QUICK_ITERATIONS if args.quick else None,
            force=args.force,
            progress=show_progress(args.quiet),
            modes=args.modes,
            hardware=args.hardware,
        )
    except RunFailure as exc:
        for rid, error in exc.errors.items():
            print(f"failed: {rid}: {error}", file=sys.stderr)
        return 1
    for key in ("md", "csv", "png"):
        print(f"{key}: {paths[key]}")
    return 0
