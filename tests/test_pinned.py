"""Pinned runs: the same seed gives the same summary, before and after speed work.

The three summaries below were recorded at commit 01b6d0c (before the speed work of issue #12)
and are compared field by field: integers, strings and flags exactly, floats to 1e-9 relative
(1e-12 absolute near zero). Only the wall-clock fields (``rps_pivot.sweep.WALL_CLOCK_FIELDS``)
are left out. A change that moves any of them changes results, not only speed.
"""

from __future__ import annotations

import math

import pytest

from rps_pivot.metrics import _jsonable
from rps_pivot.scenarios import run_local, scenario_config
from rps_pivot.sweep import WALL_CLOCK_FIELDS

REL = 1e-9
ABS = 1e-12

#: (scenario, overrides, summary) recorded at 01b6d0c; paper arena, cbf, full runs
PINNED = [
    (
        "sc2",
        {"n_robots": 6, "profile": "improved", "seed": 0},
        {
            "a0": 3.1428000000000003,
            "actuator_steps": 0,
            "capacity_exceeded_steps": 0,
            "capacity_mean": 0.6780941345055029,
            "capacity_peak": 1.0000000000000038,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9978340860147106,
            "distance_by_robot": [
                0.0,
                4.168656461032029,
                4.665945144374398,
                4.614332853741926,
                4.9516084407916665,
                5.195589095855145,
            ],
            "distance_to_k_stop": 19.024837590177583,
            "distance_to_k_stop_by_robot": [
                0.0,
                3.439850926555695,
                3.874943040004083,
                3.789442862708523,
                3.6948896771583306,
                4.22571108375095,
            ],
            "distance_total": 23.596131995795165,
            "end_reason": "operator",
            "epsilon": 0.32,
            "final_area": 0.006807034472967577,
            "iterations": 1385,
            "k_converge": 1384,
            "k_stop": 1096,
            "k_stop_tiles": [1096],
            "max_pivot_distance": 1.136860677404857,
            "min_distance": 0.20285539736653563,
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
            "overlap_ratio": 0.5363647516158455,
            "profile": "improved",
            "qp_failures": 0,
            "r_comm": 1.25,
            "residue_area": 5.460233346672552e-05,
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
                "TO_PIVOT": 1195,
                "TRACK_PACKING": 1775,
                "TRACK_SPILL": 3668,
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
            "capacity_mean": 0.5799639648583121,
            "capacity_peak": 1.0000000000000102,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9957427388180822,
            "distance_by_robot": [
                0.0,
                2.370934784650358,
                2.8941132292435676,
                3.0768047124272595,
                2.9930248119658436,
                3.268627445375857,
                3.3282219622759968,
                2.9722782915474752,
            ],
            "distance_to_k_stop": 19.177071542696844,
            "distance_to_k_stop_by_robot": [
                0.0,
                2.1176935195774296,
                2.6240858135775396,
                2.8913507918668544,
                2.733793213734896,
                2.9163118647928665,
                3.0281234395254835,
                2.8657128996217747,
            ],
            "distance_total": 20.90400523748636,
            "end_reason": "operator",
            "epsilon": 0.3504764870962487,
            "final_area": 0.011096125544550578,
            "iterations": 839,
            "k_converge": 838,
            "k_stop": 747,
            "k_stop_tiles": [747],
            "max_pivot_distance": 1.1716088500104824,
            "min_distance": 0.2051343188777322,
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
            "overlap_ratio": 0.7663157937028144,
            "profile": "improved",
            "qp_failures": 0,
            "r_comm": 1.25,
            "residue_area": 0.00012048274510458935,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 1,
            "shape": "hexagon",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "DEPLOY": 312,
                "HERD": 0,
                "STOPPED": 0,
                "TO_PIVOT": 362,
                "TRACK_PACKING": 1518,
                "TRACK_SPILL": 3674,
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
            "capacity_mean": 0.3474825799735049,
            "capacity_peak": 1.000000000000003,
            "capacity_per_step": 0.0008167500000000001,
            "completed": True,
            "covered_fraction": 0.9992171903627118,
            "distance_by_robot": [
                0.0,
                6.9164278894108415,
                4.377614371875284,
                4.909266602212015,
                4.624156625975744,
                5.597469499168003,
            ],
            "distance_to_k_stop": 21.63340839488249,
            "distance_to_k_stop_by_robot": [
                0.0,
                5.177819329470791,
                3.8141341177393313,
                4.172521448734068,
                3.9824653787739535,
                4.4864681201643455,
            ],
            "distance_total": 26.424934988641887,
            "end_reason": "team",
            "epsilon": 0.32,
            "final_area": 0.002460214128069178,
            "iterations": 3006,
            "k_converge": 3005,
            "k_stop": 2143,
            "k_stop_tiles": [2143],
            "max_pivot_distance": 1.092472582637616,
            "min_distance": 0.18535610159422636,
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
            "overlap_ratio": 0.5934580004066062,
            "profile": "paper",
            "qp_failures": 0,
            "r_comm": 1.25,
            "residue_area": 2.2000927400468475e-05,
            "rounds": 1,
            "safety": "cbf",
            "scenario": "single-packing",
            "seed": 2,
            "shape": "circle",
            "tile_centers": [[0.0, 0.0]],
            "tiles": 1,
            "tiles_covered": 1,
            "time_in_state": {
                "DEPLOY": 406,
                "HERD": 0,
                "STOPPED": 0,
                "TO_PIVOT": 3554,
                "TRACK_PACKING": 3119,
                "TRACK_SPILL": 7946,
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
