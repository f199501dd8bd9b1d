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
:func:`rps_pivot.studies.sweep.write_record`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.metrics import RunResult, _jsonable

from .report import fmt_mean_std, markdown_table, staged_folder, write_csv, write_text

HELP = "compare APF-only, centralized and local barrier certificates on Sc. 1 and Sc. 2"

#: the safety modes compared, in table order
MODES = ("apf", "cbf", "cbf-local")
MODE_NAMES = {"apf": "APF only", "cbf": "barrier-certified", "cbf-local": "local certificate"}
MODE_COLOURS = {"apf": "tab:orange", "cbf": "tab:blue", "cbf-local": "tab:green"}
#: Sc. 1 packing shapes (panel order of Fig. 4) and Sc. 2 team sizes (Table I)
SC1_SHAPES = ("triangle", "square", "hexagon", "circle")
SC2_SIZES = (2, 6, 11, 16)
#: summary metrics aggregated per case and mode
METRICS = (
    "too_close_pairs",
    "too_close_steps",
    "min_distance",
    "out_of_bounds_steps",
    "k_stop",
    "k_converge",
    "distance_to_k_stop",
    "qp_seconds_per_step",
)
#: iteration cap of ``--quick`` runs
QUICK_ITERATIONS = 400


def collision_threshold() -> float:
    """The testbed's too-close distance between collision centres (m)."""
    from robotarium_shim.robotarium import ARobotarium

    return float(ARobotarium.COLLISION_DIAMETER)


@dataclass(frozen=True)
class Case:
    """One scenario setting compared across modes and seeds: a preset plus overrides."""

    label: str
    scenario: str
    overrides: tuple[tuple[str, Any], ...] = ()

    def config(self, safety: str, seed: int, max_iterations: int | None = None):
        """The :class:`~rps_pivot.model.config.ScenarioConfig` of this case (one mode, seed)."""
        from .scenarios import scenario_config

        extra: dict[str, Any] = {"safety": safety, "seed": seed}
        if max_iterations is not None:
            extra["max_iterations"] = max_iterations
        return scenario_config(self.scenario, **{**dict(self.overrides), **extra})


def sc1_case(shape: str, n_robots: int = 8) -> Case:
    """Sc. 1 on one packing shape (the square axis-aligned, as drawn in Fig. 4)."""
    overrides: dict[str, Any] = {"n_robots": n_robots, "shape": shape}
    if shape == "square":
        overrides["packing_heading"] = math.pi / 4
    return Case(f"sc1-{shape}", "sc1", tuple(overrides.items()))


def sc2_case(n_robots: int) -> Case:
    """Sc. 2 with a team of ``n_robots`` (pivot included) on the circular packing."""
    return Case(f"sc2-n{n_robots}", "sc2", (("n_robots", n_robots),))


def default_cases() -> list[Case]:
    """Sc. 1 (four shapes, N = 8) and Sc. 2 (N = 2, 6, 11, 16)."""
    return [sc1_case(s) for s in SC1_SHAPES] + [sc2_case(n) for n in SC2_SIZES]


#: cases whose seed-0 minimum-distance curves are plotted (when present)
REPRESENTATIVE = ("sc1-square", "sc1-circle", "sc2-n2", "sc2-n16")


# ---------------------------------------------------------------------------------------------
# Running


@dataclass(frozen=True)
class RunSpec:
    """One run: a case in one safety mode with one seed.

    ``keep`` returns the whole :class:`RunResult` (poses, series, snapshots) to the driver;
    otherwise only the summary and the minimum-distance series come back.
    """

    case: Case
    safety: str
    seed: int
    max_iterations: int | None = None
    keep: bool = False
    snapshot_every: int = 0

    @property
    def id(self) -> str:
        return f"{self.case.label}-{self.safety}-s{self.seed}"


@dataclass
class RunOutcome:
    """What a run sends back: its record (config and summary) and, if kept, the full result."""

    spec: RunSpec
    record: dict[str, Any]
    min_distance: np.ndarray
    result: RunResult | None = field(default=None, repr=False)


def execute(spec: RunSpec) -> RunOutcome:
    """Run one :class:`RunSpec` on the local shim (in the calling process)."""
    from .scenarios import run_local

    config = spec.case.config(spec.safety, spec.seed, spec.max_iterations)
    result = run_local(config, snapshot_every=spec.snapshot_every)
    record = _jsonable(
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
    md = np.asarray(result.series["min_distance"], dtype=np.float32)
    return RunOutcome(spec, record, md, result if spec.keep else None)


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
    from .sweep import write_record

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
) -> list[RunSpec]:
    """Every (case, mode, seed) run; ``keep(case, mode, seed)`` marks runs returned whole."""
    _check_inputs(cases, seeds, max_iterations, modes)
    specs = []
    for case in cases:
        for mode in modes:
            for seed in seeds:
                k = bool(keep(case, mode, seed)) if keep is not None else False
                specs.append(
                    RunSpec(case, mode, seed, max_iterations, k, snapshot_every if k else 0)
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


# ---------------------------------------------------------------------------------------------
# Aggregation


def _stats(values: Sequence[float]) -> dict[str, float]:
    from .sweep import describe

    d = describe(values)
    return {"n": d["n"], "mean": d["mean"], "std": d["std"]}


def aggregate(cases: Sequence[Case], records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (case, mode): run count, verdict counts and n/mean/std of :data:`METRICS`.

    A metric that is ``None`` in a run (k_stop of a run that never reached 1%) is left out of
    its mean, and so is ``distance_to_k_stop`` of such a run; ``<metric>_n`` counts the runs
    that define it.
    """
    rows = []
    for case in cases:
        for mode in MODES:
            group = [r for r in records if r["case"] == case.label and r["safety"] == mode]
            if not group:
                continue
            cfg = group[0]["config"]
            verdicts: dict[str, int] = {}
            for r in group:
                v = str(r["summary"].get("verdict", "n/a"))
                verdicts[v] = verdicts.get(v, 0) + 1
            row: dict[str, Any] = {
                "case": case.label,
                "scenario": case.scenario,
                "shape": cfg.get("shape"),
                "n_robots": cfg.get("n_robots"),
                "safety": mode,
                "n_runs": len(group),
                "runs_with_too_close": sum(
                    1 for r in group if (r["summary"].get("too_close_steps") or 0) > 0
                ),
                "verdict_ok": verdicts.get("ok", 0),
                "verdicts": ";".join(f"{k}:{v}" for k, v in sorted(verdicts.items())),
                "completed": sum(1 for r in group if r["summary"].get("completed")),
                "min_distance_min": min(
                    float(r["summary"]["min_distance"])
                    for r in group
                    if r["summary"].get("min_distance") is not None
                ),
            }
            for m in METRICS:
                # distance *to k_stop* only where the run reached k_stop
                need = "k_stop" if m == "distance_to_k_stop" else m
                vals = [float(r["summary"][m]) for r in group if r["summary"].get(need) is not None]
                for stat, value in _stats(vals).items():
                    row[f"{m}_{stat}"] = value
            rows.append(row)
    return rows


CSV_HEADER = (
    "case",
    "scenario",
    "shape",
    "n_robots",
    "safety",
    "n_runs",
    "runs_with_too_close",
    "verdict_ok",
    "verdicts",
    "completed",
    "min_distance_min",
    *(f"{m}_{s}" for m in METRICS for s in ("n", "mean", "std")),
)


def _mean_std_cell(row: Mapping[str, Any], metric: str, digits: int, scale: float = 1.0) -> str:
    """``mean ± std`` of ``metric`` in ``row``, with ``(n/K)`` when only n of K runs define it."""
    text = fmt_mean_std(row[f"{metric}_mean"] * scale, row[f"{metric}_std"] * scale, digits)
    defined, n = row[f"{metric}_n"], row["n_runs"]
    return text if defined == n else f"{text} ({defined}/{n})"


def _table_rows(rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    out = []
    for r in rows:
        n = r["n_runs"]
        verdict = f"{r['verdict_ok']}/{n} ok"
        if r["verdict_ok"] != n:
            verdict += f" ({r['verdicts']})"
        out.append(
            [
                r["case"],
                MODE_NAMES[r["safety"]],
                str(n),
                f"{_mean_std_cell(r, 'too_close_pairs', 1)} [{r['runs_with_too_close']}/{n} runs]",
                _mean_std_cell(r, "too_close_steps", 1),
                f"{_mean_std_cell(r, 'min_distance', 3)} (min {r['min_distance_min']:.3f})",
                _mean_std_cell(r, "out_of_bounds_steps", 1),
                verdict,
                f"{r['completed']}/{n}",
                _mean_std_cell(r, "k_stop", 0),
                _mean_std_cell(r, "distance_to_k_stop", 2),
                _mean_std_cell(r, "qp_seconds_per_step", 3, 1000.0),
            ]
        )
    return out


TABLE_HEADER = (
    "case",
    "mode",
    "runs",
    "too-close pair counts",
    "too-close steps",
    "min distance (m)",
    "out-of-bounds steps",
    "testbed verdict",
    "completed",
    "k_stop",
    "distance to k_stop (m)",
    "safety filter (ms/step)",
)


def _k_stop_change(rows: Sequence[Mapping[str, Any]], base: str, other: str) -> str | None:
    """A sentence on how mean k_stop of ``other`` compares with ``base`` over the cases."""
    by = {(r["case"], r["safety"]): r for r in rows}
    changes, one_sided = [], []
    for case in dict.fromkeys(r["case"] for r in rows):
        a, c = by.get((case, base)), by.get((case, other))
        if a is None or c is None:
            continue
        if a["k_stop_n"] and c["k_stop_n"]:
            changes.append((case, (c["k_stop_mean"] - a["k_stop_mean"]) / a["k_stop_mean"]))
        elif a["k_stop_n"] or c["k_stop_n"]:
            reached = MODE_NAMES[base] if a["k_stop_n"] else MODE_NAMES[other]
            one_sided.append(f"{case} (reached 1% only with {reached})")
    if not changes and not one_sided:
        return None
    pair = f"{MODE_NAMES[other]} against {MODE_NAMES[base]}"
    if changes:
        rel = np.array([c for _, c in changes])
        lo, hi = min(changes, key=lambda t: t[1]), max(changes, key=lambda t: t[1])
        text = (
            f"Mean k_stop, {pair}: {100 * rel.mean():+.1f}% on average over the "
            f"{len(changes)} cases where both reached 1% (from {100 * lo[1]:+.1f}% in {lo[0]} "
            f"to {100 * hi[1]:+.1f}% in {hi[0]})."
        )
    else:
        text = f"Mean k_stop, {pair}: no case reached 1% in both modes."
    if one_sided:
        text += " k_stop was reached in one mode only in: " + ", ".join(one_sided) + "."
    return text


def findings(rows: Sequence[Mapping[str, Any]], threshold: float) -> str:
    """A paragraph of observations computed from the aggregated rows."""
    sentences = []
    present = [m for m in MODES if any(r["safety"] == m for r in rows)]
    for mode in present:
        group = [r for r in rows if r["safety"] == mode]
        runs = sum(r["n_runs"] for r in group)
        bad = sum(r["runs_with_too_close"] for r in group)
        ok = sum(r["verdict_ok"] for r in group)
        done = sum(r["completed"] for r in group)
        closest = min(group, key=lambda r: r["min_distance_min"])
        oob = sum(r["out_of_bounds_steps_mean"] * r["n_runs"] for r in group)
        pairs = sum(r["too_close_pairs_mean"] * r["too_close_pairs_n"] for r in group)
        name = MODE_NAMES[mode]
        text = f"{name[0].upper()}{name[1:]}: {bad} of {runs} runs had too-close pair counts"
        if bad:
            worst = max(group, key=lambda r: r["too_close_pairs_mean"])
            text += (
                f" ({pairs:.0f} in all, most in {worst['case']}: "
                f"{worst['too_close_pairs_mean']:.1f} per run on average)"
            )
        side = "below" if closest["min_distance_min"] < threshold else "above"
        text += (
            f"; the closest approach of two robot centres was {closest['min_distance_min']:.3f} m "
            f"({closest['case']}), {side} the {threshold:.3f} m collision diameter; "
            f"{ok} of {runs} runs got the testbed verdict ok; {done} of {runs} completed; "
            f"{oob:.0f} out-of-bounds steps in all."
        )
        sentences.append(text)
    for base, other in (("apf", "cbf"), ("cbf", "cbf-local")):
        text = _k_stop_change(rows, base, other)
        if text is not None:
            sentences.append(text)
    if not any(r["k_stop_n"] for r in rows):
        sentences.append("No run reached k_stop (1% area left).")
    if present:
        ms = {
            m: 1000 * np.mean([r["qp_seconds_per_step_mean"] for r in rows if r["safety"] == m])
            for m in present
        }
        times = ", ".join(f"{ms[m]:.3f} ms ({MODE_NAMES[m]})" for m in present)
        sentences.append(f"Time per step in the safety filter (mean over cases): {times}.")
    return " ".join(sentences)


def plot_min_distance(
    outcomes: Mapping[str, RunOutcome], cases: Sequence[Case], seed: int, threshold: float
):
    """Minimum centre distance over time of ``seed``'s runs, one panel per case, every mode."""
    from matplotlib.figure import Figure

    modes = [m for m in MODES if any(o.spec.safety == m for o in outcomes.values())]
    panels = [c for c in cases if all(f"{c.label}-{m}-s{seed}" in outcomes for m in modes)]
    if not panels:
        raise ValueError(f"no case has every mode of seed {seed} to plot")
    cols = min(len(panels), 2)
    nrows = math.ceil(len(panels) / cols)
    fig = Figure(figsize=(5.5 * cols, 3.2 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, cols, squeeze=False)).ravel()
    for ax, case in zip(axes, panels, strict=False):
        top = 2 * threshold
        for mode in modes:
            md = outcomes[f"{case.label}-{mode}-s{seed}"].min_distance
            finite = md[np.isfinite(md)]
            top = max(top, float(finite.max()) if finite.size else top)
            colour, name = MODE_COLOURS[mode], MODE_NAMES[mode]
            ax.plot(np.arange(md.size), md, "-", lw=0.8, color=colour, label=name)
        ax.axhline(threshold, color="red", ls="--", lw=1.0, label=f"collision {threshold:.3f} m")
        ax.set_ylim(0.0, 1.05 * top)
        ax.set_xlabel("iteration k")
        ax.set_ylabel("min centre distance (m)")
        ax.set_title(f"{case.label}, seed {seed}")
        ax.legend(fontsize=7, loc="best")
    for ax in axes[len(panels) :]:
        ax.set_axis_off()
    return fig


def write_outputs(
    folder: Path,
    cases: Sequence[Case],
    outcomes: Mapping[str, RunOutcome],
    seeds: Sequence[int],
    plot_cases: Sequence[Case] | None = None,
) -> dict[str, Path]:
    """Write ``safety.csv``, ``safety.md`` and ``min_distance.png`` into ``folder``."""
    from .plotting import save_figure

    threshold = collision_threshold()
    modes = [m for m in MODES if any(o.spec.safety == m for o in outcomes.values())]
    rows = aggregate(cases, [o.record for o in outcomes.values()])
    csv_path = write_csv(folder / "safety.csv", CSV_HEADER, rows)
    plot_cases = list(plot_cases) if plot_cases is not None else representative_cases(cases)
    png = save_figure(
        plot_min_distance(outcomes, plot_cases, seeds[0], threshold), folder / "min_distance.png"
    )
    md = [
        "# Safety: APF only, centralized and local barrier certificates",
        "",
        f"{len(cases)} cases x {len(modes)} mode(s) ({', '.join(modes)}) x {len(seeds)} "
        f"seed(s) (seeds {', '.join(map(str, seeds))}); mean ± std over seeds. The testbed "
        "counts one too-close pair count per pair and step whose collision centres "
        f"({collision_offset():.3f} m ahead of the robot centres) are within {threshold:.3f} m; "
        "a too-close step is a step with at least one. The minimum distance is between robot "
        "centres. A bracketed (n/K) means only n of the K runs define the value (k_stop: the "
        "run reached 1% of the initial area). The safety filter time is per step, over the "
        "whole team (the centralized QP, or every planet's local QP).",
        "",
        markdown_table(TABLE_HEADER, _table_rows(rows)),
        "## Findings",
        "",
        findings(rows, threshold),
        "",
        f"Data: [safety.csv]({csv_path.name}); per-run records in `runs/`.",
        "",
        f"![minimum distance over time]({png.name})",
        "",
    ]
    md_path = write_text(folder / "safety.md", "\n".join(md))
    return {"csv": csv_path, "md": md_path, "png": png}


def report_section(md_path: str | Path) -> str:
    """The table and findings of a written ``safety.md``, for a report to include whole
    (``reproduce`` puts it under its safety heading)."""
    text = Path(md_path).read_text()
    start = text.index("| case |")
    return text[start:].split("\nData:", 1)[0].replace("## Findings", "**Findings.**").strip()


def collision_offset() -> float:
    from robotarium_shim.robotarium import ARobotarium

    return float(ARobotarium.COLLISION_OFFSET)


def representative_cases(cases: Sequence[Case]) -> list[Case]:
    """The :data:`REPRESENTATIVE` cases present in ``cases`` (else the first four)."""
    chosen = [c for c in cases if c.label in REPRESENTATIVE]
    return chosen or list(cases[:4])


def compare_safety(
    out: str | Path,
    cases: Sequence[Case] | None = None,
    seeds: Sequence[int] = tuple(range(10)),
    jobs: int = 1,
    max_iterations: int | None = None,
    force: bool = False,
    progress: bool = False,
    modes: Sequence[str] = MODES,
) -> dict[str, Path]:
    """Run the comparison and write its outputs into ``out`` (complete, or absent on failure).

    Returns the paths of ``csv``, ``md`` and ``png``.
    """
    from tqdm import tqdm

    cases = default_cases() if cases is None else list(cases)
    seeds = list(seeds)
    specs = comparison_specs(cases, seeds, max_iterations, modes=modes)
    with staged_folder(out, force) as tmp:
        with tqdm(total=len(specs), unit="run", file=sys.stderr, disable=not progress) as bar:
            outcomes = run_all(specs, jobs, tmp, on_done=lambda _s: bar.update(1))
        paths = write_outputs(tmp, cases, outcomes, seeds)
    return {k: Path(out) / p.name for k, p in paths.items()}


# ---------------------------------------------------------------------------------------------
# Command


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def default_jobs() -> int:
    """Worker processes by default: every core."""
    return os.cpu_count() or 1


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
    from rps_pivot.cli import check_output_folder, show_progress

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
        )
    except RunFailure as exc:
        for rid, error in exc.errors.items():
            print(f"failed: {rid}: {error}", file=sys.stderr)
        return 1
    for key in ("md", "csv", "png"):
        print(f"{key}: {paths[key]}")
    return 0
