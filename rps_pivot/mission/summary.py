"""The run's summary: what a finished mission measured, as a :class:`RunResult`.

Every field is a measurement of the run (the recorder's series, the rounds' counts, the
certificates' failures); ``wall_seconds`` and ``steps_per_second`` are its only timings.
``units`` names the unit of each quantity and ``modes`` the hybrid states by their codes (the
``modes`` series holds the codes; events and ``time_in_state`` use the names). The result's
snapshots always hold the spill at the first and at the last iteration.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rps_pivot.model.config import to_mapping
from rps_pivot.model.filters import COUNTS
from rps_pivot.model.metrics import RunResult
from rps_pivot.model.modes import CLEANING_MODES, Mode

#: unit of each summary quantity (the series of the same name share it)
UNITS: dict[str, str] = {
    "iteration": "one Robotarium step of TIME_STEP = 0.033 s",
    "k_stop, k_converge, iterations": "iterations",
    "time_in_state": "robot-steps: planet x iteration pairs in each state (pivot not counted)",
    "a0, final_area, residue_area, capacity_per_step, area, total_area, cleaned": "m^2",
    "distance*, min_distance, epsilon, r_comm, max_pivot_distance, obstacle_clearance": "m",
    "capacity_peak, capacity_mean, overlap_ratio, covered_fraction": "fraction (1 = 100%)",
    "too_close_steps, out_of_bounds_steps, actuator_steps, capacity_exceeded_steps": "iterations",
    "wall_seconds, qp_seconds_per_step": "s (wall clock)",
    "steps_per_second": "iterations per wall-clock second",
}


def _named_event(event: dict[str, Any]) -> dict[str, Any]:
    """``event`` with its mode codes (``mode``, ``previous``) replaced by the modes' names."""
    named = dict(event)
    for key in ("mode", "previous"):
        if key in named and isinstance(named[key], (int, np.integer)):
            named[key] = Mode(int(named[key])).name
    return named


def capacity_summary(mission, series: dict[str, np.ndarray]) -> dict[str, Any]:
    """Use of the processing capacity V dt: peak over robots and steps, mean while cleaning."""
    use = series["cleaned_by"][:, 1:] / mission.capacity
    cleaning = np.isin(series["modes"][:, 1:], CLEANING_MODES)
    return {
        "capacity_per_step": mission.capacity,
        "capacity_peak": float(use.max()) if use.size else 0.0,
        "capacity_mean": float(use[cleaning].mean()) if cleaning.any() else 0.0,
        "capacity_exceeded_steps": int(np.count_nonzero(use > 1.0 + 1e-9)),
        "residue_area": mission.world.residue_area(),
    }


def summarise(mission, st, r, wall: float) -> RunResult:
    """The :class:`RunResult` of ``mission`` whose loop state ``st`` ended at step ``st.k``.

    ``r`` is the Robotarium (its ``errors`` counts, when it keeps them); ``wall`` the run's
    wall-clock seconds.
    """
    cfg, k, comm, clearance = mission.config, st.k, st.comm, st.clearance
    safety = {**COUNTS, **st.safety.counts()}
    k_stop, k_converge, rec, mode_time = (
        st.rounds.k_stop,
        st.rounds.k_converge,
        st.rec,
        st.mode_time,
    )
    extra = _rounds_summary(mission, st)
    errors = getattr(r, "errors", None)
    series = rec.series()
    series["max_pivot_distance"] = comm[: k + 1]
    if cfg.obstacles:
        series["obstacle_clearance"] = clearance[: k + 1]
    series_area = series["area"]
    dist = series["distance"]
    travel_to_stop = float(dist[k_stop][1:].sum()) if k_stop is not None else None
    iterations = k + 1
    summary = {
        "scenario": "single-packing" if cfg.tiling == "single" else "sequential",
        "n_robots": cfg.n_robots,
        "shape": cfg.shape,
        "safety": cfg.safety,
        "seed": cfg.seed,
        "a0": mission.a0,
        "final_area": float(series_area[-1]),
        "k_stop": k_stop,
        "k_converge": k_converge,
        "completed": k_converge is not None and mission.gathered_at_end,
        "iterations": iterations,
        "epsilon": mission.epsilon,
        "distance_to_k_stop": travel_to_stop,
        "distance_total": float(dist[-1][1:].sum()),
        "distance_by_robot": [float(v) for v in dist[-1]],
        "distance_to_k_stop_by_robot": None if k_stop is None else [float(v) for v in dist[k_stop]],
        **capacity_summary(mission, series),
        "overlap_ratio": mission.world.overlap_ratio(),
        "min_distance": float(np.min(series["min_distance"])),
        "too_close_steps": int(np.count_nonzero(series["too_close"])),
        "out_of_bounds_steps": int(np.count_nonzero(series["out_of_bounds"])),
        "actuator_steps": None if errors is None else int(errors.actuator),
        **{f: safety[f] for f in ("qp_failures", "qp_fallbacks")},
        "qp_seconds_per_step": float(np.mean(series["qp_seconds"])),
        "time_in_state": {m.name: int(mode_time[1:, m].sum()) for m in Mode},
        "modes": {int(m): m.name for m in Mode},
        "units": UNITS,
        "wall_seconds": wall,
        "steps_per_second": iterations / wall if wall > 0 else None,
        **extra,
    }
    snapshots = {0: mission.world.initial_spill.copy(), **rec.snapshots}
    snapshots.setdefault(k, mission.world.spill.copy())
    events = [_named_event(e) for e in rec.events]
    return RunResult(to_mapping(cfg), summary, series, events, dict(sorted(snapshots.items())))


def _rounds_summary(mission, st) -> dict[str, Any]:
    """The rounds, operator actions and safety-filter counts of a run (the summary's tail)."""
    cfg, rounds, k = mission.config, st.rounds, st.k
    counts = {**COUNTS, **st.safety.counts()}  # the filter's (others: None)
    comm, clearance = st.comm, st.clearance
    ops = rounds.ops
    return {
        "k_stop_tiles": rounds.k_stop_tiles,
        "tiles": len(mission.packings),
        "tile_centers": [list(t.center) for t in mission.packings],
        "tiles_covered": rounds.tiles_covered(),
        "rounds": rounds.rounds,
        "operator_actions": ops,
        "operator_action_count": int(sum(ops.values())),
        "end_reason": rounds.end_reason,
        "profile": cfg.profile,
        "covered_fraction": mission.covered_fraction(),
        "r_comm": mission.r_comm,
        "max_pivot_distance": float(comm[: k + 1].max()),
        "obstacle_clearance": float(clearance[: k + 1].min()) if cfg.obstacles else None,
        **{f: counts[f] for f in ("local_qp_failures", "local_sidesteps", "local_sidestep_steps")},
        "messages": mission.comms.radio.counts.as_dict(),
        "message_count": mission.comms.radio.counts.delivered,
        "radio_drop_rate": cfg.radio_drop_rate,
        "mode_changes_after_k_stop": _mode_changes_after(st.rec.events, rounds.k_stop),
        "gathered_at_end": mission.gathered_at_end,
    }


def _mode_changes_after(events: list[dict[str, Any]], k_stop: int | None) -> int | None:
    """The most mode changes of one planet after k_stop (None: no k_stop)."""
    if k_stop is None:
        return None
    counts: dict[int, int] = {}
    for e in events:
        if e["kind"] == "mode" and e["k"] > k_stop:
            counts[e["robot"]] = counts.get(e["robot"], 0) + 1
    return max(counts.values(), default=0)
