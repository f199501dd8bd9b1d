"""Reproduce the paper's results in one command (``rps-pivot reproduce --out DIR``).

Runs Sc. 1 (four shapes, N = 8) and Sc. 2 (N = 2, 6, 11, 16) in the three safety modes for K
seeds (independent runs in parallel worker processes), plus the later scenarios (``sc3``, ``sc4``,
``sc5``) when this version of :mod:`rps_pivot.studies.scenarios` defines them, and writes into
``DIR``:

- ``table1.md`` / ``table1.csv``: Table I (k_stop, completions and distance) as mean ± std over
  seeds of the barrier-certified runs, for both profiles (``paper`` and ``improved``), beside the
  paper's numbers and the area-rate bound 0.99 A / (n_planets V dt);
- ``figures/``: Figs. 4, 5, 7 and 9a-c from the first seed's barrier-certified runs, and Figs.
  6c-d, 8, 9d-e when their scenario and plotting function exist;
- ``safety/``: APF only against the centralized and the local barrier certificate
  (:mod:`rps_pivot.studies.compare`);
- ``animations/``: GIFs of Sc. 1 (and Sc. 5 when it exists);
- ``runs/``: one JSON record (config and summary) per run;
- ``REPORT.md``, linking every table and figure.

Everything is written into a temporary folder renamed to ``DIR`` at the end: ``DIR`` is complete
or absent.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.config import PROFILES

from . import compare, compare_cases, compare_report
from .cmdline import default_jobs, positive_int
from .compare import RunFailure
from .compare_cases import Case, RunSpec, sc1_case, sc2_case
from .report import staged_folder, write_csv, write_text
from .reproduce_table1 import PROFILE_LINES, sc2_profile_case, table1_markdown, table1_rows

HELP = "reproduce Table I, Figs. 4-9 and the safety comparison into one folder with REPORT.md"

#: default seeds: measured so that the default run ends within 10 minutes on 2 cores
DEFAULT_SEEDS = 3
#: iteration cap and GIF length of ``--quick``
QUICK_ITERATIONS = 400
#: remaining-spill snapshots of the runs drawn in figures and animations, every this many steps
SNAPSHOT_EVERY = 100


@dataclass(frozen=True)
class OptionalFigure:
    """A figure of a scenario that later versions add: shown when both parts exist."""

    preset: str
    function: str
    title: str


OPTIONAL_FIGURES = (
    OptionalFigure("situation2", "fig6ab", "Figs. 6a-b: Situation II, dS exists at the start"),
    OptionalFigure("sc3", "fig9de", "Figs. 9d-e: coverage failure of robot 4 (Sc. 3)"),
    OptionalFigure("sc4", "fig6cd", "Figs. 6c-d: obstacle appearing at k = 1300 (Sc. 4)"),
    OptionalFigure("sc5", "fig8", "Fig. 8: sequential coverage of a large spill (Sc. 5)"),
)
#: Fig. 9e compares Sc. 3 with the same run without the failure
SC3_REFERENCE = Case("sc3-without-failure", "sc3", (("faults", ()),))
#: summary values listed for each later scenario, those present in its summary
EXTRA_SUMMARY_KEYS = (
    "k_stop",
    "k_converge",
    "iterations",
    "covered_fraction",
    "tiles_covered",
    "tiles",
    "too_close_steps",
    "min_distance",
    "verdict",
)
#: scenarios animated besides Sc. 1, when present
EXTRA_ANIMATIONS = ("sc5",)


def available_extras() -> list[str]:
    """The later scenario presets (situation2, sc3, sc4, sc5) this version defines."""
    from .scenarios import PRESETS

    return [f.preset for f in OPTIONAL_FIGURES if f.preset in PRESETS]


def _single_result_function(fn: Any) -> bool:
    """Whether ``fn`` can be called as ``fn(result)``."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return False
    positional = [
        p
        for p in params
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
    ]
    required = [
        p
        for p in params
        if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    return bool(positional) and len(required) <= 1


# ---------------------------------------------------------------------------------------------
# Table I


TABLE1_CSV = (
    "profile",
    "n_robots",
    "n_runs",
    "completed_n",
    "bound_k_stop",
    "k_stop_n",
    "k_stop_mean",
    "k_stop_std",
    "paper_k_stop",
    "distance_to_k_stop_n",
    "distance_to_k_stop_mean",
    "distance_to_k_stop_std",
    "paper_distance",
)


# ---------------------------------------------------------------------------------------------
# Driver


def reproduce(
    out: str | Path,
    seeds: Sequence[int] = tuple(range(DEFAULT_SEEDS)),
    jobs: int = 2,
    max_iterations: int | None = None,
    sc1_shapes: Sequence[str] = compare_cases.SC1_SHAPES,
    sc2_sizes: Sequence[int] = compare_cases.SC2_SIZES,
    extras: bool = True,
    gif_frames: int = 100,
    force: bool = False,
    progress: bool = False,
) -> Path:
    """Run everything and write ``out`` (see the module docstring); returns ``out/REPORT.md``.

    Parameters
    ----------
    seeds : seeds of every Sc. 1 / Sc. 2 case and mode; figures use the first.
    jobs : worker processes (1: in this process).
    max_iterations : iteration cap of every run (``None``: the scenario's).
    sc1_shapes, sc2_sizes : the Sc. 1 shapes (1 to 4) and Sc. 2 team sizes run.
    extras : also run sc3 / sc4 / sc5 when this version defines them.
    gif_frames : frames of each GIF at most.
    """
    from tqdm import tqdm

    from . import plotting
    from .animation import write_gif
    from .plotting import fig4_trajectories, fig5_snapshots, fig7_team_sizes, fig9abc, save_figure

    t0 = time.perf_counter()
    seeds = list(seeds)
    if not 1 <= len(sc1_shapes) <= 4:
        raise ValueError(f"sc1_shapes takes 1 to 4 shapes, got {list(sc1_shapes)}")
    if len(sc2_sizes) == 0:
        raise ValueError("sc2_sizes needs at least one team size")
    cases = [sc1_case(s) for s in sc1_shapes] + [sc2_case(n) for n in sc2_sizes]
    first = seeds[0] if seeds else None
    snap = SNAPSHOT_EVERY
    if max_iterations is not None:
        snap = max(1, min(SNAPSHOT_EVERY, max_iterations // 10))
    specs = compare.comparison_specs(
        cases, seeds, max_iterations, keep=lambda c, m, s: m == "cbf" and s == first,
        snapshot_every=snap,
    )  # fmt: skip
    extra_keys = available_extras() if extras else []
    extra_cases = {key: Case(key, key) for key in extra_keys}
    specs += [RunSpec(extra_cases[k], "cbf", first, max_iterations, True, snap) for k in extra_keys]
    # Table I also in the paper profile (barrier-certified; the improved runs are the Sc. 2 cases)
    specs += [
        RunSpec(sc2_profile_case(n, "paper"), "cbf", seed, max_iterations)
        for n in sc2_sizes
        for seed in seeds
    ]
    if "sc3" in extra_keys:
        specs.append(RunSpec(SC3_REFERENCE, "cbf", first, max_iterations, True, snap))
    figure_steps = 4 + 1 + len(extra_keys) + 1 + sum(k in EXTRA_ANIMATIONS for k in extra_keys)

    with staged_folder(out, force) as tmp:
        bar = tqdm(
            total=len(specs) + figure_steps, unit="step", file=sys.stderr, disable=not progress
        )
        try:
            bar.set_description("runs")
            outcomes = compare.run_all(specs, jobs, tmp, on_done=lambda _s: bar.update(1))
            records = [o.record for o in outcomes.values()]
            bar.set_description("figures")

            def kept(case: Case) -> Any:
                return outcomes[f"{case.label}-cbf-s{first}"].result

            figures = tmp / "figures"
            figures.mkdir()
            report: dict[str, Any] = {"figures": [], "missing": []}

            def figure(fig, name: str, title: str) -> None:
                save_figure(fig, figures / name)
                report["figures"].append((title, f"figures/{name}"))
                bar.update(1)

            sc1 = {s: kept(sc1_case(s)) for s in sc1_shapes}
            sc2 = {n: kept(sc2_case(n)) for n in sc2_sizes}
            figure(fig4_trajectories(sc1), "fig4_shapes.png", "Fig. 4: trajectories per shape")
            shape5 = "circle" if "circle" in sc1 else next(iter(sc1))
            r5 = sc1[shape5]
            last = r5.summary.get("k_stop") or r5.summary["iterations"] - 1
            ks = np.unique(np.linspace(0, last, 4).astype(int))
            figure(fig5_snapshots(r5, ks), "fig5_snapshots.png", f"Fig. 5: snapshots ({shape5})")
            figure(fig7_team_sizes(sc2), "fig7_team_sizes.png", "Fig. 7: team sizes")
            figure(fig9abc(sc2), "fig9abc.png", "Fig. 9a-c: area, convergence, distance")

            for opt in OPTIONAL_FIGURES:
                fn = getattr(plotting, opt.function, None)
                if opt.preset not in extra_keys:
                    why = f"scenario {opt.preset!r} is not in this version's PRESETS"
                    if not extras:
                        why = "later scenarios not run (extras off)"
                    report["missing"].append((opt.title, why))
                    continue
                if fn is None or not _single_result_function(fn):
                    why = (
                        f"plotting.{opt.function} does not exist"
                        if fn is None
                        else f"plotting.{opt.function}{inspect.signature(fn)} is not a "
                        "one-result figure this version knows how to call"
                    )
                    report["missing"].append((opt.title, why))
                    bar.update(1)
                    continue
                result = outcomes[f"{opt.preset}-cbf-s{first}"].result
                if opt.preset == "sc3":
                    reference = outcomes[f"{SC3_REFERENCE.label}-cbf-s{first}"].result
                    figure(fn(result, reference), f"{opt.function}.png", opt.title)
                else:
                    figure(fn(result), f"{opt.function}.png", opt.title)

            anims = tmp / "animations"
            anims.mkdir()
            report["animations"] = []
            targets = [(f"Sc. 1 ({shape5} packing)", "sc1.gif", r5)]
            targets += [
                (f"Sc. 5 ({k})", f"{k}.gif", outcomes[f"{k}-cbf-s{first}"].result)
                for k in extra_keys
                if k in EXTRA_ANIMATIONS
            ]
            for title, name, res in targets:
                _, frames = write_gif(res, anims / name, max_frames=gif_frames)
                report["animations"].append((f"{title}, {frames} frames", f"animations/{name}"))
                bar.update(1)
            if "sc5" not in extra_keys:
                report["missing"].append(
                    ("Sc. 5 animation", "scenario 'sc5' is not in this version's PRESETS")
                )

            (tmp / "safety").mkdir()
            safety = compare_report.write_outputs(tmp / "safety", cases, outcomes, seeds)
            tables = {p: table1_rows(records, sc2_sizes, p) for p in PROFILES}
            write_csv(tmp / "table1.csv", TABLE1_CSV, [r for p in PROFILES for r in tables[p]])
            table1 = "".join(
                f"### Profile `{p}`\n\n{PROFILE_LINES[p]}\n\n{table1_markdown(tables[p])}\n"
                for p in PROFILES
            )
            write_text(tmp / "table1.md", "# Table I\n\n" + table1)
            bar.update(1)
            extra_lines = [_extra_line(k, outcomes[f"{k}-cbf-s{first}"].record) for k in extra_keys]
            text = _report_text(
                seeds=seeds,
                max_iterations=max_iterations,
                jobs=jobs,
                n_runs=len(specs),
                wall=time.perf_counter() - t0,
                table1=table1,
                safety_findings=compare_report.report_section(safety["md"]),
                report=report,
                extra_lines=extra_lines,
            )
            write_text(tmp / "REPORT.md", text)  # last: a folder with REPORT.md is complete
        finally:
            bar.close()
    return Path(out) / "REPORT.md"


def _extra_line(key: str, record: Mapping[str, Any]) -> str:
    s = record["summary"]
    keys = [k for k in EXTRA_SUMMARY_KEYS if k in s]
    values = ", ".join(
        f"{k} = {s[k]:.4g}" if isinstance(s[k], float) else f"{k} = {s[k]}" for k in keys
    )
    return f"- `{key}` (seed {record['seed']}): {values}"


def _report_text(
    *,
    seeds: Sequence[int],
    max_iterations: int | None,
    jobs: int,
    n_runs: int,
    wall: float,
    table1: str,
    safety_findings: str,
    report: Mapping[str, Any],
    extra_lines: Sequence[str],
) -> str:
    from .cmdline import version

    cap = "each scenario's own" if max_iterations is None else str(max_iterations)
    lines = [
        "# rps-pivot: reproduction report",
        "",
        f"rps-pivot {version()}; seeds {', '.join(map(str, seeds))}; iteration cap {cap}; "
        f"{n_runs} runs on {jobs} worker process(es); wall time {wall:.0f} s. Figures and "
        f"animations show seed {seeds[0]} with the barrier certificate; tables are mean ± std "
        "over seeds.",
        "",
        "## Table I (Sc. 2, circular packing, barrier-certified), both profiles",
        "",
        "Every run enforces the processing capacity (at most V dt removed per robot and step) "
        "and hears the pivot only within r_comm; operator actions are counted per run in "
        "`runs/*.json` (`operator_actions`).",
        "",
        table1,
        "Files: [table1.md](table1.md), [table1.csv](table1.csv).",
        "",
        "## Figures",
        "",
    ]
    for title, rel in report["figures"]:
        lines += [f"### {title}", "", f"![{title}]({rel})", "", f"File: [{rel}]({rel})", ""]
    if report["missing"]:
        lines += ["### Not available in this version", ""]
        lines += [
            f"- {title}: not available in this version ({why})." for title, why in report["missing"]
        ]
        lines.append("")
    if extra_lines:
        lines += ["### Later scenarios (seed run summaries)", "", *extra_lines, ""]
    lines += ["## Animations", ""]
    lines += [f"- [{title}]({rel})" for title, rel in report["animations"]]
    lines += [
        "",
        "## Safety: APF only, centralized and local barrier certificates",
        "",
        safety_findings,
        "",
        "Table: [safety/safety.md](safety/safety.md); data: [safety/safety.csv](safety/safety.csv);"
        " minimum distance over time: [safety/min_distance.png](safety/min_distance.png).",
        "",
        "![minimum distance over time](safety/min_distance.png)",
        "",
        "Per-run records (config and summary): `runs/*.json`.",
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot reproduce``."""
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--seeds",
        type=positive_int,
        default=DEFAULT_SEEDS,
        metavar="K",
        help=f"seeds 0..K-1 (default {DEFAULT_SEEDS})",
    )
    compare.add_run_options(parser)


def run(args: argparse.Namespace) -> int:
    """``rps-pivot reproduce``: 0 on success, 1 if a run failed (nothing is written then)."""
    from .cmdline import check_output_folder, show_progress

    check_output_folder(args.out, args.force)
    try:
        path = reproduce(
            args.out,
            seeds=[0] if args.quick else list(range(args.seeds)),
            jobs=args.jobs or default_jobs(),
            max_iterations=QUICK_ITERATIONS if args.quick else None,
            gif_frames=30 if args.quick else 100,
            force=args.force,
            progress=show_progress(args.quiet),
        )
    except RunFailure as exc:
        for rid, error in exc.errors.items():
            print(f"failed: {rid}: {error}", file=sys.stderr)
        return 1
    print(f"report: {path}")
    return 0


__all__ = [
    "DEFAULT_SEEDS",
    "OPTIONAL_FIGURES",
    "reproduce",
]
