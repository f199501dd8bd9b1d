"""Pinned runs: the same seed gives the same summary, before and after speed work.

The three summaries below were recorded when the shim's ``_solve_qp`` (the mission's
still-point certificate) became exact (Lawson-Hanson least distance, issue #12). Before, it was
an OSQP solve at 1e-8: the first two runs agreed with it to 1e-8 relative with the same k_stop
and iterations; the third (paper profile) drifted to another k_stop (2419 -> 2341), as a
chaotic run does from a 1e-7 m/s change. They are compared field by field: integers, strings
and flags exactly, floats to 1e-9 relative (1e-12 absolute near zero). Only the wall-clock
fields (``rps_pivot.studies.sweep.WALL_CLOCK_FIELDS``) are left out. A change that moves any of
them changes results, not only speed.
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
            "capacity_mean": 0.6773533988127383,
            "capacity_peak": 1.0000000000000058,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9976641715072266,
            "distance_by_robot": [
                0.0,
                4.180714375032762,
                4.658633755000339,
                4.67213161357298,
                4.877761084372534,
                5.155181091164708,
            ],
            "distance_to_k_stop": 19.010087200759127,
            "distance_to_k_stop_by_robot": [
                0.0,
                3.432148293477237,
                3.871002857344545,
                3.7964225771647766,
                3.687228124750495,
                4.223285348022074,
            ],
            "distance_total": 23.54442191914332,
            "end_reason": "operator",
            "epsilon": 0.32,
            "final_area": 0.007341041787088267,
            "iterations": 1382,
            "k_converge": 1381,
            "k_stop": 1097,
            "k_stop_tiles": [1097],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.136860677404857,
            "min_distance": 0.20201098221024405,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 1,
            "operator_actions": {
                "end_test": 1,
                "stall_end": 0,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.5361551483469637,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 4.546155262085622e-05,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 0,
            "shape": "circle",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "DEPLOY": 282,
                "HERD": 0,
                "STOPPED": 0,
                "TO_PIVOT": 1175,
                "TRACK_PACKING": 1782,
                "TRACK_SPILL": 3666,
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
            "capacity_mean": 0.5603361230990548,
            "capacity_peak": 1.0000000000000062,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9961398545297899,
            "distance_by_robot": [
                0.0,
                3.2943957568685476,
                3.861946984876424,
                4.109602704038245,
                3.6764086378447898,
                4.173097959513724,
                5.116150146739446,
                3.5069206189541884,
            ],
            "distance_to_k_stop": 19.85234018792687,
            "distance_to_k_stop_by_robot": [
                0.0,
                2.525703937432822,
                2.6274903719872937,
                3.194162653652219,
                2.8696471768099614,
                2.7861083613648954,
                2.9693105238411173,
                2.8799171628385625,
            ],
            "distance_total": 27.738522808835363,
            "end_reason": "operator",
            "epsilon": 0.3504764870962487,
            "final_area": 0.010061083153555413,
            "iterations": 1492,
            "k_converge": 1491,
            "k_stop": 718,
            "k_stop_tiles": [718],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.1716088500104824,
            "min_distance": 0.17929845366616587,
            "n_robots": 8,
            "obstacle_clearance": None,
            "operator_action_count": 1,
            "operator_actions": {
                "end_test": 1,
                "stall_end": 0,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.7737593315858816,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 0.00010907856512069739,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 1,
            "shape": "hexagon",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "DEPLOY": 313,
                "HERD": 0,
                "STOPPED": 0,
                "TO_PIVOT": 4748,
                "TRACK_PACKING": 1617,
                "TRACK_SPILL": 3759,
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
            "capacity_mean": 0.3090255355350592,
            "capacity_peak": 1.0000000000000036,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9987337091378287,
            "distance_by_robot": [
                0.0,
                6.115564555761304,
                5.974323602556457,
                6.470760285275192,
                5.625805441885276,
                5.834396991606785,
            ],
            "distance_to_k_stop": 23.197315942205233,
            "distance_to_k_stop_by_robot": [
                0.0,
                4.70989488107306,
                4.5909354168172545,
                4.918838949359584,
                4.346860015540932,
                4.630786679414402,
            ],
            "distance_total": 30.020850877085014,
            "end_reason": "team",
            "epsilon": 0.32,
            "final_area": 0.00397969892163196,
            "iterations": 3318,
            "k_converge": 3317,
            "k_stop": 2341,
            "k_stop_tiles": [2341],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.12526609830009,
            "min_distance": 0.18986389921393182,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 0,
            "operator_actions": {
                "end_test": 0,
                "stall_end": 0,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.6516584356949577,
            "profile": "paper",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 1.61070186129696e-05,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 2,
            "shape": "circle",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "DEPLOY": 407,
                "HERD": 0,
                "STOPPED": 0,
                "TO_PIVOT": 3742,
                "TRACK_PACKING": 4106,
                "TRACK_SPILL": 8330,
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
