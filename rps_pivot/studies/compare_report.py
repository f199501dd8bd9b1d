"""The safety comparison's outputs: per (case, mode) statistics, tables, findings and figure.

:func:`aggregate` turns the per-run records into rows (n/mean/std of every metric, verdict
counts); :func:`write_outputs` writes ``safety.csv``, ``safety.md`` (table and computed
findings) and ``min_distance.png``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .compare_cases import (
    METRICS,
    MODE_COLOURS,
    MODE_NAMES,
    MODES,
    Case,
    RunOutcome,
    collision_offset,
    collision_threshold,
    representative_cases,
)
from .report import fmt_mean_std, markdown_table, write_csv, write_text


def _stats(values: Sequence[float]) -> dict[str, float]:
    from .sweep_records import describe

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
        text += (
            f"; the closest approach of two robot centres was {closest['min_distance_min']:.3f} m "
            f"({closest['case']}; the {threshold:.3f} m too-close distance is between collision "
            "centres, see the figure); "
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


#: steps per chunk of :func:`collision_distance` (bounds its (steps, N, N) temporaries)
_CHUNK = 2048


def collision_distance(poses: np.ndarray, offset: float) -> np.ndarray:
    """Per step, the smallest distance between two robots' collision centres: the points
    ``offset`` ahead of each pose (K, 3, N) along its heading, as the testbed measures them."""
    from rps_pivot.model.metrics import min_pair_distance

    poses = np.asarray(poses, dtype=float)
    heading = poses[:, 2, :]
    centres = np.stack(
        (poses[:, 0] + offset * np.cos(heading), poses[:, 1] + offset * np.sin(heading)), axis=-1
    )  # (K, N, 2)
    parts = [min_pair_distance(centres[i : i + _CHUNK]) for i in range(0, len(centres), _CHUNK)]
    return np.concatenate(parts) if parts else np.zeros(0)


def plot_min_distance(
    outcomes: Mapping[str, RunOutcome], cases: Sequence[Case], seed: int, threshold: float
):
    """Smallest distance between two robots' collision centres over time (what the testbed's
    too-close rule measures) of ``seed``'s runs, one panel per case, every mode."""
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
            ax.plot(np.arange(md.size), md, "-", lw=0.8, color=colour, label=f"{mode} ({name})")
        ax.axhline(threshold, color="red", ls="--", lw=1.0, label=f"too close: < {threshold:.3f} m")
        ax.set_ylim(0.0, 1.05 * top)
        ax.set_xlabel("iteration k")
        ax.set_ylabel(f"min collision-centre distance (m)\n({collision_offset():.3f} m ahead)")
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
        f"![minimum collision-centre distance over time]({png.name})",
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
