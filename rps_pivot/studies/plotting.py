"""Figures of the paper from :class:`~rps_pivot.model.metrics.RunResult` objects.

Every function here only reads results and returns a matplotlib :class:`~matplotlib.figure.Figure`;
nothing is shown. :func:`save_figure` writes a PNG atomically. The packing outline is rebuilt from
each result's config (shape, circumradius, heading; centre at the origin), the arena from its
``arena`` name. Robot ``i`` has the same colour in every figure (the Robotarium's colour map) and
robot 0, the pivot, is marked "1" as in the paper.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rps_pivot.mission.display import robot_colours, spill_rgba
from rps_pivot.model.config import ARENAS
from rps_pivot.model.geometry import Packing
from rps_pivot.model.metrics import RunResult, atomic_write

__all__ = [
    "PAPER_SHAPE_ORDER",
    "arena_bounds",
    "draw_trajectories",
    "fig4_trajectories",
    "fig5_snapshots",
    "fig6ab",
    "fig7_team_sizes",
    "fig9abc",
    "packing_of",
    "plot_area",
    "save_figure",
    "save_run_figures",
]

#: panel order of Fig. 4
PAPER_SHAPE_ORDER = ("triangle", "square", "hexagon", "circle")
PIVOT = 0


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
    ax.annotate("1", xy, ha="center", va="center", fontsize=8, zorder=6)


def draw_trajectories(
    ax: Axes, result: RunResult, upto: int | None = None, starts: bool = True
) -> None:
    """Draw the packing outline, every planet's path up to iteration ``upto`` and the pivot.

    Parameters
    ----------
    ax : axes to draw on.
    result : the run.
    upto : last iteration drawn (inclusive); ``None`` draws the whole run.
    starts : mark each planet's start position with a hollow square.
    """
    poses = _poses(result)
    k = poses.shape[0] - 1 if upto is None else int(np.clip(upto, 0, poses.shape[0] - 1))
    n = poses.shape[2]
    colours = robot_colours(n)
    _setup_arena(ax, result)
    _outline(ax, result)
    for i in range(n):
        if i == PIVOT:
            continue
        ax.plot(poses[: k + 1, 0, i], poses[: k + 1, 1, i], "-", color=colours[i], lw=1.0)
        if starts:
            ax.plot(poses[0, 0, i], poses[0, 1, i], "s", ms=5, mfc="none", mec=colours[i])
        ax.plot(poses[k, 0, i], poses[k, 1, i], "o", ms=5, color=colours[i])
    _mark_pivot(ax, poses[k, :2, PIVOT])


def _stop_marker(ax: Axes, x: np.ndarray, y: np.ndarray, k_stop, colour) -> None:
    if k_stop is not None and 0 <= int(k_stop) < len(y):
        ax.plot(x[int(k_stop)], y[int(k_stop)], "*", ms=12, color=colour, mec="k", zorder=5)


def _line_colours(m: int) -> list:
    import matplotlib.pyplot as plt

    return list(plt.get_cmap("tab10")(np.arange(m) % 10))


def _check_labels(results: Sequence[RunResult], labels: Sequence[str] | None) -> list[str]:
    if len(results) == 0:
        raise ValueError("need at least one result to plot")
    if labels is None:
        return [f"N = {r.config.get('n_robots', '?')}" for r in results]
    if len(labels) != len(results):
        raise ValueError(f"got {len(labels)} labels for {len(results)} results")
    return [str(label) for label in labels]


def plot_area(
    results: Sequence[RunResult], labels: Sequence[str] | None = None, ax: Axes | None = None
) -> Figure:
    """Remaining spill area A(k) of each result, with a star at its k_stop.

    Returns the figure of ``ax`` (a new one when ``ax`` is ``None``).
    """
    labels = _check_labels(results, labels)
    if ax is None:
        fig = Figure(figsize=(5, 3.5), layout="constrained")
        ax = fig.add_subplot()
    for res, label, colour in zip(results, labels, _line_colours(len(results)), strict=True):
        area = np.asarray(res.series["area"])
        k = np.arange(area.size)
        ax.plot(k, area, "-", color=colour, label=label)
        _stop_marker(ax, k, area, res.summary.get("k_stop"), colour)
    ax.set_xlabel("iteration k")
    ax.set_ylabel("remaining area A (m²)")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=8)
    return ax.figure


def fig4_trajectories(results_by_shape: Mapping[str, RunResult]) -> Figure:
    """Fig. 4: one panel per packing shape (2 x 2) with the trajectories of the whole run."""
    if not 1 <= len(results_by_shape) <= 4:
        raise ValueError(f"fig4 takes 1 to 4 shapes, got {len(results_by_shape)}")
    order = [s for s in PAPER_SHAPE_ORDER if s in results_by_shape]
    order += [s for s in results_by_shape if s not in order]
    fig = Figure(figsize=(9, 9), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, shape in zip(axes, order, strict=False):
        draw_trajectories(ax, results_by_shape[shape])
        ax.set_title(f"{shape} packing")
    for ax in axes[len(order) :]:
        ax.set_axis_off()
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
    for ax, snap_k in _snapshot_panels(fig, result, ks):
        draw_trajectories(ax, result, upto=snap_k, starts=False)
    return fig


def _snapshot_panels(fig: Figure, result: RunResult, ks: Sequence[int]) -> list[tuple[Any, int]]:
    """One panel per iteration of ``ks``: the remaining spill of the nearest stored snapshot,
    titled with its iteration; returns (axes, snapshot iteration) pairs to draw on."""
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    panels = []
    for ax, k in zip(np.atleast_1d(fig.subplots(1, len(ks))), ks, strict=True):
        snap = _nearest_snapshot(result, int(k))
        ax.imshow(
            spill_rgba(result.snapshots[snap], (0.3, 0.3, 0.3, 0.6)),
            extent=arena_bounds(result),
            origin="lower",
            interpolation="nearest",
        )
        ax.set_title(f"k = {snap}")
        panels.append((ax, snap))
    return panels


def _sorted_by_n(results_by_n: Mapping[int, RunResult]) -> list[tuple[int, RunResult]]:
    if len(results_by_n) == 0:
        raise ValueError("need at least one result to plot")
    return sorted(results_by_n.items())


def fig7_team_sizes(results_by_n: Mapping[int, RunResult]) -> Figure:
    """Fig. 7: row 1 the initial distributions (packing disc darker), row 2 the trajectories."""
    items = _sorted_by_n(results_by_n)
    m = len(items)
    fig = Figure(figsize=(3.2 * m, 6.6), layout="constrained")
    axes = fig.subplots(2, m, squeeze=False)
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
                top.plot(poses[0, 0, i], poses[0, 1, i], "o", ms=6, color=colours[i], mec="k")
        _mark_pivot(top, poses[0, :2, PIVOT])
        top.set_title(f"N = {n}: initial")
        draw_trajectories(bottom, res)
        bottom.set_title(f"N = {n}: trajectories")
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


def _draw_obstacles(ax: Axes, result: RunResult) -> None:
    for _, segs in _obstacle_segments(result):
        for seg in segs:
            ax.plot(seg[:, 0], seg[:, 1], "-", color="firebrick", lw=3, solid_capstyle="round")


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
    snap = _nearest_snapshot(result, k_obs)
    ax_c.imshow(
        spill_rgba(result.snapshots[snap], (0.3, 0.3, 0.3, 0.6)),
        extent=arena_bounds(result),
        origin="lower",
        interpolation="nearest",
    )
    draw_trajectories(ax_c, result, upto=k_obs, starts=False)
    _draw_obstacles(ax_c, result)
    ax_c.set_title(f"(c) obstacle appears at k = {k_obs}")
    draw_trajectories(ax_d, result)
    _draw_obstacles(ax_d, result)
    ax_d.set_title("(d) trajectories avoiding it")
    return fig


#: colours of the hybrid states in Fig. 6a-b (States 1-4 of Fig. 3)
STATE_COLOURS = {1: "tab:gray", 2: "tab:green", 3: "tab:blue", 4: "tab:orange"}


def fig6ab(result: RunResult) -> Figure:
    """Figs. 6a-b (Situation II): (a) the spill covering part of the packing and the robots'
    start, (b) the paths coloured by the state each robot is in (States 1-4 of Fig. 3)."""
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    poses = _poses(result)
    modes = np.asarray(result.series.get("modes", np.zeros((0, 0))))
    if modes.shape[:2] != poses.shape[::2]:
        raise ValueError(f"result has no (K, N) modes series matching its poses {poses.shape}")
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax_a, ax_b = fig.subplots(1, 2)
    first = min(result.snapshots)
    for ax in (ax_a, ax_b):
        ax.imshow(
            spill_rgba(result.snapshots[first], (0.3, 0.3, 0.3, 0.45)),
            extent=arena_bounds(result),
            origin="lower",
            interpolation="nearest",
        )
    draw_trajectories(ax_a, result, upto=0)
    ax_a.set_title("(a) Situation II: dS exists at the start")
    _setup_arena(ax_b, result)
    _outline(ax_b, result)
    for i in range(poses.shape[2]):
        if i == PIVOT:
            continue
        xy, m = poses[:, :2, i], modes[:, i]
        for state, colour in STATE_COLOURS.items():
            # each state's stretches of the path, broken where the robot is in another state
            path = np.where((m == state)[:, None], xy, np.nan)
            ax_b.plot(path[:, 0], path[:, 1], "-", color=colour, lw=1.0)
        ax_b.plot(xy[0, 0], xy[0, 1], "s", ms=5, mfc="none", mec="k")
        ax_b.annotate(str(i + 1), xy[0], fontsize=7, xytext=(3, 3), textcoords="offset points")
    _mark_pivot(ax_b, poses[-1, :2, PIVOT])
    for state, colour in STATE_COLOURS.items():
        ax_b.plot([], [], "-", color=colour, label=f"State {state}")
    ax_b.legend(fontsize=7, loc="upper right")
    ax_b.set_title("(b) trajectories by state")
    return fig


def fig8(result: RunResult, ks: Sequence[int] | None = None) -> Figure:
    """Fig. 8 (Sc. 5): remaining spill and paths at the stored snapshots nearest to ``ks``
    (default: four evenly spread over the run), with every packing of the partition outlined."""
    centers = result.summary.get("tile_centers")
    if result.config.get("tiling", "single") == "single" or not centers:
        raise ValueError("result is not a sequential coverage run (tiling 'single')")
    cfg = result.config
    tiles = [
        Packing(cfg["shape"], float(cfg["packing_radius"]), tuple(c), float(cfg["packing_heading"]))
        for c in centers
    ]
    poses = _poses(result)
    if ks is None:
        ks = np.linspace(0, poses.shape[0] - 1, 4).astype(int)
    colours = robot_colours(poses.shape[2])
    fig = Figure(figsize=(3.4 * len(ks), 3.6), layout="constrained")
    for ax, snap in _snapshot_panels(fig, result, ks):
        _setup_arena(ax, result)
        for t in tiles:
            xy = np.asarray(t.polygon().exterior.coords)
            ax.plot(xy[:, 0], xy[:, 1], ":", color="0.5", lw=0.8)
        for i in range(1, poses.shape[2]):
            ax.plot(poses[: snap + 1, 0, i], poses[: snap + 1, 1, i], "-", color=colours[i], lw=0.8)
        ax.plot(poses[: snap + 1, 0, PIVOT], poses[: snap + 1, 1, PIVOT], "k-", lw=1.2)
        _mark_pivot(ax, poses[snap, :2, PIVOT])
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
        label=f"coverage failure (k = {start}..{end})",
    )
    _mark_pivot(ax_d, poses[-1, :2, PIVOT])
    ax_d.legend(fontsize=7, loc="upper right")
    ax_d.set_title(f"(d) robot {robot + 1}")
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


def save_run_figures(result: RunResult, folder: str | Path) -> list[Path]:
    """Write ``trajectories.png`` and ``area.png`` of one run into ``folder``; their paths."""
    folder = Path(folder)
    traj = Figure(figsize=(6, 6), layout="constrained")
    ax = traj.add_subplot()
    draw_trajectories(ax, result)
    cfg = result.config
    ax.set_title(f"{cfg.get('shape')} packing, N = {cfg.get('n_robots')}, {cfg.get('safety')}")
    area = plot_area([result], [f"N = {cfg.get('n_robots')}"])
    return [
        save_figure(traj, folder / "trajectories.png"),
        save_figure(area, folder / "area.png"),
    ]
