"""Safety filters: what stands between the controllers' commands and the wheels.

A filter is built once per run from a :class:`FilterSetup` and called every step with a
:class:`FilterStep`; it owns its state and its counts (:meth:`SafetyFilter.counts`, merged into
the run's summary). The mission calls the filter of the scenario's ``safety`` mode by name
(:mod:`rps_pivot.model.filter_registry`), never a mode string of its own. ``apf`` is
:class:`NoFilter` (the potentials of eq. 7 are the only collision avoidance).

Imports only numpy (inlined into testbed scripts).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: the counts a filter reports, and their values for a filter that does not have them
COUNTS: dict[str, int | None] = {
    "qp_failures": 0,
    "qp_fallbacks": 0,
    "local_qp_failures": None,
    "local_sidesteps": None,
    "local_sidestep_steps": None,
}


@dataclass(frozen=True)
class FilterSetup:
    """What a filter is built from.

    Attributes
    ----------
    params : the controller parameters (``ControllerParams``).
    bounds : arena (x_min, x_max, y_min, y_max), m.
    dt : the Robotarium's time step, s.
    n_planets : team size.
    solve_qp : the rps API's ``barrier_certificates._solve_qp`` (None: not available).
    kernel : a compiled certificate solve (``rps_pivot.accel``; None: numpy).
    """

    params: Any
    bounds: tuple[float, float, float, float]
    dt: float
    n_planets: int
    solve_qp: Callable | None = None
    kernel: Callable | None = None


@dataclass(frozen=True)
class FilterStep:
    """One step's input of a filter.

    Attributes
    ----------
    dxu : (2, N) nominal unicycle commands.
    x : (3, N) poses (the world side's: a central filter is the testbed's certificate).
    obs : the planets' :class:`~rps_pivot.model.sensing.ObservationBatch` (local filters).
    still : (N,) robots held still (stopped or frozen; not the pivot).
    herding : the pivot is on the move (led to the next packing).
    distances : (7, N) distance-sensor readings, or None.
    endpoints : (2, 7, N) where the rays end, or None.
    signals : (N,) the light signals the robots show.
    """

    dxu: np.ndarray
    x: np.ndarray
    obs: Any
    still: np.ndarray
    herding: bool
    distances: np.ndarray | None
    endpoints: np.ndarray | None
    signals: np.ndarray


class SafetyFilter(Protocol):
    """A safety filter (see the module docstring)."""

    def certify(self, step: FilterStep) -> np.ndarray:
        """The (2, N) commands to send."""
        ...

    def sent(self, dxu: np.ndarray, robots: np.ndarray) -> None:
        """The commands the robots ``robots`` were sent (after the wheel limits)."""
        ...

    def counts(self) -> dict[str, int | None]:
        """Its counts of the run so far (keys of :data:`COUNTS`)."""
        ...


class NoFilter:
    """``apf``: the commands go out as the controllers made them."""

    def __init__(self, setup: FilterSetup | None = None) -> None:
        self.setup = setup

    def certify(self, step: FilterStep) -> np.ndarray:
        return step.dxu

    def sent(self, dxu: np.ndarray, robots: np.ndarray) -> None:
        return None

    def counts(self) -> dict[str, int | None]:
        return {}
