"""Figures of the paper from :class:`~rps_pivot.model.metrics.RunResult` objects.

Every function here only reads results and returns a matplotlib :class:`~matplotlib.figure.Figure`;
nothing is shown. Each panel of a run is drawn as ``rps-pivot run`` draws it
(:func:`~rps_pivot.studies.run_figures.draw_trajectories`: spill, packing, obstacles, paths
coloured by hybrid state, robots labelled with their index in the config, robot 0 the pivot;
the paper numbers from 1). The run figures are re-exported here (:func:`draw_trajectories`,
:func:`plot_area`, :func:`save_run_figures`, :func:`save_figure`, ...).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rps_pivot.mission.display import robot_colours, spill_rgba
from rps_pivot.model.metrics import RunResult

from .run_figures import (
    PIVOT,
    REMAINING_SPILL_RGBA,
    arena_bounds,
    draw_outline,
    draw_trajectories,
    line_colours,
    mark_pivot,
    obstacle_segments,
    packing_of,
    plot_area,
    poses_of,
    run_legend,
    run_title,
    save_figure,
    save_run_figures,
    setup_arena,
    shared_label,
    stop_marker,
    trajectories_figure,
)

__all__ = [
    "PAPER_SHAPE_ORDER",
    "arena_bounds",
    "draw_trajectories",
    "fig4_trajectories",
    "fig5_snapshots",
    "fig6ab",
    "fig6cd",
    "fig7_team_sizes",
    "fig8",
    "fig9abc",
    "fig9de",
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
            handles.setdefault(shared_label(h.get_label()), h)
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
        poses = poses_of(res)
        setup_arena(top, res)
        top.set_facecolor("0.92")
        xy = np.asarray(packing_of(res).polygon().exterior.coords)
        top.fill(xy[:, 0], xy[:, 1], color="0.6")
        colours = robot_colours(poses.shape[2])
        for i in range(poses.shape[2]):
            if i != PIVOT:
                top.plot(poses[0, 0, i], poses[0, 1, i], "o", ms=9, color=colours[i], mec="k")
                top.annotate(str(i), poses[0, :2, i], ha="center", va="center", fontsize=6)
        mark_pivot(top, poses[0, :2, PIVOT])
        top.set_title(f"N = {n}: initial")
        for h in draw_trajectories(bottom, res):
            handles.setdefault(shared_label(h.get_label()), h)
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
    for (n, res), colour in zip(items, line_colours(len(items)), strict=True):
        one_planet = poses_of(res).shape[2] == 2
        lyap = np.asarray(res.series["lyapunov_pivot" if one_planet else "lyapunov_pairwise"])
        k = np.arange(lyap.size)
        label = f"N = {n}" + (" (pivot form)" if one_planet else "")
        ax_b.plot(k, lyap, "-", color=colour, label=label)
        stop_marker(ax_b, k, lyap, res.summary.get("k_stop"), colour)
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


def fig6cd(result: RunResult) -> Figure:
    """Figs. 6c-d (Sc. 4): (c) the spill and paths when the obstacle appears, (d) the run."""
    events = obstacle_segments(result)
    if not events:
        raise ValueError("result has no obstacle events (Sc. 4)")
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    k_obs = events[0][0]
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax_c, ax_d = fig.subplots(1, 2)
    draw_trajectories(ax_c, result, upto=k_obs, starts=False)
    last = poses_of(result).shape[0] - 1
    ended = f" (the run ended at k = {last})" if k_obs > last else ""
    ax_c.set_title(f"(c) obstacle appears at k = {k_obs}{ended}", fontsize=10)
    run_legend(ax_d, draw_trajectories(ax_d, result))
    ax_d.set_title("(d) trajectories avoiding it")
    return fig


def fig6ab(result: RunResult) -> Figure:
    """Figs. 6a-b (Situation II): (a) the spill covering part of the packing (dS exists before
    the task) and the robots' start, (b) the paths coloured by the state each robot is in."""
    if not result.snapshots:
        raise ValueError("result has no snapshots; run it with snapshot_every > 0")
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax_a, ax_b = fig.subplots(1, 2)
    draw_trajectories(ax_a, result, upto=0)
    ax_a.set_title("(a) Situation II: dS exists at the start", fontsize=10)
    run_legend(ax_b, draw_trajectories(ax_b, result))
    ax_b.set_title("(b) trajectories by state")
    return fig


def fig8(result: RunResult, ks: Sequence[int] | None = None) -> Figure:
    """Fig. 8 (Sc. 5): remaining spill and paths at the stored snapshots nearest to ``ks``
    (default: four evenly spread over the run), with every packing of the partition outlined."""
    centers = result.summary.get("tile_centers")
    if result.config.get("tiling", "single") == "single" or not centers:
        raise ValueError("result is not a sequential coverage run (tiling 'single')")
    poses = poses_of(result)
    if ks is None:
        ks = np.linspace(0, poses.shape[0] - 1, 4).astype(int)
    fig = Figure(figsize=(3.4 * len(ks), 4.2), layout="constrained")
    handles: dict[str, Any] = {}
    for ax, snap in _snapshot_panels(fig, result, ks, draw_spill=False):
        for h in draw_trajectories(ax, result, upto=snap, starts=False):
            handles.setdefault(shared_label(h.get_label()), h)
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
    poses = poses_of(faulty)
    end = poses.shape[0] if fault["end"] is None else min(int(fault["end"]), poses.shape[0])
    fig = Figure(figsize=(9, 4), layout="constrained")
    ax_d, ax_e = fig.subplots(1, 2)
    setup_arena(ax_d, faulty)
    draw_outline(ax_d, faulty)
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
    mark_pivot(ax_d, poses[-1, :2, PIVOT])
    ax_d.legend(fontsize=7, loc="upper right")
    ax_d.set_title(f"(d) robot {robot}")
    area = np.asarray(faulty.series["area"])
    ax_e.plot(np.arange(area.size), area, "--", color="red", label="with failure")
    stop_marker(ax_e, np.arange(area.size), area, faulty.summary.get("k_stop"), "red")
    if nominal is not None:
        ref = np.asarray(nominal.series["area"])
        ax_e.plot(np.arange(ref.size), ref, "-", color="black", label="without failure")
        stop_marker(ax_e, np.arange(ref.size), ref, nominal.summary.get("k_stop"), "black")
    for k in (start, end):
        ax_e.axvline(k, color="0.6", lw=0.8, ls=":")
    ax_e.set_xlabel("iteration k")
    ax_e.set_ylabel("remaining area A (m²)")
    ax_e.set_ylim(bottom=0.0)
    ax_e.legend(fontsize=8)
    ax_e.set_title("(e) area")
    return fig
