"""Pinned runs: the same seed gives the same summary, before and after speed work.

The three summaries below were recorded on main at 26eafec (the still-point certificate in,
before the speed work of issue #12, which gives the same values) and are compared field by
field: integers, strings and flags exactly, floats to 1e-9 relative (1e-12 absolute near zero).
Only the wall-clock fields (``rps_pivot.studies.sweep.WALL_CLOCK_FIELDS``) are left out. A change
that moves any of them changes results, not only speed.
"""

from __future__ import annotations

import math

import pytest

from rps_pivot.model.metrics import _jsonable
from rps_pivot.studies.scenarios import run_local, scenario_config
from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS

REL = 1e-9
ABS = 1e-12

#: (scenario, overrides, summary) recorded at 26eafec; paper arena, cbf, full runs
PINNED = [
    (
        "sc2",
        {"n_robots": 6, "profile": "improved", "seed": 0},
        {
            "a0": 3.1428000000000003,
            "actuator_steps": 0,
            "capacity_exceeded_steps": 0,
            "capacity_mean": 0.677353399326113,
            "capacity_peak": 1.0000000000000087,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9976641722179337,
            "distance_by_robot": [
                0.0,
                4.180714335817089,
                4.658633714823477,
                4.67213165115667,
                4.877761072161213,
                5.1551810834315885,
            ],
            "distance_to_k_stop": 19.010087140946336,
            "distance_to_k_stop_by_robot": [
                0.0,
                3.4321482922684203,
                3.871002827425058,
                3.7964225620627996,
                3.687228119783685,
                4.223285339406373,
            ],
            "distance_total": 23.544421857390038,
            "end_reason": "operator",
            "epsilon": 0.32,
            "final_area": 0.007341039553477923,
            "iterations": 1382,
            "k_converge": 1381,
            "k_stop": 1097,
            "k_stop_tiles": [1097],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.136860677404857,
            "min_distance": 0.20201098319048041,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 1,
            "operator_actions": {
                "end_test": 1,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.5361551470102984,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 4.5461393516941774e-05,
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
            "capacity_mean": 0.5603361237097116,
            "capacity_peak": 1.0000000000000078,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9961398552406556,
            "distance_by_robot": [
                0.0,
                3.294395585141762,
                3.861946735011933,
                4.10960274214433,
                3.6764087598507382,
                4.173098155635519,
                5.116150246300896,
                3.506920741448421,
            ],
            "distance_to_k_stop": 19.852340221551017,
            "distance_to_k_stop_by_robot": [
                0.0,
                2.525703935853487,
                2.6274903693370737,
                3.1941626428108063,
                2.8696471918371724,
                2.7861083837682825,
                2.96931051619354,
                2.879917181750652,
            ],
            "distance_total": 27.7385229655336,
            "end_reason": "operator",
            "epsilon": 0.3504764870962487,
            "final_area": 0.010061081300755049,
            "iterations": 1492,
            "k_converge": 1491,
            "k_stop": 718,
            "k_stop_tiles": [718],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.1716088500104824,
            "min_distance": 0.17929848115500577,
            "n_robots": 8,
            "obstacle_clearance": None,
            "operator_action_count": 1,
            "operator_actions": {
                "end_test": 1,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.7737593281445917,
            "profile": "improved",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 0.00010907876019287177,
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
            "capacity_mean": 0.31886595483014807,
            "capacity_peak": 1.0000000000000038,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.998881253825618,
            "distance_by_robot": [
                0.0,
                5.63620677354483,
                5.004099566382437,
                6.153021329775082,
                5.6602096382003175,
                5.993646137885311,
            ],
            "distance_to_k_stop": 24.096717421359386,
            "distance_to_k_stop_by_robot": [
                0.0,
                4.923399344330633,
                4.438164633922004,
                5.070536410907723,
                4.703278068271614,
                4.961338963927414,
            ],
            "distance_total": 28.447183445787978,
            "end_reason": "team",
            "epsilon": 0.32,
            "final_area": 0.003515995476847925,
            "iterations": 2889,
            "k_converge": 2888,
            "k_stop": 2419,
            "k_stop_tiles": [2419],
            "local_qp_failures": None,
            "local_sidestep_steps": None,
            "local_sidesteps": None,
            "max_pivot_distance": 1.1586810417386246,
            "min_distance": 0.1904316426881333,
            "n_robots": 6,
            "obstacle_clearance": None,
            "operator_action_count": 0,
            "operator_actions": {
                "end_test": 0,
                "new_round": 0,
                "revisit": 0,
                "stall_move_on": 0,
                "stall_round": 0,
            },
            "out_of_bounds_steps": 0,
            "overlap_ratio": 0.656315346731122,
            "profile": "paper",
            "qp_failures": 0,
            "qp_fallbacks": 0,
            "r_comm": 1.25,
            "residue_area": 1.53577280659523e-05,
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
                "TO_PIVOT": 1979,
                "TRACK_PACKING": 4131,
                "TRACK_SPILL": 7923,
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
