"""The local Robotarium simulator: ``Robotarium`` (API v2 + v1 names) on :class:`ARobotarium`.

The constants, the keyword-argument checks, the sensors and the figure are the base class's
(:mod:`robotarium_shim.robotarium_abc`); this module adds the step, the start-up drive
(:mod:`robotarium_shim._sim.startup_drive`), ``debug()`` (worded by
:mod:`robotarium_shim._sim.verdict`), the v1 names, strict mode and the verifier's
:func:`harness`. The error counts (``r.errors``, ``r.last_step_errors``) and how a failed
barrier QP reaches the live Robotarium (:func:`record_qp_failure`) are described in
:mod:`robotarium_shim._sim.errors`; the names of those modules that scripts and the verifier use
are importable from here too.
"""

from __future__ import annotations

import logging
import time
import warnings

import numpy as np

from robotarium_shim._sim.errors import (
    CallOrderError,
    ErrorCounts,
    RobotariumTypeError,
    RobotariumValueError,
    StepErrors,
    record_qp_failure,
)
from robotarium_shim._sim.errors import active_robotarium as _active
from robotarium_shim._sim.sensor_model import wrap_angle
from robotarium_shim._sim.settings import ShimSettings, current_settings
from robotarium_shim._sim.startup_drive import drive_to_initial_conditions
from robotarium_shim._sim.verdict import NEVER_REACHES as NEVER_REACHES
from robotarium_shim._sim.verdict import TESTBED_MAX_ITERATIONS as TESTBED_MAX_ITERATIONS
from robotarium_shim._sim.verdict import (
    DebugReport,
    assess,
    last_debug_report,
    remember_report,
    run_extras,
    write_report,
)
from robotarium_shim.robotarium_abc import ARobotarium

__all__ = [
    "ARobotarium",
    "CallOrderError",
    "DebugReport",
    "ErrorCounts",
    "Robotarium",
    "RobotariumHarness",
    "RobotariumTypeError",
    "RobotariumValueError",
    "StepErrors",
    "active_robotarium",
    "harness",
    "last_debug_report",
    "record_qp_failure",
]

log = logging.getLogger(__name__)


class Robotarium(ARobotarium):
    """Simulated Robotarium; keyword arguments only, as the API v2 ``rps.robotarium.Robotarium``.

    Parameters
    ----------
    number_of_robots : int
        0..50 (the testbed runs at most 20). ``-1`` (v1 default) takes the count from
        ``initial_conditions`` (not in strict mode).
    show_figure : bool
        Draw the arena (overridden by the ``show_figure`` / ``RPS_SHIM_NO_FIGURE`` setting).
    sim_in_real_time : bool
        Sleep so each step takes at least ``TIME_STEP`` of wall time (never in fast mode).
    initial_conditions : numpy.ndarray
        3 x N poses, or empty for random well-spaced poses.
    use_distance_sensors : bool
        Simulate the 7 distance sensors each step.
    obstacles : array_like or None
        M x 2 x 2 line segments seen by the distance sensors.
    skip_initialization : bool
        Start at ``initial_conditions`` instead of driving there from the chargers with
        :meth:`initialize` (the testbed always drives).
    show_arena_boundaries, show_robot_patches, show_distance_endpoints, show_distance_rays,
    show_obstacles : bool
        Figure layers.

    Examples
    --------
    >>> import numpy as np
    >>> from robotarium_shim.robotarium import Robotarium
    >>> start = np.array([[-0.5, 0.5], [0.0, 0.0], [0.0, 0.0]])
    >>> r = Robotarium(number_of_robots=2, show_figure=False, initial_conditions=start,
    ...                sim_in_real_time=False)
    >>> x = r.get_poses()  # after the start-up drive from the chargers to ``start``
    >>> r.set_velocities(np.arange(2), np.array([[0.1, 0.1], [0.0, 0.0]]))  # v (m/s), w (rad/s)
    >>> r.step()
    >>> bool(np.all(r.get_poses()[0] > x[0]))  # both drove along +x
    True
    >>> report = r.debug()
    Your simulation took approximately ... real seconds to execute.
    <BLANKLINE>
    No errors or warnings in your simulation!  Your script will run on the Robotarium!
    >>> report.verdict
    'ok'
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        if self._settings.strict:
            self.__class__ = _StrictRobotarium
        if not self.skip_initialization and self.number_of_robots > 0:
            self.initialize(self.initial_conditions)

    # ------------------------------------------------------------------ shim-only state
    @property
    def settings(self) -> ShimSettings:
        """The shim settings this Robotarium was built with (shim only)."""
        return self._settings

    @property
    def profile(self):
        """The arena profile (shim only)."""
        return self._profile

    @property
    def rng(self) -> np.random.Generator:
        """The Robotarium's seeded generator: charger draw, waypoints, sensor noise (shim only)."""
        return self._rng

    @property
    def errors(self) -> ErrorCounts:
        """Run totals of the counted errors (shim only; see the module docstring)."""
        return self._errors

    @property
    def last_step_errors(self) -> StepErrors:
        """What the most recent ``step()`` counted (shim only)."""
        return self._last_step_errors

    @property
    def iterations(self) -> int:
        """Iterations so far, start-up drive included (shim only; the testbed's ``_iterations``)."""
        return self._iterations

    @property
    def startup_iterations(self) -> int | None:
        """Iterations the start-up drive took (None: skipped, or stopped at the cap)."""
        return self._startup_iterations

    # ------------------------------------------------------------------ v2 API
    def get_poses(self) -> np.ndarray:
        """Return a 3 x N copy of the poses [x; y; theta]; must alternate with ``step()``."""
        if self._checked_poses_already:
            raise CallOrderError(
                "get_poses() was called twice in a row; call step() between get_poses() calls"
            )
        self._checked_poses_already = True
        self._called_step_already = False
        if self._hardware is not None:  # what the tracker reports
            measured = self._hardware.measured()
            measured[2] = wrap_angle(measured[2])
            return measured
        return self.poses.copy()

    def step(self) -> None:
        """Advance the simulation by one ``TIME_STEP`` (see the module docstring for errors)."""
        if self._called_step_already:
            raise CallOrderError(
                "step() was called twice in a row (or before get_poses()); call get_poses() "
                "before each step()"
            )
        self._called_step_already = True
        self._checked_poses_already = False
        self._advance()

    def _advance(self) -> None:
        """Count errors (not while initializing), threshold, integrate, sense, draw, pace."""
        compute = time.perf_counter() - self._previous_step_time  # the script's own time
        if not self._initializing:
            self._compute_times.append(compute)
        p = self.poses
        th = p[2]
        wheels, heading = self._step_inputs()  # for the error counts and the motion
        over_limit = 1  # robots with a wheel over the limit (unknown while initializing)
        if not self._initializing:
            over_limit = self._count_errors(wheels, heading)
        else:
            self._last_step_errors = StepErrors()
            self._pending_qp_failures = 0

        dt = self.TIME_STEP
        hw = None if self._initializing else self._hardware
        if hw is not None:  # the robots' own chain (robotarium_shim._sim.hardware)
            applied, wheels, _ = hw.advance(p, self.velocities, compute)
            p[2] = wrap_angle(p[2])
            hw.record_pose(p)
        else:
            if over_limit:  # otherwise clipping changes nothing
                # np.minimum/np.maximum: np.clip's values, without its Python wrapper's cost
                limit = self.MAX_WHEEL_VELOCITY
                np.minimum(np.maximum(wheels, -limit, out=wheels), limit, out=wheels)
            applied = self._diff_to_uni(wheels)
            p[:2] += (dt * applied[0]) * heading
            p[2] = wrap_angle(th + dt * applied[1])
        self._sensors.record_motion(applied, wheels)
        if self.use_distance_sensors:
            self._sensors.update_distances(p)
        self._iterations += 1

        if self._figure is not None:
            self._draw_robots()

        if self.sim_in_real_time and not self._settings.fast:
            remaining = self._previous_step_time + dt - time.perf_counter()
            if remaining > 0:
                time.sleep(remaining)
        self._previous_step_time = time.perf_counter()

    def _count_errors(self, wheels: np.ndarray, heading: np.ndarray) -> int:
        """Count this step's errors; return the number of robots over the wheel limit."""
        n_close, n_out, n_act = self._step_counts(wheels, heading)
        e = self._errors
        e.too_close += n_close
        e.too_close_iterations += int(n_close > 0)
        e.out_of_bounds += int(n_out > 0)
        e.actuator += int(n_act > 0)
        self._last_step_errors = StepErrors(n_close, n_out, n_act, self._pending_qp_failures)
        self._pending_qp_failures = 0
        if self._settings.fail_fast and (n_close or n_out):
            raise RuntimeError(
                f"fail-fast mode: iteration {self._iterations} has {n_close} too-close pair(s) "
                f"and {n_out} robot(s) outside the boundaries"
            )
        return n_act

    def _record_qp_failure(self, count: int) -> None:
        if self._initializing:
            return
        self._errors.qp_failures += count
        self._pending_qp_failures += count

    # ------------------------------------------------------------------ start-up drive
    def initialize(self, initial_conditions: np.ndarray) -> None:
        """Drive the robots from the chargers to ``initial_conditions`` (the testbed's drive).

        See :mod:`robotarium_shim._sim.startup`. No errors are counted meanwhile; the iterations
        count toward the run time. The drive runs on the exact simulator even with a hardware
        model on (the model starts where it ends). With the ``startup_limit`` setting (read at
        call time), a drive that needs more iterations stops there and records the hard error
        "never reaches its initial conditions" (shown by :meth:`debug`).
        """
        goals = np.asarray(initial_conditions, dtype=float)
        if goals.shape != (3, self.number_of_robots):
            raise RobotariumValueError(
                f"initial_conditions has shape {goals.shape}; expected (3, {self.number_of_robots})"
            )
        limit = current_settings().startup_limit
        self._initializing = True
        try:
            reached = drive_to_initial_conditions(self, goals, self._rng, limit)
        finally:
            self._initializing = False
            self.velocities[:] = 0.0
            self._called_step_already = True
            self._checked_poses_already = False
            if self._hardware is not None:  # the hardware takes over where the drive ended
                self._hardware.reset(self.poses)
        if reached:
            self._startup_iterations = self._iterations
        else:
            self._startup_error = (
                f"the start-up drive {NEVER_REACHES} within {self._iterations} iterations "
                f"(startup_limit={limit})"
            )
            log.warning("%s", self._startup_error)

    # ------------------------------------------------------------------ report
    def debug(self) -> DebugReport:
        """Print the public simulator's verdict, word for word, and return it.

        The shim's own checks (robot count over 20, a start-up drive stopped at
        ``startup_limit``) add lines to the error block; a declared duration or robot count is
        checked by :meth:`report` / :func:`harness` instead.
        """
        report = self._assess(None, None)
        print(report.stdout, end="")
        remember_report(report)
        if self._settings.report_path is not None:
            self._write_report(report, self._settings.report_path)
        return report

    def _write_report(self, report: DebugReport, path: str) -> None:
        """Write ``report`` (plus how the Robotarium was built) as JSON, atomically."""
        write_report(
            report,
            path,
            {
                "skip_initialization": self.skip_initialization,
                "sim_in_real_time": self.sim_in_real_time,
                "strict": self._settings.strict,
                **run_extras(
                    self._min_pair_distance,
                    self._min_wall_margin,
                    self._compute_times,
                    self._hardware,
                    self._settings.hardware_draw,
                ),
            },
        )

    def report(
        self,
        *,
        declared_duration: float | None = None,
        declared_robots: int | None = None,
    ) -> DebugReport:
        """The :class:`DebugReport` that :meth:`debug` would print, without printing (shim only)."""
        return self._assess(declared_duration, declared_robots)

    def _assess(self, declared_duration: float | None, declared_robots: int | None) -> DebugReport:
        return assess(
            self._errors,
            self._iterations,
            self.TIME_STEP,
            self.number_of_robots,
            startup_error=self._startup_error,
            startup_iterations=self._startup_iterations,
            declared_duration=declared_duration,
            declared_robots=declared_robots,
        )

    # ------------------------------------------------------------------ v2 sensor hooks
    def simulate_encoder_readings(self) -> None:
        """Refresh the encoder readings (the shim integrates them every step; nothing to do)."""

    def simulate_accelerations(self) -> None:
        """Refresh the accelerometer readings (the shim draws them on request)."""

    def simulate_gyros(self) -> None:
        """Refresh the gyro readings (the shim draws them on request)."""

    def simulate_magnetometers(self) -> None:
        """Refresh the magnetometer readings (the shim draws them on request)."""

    def simulate_orientations(self) -> None:
        """Refresh the heading readings (the shim draws them on request)."""

    # ------------------------------------------------------------------ v1 names
    def _v1(self, name: str, new: str) -> None:
        """Refuse a v1 name in strict (testbed) mode, as the API v2 testbed does."""
        if self._settings.strict:
            raise AttributeError(
                f"'Robotarium' object has no attribute {name!r} (rps API v1 name; the testbed "
                f"runs API v2: use {new})"
            )

    @property
    def call_at_scripts_end(self):
        """v1 name of :meth:`debug` (deprecated; absent in strict mode)."""
        self._v1("call_at_scripts_end", "debug()")
        return self._call_at_scripts_end

    def _call_at_scripts_end(self) -> DebugReport:
        if not self._warned_v1:
            self._warned_v1 = True
            warnings.warn(
                "call_at_scripts_end() is the v1 name; use debug()",
                DeprecationWarning,
                stacklevel=2,
            )
        return self.debug()

    @property
    def figure(self):
        """v1 name of ``_fig`` (None without a figure)."""
        self._v1("figure", "_fig")
        return self._fig

    @property
    def axes(self):
        """v1 name of ``_axes_handle`` (None without a figure)."""
        self._v1("axes", "_axes_handle")
        return self._axes_handle

    @property
    def boundaries(self) -> list[float]:
        """v1 boundaries ``[x_min, y_min, width, height]``."""
        self._v1("boundaries", "BOUNDARIES")
        x0, x1, y0, y1 = (float(v) for v in self.BOUNDARIES)
        return [x0, y0, x1 - x0, y1 - y0]

    @property
    def time_step(self) -> float:
        """v1 name of ``TIME_STEP``."""
        self._v1("time_step", "TIME_STEP")
        return self.TIME_STEP


#: Instance names the shim adds beyond the v2 ``Robotarium``: absent in strict (testbed) mode.
SHIM_ONLY_NAMES = frozenset(
    {
        "settings",
        "profile",
        "rng",
        "errors",
        "last_step_errors",
        "iterations",
        "startup_iterations",
        "report",
        "call_at_scripts_end",
        "figure",
        "axes",
        "boundaries",
        "time_step",
        "NUMBER_OF_DISTANCE_SENSORS",
        "DISTANCE_SENSOR_NOISE",
        "DISTANCE_SENSOR_DROPOUT",
        "DISTANCE_SENSOR_OUTLIER",
        "DISTANCE_SENSOR_MOUNTS",
        "ENCODER_COUNTS_PER_REV",
        "ENCODER_GEAR_RATIO",
    }
)


class _StrictRobotarium(Robotarium):
    """A Robotarium built in strict mode: the shim-only and v1 names raise ``AttributeError``.

    Strict mode swaps an instance's class to this one at the end of ``__init__``, so a user's
    script sees the v2 surface only. The verifier reads the shim's counts from outside through
    :func:`harness`.
    """

    def __getattribute__(self, name: str):
        if name in SHIM_ONLY_NAMES:
            raise AttributeError(
                f"'Robotarium' object has no attribute {name!r} (not in the testbed's rps API v2)"
            )
        return object.__getattribute__(self, name)


_StrictRobotarium.__name__ = _StrictRobotarium.__qualname__ = "Robotarium"


class RobotariumHarness:
    """The verifier's view of a Robotarium: the shim's counts and verdict, in any mode.

    Parameters
    ----------
    robotarium : Robotarium
        A Robotarium, strict or not.
    """

    def __init__(self, robotarium: Robotarium) -> None:
        self._r = robotarium

    @property
    def errors(self) -> ErrorCounts:
        """Run totals of the counted errors."""
        return self._r._errors

    @property
    def last_step_errors(self) -> StepErrors:
        """What the most recent ``step()`` counted."""
        return self._r._last_step_errors

    @property
    def iterations(self) -> int:
        """Iterations so far, start-up drive included."""
        return self._r._iterations

    @property
    def startup_iterations(self) -> int | None:
        """Iterations of the start-up drive (None: skipped or stopped at its cap)."""
        return self._r._startup_iterations

    @property
    def startup_error(self) -> str | None:
        """The "never reaches its initial conditions" hard error, if recorded."""
        return self._r._startup_error

    @property
    def min_pair_distance(self) -> float:
        """Smallest distance between collision centres over the counted steps (inf: none)."""
        return float(self._r._min_pair_distance)

    @property
    def min_wall_margin(self) -> float:
        """Smallest margin of a pose inside ``BOUNDARIES`` over the counted steps (m)."""
        return float(self._r._min_wall_margin)

    @property
    def compute_times(self) -> np.ndarray:
        """The script's own wall time before each counted step, seconds."""
        return np.asarray(self._r._compute_times, dtype=float)

    @property
    def hardware(self):
        """The run's :class:`~robotarium_shim._sim.hardware.HardwareState` (None: model off)."""
        return self._r._hardware

    def report(
        self, *, declared_duration: float | None = None, declared_robots: int | None = None
    ) -> DebugReport:
        """The verdict :meth:`Robotarium.debug` would print, without printing."""
        return Robotarium._assess(self._r, declared_duration, declared_robots)


def harness(robotarium: Robotarium) -> RobotariumHarness:
    """The verifier's :class:`RobotariumHarness` of ``robotarium`` (works in strict mode)."""
    if not isinstance(robotarium, Robotarium):
        raise TypeError(f"harness() needs a Robotarium, got {type(robotarium).__name__}")
    return RobotariumHarness(robotarium)


def active_robotarium() -> Robotarium | None:
    """The most recently constructed Robotarium still alive in this context (None if none)."""
    return _active()
