"""The parts of the ``rps`` API a mission uses, and the robot facts it reads from them.

The mission reaches the Robotarium only through :class:`RpsApi` (injected, so tests can swap
it), and the facts the API states about the robots (time step, wheel geometry, the distance
sensors' mounts) are read from the Robotarium object, never restated here:
:func:`distance_sensors` hands v2's ``DISTANCE_SENSORS_ORIENTATION`` and ``CENTER_OFFSET`` to
the model as a :class:`~rps_pivot.model.sensing.DistanceSensors`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rps_pivot.model.sensing import DistanceSensors

#: the Robotarium's time step (s), used when the Robotarium object does not state it
DT = 0.033


@dataclass(frozen=True)
class RpsApi:
    """The parts of the ``rps`` package a mission uses (injected so tests can swap them)."""

    robotarium: Any
    create_uni_barrier_certificate_with_boundary: Callable[..., Callable]
    create_si_to_uni_mapping: Callable[..., tuple[Callable, Callable]]
    create_si_to_uni_dynamics: Callable[..., Callable]
    #: ``barrier_certificates._solve_qp(N, vhat, A, b)``, the solver of the mission's certificate
    solve_qp: Callable[..., Any] | None = None


def load_rps() -> RpsApi:
    """Import the ``rps`` package (the testbed's, or the shim once its alias is installed)."""
    import rps.robotarium as robotarium
    from rps.utilities.barrier_certificates import (
        _solve_qp,
        create_uni_barrier_certificate_with_boundary,
    )
    from rps.utilities.transformations import create_si_to_uni_dynamics, create_si_to_uni_mapping

    return RpsApi(
        robotarium,
        create_uni_barrier_certificate_with_boundary,
        create_si_to_uni_mapping,
        create_si_to_uni_dynamics,
        _solve_qp,
    )


def distance_sensors(r: Any) -> DistanceSensors | None:
    """The distance sensors' layout the Robotarium ``r`` states (``None`` if it states none).

    v2 gives the mounts as ``DISTANCE_SENSORS_ORIENTATION``, rows x, y, heading (body frame),
    one column per sensor, and the forward shift of the rays' origin as ``CENTER_OFFSET``.
    """
    orientation = getattr(r, "DISTANCE_SENSORS_ORIENTATION", None)
    offset = getattr(r, "CENTER_OFFSET", None)
    if orientation is None or offset is None:
        return None
    return DistanceSensors.from_orientation(orientation, float(offset))
