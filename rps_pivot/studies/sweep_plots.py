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
    return ", ".join(f"{k}={_fmt(row[k])}" for k in keys)


def _fmt(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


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
        ax.errorbar(
            xs, mean, yerr=err, marker="o", capsize=4, label=f"sweep {label}".strip() + " (95% CI)"
        )
    if not drawn:
        ax.text(0.5, 0.5, "no run of the sweep reached 1%", transform=ax.transAxes, ha="center")
    if table_i:
        n = sorted(table_i)
        ax.plot(n, [table_i[k]["k_stop"] for k in n], "s--", color="k", label="Table I (paper)")
    ax.set_xlabel("N (robots, pivot included)" if x == "n_robots" else x)
    ax.set_ylabel("k_stop (iterations)")
    ax.set_title("Iterations until 1% of the spill is left")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def coverage_curves(
    records: Sequence[Mapping[str, Any]], every: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Common iteration grid and the (runs, K) matrix of A(k)/A(0) of ``records``.

    Curves are interpolated onto the grid; a run that ended early keeps its last value (the
    mission stops once covered and gathered, so its area no longer changes).
    """
    if not records:
        raise ValueError("coverage_curves needs at least one run record")
    curves = [r["area_curve"] for r in records]
    end = max(c["k"][-1] for c in curves)
    if every is None:
        every = max(1, int(np.diff(curves[0]["k"][:2])[0]) if len(curves[0]["k"]) > 1 else 1)
    grid = np.arange(0, end + 1, every, dtype=float)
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
            ax.fill_between(
                k, 100 * (mean - half), 100 * (mean + half), color=line.get_color(), alpha=0.25
            )
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="1% (k_stop)")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("spill left A(k)/A(0) (%)")
    ax.set_title("Coverage over time (mean, 95% band over seeds)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def save_png(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    path = Path(path)
    atomic_write(path, lambda f: f.write(buf.getvalue()))
    return path


def write_plots(spec: Any, out: str | Path) -> list[Path]:
    """Write the sweep's plots into ``out``: ``coverage.png`` and, with N swept, ``k_stop.png``."""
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
        paths.append(save_png(plot_k_stop(read_table(table)), out / "k_stop.png"))
    return paths
