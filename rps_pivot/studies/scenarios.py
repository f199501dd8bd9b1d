"""The paper's scenarios as named configurations, and running a configuration locally.

``run_local`` runs a :class:`~rps_pivot.model.config.ScenarioConfig` on the local Robotarium shim
(``rps`` resolved to :mod:`robotarium_shim`, the scenario's arena profile, no real-time waiting)
and returns the :class:`~rps_pivot.model.metrics.RunResult` with the shim's verdict in its summary.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from rps_pivot.model.config import (
    ARENAS,
    Fault,
    ObstacleEvent,
    ScenarioConfig,
    scenario_from_mapping,
)
from rps_pivot.model.metrics import RunResult

#: Table I of the paper: k_stop and distance traveled for N = 2, 6, 11, 16 (circular packing).
TABLE_I = {
    2: {"k_stop": 7662, "distance": 73.33},
    6: {"k_stop": 2247, "distance": 257.78},
    11: {"k_stop": 1491, "distance": 454.94},
    16: {"k_stop": 910, "distance": 607.53},
}

#: What each named scenario sets on top of the :class:`ScenarioConfig` defaults.
PRESETS: dict[str, dict[str, Any]] = {
    # Sc. 1: adaptiveness to packing shapes (N = 8, Situation I)
    "sc1": {"n_robots": 8, "shape": "circle", "spill": "packing"},
    # Sc. 2: scalability (circular packing; N in 2, 6, 11, 16)
    "sc2": {"n_robots": 6, "shape": "circle", "spill": "packing"},
    # Situation II of Fig. 2b / Fig. 6a-b: the spill covers part of the packing
    "situation2": {"n_robots": 8, "shape": "circle", "spill": "partial"},
    # Sc. 3: in the setting of Fig. 4 (N = 8), robot 4 loses its coverage ability at k = 500
    # and regains it at k = 1500
    "sc3": {
        "n_robots": 8,
        "shape": "circle",
        "spill": "packing",
        "faults": (Fault("coverage", robot=3, start=500, end=1500),),
    },
    # Sc. 3 with a team of 4 (3 planets): coverage is still under way when robot 4 recovers
    "sc3-n4": {
        "n_robots": 4,
        "shape": "circle",
        "spill": "packing",
        "faults": (Fault("coverage", robot=3, start=500, end=1500),),
    },
    # Sc. 3 variant: a robot loses its mobility at k = 500 and stays as an obstacle
    "sc3-mobility": {
        "n_robots": 6,
        "shape": "circle",
        "spill": "packing",
        "faults": (Fault("mobility", robot=3, start=500),),
    },
    # Sc. 4: an unknown obstacle appears inside the packing at k = 1300
    "sc4": {
        "n_robots": 4,
        "shape": "circle",
        "spill": "packing",
        "obstacles": (ObstacleEvent(1300, (((0.25, -0.45), (0.5, -0.2)),)),),
    },
    # Sc. 4 variant: the obstacle is a robot that stops inside the packing at k = 1300
    "sc4-robot": {
        "n_robots": 4,
        "shape": "circle",
        "spill": "packing",
        "faults": (Fault("mobility", robot=2, start=1300),),
    },
    # Sc. 5: a large irregular spill covered packing after packing (hexagonal circle packing)
    "sc5": {
        "n_robots": 4,
        "shape": "circle",
        "spill": "blob",
        "tiling": "hex",
        "packing_radius": 0.4,
        "spill_radius": 0.5,
        "spill_aspect": 1.2,
        "max_iterations": 27000,
    },
}


def scenario_config(name: str, **overrides: Any) -> ScenarioConfig:
    """The :class:`ScenarioConfig` of scenario ``name`` with ``overrides`` applied.

    Nested fields take objects or tables alike, as TOML does: ``controller`` a
    :class:`~rps_pivot.model.params.ControllerParams` or a mapping of its fields, ``faults`` /
    ``obstacles`` lists of :class:`Fault` / :class:`ObstacleEvent` or of mappings.

    Examples
    --------
    >>> from rps_pivot import scenario_config
    >>> config = scenario_config("sc2", n_robots=4, max_iterations=30)
    >>> config.n_robots, config.n_planets, config.safety
    (4, 3, 'cbf')
    >>> scenario_config("sc9")
    Traceback (most recent call last):
    ...
    ValueError: unknown scenario 'sc9'; expected one of [...]
    """
    if not isinstance(name, str) or name not in PRESETS:
        raise ValueError(f"unknown scenario {name!r}; expected one of {sorted(PRESETS)}")
    check_options(overrides)
    return scenario_from_mapping({**PRESETS[name], **overrides}, where=f"scenario {name!r}")


def check_options(overrides: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming any override that is not a :class:`ScenarioConfig` field."""
    fields = {f.name for f in dataclasses.fields(ScenarioConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"unknown scenario option(s) {unknown}; expected some of {sorted(fields)}")


def run_local(
    config: ScenarioConfig,
    *,
    show_figure: bool = False,
    snapshot_every: int = 0,
    snapshot_at: Sequence[int] = (),
    progress: Callable[[int], None] | None = None,
    preset: str | None = None,
) -> RunResult:
    """Run ``config`` on the local shim and return its result.

    Parameters
    ----------
    config : the scenario.
    show_figure : draw the live Robotarium figure.
    snapshot_every : store the remaining-spill raster every this many iterations (0: never;
        the first and the last iteration are always stored).
    snapshot_at : iterations at which the raster is stored as well.
    progress : called with each finished iteration k.
    preset : the name of the preset ``config`` came from, recorded in the summary.

    The summary gains ``preset``, ``version`` (of rps-pivot), ``verdict`` and
    ``verdict_reasons``: what the testbed's verifier rules say about the run (the shim's
    :meth:`~robotarium_shim.robotarium.Robotarium.report`). The mission runs the compiled
    kernels of :mod:`rps_pivot.accel` when numba is installed (the same results;
    ``RPS_PIVOT_ACCEL=0`` turns them off).

    Examples
    --------
    >>> from rps_pivot import run_local, scenario_config
    >>> result = run_local(scenario_config("sc2", n_robots=4, max_iterations=30))
    >>> result.summary["iterations"], result.series["poses"].shape
    (30, (30, 3, 4))
    >>> result.summary["verdict"]
    'ok'
    """
    if not isinstance(config, ScenarioConfig):
        hint = f" (e.g. run_local(scenario_config({config!r})))" if isinstance(config, str) else ""
        raise TypeError(
            f"run_local expects a ScenarioConfig{hint}, got {type(config).__name__} {config!r}"
        )
    check_run_options(snapshot_every, snapshot_at, progress, preset)
    from robotarium_shim._sim import alias
    from robotarium_shim._sim.settings import use_settings
    from rps_pivot.accel import kernels
    from rps_pivot.mission.loop import CoverageMission

    alias.install()
    with use_settings(arena=config.arena, fast=True, show_figure=show_figure):
        mission = CoverageMission(
            config,
            show_figure=show_figure,
            snapshot_every=snapshot_every,
            snapshot_at=tuple(int(k) for k in snapshot_at),
        )
        mission.use_kernels(**kernels())  # compiled when numba is there: the same results
        r = mission.make_robotarium(skip_initialization=True)
        result = mission.run(r, progress=progress)
        report = r.report()
    from .cmdline import version

    result.summary["preset"] = preset
    result.summary["version"] = version()
    result.summary["verdict"] = report.verdict
    result.summary["verdict_reasons"] = list(report.reasons)
    result.summary["actuator_steps"] = report.actuator
    return result


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_run_options(
    snapshot_every: Any, snapshot_at: Any, progress: Any, preset: Any = None
) -> None:
    """``ValueError``/``TypeError`` naming the value unless :func:`run_local`'s options are
    valid."""
    if not _is_int(snapshot_every) or snapshot_every < 0:
        raise ValueError(
            f"snapshot_every must be an integer >= 0 (0: never), got {snapshot_every!r}"
        )
    if isinstance(snapshot_at, (str, bytes)) or not isinstance(snapshot_at, Iterable):
        raise TypeError(f"snapshot_at must be a sequence of iterations, got {snapshot_at!r}")
    bad = [k for k in snapshot_at if not _is_int(k) or k < 0]
    if bad:
        raise ValueError(f"snapshot_at must hold integer iterations >= 0, got {bad[0]!r}")
    if progress is not None and not callable(progress):
        raise TypeError(
            f"progress must be a callable taking the iteration k, or None; got {progress!r}"
        )
    if preset is not None and not isinstance(preset, str):
        raise TypeError(f"preset must be a preset name or None, got {preset!r}")


def active_arena(robotarium: Any) -> str:
    """Name of the arena profile the active ``rps`` runs in (a key of ``ARENAS``).

    ``robotarium`` is the ``rps.robotarium`` module: a robot-less instance reads its
    ``BOUNDARIES``, which are matched against the profiles.
    """
    bounds = robotarium.Robotarium(number_of_robots=0, show_figure=False).BOUNDARIES
    for name, b in ARENAS.items():
        if np.allclose(b, bounds):
            return name
    raise ValueError(f"arena boundaries {list(bounds)} match no profile of {sorted(ARENAS)}")


def default_packing_radius(arena: str) -> float:
    """The paper's 1 m packing in its 3 m x 3 m arena; at most 0.95 m fits the 2 m-high testbed."""
    return 1.0 if arena == "paper" else 0.9


def add_experiment_arguments(parser: Any, out_help: str, max_iterations: int | None) -> None:
    """``--seed``, ``--max-iterations`` and ``--out``, as every experiment script takes them."""
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-iterations", type=int, default=max_iterations)
    parser.add_argument("--out", default=None, help=f"output folder (default {out_help})")
