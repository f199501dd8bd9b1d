"""The local Robotarium simulator: ``ARobotarium`` constants and ``Robotarium`` (API v2 + v1 names).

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
weak reference held in a :class:`contextvars.ContextVar` (set by ``Robotarium.__init__``,
so it is per thread / per asyncio task, and no module-level state is touched). The failure
shows in ``r.errors.qp_failures`` and in the next ``r.last_step_errors.qp_failures``.
Failures during the start-up drive are not counted, like the other errors.
"""

from __future__ import annotations

import contextvars
import dataclasses
import logging
import time
import warnings
import weakref
from dataclasses import dataclass

import numpy as np

from robotarium_shim.arena import MAX_ROBOTS, get_profile
from robotarium_shim.sensors import (
    DISTANCE_SENSOR_MOUNTS,
    ENCODER_COUNTS_PER_REV,
    ENCODER_GEAR_RATIO,
    SensorSuite,
    wrap_angle,
)
from robotarium_shim.settings import ShimSettings, current_settings

__all__ = [
    "ARobotarium",
    "CallOrderError",
    "DebugReport",
    "ErrorCounts",
    "Robotarium",
    "RobotariumTypeError",
    "RobotariumValueError",
    "StepErrors",
    "last_debug_report",
    "record_qp_failure",
]

log = logging.getLogger(__name__)

#: Verifier limits (public rules of the testbed).
MAX_TOO_CLOSE_ITERATIONS = 100
MAX_OUT_OF_BOUNDS_ITERATIONS = 100
MAX_TESTBED_ROBOTS = 20
MAX_DURATION_RATIO = 1.5

#: Start-up drive: a robot counts as placed within these tolerances of its initial condition.
_INIT_POSITION_TOL = 0.05
_INIT_ROTATION_TOL = 0.1
_INIT_MAX_ITERATIONS = 6000
_STALL_ITERATIONS = 90
_STALL_PROGRESS = 0.01
_DETOUR_ITERATIONS = 60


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


@dataclass(frozen=True)
class DebugReport:
    """Verdict of :meth:`Robotarium.debug` under the public verifier rules."""

    iterations: int
    estimated_seconds: float
    too_close: int
    out_of_bounds: int
    actuator: int
    qp_failures: int
    n_robots: int
    verdict: str
    reasons: tuple[str, ...]
    too_close_iterations: int = 0

    def __post_init__(self) -> None:
        if self.verdict not in ("ok", "warnings", "will_not_run"):
            raise ValueError(
                f"verdict={self.verdict!r}; expected 'ok', 'warnings' or 'will_not_run'"
            )


_active_robotarium: contextvars.ContextVar[weakref.ref | None] = contextvars.ContextVar(
    "robotarium_shim_active_robotarium", default=None
)
_last_report: contextvars.ContextVar[DebugReport | None] = contextvars.ContextVar(
    "robotarium_shim_last_debug_report", default=None
)


def record_qp_failure(count: int = 1) -> bool:
    """Count ``count`` failed barrier QPs on the most recently constructed live Robotarium.

    Returns
    -------
    bool
        Whether a live Robotarium received the count.
    """
    ref = _active_robotarium.get()
    r = ref() if ref is not None else None
    if r is None:
        return False
    r._record_qp_failure(int(count))
    return True


def last_debug_report() -> DebugReport | None:
    """The report of the last ``debug()`` call in this context (None if none)."""
    return _last_report.get()


class ARobotarium:
    """Robotarium constants (API v2 class attributes)."""

    TIME_STEP = 0.033
    MAX_LINEAR_VELOCITY = 0.2
    ROBOT_DIAMETER = 0.11
    WHEEL_RADIUS = 0.016
    BASE_LENGTH = 0.11
    COLLISION_DIAMETER = 0.135
    COLLISION_OFFSET = 0.025
    CENTER_OFFSET = 0.01
    BOUNDARIES = [-1.6, 1.6, -1.0, 1.0]  # noqa: RUF012  (a list, as in the testbed's rps)
    MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS
    MAX_ANGULAR_VELOCITY = (
        2 * (WHEEL_RADIUS / ROBOT_DIAMETER) * (MAX_LINEAR_VELOCITY / WHEEL_RADIUS)
    )
    NUMBER_OF_DISTANCE_SENSORS = 7
    DISTANCE_SENSOR_RANGE = 1.2
    DISTANCE_SENSOR_NOISE = 0.03
    DISTANCE_SENSOR_DROPOUT = 0.035
    DISTANCE_SENSOR_OUTLIER = 0.014
    DISTANCE_SENSOR_MOUNTS = DISTANCE_SENSOR_MOUNTS
    ENCODER_COUNTS_PER_REV = ENCODER_COUNTS_PER_REV
    ENCODER_GEAR_RATIO = ENCODER_GEAR_RATIO

    @classmethod
    def _uni_to_diff(cls, dxu: np.ndarray) -> np.ndarray:
        """Unicycle [v; omega] to wheel speeds [left; right] in rad/s."""
        r, L = cls.WHEEL_RADIUS, cls.BASE_LENGTH
        return np.vstack([(dxu[0] - 0.5 * L * dxu[1]) / r, (dxu[0] + 0.5 * L * dxu[1]) / r])

    @classmethod
    def _diff_to_uni(cls, dxdd: np.ndarray) -> np.ndarray:
        """Wheel speeds [left; right] to unicycle [v; omega]."""
        r, L = cls.WHEEL_RADIUS, cls.BASE_LENGTH
        return np.vstack([0.5 * r * (dxdd[0] + dxdd[1]), r / L * (dxdd[1] - dxdd[0])])


def _require_bool(name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise RobotariumTypeError(f"{name}={value!r} must be a bool, got {type(value).__name__}")
    return bool(value)


class Robotarium(ARobotarium):
    """Simulated Robotarium.

    Parameters
    ----------
    number_of_robots : int
        0..50 (the testbed runs at most 20). ``-1`` (v1 default) takes the count from
        ``initial_conditions``.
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
        Start at ``initial_conditions`` instead of driving there from the chargers.
    show_arena_boundaries, show_robot_patches, show_distance_endpoints, show_distance_rays,
    show_obstacles : bool
        Figure layers.
    """

    def __init__(
        self,
        number_of_robots: int = -1,
        show_figure: bool = False,
        sim_in_real_time: bool = True,
        initial_conditions: np.ndarray | None = None,
        *,
        use_distance_sensors: bool = False,
        obstacles: np.ndarray | None = None,
        skip_initialization: bool = False,
        show_arena_boundaries: bool = True,
        show_robot_patches: bool = True,
        show_distance_endpoints: bool = True,
        show_distance_rays: bool = False,
        show_obstacles: bool = True,
    ) -> None:
        settings = current_settings()
        self.settings: ShimSettings = settings
        self.profile = get_profile(settings.arena)
        self.BOUNDARIES = list(self.profile.boundaries)

        if initial_conditions is None:
            initial_conditions = np.array([])
        if isinstance(number_of_robots, bool) or not isinstance(
            number_of_robots, (int, np.integer)
        ):
            raise RobotariumTypeError(
                f"number_of_robots={number_of_robots!r} must be an int, got "
                f"{type(number_of_robots).__name__}"
            )
        if not isinstance(initial_conditions, np.ndarray):
            raise RobotariumTypeError(
                f"initial_conditions must be a numpy ndarray, got "
                f"{type(initial_conditions).__name__}"
            )
        show_figure = _require_bool("show_figure", show_figure)
        self.sim_in_real_time = _require_bool("sim_in_real_time", sim_in_real_time)
        self.use_distance_sensors = _require_bool("use_distance_sensors", use_distance_sensors)
        self.skip_initialization = _require_bool("skip_initialization", skip_initialization)
        layers = {
            "show_arena_boundaries": show_arena_boundaries,
            "show_robot_patches": show_robot_patches,
            "show_distance_endpoints": show_distance_endpoints,
            "show_distance_rays": show_distance_rays,
            "show_obstacles": show_obstacles,
        }
        layers = {k: _require_bool(k, v) for k, v in layers.items()}

        if int(number_of_robots) == -1 and settings.strict:
            raise RobotariumValueError(
                "number_of_robots=-1 is the v1 default; the testbed (API v2) needs "
                "number_of_robots=N (0..50)"
            )
        n = int(number_of_robots)
        if n == -1 and initial_conditions.size > 0 and initial_conditions.ndim == 2:
            n = initial_conditions.shape[1]
        if n == -1:
            raise RobotariumValueError(
                "number_of_robots=-1 (v1 default) needs a 3xN initial_conditions to take N "
                "from; pass number_of_robots=N (0..50)"
            )
        if not 0 <= n <= MAX_ROBOTS:
            raise RobotariumValueError(
                f"number_of_robots={number_of_robots!r} is out of range; expected 0..{MAX_ROBOTS}"
            )
        self.number_of_robots = n

        self.rng = np.random.default_rng(settings.seed)
        if initial_conditions.size > 0:
            if initial_conditions.shape != (3, n):
                raise RobotariumValueError(
                    f"initial_conditions has shape {initial_conditions.shape}; expected (3, {n})"
                )
            ic = np.asarray(initial_conditions, dtype=float).copy()
            if not np.all(np.isfinite(ic)):
                raise RobotariumValueError(
                    f"initial_conditions contains non-finite values: {ic[~np.isfinite(ic)]!r}"
                )
        else:
            ic = self.profile.random_poses(n, self.rng)
        self.initial_conditions = ic
        self.obstacles = self._check_obstacles(obstacles)

        self.velocities = np.zeros((2, n))
        self.errors = ErrorCounts()
        self.last_step_errors = StepErrors()
        self.iterations = 0
        self._pending_qp_failures = 0
        self._initializing = False
        self._called_step_already = True
        self._checked_poses_already = False
        self._warned_v1 = False
        self._previous_step_time = time.perf_counter()

        if self.skip_initialization or n == 0:
            self.poses = ic.copy()
        else:
            self.poses = self.profile.charger_poses(n, self.rng, self.ROBOT_DIAMETER)
        self.poses[2] = wrap_angle(self.poses[2])

        self._sensors = SensorSuite(n, self.rng, self, self.obstacles)
        if self.use_distance_sensors:
            self._sensors.update_distances(self.poses)

        self.show_figure = show_figure if settings.show_figure is None else settings.show_figure
        self._figure = None
        self._fig = None
        self._axes_handle = None
        if self.show_figure:
            from robotarium_shim.figure import ArenaFigure

            self._figure = ArenaFigure(
                self.BOUNDARIES,
                self.poses,
                self.ROBOT_DIAMETER,
                self.obstacles,
                **layers,
            )
            self._fig = self._figure.fig
            self._axes_handle = self._figure.axes

        _active_robotarium.set(weakref.ref(self))

        if not self.skip_initialization and n > 0:
            self._drive_to_initial_conditions()

    # ------------------------------------------------------------------ validation
    @staticmethod
    def _check_obstacles(obstacles) -> np.ndarray | None:
        if obstacles is None:
            return None
        try:
            obs = np.asarray(obstacles, dtype=float)
        except (TypeError, ValueError):
            raise RobotariumTypeError(
                f"obstacles={obstacles!r} must be an M x 2 x 2 array of segments"
            ) from None
        if obs.size == 0:
            return np.zeros((0, 2, 2))
        if obs.ndim != 3 or obs.shape[1:] != (2, 2):
            raise RobotariumValueError(
                f"obstacles has shape {obs.shape}; expected (M, 2, 2) segments"
            )
        if not np.all(np.isfinite(obs)):
            raise RobotariumValueError("obstacles contains non-finite values")
        return obs

    # ------------------------------------------------------------------ v2 API
    def get_poses(self) -> np.ndarray:
        """Return a 3 x N copy of the poses [x; y; theta]; must alternate with ``step()``."""
        if self._checked_poses_already:
            raise CallOrderError(
                "get_poses() was called twice in a row; call step() between get_poses() calls"
            )
        self._checked_poses_already = True
        self._called_step_already = False
        return self.poses.copy()

    def set_velocities(self, ids, velocities) -> None:
        """Write unicycle commands into columns ``ids``.

        Parameters
        ----------
        ids : array_like of int
            M robot indices in ``0..N-1``.
        velocities : array_like
            2 x M commands [v; omega] (finite).
        """
        n = self.number_of_robots
        idx = np.asarray(ids)
        if idx.ndim == 0:
            idx = idx.reshape(1)
        if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
            raise RobotariumValueError(
                f"ids={ids!r} must be a 1-D sequence of integer robot indices"
            )
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            bad = idx[(idx < 0) | (idx >= n)]
            raise RobotariumValueError(
                f"ids contains {bad.tolist()!r}; expected indices 0..{n - 1}"
            )
        try:
            vel = np.asarray(velocities, dtype=float)
        except (TypeError, ValueError):
            raise RobotariumTypeError(
                f"velocities={velocities!r} must be a numeric 2 x M array"
            ) from None
        if vel.ndim == 1 and vel.shape == (2,) and idx.size == 1:
            vel = vel.reshape(2, 1)
        if vel.shape != (2, idx.size):
            raise RobotariumValueError(
                f"velocities has shape {vel.shape}; expected (2, {idx.size}) for {idx.size} ids"
            )
        if not np.all(np.isfinite(vel)):
            bad = vel[~np.isfinite(vel)]
            raise RobotariumValueError(
                f"velocities contains non-finite value(s) {bad.tolist()!r}; expected finite "
                "[v; omega]"
            )
        self.velocities[:, idx] = vel

    def step(self) -> None:
        """Advance the simulation by one ``TIME_STEP`` (see the module docstring for errors)."""
        if self._called_step_already:
            raise CallOrderError(
                "step() was called twice in a row (or before get_poses()); call get_poses() "
                "before each step()"
            )
        self._called_step_already = True
        self._checked_poses_already = False

        wheels = self._uni_to_diff(self.velocities)
        limit = self.MAX_WHEEL_VELOCITY
        if not self._initializing:
            self._count_errors(wheels)
        else:
            self.last_step_errors = StepErrors()
            self._pending_qp_failures = 0

        clipped = np.clip(wheels, -limit, limit)
        applied = self._diff_to_uni(clipped)
        p = self.poses
        th = p[2]
        dt = self.TIME_STEP
        p[0] = p[0] + dt * applied[0] * np.cos(th)
        p[1] = p[1] + dt * applied[0] * np.sin(th)
        p[2] = wrap_angle(th + dt * applied[1])
        self._sensors.record_motion(applied, clipped)
        if self.use_distance_sensors:
            self._sensors.update_distances(p)
        self.iterations += 1

        if self._figure is not None:
            if self.use_distance_sensors:
                from robotarium_shim.sensors import sensor_rays

                origins, _ = sensor_rays(p, self.CENTER_OFFSET)
                self._figure.update(p, self._sensors.endpoints(p), origins)
            else:
                self._figure.update(p)

        if self.sim_in_real_time and not self.settings.fast:
            remaining = self._previous_step_time + dt - time.perf_counter()
            if remaining > 0:
                time.sleep(remaining)
        self._previous_step_time = time.perf_counter()

    def _count_errors(self, wheels: np.ndarray) -> None:
        p = self.poses
        x0, x1, y0, y1 = self.BOUNDARIES
        outside = (p[0] < x0) | (p[0] > x1) | (p[1] < y0) | (p[1] > y1)
        n_out = int(np.count_nonzero(outside))
        over = np.abs(wheels) > self.MAX_WHEEL_VELOCITY * (1 + 1e-9)
        n_act = int(np.count_nonzero(over.any(axis=0)))
        n_close = 0
        if self.number_of_robots > 1:
            c = p[:2] + self.COLLISION_OFFSET * np.vstack([np.cos(p[2]), np.sin(p[2])])
            d = c[:, :, None] - c[:, None, :]
            d2 = d[0] ** 2 + d[1] ** 2
            iu = np.triu_indices(self.number_of_robots, 1)
            n_close = int(np.count_nonzero(d2[iu] <= self.COLLISION_DIAMETER**2))
        e = self.errors
        e.too_close += n_close
        e.too_close_iterations += int(n_close > 0)
        e.out_of_bounds += int(n_out > 0)
        e.actuator += int(n_act > 0)
        self.last_step_errors = StepErrors(n_close, n_out, n_act, self._pending_qp_failures)
        self._pending_qp_failures = 0
        if self.settings.fail_fast and (n_close or n_out):
            raise RuntimeError(
                f"fail-fast mode: iteration {self.iterations} has {n_close} too-close pair(s) and "
                f"{n_out} robot(s) outside the boundaries"
            )

    def _record_qp_failure(self, count: int) -> None:
        if self._initializing:
            return
        self.errors.qp_failures += count
        self._pending_qp_failures += count

    # ------------------------------------------------------------------ start-up drive
    def _drive_to_initial_conditions(self) -> None:
        from robotarium_shim.utilities.barrier_certificates import (
            create_uni_barrier_certificate_with_boundary,
        )
        from robotarium_shim.utilities.controllers import create_pose_controller_hybrid

        barrier = create_uni_barrier_certificate_with_boundary(
            boundary_points=np.array(self.BOUNDARIES)
        )
        controller = create_pose_controller_hybrid()
        goals = self.initial_conditions
        n = self.number_of_robots
        ids = np.arange(n)
        x0, x1, y0, y1 = self.BOUNDARIES
        best = np.full(n, np.inf)
        stall = np.zeros(n, dtype=int)
        detour_left = np.zeros(n, dtype=int)
        waypoints = goals.copy()
        self._initializing = True
        try:
            for _ in range(_INIT_MAX_ITERATIONS):
                x = self.get_poses()
                dist = np.hypot(*(x[:2] - goals[:2]))
                ang = np.abs(wrap_angle(x[2] - goals[2]))
                done = (dist <= _INIT_POSITION_TOL) & (ang <= _INIT_ROTATION_TOL)
                if done.all():
                    break
                # Rotation counts as progress too (0.1 m per radian).
                err = dist + 0.1 * ang
                improved = err < best - _STALL_PROGRESS
                best = np.where(improved, err, best)
                stall = np.where(improved | done | (detour_left > 0), 0, stall + 1)
                stuck = (stall > _STALL_ITERATIONS) & (dist > _INIT_POSITION_TOL)
                if stuck.any():
                    k = int(stuck.sum())
                    heading = self.rng.uniform(-np.pi, np.pi, k)
                    reach = self.rng.uniform(0.2, 0.4, k)
                    pts = x[:2, stuck] + reach * np.vstack([np.cos(heading), np.sin(heading)])
                    margin = 0.2
                    pts[0] = np.clip(pts[0], x0 + margin, x1 - margin)
                    pts[1] = np.clip(pts[1], y0 + margin, y1 - margin)
                    waypoints[:2, stuck] = pts
                    waypoints[2, stuck] = heading
                    detour_left[stuck] = _DETOUR_ITERATIONS
                    stall[stuck] = 0
                    best[stuck] = np.inf
                targets = np.where(detour_left > 0, waypoints, goals)
                dxu = np.asarray(controller(x, targets), dtype=float)
                dxu[:, done & (detour_left == 0)] = 0.0
                # In position but not yet aligned: turn in place (the hybrid controller only
                # rotates inside its own, tighter position error).
                align = ~done & (detour_left == 0) & (dist <= _INIT_POSITION_TOL)
                if align.any():
                    turn = wrap_angle(goals[2, align] - x[2, align])
                    dxu[0, align] = 0.0
                    dxu[1, align] = np.clip(2.0 * turn, -2.0, 2.0)
                dxu = np.asarray(barrier(dxu, x), dtype=float)
                detour_left = np.maximum(detour_left - 1, 0)
                self.set_velocities(ids, dxu)
                self.step()
            else:
                log.warning(
                    "start-up drive stopped after %d iterations with robots %s not at their "
                    "initial conditions",
                    _INIT_MAX_ITERATIONS,
                    np.flatnonzero(~done).tolist(),
                )
        finally:
            self._initializing = False
            self.velocities[:] = 0.0
            self._called_step_already = True
            self._checked_poses_already = False

    # ------------------------------------------------------------------ report
    def debug(
        self,
        *,
        declared_duration: float | None = None,
        declared_robots: int | None = None,
    ) -> DebugReport:
        """Print the testbed-style verdict and return it as a :class:`DebugReport`.

        Parameters
        ----------
        declared_duration : float, optional
            Declared experiment duration in seconds; a run over 1.5 x this will not run.
        declared_robots : int, optional
            Declared robot count; any other count will not run.
        """
        report, fatal, warn = self._assess(declared_duration, declared_robots)
        seconds = report.estimated_seconds
        verdict = report.verdict
        print("##### DEBUG OUTPUT #####")
        print(
            f"Your simulation will take approximately {seconds:.2f} real seconds when deployed "
            "on the Robotarium."
        )
        if verdict == "ok":
            print("No errors in your simulation! Acceptance of your experiment is likely!")
        elif verdict == "warnings":
            print("Your simulation has warnings (it may still be accepted):")
            for line in warn:
                print(f"\t{line}")
        else:
            print(
                "Please fix the following errors; your simulation will NOT run on the Robotarium:"
            )
            for line in fatal:
                print(f"\t{line}")
            for line in warn:
                print(f"\t(warning) {line}")
        _last_report.set(report)
        if self.settings.report_path is not None:
            self._write_report(report, self.settings.report_path)
        return report

    def _write_report(self, report: DebugReport, path: str) -> None:
        """Write ``report`` (plus how the Robotarium was built) as JSON, atomically."""
        import json
        import os
        import tempfile

        doc = dataclasses.asdict(report)
        doc["reasons"] = list(report.reasons)
        doc["too_close_pairs"] = report.too_close
        doc["skip_initialization"] = self.skip_initialization
        doc["sim_in_real_time"] = self.sim_in_real_time
        doc["strict"] = self.settings.strict
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".report.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(doc, f, indent=2, sort_keys=True)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def report(
        self,
        *,
        declared_duration: float | None = None,
        declared_robots: int | None = None,
    ) -> DebugReport:
        """The :class:`DebugReport` that :meth:`debug` would print, without printing."""
        return self._assess(declared_duration, declared_robots)[0]

    def _assess(
        self, declared_duration: float | None, declared_robots: int | None
    ) -> tuple[DebugReport, list[str], list[str]]:
        e = self.errors
        iters = self.iterations
        seconds = iters * self.TIME_STEP
        fatal: list[str] = []
        warn: list[str] = []
        if e.too_close_iterations > MAX_TOO_CLOSE_ITERATIONS:
            fatal.append(
                f"{e.too_close_iterations} iterations with robots too close "
                f"({e.too_close} pair counts; limit {MAX_TOO_CLOSE_ITERATIONS} iterations)"
            )
        elif e.too_close_iterations:
            warn.append(
                f"{e.too_close_iterations} iterations with robots too close "
                f"({e.too_close} pair counts; the verifier rejects over "
                f"{MAX_TOO_CLOSE_ITERATIONS})"
            )
        if e.out_of_bounds > MAX_OUT_OF_BOUNDS_ITERATIONS:
            fatal.append(
                f"{e.out_of_bounds} iterations with robots outside the boundaries "
                f"(limit {MAX_OUT_OF_BOUNDS_ITERATIONS})"
            )
        elif e.out_of_bounds:
            warn.append(
                f"{e.out_of_bounds} iterations with robots outside the boundaries (the verifier "
                f"rejects over {MAX_OUT_OF_BOUNDS_ITERATIONS})"
            )
        if self.number_of_robots > MAX_TESTBED_ROBOTS:
            fatal.append(
                f"{self.number_of_robots} robots (the testbed runs at most {MAX_TESTBED_ROBOTS})"
            )
        if declared_robots is not None and declared_robots != self.number_of_robots:
            fatal.append(f"{self.number_of_robots} robots used but {declared_robots} declared")
        if declared_duration is not None and seconds > MAX_DURATION_RATIO * declared_duration:
            fatal.append(
                f"estimated run time {seconds:.1f} s exceeds {MAX_DURATION_RATIO} x the declared "
                f"{declared_duration:.1f} s"
            )
        if e.actuator:
            pct = 100.0 * e.actuator / max(iters, 1)
            warn.append(f"actuator limits exceeded in {e.actuator} iterations ({pct:.2f}%)")
        if e.qp_failures:
            warn.append(f"{e.qp_failures} barrier QP failure(s)")
        verdict = "will_not_run" if fatal else ("warnings" if warn else "ok")
        report = DebugReport(
            iterations=iters,
            estimated_seconds=seconds,
            too_close=e.too_close,
            out_of_bounds=e.out_of_bounds,
            actuator=e.actuator,
            qp_failures=e.qp_failures,
            n_robots=self.number_of_robots,
            verdict=verdict,
            reasons=tuple(fatal + warn),
            too_close_iterations=e.too_close_iterations,
        )
        return report, fatal, warn

    # ------------------------------------------------------------------ sensors
    def _need_distance_sensors(self) -> None:
        if not self.use_distance_sensors:
            raise RuntimeError(
                "distance sensors are off; construct the Robotarium with use_distance_sensors=True"
            )

    def get_distances(self) -> np.ndarray:
        """7 x N distance readings in metres (-1: nothing within range or dropout)."""
        self._need_distance_sensors()
        return self._sensors.distances.copy()

    def get_distance_endpoints(self) -> np.ndarray:
        """2 x 7 x N world points of the readings (NaN where a reading is -1)."""
        self._need_distance_sensors()
        return self._sensors.endpoints(self.poses)

    def get_encoders(self) -> np.ndarray:
        """2 x N cumulative (left, right) encoder counts (28 counts/rev x gear ratio 100.37)."""
        return self._sensors.encoders()

    def get_accelerations(self) -> np.ndarray:
        """3 x N body-frame accelerations (forward, left, up) in m/s^2, noisy."""
        return self._sensors.accelerations()

    def get_gyros(self) -> np.ndarray:
        """3 x N body-frame angular rates in rad/s, noisy."""
        return self._sensors.gyros()

    def get_magnetic_fields(self) -> np.ndarray:
        """3 x N body-frame magnetic field in microtesla, noisy."""
        return self._sensors.magnetic_fields(self.poses)

    def get_orientations(self) -> np.ndarray:
        """Length-N headings in (-pi, pi], noisy."""
        return self._sensors.orientations(self.poses)

    def robot_colormap(self) -> np.ndarray:
        """N x 3 RGB colours, one per robot (the figure uses the same)."""
        from robotarium_shim.figure import robot_colormap

        return robot_colormap(self.number_of_robots)

    # ------------------------------------------------------------------ v1 names
    def _v1(self, name: str, new: str) -> None:
        """Refuse a v1 name in strict (testbed) mode, as the API v2 testbed does."""
        if self.settings.strict:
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
        x0, x1, y0, y1 = self.BOUNDARIES
        return [x0, y0, x1 - x0, y1 - y0]

    @property
    def time_step(self) -> float:
        """v1 name of ``TIME_STEP``."""
        self._v1("time_step", "TIME_STEP")
        return self.TIME_STEP
