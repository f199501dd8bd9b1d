"""Pinned runs: the same seed gives the same summary, before and after speed work.

The three summaries below were recorded when the shim's ``_solve_qp`` (the mission's
still-point certificate) became exact (Lawson-Hanson least distance, issue #12). Before, it was
an OSQP solve at 1e-8: the first two runs agreed with it to 1e-8 relative with the same k_stop
and iterations; the third (paper profile) drifted to another k_stop (2419 -> 2341), as a
chaotic run does from a 1e-7 m/s change. They are compared field by field: integers, strings
and flags exactly, floats to 1e-9 relative (1e-12 absolute near zero). Only the wall-clock
fields (``rps_pivot.studies.sweep.WALL_CLOCK_FIELDS``) are left out. A change that moves any of
them changes results, not only speed.

Re-pinned for issue 21 (the team ends a packing from its messages, no operator in either
profile, the rules that end a planet's search): every run changed, by design.
"""

from __future__ import annotations

import math

import pytest

from rps_pivot.model.metrics import _jsonable
from rps_pivot.studies.scenarios import run_local, scenario_config
from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS

REL = 1e-9
ABS = 1e-12

#: (scenario, overrides, summary) with the exact _solve_qp; paper arena, cbf, full runs
PINNED = [
    (
        "sc2",
        {"n_robots": 6, "profile": "improved", "seed": 0},
        {
            "a0": 3.1428000000000003,
            "actuator_steps": 0,
            "capacity_exceeded_steps": 0,
            "capacity_mean": 0.6978479548645461,
            "capacity_peak": 1.0000000000000058,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9971205192007484,
            "distance_by_robot": [
                0.0,
                3.610852902011424,
                4.442371833071998,
                4.31938060719098,
                5.203914194661308,
                4.807360143665328,
            ],
            "distance_to_k_stop": 19.045847652771435,
            "distance_to_k_stop_by_robot": [
                0.0,
                3.433895844094516,
                3.886202069870171,
                3.803603716807186,
                3.6935335539157763,
                4.228612468083789,
            ],
            "distance_total": 22.383879680601037,
            "end_reason": "team",
            "epsilon": 0.32,
            "final_area": 0.009049632255887907,
            "gathered_at_end": True,
            "iterations": 1399,
            "k_converge": 1398,
            "k_stop": 1098,
            "k_stop_tiles": [1098],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.136860677404857,
            "message_count": 8688,
            "messages": {
                "reports_sent": 263,
                "reports_delivered": 263,
                "reports_out_of_range": 0,
                "reports_dropped": 0,
                "commands_delivered": 0,
                "light_signals_seen": 8425,
            },
            "min_distance": 0.2079143352456188,
            "mode_changes_after_k_stop": 3,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 0,
            "operator_actions": {
                "new_round": 0,
                "stall_round": 0,
                "end_test": 0,
                "stall_end": 0,
                "stall_move_on": 0,
                "revisit": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.5341852636686494,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "radio_drop_rate": 0.0,
            "residue_area": 4.786046277680681e-05,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 0,
            "shape": "circle",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "STOPPED": 0,
                "DEPLOY": 282,
                "TO_PIVOT": 1423,
                "TRACK_PACKING": 1782,
                "TRACK_SPILL": 3503,
                "HERD": 0,
            },
            "too_close_steps": 0,
            "verdict": "ok",
            "verdict_reasons": [],
        },
    ),
    (
        "sc1",
        {"n_robots": 8, "seed": 1, "shape": "hexagon"},
        {
            "a0": 2.6064000000000003,
            "actuator_steps": 0,
            "capacity_exceeded_steps": 0,
            "capacity_mean": 0.6336115340408733,
            "capacity_peak": 1.000000000000007,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9954907160466463,
            "distance_by_robot": [
                0.0,
                2.8061855947650045,
                3.087970850042822,
                3.432064574647381,
                3.077650956166502,
                3.456087675099837,
                3.9864008179015253,
                3.1782521584070897,
            ],
            "distance_to_k_stop": 19.747661211308724,
            "distance_to_k_stop_by_robot": [
                0.0,
                2.5296520341964586,
                2.6295342643805806,
                3.2163305546383794,
                2.8973065700665055,
                2.794124019209244,
                2.9783474152641003,
                2.7023663535534563,
            ],
            "distance_total": 23.024612627030162,
            "end_reason": "team",
            "epsilon": 0.3504764870962487,
            "final_area": 0.011752997696021042,
            "gathered_at_end": True,
            "iterations": 1077,
            "k_converge": 1076,
            "k_stop": 720,
            "k_stop_tiles": [720],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.1716088500104824,
            "message_count": 13571,
            "messages": {
                "reports_sent": 307,
                "reports_delivered": 307,
                "reports_out_of_range": 0,
                "reports_dropped": 0,
                "commands_delivered": 0,
                "light_signals_seen": 13264,
            },
            "min_distance": 0.2132635361595262,
            "mode_changes_after_k_stop": 1,
            "n_robots": 8,
            "obstacle_clearance": None,
            "operator_action_count": 0,
            "operator_actions": {
                "new_round": 0,
                "stall_round": 0,
                "end_test": 0,
                "stall_end": 0,
                "stall_move_on": 0,
                "revisit": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.7631667073761936,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "radio_drop_rate": 0.0,
            "residue_area": 0.00011486020701895941,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 1,
            "shape": "hexagon",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "STOPPED": 0,
                "DEPLOY": 313,
                "TO_PIVOT": 2468,
                "TRACK_PACKING": 1528,
                "TRACK_SPILL": 3223,
                "HERD": 0,
            },
            "too_close_steps": 0,
            "verdict": "ok",
            "verdict_reasons": [],
        },
    ),
    (
        "sc2",
        {"n_robots": 6, "profile": "paper", "seed": 2},
        {
            "a0": 3.1428000000000003,
            "actuator_steps": 0,
            "capacity_exceeded_steps": 0,
            "capacity_mean": 0.4109961023215878,
            "capacity_peak": 1.0000000000000029,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.998361503713999,
            "distance_by_robot": [
                0.0,
                5.179931469816878,
                4.350948909168474,
                6.213082813948318,
                5.4238480937475,
                2.9408029697269713,
            ],
            "distance_to_k_stop": 22.155411091024423,
            "distance_to_k_stop_by_robot": [
                0.0,
                4.627919313579125,
                3.6374979653662014,
                5.876893273908228,
                5.2298368990776956,
                2.7832636390931698,
            ],
            "distance_total": 24.108614256408142,
            "end_reason": "team",
            "epsilon": 0.32,
            "final_area": 0.005149466127644074,
            "gathered_at_end": True,
            "iterations": 2898,
            "k_converge": 2897,
            "k_stop": 2556,
            "k_stop_tiles": [2556],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.0986255651217494,
            "message_count": 27286,
            "messages": {
                "reports_sent": 588,
                "reports_delivered": 588,
                "reports_out_of_range": 0,
                "reports_dropped": 0,
                "commands_delivered": 5,
                "light_signals_seen": 26693,
            },
            "min_distance": 0.20711225790257695,
            "mode_changes_after_k_stop": 1,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 0,
            "operator_actions": {
                "new_round": 0,
                "stall_round": 0,
                "end_test": 0,
                "stall_end": 0,
                "stall_move_on": 0,
                "revisit": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.5741121159258783,
            "profile": "paper",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "radio_drop_rate": 0.0,
            "residue_area": 3.960463175369808e-05,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 2,
            "shape": "circle",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "STOPPED": 0,
                "DEPLOY": 407,
                "TO_PIVOT": 4731,
                "TRACK_PACKING": 3186,
                "TRACK_SPILL": 6161,
                "HERD": 0,
            },
            "too_close_steps": 0,
            "verdict": "ok",
            "verdict_reasons": [],
        },
    ),
]


def _mismatches(expected, actual, where: str = "summary") -> list[str]:
    """Paths where ``actual`` differs from ``expected`` (floats within REL / ABS)."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict) or set(expected) != set(actual):
            return [f"{where}: keys {sorted(expected)} != {sorted(actual or {})}"]
        return [m for k in expected for m in _mismatches(expected[k], actual[k], f"{where}.{k}")]
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(expected) != len(actual):
            return [f"{where}: {expected!r} != {actual!r}"]
        return [
            m
            for i, (e, a) in enumerate(zip(expected, actual, strict=True))
            for m in _mismatches(e, a, f"{where}[{i}]")
        ]
    if isinstance(expected, float) and not isinstance(actual, bool):
        if isinstance(actual, (int, float)) and math.isclose(
            expected, actual, rel_tol=REL, abs_tol=ABS
        ):
            return []
        return [f"{where}: expected {expected!r}, got {actual!r}"]
    if type(expected) is not type(actual) or expected != actual:
        return [f"{where}: expected {expected!r}, got {actual!r}"]
    return []


@pytest.mark.parametrize(
    ("name", "overrides", "expected"),
    PINNED,
    ids=[
        f"{n}-N{o['n_robots']}-seed{o['seed']}-{o.get('shape', o.get('profile', ''))}"
        for n, o, _ in PINNED
    ],
)
def test_summary_is_pinned(name, overrides, expected):
    summary = run_local(scenario_config(name, **overrides)).summary
    actual = {k: v for k, v in _jsonable(summary).items() if k not in WALL_CLOCK_FIELDS}
    assert _mismatches(expected, actual) == []


def test_mismatches_sees_a_change():
    """The comparison itself: a float off by more than REL, a changed int, a missing key."""
    base = PINNED[0][2]
    assert _mismatches(base, base) == []
    off = {**base, "a0": base["a0"] * (1 + 10 * REL)}
    assert _mismatches(base, off) == [f"summary.a0: expected {base['a0']!r}, got {off['a0']!r}"]
    assert _mismatches(base, {**base, "a0": base["a0"] * (1 + 0.1 * REL)}) == []
    assert _mismatches(base, {**base, "k_stop": base["k_stop"] + 1}) != []
    assert _mismatches(base, {k: v for k, v in base.items() if k != "k_stop"}) != []
    assert _mismatches(base, {**base, "k_stop": float(base["k_stop"])}) != []


def test_the_numpy_sweep_gives_the_pinned_summary_too(monkeypatch):
    """run_local sweeps with the compiled kernel when numba is installed; without it (or with
    RPS_PIVOT_ACCEL=0) the numpy code must give the same pinned summary."""
    from rps_pivot.accel import ENV_VAR

    monkeypatch.setenv(ENV_VAR, "0")
    name, overrides, expected = PINNED[0]
    summary = run_local(scenario_config(name, **overrides)).summary
    actual = {k: v for k, v in _jsonable(summary).items() if k not in WALL_CLOCK_FIELDS}
    assert _mismatches(expected, actual) == []
