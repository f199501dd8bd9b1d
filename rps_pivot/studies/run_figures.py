"""The figures of one run (``rps-pivot run``): its trajectories and its area curve.

:func:`draw_trajectories` draws a run at any iteration: the spill at the start and the spill
left, the packing (every tile of a sequential run), the obstacles present by then, each planet's
path coloured by its hybrid state (:data:`~rps_pivot.mission.display.STATE_COLOURS`), faults,
and every robot labelled with its index in the config (robot 0 is the pivot; the paper numbers
from 1). :func:`trajectories_figure` and :func:`plot_area` are ``trajectories.png`` and
``area.png``; the paper's figures (:mod:`rps_pivot.studies.plotting`) and the GIF
(:mod:`rps_pivot.studies.animation`) are drawn with the same functions. Everything only reads
:class:`~rps_pivot.model.metrics.RunResult` objects; :func:`save_figure` writes a PNG atomically.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rps_pivot.mission.display import STATE_COLOURS, STATE_NAMES, spill_rgba
from rps_pivot.model.config import ARENAS
from rps_pivot.model.geometry import Packing
from rps_pivot.model.metrics import RunResult, atomic_write

__all__ = [
    "arena_bounds",
    "check_labels",
    "draw_outline",
    "draw_trajectories",
    "line_colours",
    "mark_pivot",
    "obstacle_segments",
    "packing_of",
    "plot_area",
    "poses_of",
    "run_legend",
    "run_title",
    "save_figure",
    "save_run_figures",
    "setup_arena",
    "shared_label",
    "stop_marker",
    "tiles_of",
    "trajectories_figure",
]

PIVOT = 0
#: the spill at the start and the spill left, as drawn under the paths
INITIAL_SPILL_RGBA = (0.80, 0.68, 0.50, 0.35)
REMAINING_SPILL_RGBA = (0.45, 0.30, 0.10, 0.75)
OBSTACLE_COLOUR = "firebrick"


def packing_of(result: RunResult) -> Packing:
    """The packing a result covered, rebuilt from its config (centre at the origin)."""
    cfg = result.config
    try:
        return Packing(
            shape=cfg["shape"],
            radius=float(cfg["packing_radius"]),
            center=(0.0, 0.0),
            heading=float(cfg["packing_heading"]),
        )
    except KeyError as exc:
        raise ValueError(f"result config lacks the key {exc.args[0]!r}") from None


def arena_bounds(result: RunResult) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of the arena a result ran in."""
    arena = result.config.get("arena")
    if arena not in ARENAS:
        raise ValueError(f"result config arena must be one of {tuple(ARENAS)}, got {arena!r}")
    return ARENAS[arena]


def poses_of(result: RunResult) -> np.ndarray:
    poses = np.asarray(result.series.get("poses", np.zeros((0, 3, 0))))
    if poses.ndim != 3 or poses.shape[0] == 0 or poses.shape[1] != 3:
        raise ValueError(f"result has no (K, 3, N) poses series (got shape {poses.shape})")
    return poses


def setup_arena(ax: Axes, result: RunResult) -> None:
    x0, x1, y0, y1 = arena_bounds(result)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def draw_outline(ax: Axes, result: RunResult, **kw) -> None:
    xy = np.asarray(packing_of(result).polygon().exterior.coords)
    ax.plot(xy[:, 0], xy[:, 1], kw.pop("fmt", "k--"), lw=kw.pop("lw", 1.0), **kw)


def mark_pivot(ax: Axes, xy: np.ndarray) -> None:
    ax.plot(xy[0], xy[1], "o", ms=11, mfc="white", mec="k", zorder=5)
    ax.annotate(str(PIVOT), xy, ha="center", va="center", fontsize=8, zorder=6)


def _last_snapshot(result: RunResult, k: int) -> int | None:
    """The latest stored snapshot at or before iteration ``k`` (None if there is none)."""
    stored = [s for s in result.snapshots if s <= k]
    return max(stored) if stored else None


def tiles_of(result: RunResult) -> list[Packing]:
    """Every packing of a sequential run (from its summary's tile centres), else the one."""
    cfg = result.config
    centers = result.summary.get("tile_centers")
    if cfg.get("tiling", "single") == "single" or not centers:
        return [packing_of(result)]
    radius, heading = float(cfg["packing_radius"]), float(cfg["packing_heading"])
    return [Packing(cfg["shape"], radius, tuple(c), heading) for c in centers]


def _state_runs(xy: np.ndarray, modes: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(mode, polyline) pieces of a path ``xy`` (K, 2) whose modes (K,) stay constant; each
    piece starts at the last point of the one before, so the path stays joined."""
    cuts = np.flatnonzero(np.diff(modes)) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts, len(modes)]
    return [(int(modes[a]), xy[max(a - 1, 0) : b]) for a, b in zip(starts, ends, strict=True)]


def _coverage_faults(result: RunResult) -> list[dict[str, Any]]:
    return [f for f in result.config.get("faults", ()) if f.get("kind") == "coverage"]


def draw_trajectories(
    ax: Axes,
    result: RunResult,
    upto: int | None = None,
    starts: bool = True,
    spill: bool = True,
    trail: int | None = None,
) -> list[Any]:
    """Draw one run at iteration ``upto``: spill, packing, obstacles, paths by state, robots.

    The spill at the start (light) and the spill left at the latest stored snapshot at or
    before ``upto`` (dark), the packing outline (every tile of a sequential run), the
    obstacles present by then, each planet's path coloured by its hybrid state, a coverage
    failure's stretch underlaid in red, and each robot at ``upto`` labelled with its index in
    the config (0 is the pivot, a white disc).

    Parameters
    ----------
    ax : axes to draw on.
    result : the run.
    upto : last iteration drawn (inclusive); ``None`` draws the whole run.
    starts : mark each planet's start position with a hollow square.
    spill : draw the spill rasters (when the result stores snapshots).
    trail : iterations of path drawn behind each robot (``None``: all).

    Returns
    -------
    Legend handles of what was drawn (for :func:`run_legend`).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    poses = poses_of(result)
    last = poses.shape[0] - 1
    k = last if upto is None else int(np.clip(upto, 0, last))
    lo = 0 if trail is None else max(0, k - int(trail))
    n = poses.shape[2]
    modes = np.asarray(result.series.get("modes", np.ones((poses.shape[0], n), np.int8)))
    setup_arena(ax, result)
    handles: list[Any] = []
    if spill and result.snapshots:
        extent = arena_bounds(result)
        first, now = min(result.snapshots), _last_snapshot(result, k)
        image = dict(extent=extent, origin="lower", interpolation="nearest", zorder=0)
        ax.imshow(spill_rgba(result.snapshots[first], INITIAL_SPILL_RGBA), **image)
        handles.append(Patch(color=INITIAL_SPILL_RGBA, label=f"spill at k = {first}"))
        if now is not None and now != first:
            ax.imshow(spill_rgba(result.snapshots[now], REMAINING_SPILL_RGBA), **image)
            handles.append(Patch(color=REMAINING_SPILL_RGBA, label=f"spill left at k = {now}"))
    for i, tile in enumerate(tiles_of(result)):
        xy = np.asarray(tile.polygon().exterior.coords)
        label = f"packing ({result.config.get('shape')})" if i == 0 else None
        line = ax.plot(xy[:, 0], xy[:, 1], "k--", lw=1.0, zorder=1, label=label)[0]
        if i == 0:
            handles.append(line)
    for start, segs in obstacle_segments(result):
        if start > k:
            continue
        for j, seg in enumerate(segs):
            line = ax.plot(
                seg[:, 0], seg[:, 1], "-", color=OBSTACLE_COLOUR, lw=3, solid_capstyle="round"
            )[0]
            if j == 0:
                line.set_label(f"obstacle (from k = {start})")
                handles.append(line)
    for fault in _coverage_faults(result):
        i, a = int(fault["robot"]), max(int(fault["start"]), lo)
        b = min(k, last if fault["end"] is None else int(fault["end"]) - 1)
        if a <= b and i < n:
            end = "" if fault["end"] is None else f"..{int(fault['end']) - 1}"
            (line,) = ax.plot(
                poses[a : b + 1, 0, i], poses[a : b + 1, 1, i], "-", color="red", lw=5,
                alpha=0.35, solid_capstyle="round", zorder=1.5,
                label=f"robot {i} cannot clean (k = {int(fault['start'])}{end})",
            )  # fmt: skip
            handles.append(line)
    for fault in result.config.get("faults", ()):
        i, a = int(fault["robot"]), int(fault["start"])
        if fault.get("kind") in ("mobility", "sensing") and a <= k and i < n:
            (line,) = ax.plot(
                poses[a, 0, i], poses[a, 1, i], "x", color="red", ms=10, mew=2, zorder=4.5,
                label=f"robot {i} stops (k = {a}, {fault['kind']})",
            )  # fmt: skip
            handles.append(line)
    seen: set[int] = set()
    for i in range(n):
        if i == PIVOT:
            (line,) = ax.plot(
                poses[lo : k + 1, 0, i], poses[lo : k + 1, 1, i], "k-", lw=1.2, zorder=2
            )
            if np.ptp(poses[: k + 1, :2, i], axis=0).max() > 0.05:  # it moved (led the team)
                line.set_label("pivot's path")
                handles.append(line)
            continue
        pieces = _state_runs(poses[lo : k + 1, :2, i], modes[lo : k + 1, i])
        seen.update(m for m, _ in pieces)
        ax.add_collection(
            LineCollection(
                [xy for _, xy in pieces],
                colors=[STATE_COLOURS.get(m, "k") for m, _ in pieces],
                linewidths=1.1,
                zorder=2,
            )
        )
        if starts:
            ax.plot(poses[0, 0, i], poses[0, 1, i], "s", ms=5, mfc="none", mec="k", zorder=3)
        ax.plot(
            poses[k, 0, i], poses[k, 1, i], "o", ms=9, mec="k", mew=0.6, zorder=4,
            color=STATE_COLOURS.get(int(modes[k, i]), "w"),
        )  # fmt: skip
        ax.annotate(str(i), poses[k, :2, i], ha="center", va="center", fontsize=6, zorder=5)
    mark_pivot(ax, poses[k, :2, PIVOT])
    states = [
        Line2D([], [], color=STATE_COLOURS[m], lw=2, label=STATE_NAMES[m])
        for m in sorted(seen)
        if m in STATE_COLOURS
    ]
    markers = [
        Line2D([], [], ls="", marker="o", ms=9, mfc="white", mec="k", label="pivot (robot 0)"),
        Line2D([], [], ls="", marker="o", ms=7, mfc="0.8", mec="k", label="robot i (in its state)"),
    ]
    if starts:
        markers.insert(1, Line2D([], [], ls="", marker="s", mfc="none", mec="k", label="start"))
    return handles + states + markers


def run_legend(ax: Axes, handles: Sequence[Any]) -> None:
    """The legend of :func:`draw_trajectories`' handles, outside the axes on the right."""
    ax.legend(
        handles=list(handles), loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8,
        frameon=False, borderaxespad=0.0,
    )  # fmt: skip


def run_title(result: RunResult) -> str:
    """What a run is: preset (or coverage kind), packing, team, safety, seed."""
    cfg, s = result.config, result.summary
    name = s.get("preset") or s.get("scenario") or "run"
    n = cfg.get("n_robots")
    return (
        f"{name}: {cfg.get('shape')} packing, N = {n} (pivot + {n - 1 if n else '?'}), "
        f"{cfg.get('safety')}, seed {cfg.get('seed')}"
    )


def stop_marker(ax: Axes, x: np.ndarray, y: np.ndarray, k_stop, colour) -> None:
    if k_stop is not None and 0 <= int(k_stop) < len(y):
        ax.plot(x[int(k_stop)], y[int(k_stop)], "*", ms=12, color=colour, mec="k", zorder=5)


def _stop_handle() -> Any:
    from matplotlib.lines import Line2D

    return Line2D(
        [], [], ls="", marker="*", ms=12, color="0.7", mec="k", label="k_stop (A <= 1% of A(0))"
    )


def line_colours(m: int) -> list:
    import matplotlib.pyplot as plt

    return list(plt.get_cmap("tab10")(np.arange(m) % 10))


def check_labels(results: Sequence[RunResult], labels: Sequence[str] | None) -> list[str]:
    if isinstance(results, (RunResult, Mapping, str)) or not isinstance(results, Sequence):
        raise TypeError(f"expected a list of RunResult, got {type(results).__name__}")
    if len(results) == 0:
        raise ValueError("need at least one result to plot")
    bad = [type(r).__name__ for r in results if not isinstance(r, RunResult)]
    if bad:
        raise TypeError(f"expected a list of RunResult, got an item of type {bad[0]}")
    if labels is None:
        return [f"N = {r.config.get('n_robots', '?')}" for r in results]
    if len(labels) != len(results):
        raise ValueError(f"got {len(labels)} labels for {len(results)} results")
    return [str(label) for label in labels]


def plot_area(
    results: Sequence[RunResult],
    labels: Sequence[str] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Figure:
    """Remaining spill area A(k) of each result, with a star at its k_stop (in the legend).

    One result also gets the 1% line that defines k_stop and a dotted line at k_converge.
    Returns the figure of ``ax`` (a new one when ``ax`` is ``None``).
    """
    labels = check_labels(results, labels)
    if ax is None:
        fig = Figure(figsize=(6, 3.8), layout="constrained")
        ax = fig.add_subplot()
    stops = False
    for res, label, colour in zip(results, labels, line_colours(len(results)), strict=True):
        area = np.asarray(res.series["area"])
        k = np.arange(area.size)
        ax.plot(k, area, "-", color=colour, label=label)
        stop_marker(ax, k, area, res.summary.get("k_stop"), colour)
        stops = stops or res.summary.get("k_stop") is not None
    handles, _ = ax.get_legend_handles_labels()
    if len(results) == 1:
        s = results[0].summary
        a0 = s.get("a0")
        if a0 is not None:
            handles.append(ax.axhline(0.01 * a0, color="0.5", lw=0.8, ls="--", label="1% of A(0)"))
        if s.get("k_converge") is not None:
            handles.append(
                ax.axvline(
                    s["k_converge"],
                    color="0.3",
                    lw=0.8,
                    ls=":",
                    label=f"k_converge = {s['k_converge']} (planets gathered)",
                )
            )
        res = results[0]
        for start, _ in obstacle_segments(res):
            handles.append(
                ax.axvline(
                    start, color=OBSTACLE_COLOUR, lw=1.0, label=f"obstacle appears (k = {start})"
                )
            )
        for fault in res.config.get("faults", ()):
            a, b = int(fault["start"]), fault["end"]
            label = f"robot {fault['robot']}: {fault['kind']} failure"
            if b is None:
                handles.append(
                    ax.axvline(a, color="red", lw=1.0, ls="-.", label=f"{label} (k = {a})")
                )
            else:
                span = ax.axvspan(a, int(b), color="red", alpha=0.12, lw=0)
                span.set_label(f"{label} (k = {a}..{int(b) - 1})")
                handles.append(span)
        if s.get("k_stop") is not None:
            stop = _stop_handle()
            stop.set_label(f"k_stop = {s['k_stop']} (A <= 1% of A(0))")
            handles.append(stop)
    elif stops:
        handles.append(_stop_handle())
    ax.set_xlabel("iteration k")
    ax.set_ylabel("remaining area A (m²)")
    ax.set_ylim(bottom=0.0)
    ax.legend(handles=handles, fontsize=8)
    if title is not None:
        ax.set_title(title, fontsize=10)
    return ax.figure


def shared_label(label: str) -> str:
    """A legend label shared by panels of different runs ("packing (square)" -> "packing")."""
    if label.startswith("packing"):
        return "packing"
    if label.startswith("spill left"):
        return "spill left at the end"
    return label


def obstacle_segments(result: RunResult) -> list[tuple[int, np.ndarray]]:
    """(appearance iteration, (M, 2, 2) segments) of each obstacle event of a run."""
    out = []
    for event in result.config.get("obstacles", ()):
        out.append((int(event["start"]), np.asarray(event["segments"], float).reshape(-1, 2, 2)))
    return out


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as a PNG at ``path`` through a temporary file in the same folder."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"save_figure writes PNG files; got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"folder {str(path.parent)!r} does not exist")
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi))
    return path


def trajectories_figure(result: RunResult, upto: int | None = None) -> Figure:
    """``trajectories.png``: the run (:func:`draw_trajectories`) titled and with its legend,
    sized to the arena's aspect so that it fills the figure."""
    x0, x1, y0, y1 = arena_bounds(result)
    height = 5.0
    fig = Figure(figsize=(height * (x1 - x0) / (y1 - y0) + 3.0, height), layout="constrained")
    ax = fig.add_subplot()
    run_legend(ax, draw_trajectories(ax, result, upto=upto))
    s = result.summary
    ax.set_title(
        f"{run_title(result)}\nk_stop = {s.get('k_stop')}, k_converge = {s.get('k_converge')}, "
        f"{s.get('iterations', poses_of(result).shape[0])} iterations",
        fontsize=9,
    )
    return fig


def save_run_figures(result: RunResult, folder: str | Path) -> list[Path]:
    """Write ``trajectories.png`` and ``area.png`` of one run into ``folder``; their paths."""
    folder = Path(folder)
    cfg = result.config
    area = plot_area([result], [f"A(k), N = {cfg.get('n_robots')}"], title=run_title(result))
    return [
        save_figure(trajectories_figure(result), folder / "trajectories.png"),
        save_figure(area, folder / "area.png"),
    ]
