"""Figures of the paper from :class:`~rps_pivot.model.metrics.RunResult` objects.

Every function here only reads results and returns a matplotlib :class:`~matplotlib.figure.Figure`;
nothing is shown. :func:`save_figure` writes a PNG atomically. The packing outline is rebuilt from
each result's config (shape, circumradius, heading; centre at the origin), the arena from its
``arena`` name. Paths are coloured by hybrid state
(:data:`~rps_pivot.mission.display.STATE_COLOURS`)
and every robot is labelled with its index in the config: robot 0 is the pivot (the paper
numbers from 1). :func:`trajectories_figure` and :func:`plot_area` are the figures of
``rps-pivot run``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rps_pivot.mission.display import STATE_COLOURS, STATE_NAMES, robot_colours, spill_rgba
from rps_pivot.model.config import ARENAS
from rps_pivot.model.geometry import Packing
from rps_pivot.model.metrics import RunResult, atomic_write

__all__ = [
    "PAPER_SHAPE_ORDER",
    "arena_bounds",
    "draw_trajectories",
    "fig4_trajectories",
    "fig5_snapshots",
    "fig7_team_sizes",
    "fig9abc",
    "packing_of",
    "plot_area",
    "run_legend",
    "run_title",
    "save_figure",
    "save_run_figures",
    "snapshot_figure",
    "trajectories_figure",
]

#: panel order of Fig. 4
PAPER_SHAPE_ORDER = ("triangle", "square", "hexagon", "circle")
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


def _poses(result: RunResult) -> np.ndarray:
    poses = np.asarray(result.series.get("poses", np.zeros((0, 3, 0))))
    if poses.ndim != 3 or poses.shape[0] == 0 or poses.shape[1] != 3:
        raise ValueError(f"result has no (K, 3, N) poses series (got shape {poses.shape})")
    return poses


def _setup_arena(ax: Axes, result: RunResult) -> None:
    x0, x1, y0, y1 = arena_bounds(result)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _outline(ax: Axes, result: RunResult, **kw) -> None:
    xy = np.asarray(packing_of(result).polygon().exterior.coords)
    ax.plot(xy[:, 0], xy[:, 1], kw.pop("fmt", "k--"), lw=kw.pop("lw", 1.0), **kw)


def _mark_pivot(ax: Axes, xy: np.ndarray) -> None:
    ax.plot(xy[0], xy[1], "o", ms=11, mfc="white", mec="k", zorder=5)
    ax.annotate(str(PIVOT), xy, ha="center", va="center", fontsize=8, zorder=6)


def _last_snapshot(result: RunResult, k: int) -> int | None:
    """The latest stored snapshot at or before iteration ``k`` (None if there is none)."""
    stored = [s for s in result.snapshots if s <= k]
    return max(stored) if stored else None


def _tiles(result: RunResult) -> list[Packing]:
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

    poses = _poses(result)
    last = poses.shape[0] - 1
    k = last if upto is None else int(np.clip(upto, 0, last))
    lo = 0 if trail is None else max(0, k - int(trail))
    n = poses.shape[2]
    modes = np.asarray(result.series.get("modes", np.ones((poses.shape[0], n), np.int8)))
    _setup_arena(ax, result)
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
    for i, tile in enumerate(_tiles(result)):
        xy = np.asarray(tile.polygon().exterior.coords)
        label = f"packing ({result.config.get('shape')})" if i == 0 else None
        line = ax.plot(xy[:, 0], xy[:, 1], "k--", lw=1.0, zorder=1, label=label)[0]
        if i == 0:
            handles.append(line)
    for start, segs in _obstacle_segments(result):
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
    _mark_pivot(ax, poses[k, :2, PIVOT])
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


def _stop_marker(ax: Axes, x: np.ndarray, y: np.ndarray, k_stop, colour) -> None:
    if k_stop is not None and 0 <= int(k_stop) < len(y):
        ax.plot(x[int(k_stop)], y[int(k_stop)], "*", ms=12, color=colour, mec="k", zorder=5)


def _stop_handle() -> Any:
    from matplotlib.lines import Line2D

    return Line2D(
        [], [], ls="", marker="*", ms=12, color="0.7", mec="k", label="k_stop (A <= 1% of A(0))"
    )


def _line_colours(m: int) -> list:
    import matplotlib.pyplot as plt

    return list(plt.get_cmap("tab10")(np.arange(m) % 10))


def _check_labels(results: Sequence[RunResult], labels: Sequence[str] | None) -> list[str]:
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
    labels = _check_labels(results, labels)
    if ax is None:
        fig = Figure(figsize=(6, 3.8), layout="constrained")
        ax = fig.add_subplot()
    stops = False
    for res, label, colour in zip(results, labels, _line_colours(len(results)), strict=True):
        area = np.asarray(res.series["area"])
        k = np.arange(area.size)
        ax.plot(k, area, "-", color=colour, label=label)
        _stop_marker(ax, k, area, res.summary.get("k_stop"), colour)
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
        for start, _ in _obstacle_segments(res):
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


def _generic(label: str) -> str:
    """A legend label shared by panels of different runs ("packing (square)" -> "packing")."""
    if label.startswith("packing"):
        return "packing"
    if label.startswith("spill left"):
        return "spill left at the end"
    return label


def fig4_trajectories(results_by_shape: Mapping[str, RunResult]) -> Figure:
    """Fig. 4: one panel per packing shape (2 x 2) with the trajectories of the whole run."""
    if not 1 <= len(results_by_shape) <= 4:
        raise ValueError(f"fig4 takes 1 to 4 shapes, got {len(results_by_shape)}")
    order = [s for s in PAPER_SHAPE_ORDER if s in results_by_shape]
    order += [s for s in results_by_shape if s not in order]
    fig = Figure(figsize=(9, 9), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    handles: dict[str, Any] = {}
    for ax, shape in zip(axes, order, strict=False):
        for h in draw_trajectories(ax, results_by_shape[shape]):
            handles.setdefault(_generic(h.get_label()), h)
        ax.set_title(f"{shape} packing")
    for ax in axes[len(order) :]:
        ax.set_axis_off()
    for label, h in handles.items():
        h.set_label(label)
    fig.legend(handles=list(handles.values()), loc="outside lower center", ncols=4, fontsize=8)
    return fig


def _nearest_snapshot(result: RunResult, k: int) -> int:
    stored = np.array(sorted(result.snapshots))
    return int(stored[np.argmin(np.abs(stored - k))])


def fig5_snapshots(result: RunResult, ks: Sequence[int]) -> Figure:
    """Fig. 5: remaining spill (shaded) and trajectories so far at the stored snapshot nearest
    to each iteration in ``ks``.
    """
    if len(ks) == 0:
        raise ValueError("ks must name at least one iteration")
    fig = Figure(figsize=(3.2 * len(ks), 3.4), layout="constrained")
    handles: list[Any] = []
    for ax, snap_k in _snapshot_panels(fig, result, ks, draw_spill=False):
        handles = draw_trajectories(ax, result, upto=snap_k, starts=False)
    kept = [h for h in handles if not h.get_label().startswith("spill left")]
    fig.legend(handles=kept, loc="outside lower center", ncols=min(len(kept), 5), fontsize=7)
    return fig


def snapshot_figure(result: RunResult, ks: Sequence[int]) -> Figure:
    """The run at each iteration of ``ks`` (its stored snapshot nearest to it), one panel each,
    titled with the run; ``snapshots.png`` of ``rps-pivot run --snapshots``."""
    fig = fig5_snapshots(result, ks)
    fig.suptitle(run_title(result), fontsize=10)
    return fig


def _snapshot_panels(
    fig: Figure, result: RunResult, ks: Sequence[int], draw_spill: bool = True
) -> list[tuple[Any, int]]:
    """One panel per iteration of ``ks``: the remaining spill of the nearest stored snapshot
    (unless ``draw_spill`` is false), titled with its iteration; returns (axes, snapshot
    iteration) pairs to draw on."""
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    panels = []
    for ax, k in zip(np.atleast_1d(fig.subplots(1, len(ks))), ks, strict=True):
        snap = _nearest_snapshot(result, int(k))
        if draw_spill:
            ax.imshow(
                spill_rgba(result.snapshots[snap], REMAINING_SPILL_RGBA),
                extent=arena_bounds(result),
                origin="lower",
                interpolation="nearest",
            )
        ax.set_title(f"k = {snap}")
        panels.append((ax, snap))
    return panels


def _sorted_by_n(results_by_n: Mapping[int, RunResult]) -> list[tuple[int, RunResult]]:
    if not isinstance(results_by_n, Mapping):
        raise TypeError(
            "expected a mapping of team size N to RunResult (e.g. {11: result}), got "
            f"{type(results_by_n).__name__}"
        )
    if len(results_by_n) == 0:
        raise ValueError("need at least one result to plot")
    for n, res in results_by_n.items():
        if not isinstance(res, RunResult) or isinstance(n, bool) or not isinstance(n, int):
            raise TypeError(
                f"expected team size N (an int) -> RunResult, got {n!r} -> {type(res).__name__}"
            )
    return sorted(results_by_n.items())


def fig7_team_sizes(results_by_n: Mapping[int, RunResult]) -> Figure:
    """Fig. 7: row 1 the initial distributions (packing disc darker), row 2 the trajectories."""
    items = _sorted_by_n(results_by_n)
    m = len(items)
    fig = Figure(figsize=(3.2 * m, 6.6), layout="constrained")
    axes = fig.subplots(2, m, squeeze=False)
    handles: dict[str, Any] = {}
    for col, (n, res) in enumerate(items):
        top, bottom = axes[0, col], axes[1, col]
        poses = _poses(res)
        _setup_arena(top, res)
        top.set_facecolor("0.92")
        xy = np.asarray(packing_of(res).polygon().exterior.coords)
        top.fill(xy[:, 0], xy[:, 1], color="0.6")
        colours = robot_colours(poses.shape[2])
        for i in range(poses.shape[2]):
            if i != PIVOT:
                top.plot(poses[0, 0, i], poses[0, 1, i], "o", ms=9, color=colours[i], mec="k")
                top.annotate(str(i), poses[0, :2, i], ha="center", va="center", fontsize=6)
        _mark_pivot(top, poses[0, :2, PIVOT])
        top.set_title(f"N = {n}: initial")
        for h in draw_trajectories(bottom, res):
            handles.setdefault(_generic(h.get_label()), h)
        bottom.set_title(f"N = {n}: trajectories")
    for label, h in handles.items():
        h.set_label(label)
    fig.legend(handles=list(handles.values()), loc="outside lower center", ncols=5, fontsize=8)
    return fig


def fig9abc(results_by_n: Mapping[int, RunResult]) -> Figure:
    """Fig. 9a-c: (a) area, (b) Lyapunov candidate (log scale), (c) distance of all planets.

    (b) uses the pairwise form of eq. 18, or the pivot form for a one-planet team, for which the
    pairwise sum is identically zero. Stars mark k_stop in (a) and (b).
    """
    items = _sorted_by_n(results_by_n)
    fig = Figure(figsize=(14, 4), layout="constrained")
    ax_a, ax_b, ax_c = fig.subplots(1, 3)
    results = [res for _, res in items]
    labels = [f"N = {n}" for n, _ in items]
    plot_area(results, labels, ax=ax_a)
    ax_a.set_title("(a) area evolution")
    for (n, res), colour in zip(items, _line_colours(len(items)), strict=True):
        one_planet = _poses(res).shape[2] == 2
        lyap = np.asarray(res.series["lyapunov_pivot" if one_planet else "lyapunov_pairwise"])
        k = np.arange(lyap.size)
        label = f"N = {n}" + (" (pivot form)" if one_planet else "")
        ax_b.plot(k, lyap, "-", color=colour, label=label)
        _stop_marker(ax_b, k, lyap, res.summary.get("k_stop"), colour)
        dist = np.asarray(res.series["distance"])[:, 1:].sum(axis=1)
        ax_c.plot(np.arange(dist.size), dist, "-", color=colour, label=f"N = {n}")
    ax_b.set_yscale("log")
    ax_b.set_xlabel("iteration k")
    ax_b.set_ylabel("Lyapunov candidate L (m, log scale)")
    ax_b.set_title("(b) convergence")
    ax_b.legend(fontsize=8)
    ax_c.set_xlabel("iteration k")
    ax_c.set_ylabel("distance traveled by all planets (m)")
    ax_c.set_title("(c) distance traveled")
    ax_c.legend(fontsize=8)
    return fig


def _obstacle_segments(result: RunResult) -> list[tuple[int, np.ndarray]]:
    """(appearance iteration, (M, 2, 2) segments) of each obstacle event of a run."""
    out = []
    for event in result.config.get("obstacles", ()):
        out.append((int(event["start"]), np.asarray(event["segments"], float).reshape(-1, 2, 2)))
    return out


def fig6cd(result: RunResult) -> Figure:
    """Figs. 6c-d (Sc. 4): (c) the spill and paths when the obstacle appears, (d) the run."""
    events = _obstacle_segments(result)
    if not events:
        raise ValueError("result has no obstacle events (Sc. 4)")
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    k_obs = events[0][0]
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax_c, ax_d = fig.subplots(1, 2)
    draw_trajectories(ax_c, result, upto=k_obs, starts=False)
    last = _poses(result).shape[0] - 1
    ended = f" (the run ended at k = {last})" if k_obs > last else ""
    ax_c.set_title(f"(c) obstacle appears at k = {k_obs}{ended}", fontsize=10)
    run_legend(ax_d, draw_trajectories(ax_d, result))
    ax_d.set_title("(d) trajectories avoiding it")
    return fig


def fig8(result: RunResult, ks: Sequence[int] | None = None) -> Figure:
    """Fig. 8 (Sc. 5): remaining spill and paths at the stored snapshots nearest to ``ks``
    (default: four evenly spread over the run), with every packing of the partition outlined."""
    centers = result.summary.get("tile_centers")
    if result.config.get("tiling", "single") == "single" or not centers:
        raise ValueError("result is not a sequential coverage run (tiling 'single')")
    poses = _poses(result)
    if ks is None:
        ks = np.linspace(0, poses.shape[0] - 1, 4).astype(int)
    fig = Figure(figsize=(3.4 * len(ks), 4.2), layout="constrained")
    handles: dict[str, Any] = {}
    for ax, snap in _snapshot_panels(fig, result, ks, draw_spill=False):
        for h in draw_trajectories(ax, result, upto=snap, starts=False):
            handles.setdefault(_generic(h.get_label()), h)
    for label, h in handles.items():
        h.set_label(label if label != "spill left at the end" else "spill left then")
    fig.legend(handles=list(handles.values()), loc="outside lower center", ncols=6, fontsize=7)
    return fig


def fig9de(faulty: RunResult, nominal: RunResult | None = None) -> Figure:
    """Figs. 9d-e (Sc. 3): (d) the faulty robot's path, its failure window in red; (e) the area
    with the failure (red, dashed) and without it (black)."""
    faults = [f for f in faulty.config.get("faults", ()) if f["kind"] == "coverage"]
    if not faults:
        raise ValueError("result has no coverage fault (Sc. 3)")
    fault = faults[0]
    robot, start = int(fault["robot"]), int(fault["start"])
    poses = _poses(faulty)
    end = poses.shape[0] if fault["end"] is None else min(int(fault["end"]), poses.shape[0])
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax_d, ax_e = fig.subplots(1, 2)
    _setup_arena(ax_d, faulty)
    _outline(ax_d, faulty)
    ax_d.plot(poses[:, 0, robot], poses[:, 1, robot], "-", color="tab:blue", lw=1, label="cleaning")
    ax_d.plot(
        poses[start:end, 0, robot],
        poses[start:end, 1, robot],
        "-",
        color="red",
        lw=1.6,
        label=f"coverage failure (k = {start}.."
        + ("end" if fault["end"] is None else f"{int(fault['end']) - 1}")
        + ")",
    )
    _mark_pivot(ax_d, poses[-1, :2, PIVOT])
    ax_d.legend(fontsize=7, loc="upper right")
    ax_d.set_title(f"(d) robot {robot}")
    area = np.asarray(faulty.series["area"])
    ax_e.plot(np.arange(area.size), area, "--", color="red", label="with failure")
    _stop_marker(ax_e, np.arange(area.size), area, faulty.summary.get("k_stop"), "red")
    if nominal is not None:
        ref = np.asarray(nominal.series["area"])
        ax_e.plot(np.arange(ref.size), ref, "-", color="black", label="without failure")
        _stop_marker(ax_e, np.arange(ref.size), ref, nominal.summary.get("k_stop"), "black")
    for k in (start, end):
        ax_e.axvline(k, color="0.6", lw=0.8, ls=":")
    ax_e.set_xlabel("iteration k")
    ax_e.set_ylabel("remaining area A (m²)")
    ax_e.set_ylim(bottom=0.0)
    ax_e.legend(fontsize=8)
    ax_e.set_title("(e) area")
    return fig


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
        f"{s.get('iterations', _poses(result).shape[0])} iterations",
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
