"""Figures of a sweep: they read only the aggregated table or the stored run records.

:func:`plot_k_stop` draws k_stop against N with 95% intervals beside the paper's Table I;
:func:`plot_coverage` draws the remaining-area curves A(k)/A(0) per grid cell with a 95% band.
Figures are :class:`matplotlib.figure.Figure` objects made without pyplot (no global state, no
display); :func:`write_plots` saves them atomically as PNGs.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rps_pivot.model.metrics import atomic_write


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``results.csv``; numeric cells become floats, empty cells NaN."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: _number(v) for k, v in row.items()} for row in rows]


def _number(text: str) -> Any:
    if text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text


def _label(row: Mapping[str, Any], keys: Sequence[str]) -> str:
    return ", ".join(f"{_short(k)}={_fmt(row[k])}" for k in keys)


def _short(key: str) -> str:
    """A grid key as a legend names it: the first field of a linked "a+b" key, no section."""
    return key.split("+")[0].rsplit(".", 1)[-1]


def _fmt(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _legend(ax: Any, series: int) -> None:
    # many series: one legend below the axes (the figure grows to hold it), never over them
    if series > 6:
        fig = ax.get_figure()
        width, height = fig.get_size_inches()
        fig.set_size_inches(max(width, 9.0), height + 0.16 * ((series + 1) // 2))
        fig.legend(loc="outside lower center", ncol=2, fontsize="x-small")
    else:
        ax.legend(fontsize="small")


def plot_k_stop(
    rows: Sequence[Mapping[str, Any]],
    *,
    x: str = "n_robots",
    table_i: Mapping[int, Mapping[str, float]] | None = None,
) -> Figure:
    """k_stop mean with 95% t-interval error bars against ``x``, beside Table I's values.

    ``rows`` are :func:`read_table` rows; one series per combination of the other grid keys.
    Cells where no run reached 1% (``k_stop_n == 0``) are left out.
    """
    from .scenarios import TABLE_I

    if not rows:
        raise ValueError("plot_k_stop needs at least one table row")
    if x not in rows[0]:
        raise ValueError(f"the table has no column {x!r}; sweep {x} in [grid] to plot k_stop")
    if "k_stop_mean" not in rows[0]:
        raise ValueError("the table has no k_stop columns")
    table_i = TABLE_I if table_i is None else table_i
    stats_start = list(rows[0]).index("n_runs")
    others = [k for k in list(rows[0])[:stats_start] if k != x]
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_label(row, others), []).append(row)

    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    drawn = 0
    for label, group in groups.items():
        group = [r for r in group if r.get("k_stop_n", 0) > 0]
        if not group:
            continue
        drawn += 1
        group.sort(key=lambda r: r[x])
        xs = np.array([r[x] for r in group], dtype=float)
        mean = np.array([r["k_stop_mean"] for r in group], dtype=float)
        low = np.array([r["k_stop_ci95_low"] for r in group], dtype=float)
        high = np.array([r["k_stop_ci95_high"] for r in group], dtype=float)
        err = np.vstack([np.nan_to_num(mean - low), np.nan_to_num(high - mean)])
        ax.errorbar(xs, mean, yerr=err, marker="o", capsize=4, label=label or "sweep")
    if not drawn:
        ax.text(0.5, 0.5, "no run of the sweep reached 1%", transform=ax.transAxes, ha="center")
    if table_i:
        n = sorted(table_i)
        ax.plot(n, [table_i[k]["k_stop"] for k in n], "s--", color="k", label="Table I (paper)")
    ax.set_xlabel("N (robots, pivot included)" if x == "n_robots" else x)
    ax.set_ylabel("k_stop (iterations)")
    ax.set_title("Iterations until 1% of the spill is left (mean, 95% CI)")
    ax.grid(alpha=0.3)
    _legend(ax, drawn + bool(table_i))
    return fig


def plot_grid_cells(
    rows: Sequence[Mapping[str, Any]], *, x: str = "n_robots", keys: Sequence[str]
) -> Figure:
    """One panel per value of ``x`` over the two grid ``keys``: the completion rate as colour,
    each cell's mean k_stop (completed runs) and its too-close steps written in it.

    Made for two-parameter grids (e.g. range x bearing noise); ``rows`` are :func:`read_table`
    rows.
    """
    if len(keys) != 2:
        raise ValueError(f"plot_grid_cells needs two grid keys besides {x!r}, got {list(keys)}")
    missing = [
        k for k in (x, *keys, "completed_mean", "k_stop_mean") if not rows or k not in rows[0]
    ]
    if missing:
        raise ValueError(f"the table has no column(s) {missing}")
    xs = sorted({r[x] for r in rows})
    ys, cols = (sorted({r[k] for r in rows}) for k in keys)
    fig = Figure(figsize=(3.6 * len(xs) + 0.8, 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(xs), sharey=True))
    image = None
    for ax, xv in zip(axes, xs, strict=True):
        rate = np.full((len(ys), len(cols)), np.nan)
        for r in (r for r in rows if r[x] == xv):
            i, j = ys.index(r[keys[0]]), cols.index(r[keys[1]])
            rate[i, j] = r["completed_mean"]
            k_stop = r["k_stop_mean"]
            text = (
                "-" if not math.isfinite(k_stop) or r.get("k_stop_n", 1) == 0 else f"{k_stop:.0f}"
            )
            close = r.get("too_close_steps_mean", math.nan)
            if math.isfinite(close) and close > 0:
                text += f"\n{close:.3g} close"
            ax.text(j, i, text, ha="center", va="center", fontsize="x-small")
        image = ax.imshow(rate, origin="lower", vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(cols)), [_fmt(v) for v in cols])
        ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
        ax.set_xlabel(_short(keys[1]))
        ax.set_title(f"{_short(x)} = {_fmt(xv)}")
    axes[0].set_ylabel(_short(keys[0]))
    fig.colorbar(image, ax=list(axes), label="completed runs (fraction)")
    fig.suptitle("Completion (colour) and mean k_stop per grid cell")
    return fig


def coverage_curves(
    records: Sequence[Mapping[str, Any]], every: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Common iteration grid and the (runs, K) matrix of A(k)/A(0) of ``records``.

    Curves are interpolated onto the grid, which ends at the last iteration of the longest run;
    a run that ended early keeps its last value (the mission stops once covered and gathered,
    so its area no longer changes).
    """
    if not records:
        raise ValueError("coverage_curves needs at least one run record")
    curves = [r["area_curve"] for r in records]
    end = max(c["k"][-1] for c in curves)
    if every is None:
        every = max(1, int(np.diff(curves[0]["k"][:2])[0]) if len(curves[0]["k"]) > 1 else 1)
    grid = np.arange(0, end + 1, every, dtype=float)
    if grid[-1] != end:  # the last iteration of the longest run, off the grid's step
        grid = np.append(grid, float(end))
    out = np.empty((len(records), grid.size))
    for i, (record, curve) in enumerate(zip(records, curves, strict=True)):
        k = np.asarray(curve["k"], dtype=float)
        area = np.asarray(curve["area"], dtype=float)
        a0 = float(record["summary"].get("a0") or area[0])
        out[i] = np.interp(grid, k, area / a0, right=area[-1] / a0)
    return grid, out


def plot_coverage(
    records: Sequence[Mapping[str, Any]], keys: Sequence[str] | None = None
) -> Figure:
    """Remaining spill A(k)/A(0) per grid cell: mean over seeds and its 95% t-band."""
    from scipy import stats

    if not records:
        raise ValueError("plot_coverage needs at least one run record")
    keys = list(records[0]["cell"]) if keys is None else list(keys)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for record in records:
        groups.setdefault(_label(record["cell"], keys) or "all runs", []).append(record)
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for label, group in groups.items():
        k, curves = coverage_curves(group)
        mean = curves.mean(axis=0)
        (line,) = ax.plot(k, 100 * mean, label=f"{label} (n={len(group)})")
        if len(group) > 1:
            half = stats.t.ppf(0.975, len(group) - 1) * curves.std(axis=0, ddof=1)
            half /= math.sqrt(len(group))
            low, high = np.clip(mean - half, 0, 1), np.clip(mean + half, 0, 1)  # a share of A(0)
            ax.fill_between(k, 100 * low, 100 * high, color=line.get_color(), alpha=0.25)
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="1% (k_stop)")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("spill left A(k)/A(0) (%)")
    ax.set_title("Coverage over time (mean, 95% band over seeds)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    _legend(ax, len(groups) + 1)
    return fig


def save_png(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    path = Path(path)
    atomic_write(path, lambda f: f.write(buf.getvalue()))
    return path


def write_plots(spec: Any, out: str | Path) -> list[Path]:
    """Write the sweep's plots into ``out``: ``coverage.png``; with N swept, ``k_stop.png``; with
    N and two more grid keys, ``grid.png`` (:func:`plot_grid_cells`)."""
    from .sweep_records import aggregate, load_records

    out = Path(out)
    records = load_records(spec, out)
    if not records:
        raise ValueError(f"no finished runs of {spec.name!r} in {str(out)!r} to plot")
    paths = [save_png(plot_coverage(records, spec.grid_keys), out / "coverage.png")]
    if "n_robots" in spec.grid_keys:
        table = out / "results.csv"
        if not table.exists():
            aggregate(spec, out)
        rows = read_table(table)
        paths.append(save_png(plot_k_stop(rows), out / "k_stop.png"))
        others = [k for k in spec.grid_keys if k != "n_robots"]
        if len(others) == 2:
            paths.append(save_png(plot_grid_cells(rows, keys=others), out / "grid.png"))
    return paths
