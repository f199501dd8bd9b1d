"""Testbed-scaled configurations of the paper's scenarios (3.2 m x 2.0 m arena, <= 20 robots).

:data:`TESTBED_PRESETS` maps a scenario name to the :class:`~rps_pivot.model.config.ScenarioConfig`
fields that fit it on the testbed: the ``testbed`` arena, packings of circumradius 0.8 m (every
shape then fits the 2 m height with a 0.2 m margin), at most 20 robots and an iteration cap
whose run time stays well under the testbed's 900 s. Scenarios 3 and 4 use the
:class:`~rps_pivot.model.config.Fault` and :class:`~rps_pivot.model.config.ObstacleEvent` fields;
:func:`testbed_config` lays them over the scenario's own preset when
:data:`rps_pivot.studies.scenarios.PRESETS` has one.
"""

from __future__ import annotations

from typing import Any

from rps_pivot.model.config import Fault, ObstacleEvent, ScenarioConfig

#: packing circumradius used on the testbed, metres
TESTBED_RADIUS = 0.8
#: default iteration cap of a testbed run: 4000 x 0.033 s = 132 s of mission time. The team
#: ends a packing itself (no operator); each preset's cap is about twice its measured run on the
#: shim (sc1 642-1912 iterations by shape, sc2 N = 6 974 and N = 16 525, sc3 1450, sc4 2185,
#: sc5 5252), and the declared duration follows from it (``bundle.estimated_duration``)
TESTBED_MAX_ITERATIONS = 4000

_BASE: dict[str, Any] = {
    "arena": "testbed",
    "packing_radius": TESTBED_RADIUS,
    "max_iterations": TESTBED_MAX_ITERATIONS,
}

#: scenario name -> ScenarioConfig fields on the testbed
TESTBED_PRESETS: dict[str, dict[str, Any]] = {
    # Sc. 1: packing shapes (N = 8, Situation I); --shape picks circle/square/triangle/hexagon
    "sc1": {**_BASE, "n_robots": 8, "shape": "circle", "spill": "packing"},
    # Sc. 2: scalability (circular packing; N = 6 here, --n 2..20 on the testbed: a small team
    # needs a larger --max-iterations)
    "sc2": {**_BASE, "n_robots": 6, "shape": "circle", "spill": "packing", "max_iterations": 3000},
    # Situation II: the spill covers part of the packing
    "situation2": {**_BASE, "n_robots": 8, "shape": "circle", "spill": "partial"},
    # Sc. 3: a coverage fault (robot 4 moves on but cleans nothing for k in [500, 1500)); the
    # team is small enough that coverage is still under way when the robot recovers
    "sc3": {
        **_BASE,
        "n_robots": 4,
        "shape": "circle",
        "spill": "packing",
        "faults": (Fault("coverage", 3, 500, 1500),),
        "max_iterations": 3000,
    },
    # Sc. 4: a wall segment appears inside the packing at k = 1300 (across the radial
    # direction, as in the paper-arena preset, scaled to the 0.8 m packing)
    "sc4": {
        **_BASE,
        "n_robots": 4,
        "shape": "circle",
        "spill": "packing",
        "obstacles": (ObstacleEvent(1300, (((0.20, -0.36), (0.40, -0.16)),)),),
        "max_iterations": 4500,
    },
    # Sc. 5: a spill stretched along the arena, covered in hexagonally packed circles
    "sc5": {
        **_BASE,
        "n_robots": 4,
        "shape": "circle",
        "spill": "blob",
        "tiling": "hex",
        "packing_radius": 0.35,
        "spill_radius": 0.35,
        "spill_aspect": 2.0,
        "max_iterations": 10000,
    },
}


#: every bundle scenario of the testbed study: (label, scenario, overrides)
BUNDLE_SCENARIOS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("sc1-circle", "sc1", {"shape": "circle"}),
    ("sc1-square", "sc1", {"shape": "square"}),
    ("sc1-triangle", "sc1", {"shape": "triangle"}),
    ("sc1-hexagon", "sc1", {"shape": "hexagon"}),
    ("sc2-n6", "sc2", {"n_robots": 6}),
    ("sc2-n16", "sc2", {"n_robots": 16}),
    ("sc3", "sc3", {}),
    ("sc4", "sc4", {}),
    ("sc5", "sc5", {}),
    ("situation2", "situation2", {}),
)


def testbed_config(name: str, **overrides: Any) -> ScenarioConfig:
    """The testbed :class:`ScenarioConfig` of scenario ``name`` with ``overrides`` applied.

    Scenarios in :data:`rps_pivot.studies.scenarios.PRESETS` but not in :data:`TESTBED_PRESETS`
    (e.g. ones added later) get the testbed arena, radius and iteration cap over their own preset.
    """
    from rps_pivot.studies.scenarios import PRESETS, check_options

    names = sorted(set(TESTBED_PRESETS) | set(PRESETS))
    if name not in names:
        raise ValueError(f"unknown scenario {name!r}; expected one of {names}")
    check_options(overrides)
    data = {**PRESETS.get(name, {}), **_BASE, **TESTBED_PRESETS.get(name, {}), **overrides}
    config = ScenarioConfig(**data)
    if config.arena != "testbed":
        raise ValueError(f"a testbed configuration needs arena='testbed', got {config.arena!r}")
    if config.n_robots > 20:
        raise ValueError(f"the testbed runs at most 20 robots, got n_robots={config.n_robots}")
    return config


def testbed_scenarios() -> list[str]:
    """Every scenario name :func:`testbed_config` accepts."""
    from rps_pivot.studies.scenarios import PRESETS

    return sorted(set(TESTBED_PRESETS) | set(PRESETS))
