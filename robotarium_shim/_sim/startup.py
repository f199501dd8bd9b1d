"""The start-up drive of a given initial-condition set, run on its own.

:func:`startup_iterations` builds a Robotarium that drives from the chargers to the given
initial conditions and reports how long that took (to check that a preset is reachable, and how
fast). The drive itself, as the testbed's, is :mod:`robotarium_shim._sim.startup_drive`; its names
are importable from here too.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotarium_shim._sim.startup_drive import (
    DEADLOCK_DISTANCE,
    DEADLOCK_STEPS,
    WAYPOINT_REACH,
    drive_to_initial_conditions,
)

__all__ = [
    "DEADLOCK_DISTANCE",
    "DEADLOCK_STEPS",
    "WAYPOINT_REACH",
    "drive_to_initial_conditions",
    "startup_iterations",
]


def startup_iterations(
    initial_conditions: Any, seed: int = 0, limit: int | None = None
) -> int | None:
    """Run only the start-up drive from the chargers to ``initial_conditions``.

    Parameters
    ----------
    initial_conditions : array_like
        3 x N goal poses (N >= 1).
    seed : int
        Shim seed: fixes the charger draw and the deadlock waypoints.
    limit : int or None
        Give up after this many iterations (None: no cap, as on the testbed; the drive may then
        never end).

    Returns
    -------
    int or None
        The iteration count when every robot first held its pose (the one step before the loop
        included), or None if the drive was still running at ``limit``.
    """
    from robotarium_shim._sim.settings import use_settings
    from robotarium_shim.robotarium import Robotarium

    ic = np.asarray(initial_conditions, dtype=float)
    if ic.ndim != 2 or ic.shape[0] != 3 or ic.shape[1] < 1:
        raise ValueError(f"initial_conditions must be a 3xN array (N >= 1), got shape {ic.shape}")
    with use_settings(seed=seed, startup_limit=limit, fast=True, show_figure=False):
        r = Robotarium(number_of_robots=ic.shape[1], initial_conditions=ic, sim_in_real_time=False)
    return r._startup_iterations
