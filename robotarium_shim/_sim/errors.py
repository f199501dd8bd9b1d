"""What the Robotarium raises and counts, and where a failed barrier QP is counted.

Per-step error counts
---------------------
``r.errors`` (:class:`ErrorCounts`) holds run totals counted like the testbed: one
out-of-bounds count per step with any robot centre outside ``BOUNDARIES``; one too-close count
per pair and step whose collision centres are at most ``COLLISION_DIAMETER`` apart (plus
``too_close_iterations``, the steps with any such pair, which the public verifier limits);
one actuator count per step in which any commanded wheel speed exceeds ``MAX_WHEEL_VELOCITY``;
and the number of failed barrier QPs. ``r.last_step_errors`` (:class:`StepErrors`) holds what
the most recent ``step()`` saw, so a mission loop can record it right after each step.

QP failures
-----------
A barrier certificate whose QP fails calls :func:`record_qp_failure`. It increments the
counter of the most recently constructed Robotarium that is still alive, found through a
weak reference held in a :class:`contextvars.ContextVar` (set by ``ARobotarium.__init__``
through :func:`set_active`, so it is per thread / per asyncio task, and no module-level state
is touched). The failure shows in ``r.errors.qp_failures`` and in the next
``r.last_step_errors.qp_failures``. Failures during the start-up drive are not counted, like
the other errors.

This module sits below the Robotarium and the certificates (it imports neither), so both can
use it without importing each other.
"""

from __future__ import annotations

import contextlib
import contextvars
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = [
    "CallOrderError",
    "ErrorCounts",
    "LiveRobotarium",
    "RobotariumTypeError",
    "RobotariumValueError",
    "StepErrors",
    "active_robotarium",
    "record_qp_failure",
    "recording_robotariums",
    "set_active",
]


class RobotariumValueError(AssertionError, ValueError):
    """Bad value given to the Robotarium (an ``AssertionError`` like the testbed's checks)."""


class RobotariumTypeError(AssertionError, TypeError):
    """Wrong type given to the Robotarium (an ``AssertionError`` like the testbed's checks)."""


class CallOrderError(AssertionError):
    """``get_poses()`` and ``step()`` were not called alternately."""


@dataclass
class ErrorCounts:
    """Run totals of the errors the testbed counts (initialization excluded)."""

    too_close: int = 0
    too_close_iterations: int = 0
    out_of_bounds: int = 0
    actuator: int = 0
    qp_failures: int = 0


@dataclass(frozen=True)
class StepErrors:
    """What the most recent ``step()`` saw.

    Attributes
    ----------
    too_close : int
        Robot pairs too close this step (added to ``errors.too_close``).
    out_of_bounds : int
        Robots outside ``BOUNDARIES`` this step (the total grows by one if this is > 0).
    actuator : int
        Robots whose commanded wheel speed exceeded the limit (total grows by one if > 0).
    qp_failures : int
        Failed barrier QPs recorded since the previous step.
    """

    too_close: int = 0
    out_of_bounds: int = 0
    actuator: int = 0
    qp_failures: int = 0

    @property
    def any(self) -> bool:
        """Whether this step saw any error."""
        return bool(self.too_close or self.out_of_bounds or self.actuator or self.qp_failures)


class LiveRobotarium(Protocol):
    """What the registry's users need of the live Robotarium (``ARobotarium`` has it)."""

    _rng: np.random.Generator

    def _record_qp_failure(self, count: int) -> None: ...


_active_robotarium: contextvars.ContextVar[weakref.ref | None] = contextvars.ContextVar(
    "robotarium_shim_active_robotarium", default=None
)


_recorded: contextvars.ContextVar[list | None] = contextvars.ContextVar(
    "robotarium_shim_recorded_robotariums", default=None
)


def set_active(robotarium: LiveRobotarium) -> None:
    """Make ``robotarium`` the live Robotarium of this context (held by a weak reference)."""
    _active_robotarium.set(weakref.ref(robotarium))
    kept = _recorded.get()
    if kept is not None:
        kept.append(robotarium)


@contextlib.contextmanager
def recording_robotariums() -> Iterator[list]:
    """Inside the block, every Robotarium constructed (in this context) is appended to the
    yielded list, which keeps it alive: a study reads its counts after the run returned."""
    kept: list = []
    token = _recorded.set(kept)
    try:
        yield kept
    finally:
        _recorded.reset(token)


def active_robotarium() -> LiveRobotarium | None:
    """The most recently constructed Robotarium still alive in this context (None if none)."""
    ref = _active_robotarium.get()
    return ref() if ref is not None else None


def record_qp_failure(count: int = 1) -> bool:
    """Count ``count`` failed barrier QPs on the most recently constructed live Robotarium.

    Returns
    -------
    bool
        Whether a live Robotarium received the count.
    """
    r = active_robotarium()
    if r is None:
        return False
    r._record_qp_failure(int(count))
    return True
