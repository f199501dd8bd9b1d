"""Pivot-based collective coverage (Luo, Bae, Min) for the Robotarium.

The package is layered (``docs/DEVELOPING.md`` draws it): :mod:`rps_pivot.model` (the paper's
model, no rps API), :mod:`rps_pivot.mission` (the loop over the rps API),
:mod:`rps_pivot.studies` (scenarios and studies on the local shim), :mod:`rps_pivot.testbed`
(testbed presets, bundle, verify) and :mod:`rps_pivot.cli` on top.

The most used names are importable from here (``from rps_pivot import run_local``); each is
loaded on first use, nothing at import time.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> module that defines it (loaded on first access)
EXPORTS: dict[str, str] = {
    "ControllerParams": "rps_pivot.model.params",
    "ScenarioConfig": "rps_pivot.model.config",
    "Fault": "rps_pivot.model.config",
    "ObstacleEvent": "rps_pivot.model.config",
    "load_scenario": "rps_pivot.model.config",
    "RunResult": "rps_pivot.model.metrics",
    "CoverageMission": "rps_pivot.mission.loop",
    "load_rps": "rps_pivot.mission.api",
    "PRESETS": "rps_pivot.studies.scenarios",
    "TABLE_I": "rps_pivot.studies.scenarios",
    "scenario_config": "rps_pivot.studies.scenarios",
    "run_local": "rps_pivot.studies.scenarios",
    "testbed_config": "rps_pivot.testbed.presets",
}

__all__ = ["__version__", *EXPORTS]


def __getattr__(name: str) -> Any:
    if name not in EXPORTS:
        raise AttributeError(f"module 'rps_pivot' has no attribute {name!r}")
    value = getattr(importlib.import_module(EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
