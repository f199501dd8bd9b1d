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
from abc import ABC, abstractmethod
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

#: Shim checks beyond the public simulator's ``debug()`` (public rules of the testbed).
MAX_TESTBED_ROBOTS = 20
MAX_DURATION_RATIO = 1.5
#: The testbed stops an experiment after 900 s: about 27,000 iterations, start-up included.
TESTBED_MAX_ITERATIONS = 27_000
#: The hard error recorded when the start-up drive hits ``startup_limit``.
NEVER_REACHES = "never reaches its initial conditions"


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
    """Verdict of :meth:`Robotarium.debug`, counted and worded as the public v2 simulator does.

    ``verdict`` is ``"ok"`` (no counts), ``"warnings"`` (actuator counts only) or
    ``"will_not_run"`` (any too-close or out-of-bounds count, or a shim check: more than 20
    robots, a declared count or duration broken, a start-up drive stopped at its cap).
    ``lines`` are the non-empty lines ``debug()`` prints and ``stdout`` all of it.
    ``too_close`` is in pair counts; ``too_close_iterations`` (steps with any pair) is kept for
    information and plays no part in the verdict.
    """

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
    lines: tuple[str, ...] = ()
    stdout: str = ""
    startup_iterations: int | None = None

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


class ARobotarium(ABC):
    """Robotarium constants and unit conversions (the API v2 ``rps.robotarium_abc.ARobotarium``).

    The names and values are the v2 package's; ``DISTANCE_SENSOR_NOISE``,
    ``DISTANCE_SENSOR_DROPOUT``, ``DISTANCE_SENSOR_OUTLIER``, ``DISTANCE_SENSOR_MOUNTS``,
    ``NUMBER_OF_DISTANCE_SENSORS``, ``ENCODER_COUNTS_PER_REV`` and ``ENCODER_GEAR_RATIO`` are
    older shim spellings kept as aliases (absent in strict mode).
    """

    TIME_STEP = 0.033
    MAX_LINEAR_VELOCITY = 0.2
    ROBOT_DIAMETER = 0.11
    WHEEL_RADIUS = 0.016
    BASE_LENGTH = 0.11
    COLLISION_DIAMETER = 0.135
    COLLISION_OFFSET = 0.025
    BOUNDARIES = np.array([-1.6, 1.6, -1.0, 1.0])
    CENTER_OFFSET = 0.01
    DISTANCE_SENSOR_ERROR = 0.03
    DISTANCE_SENSOR_DROPOUT_PROB = 0.035
    DISTANCE_SENSOR_OUTLIER_PROB = 0.014
    DISTANCE_SENSOR_RANGE = 1.2
    DISTANCE_SENSORS_ORIENTATION = DISTANCE_SENSOR_MOUNTS.T.copy()
    ENCODER_COUNTS_PER_REVOLUTION = ENCODER_COUNTS_PER_REV
    MOTOR_GEAR_RATIO = ENCODER_GEAR_RATIO
    IMU_ORIENTATION = np.array([0.05621, -0.013037, 0.0])
    ENCODER_NOISE_STD = 0.25
    ACCELEROMETER_NOISE_STDS = np.array([0.012929, 0.012127, 0.052979])
    GYRO_NOISE_STDS = np.array([0.001663, 0.001216, 0.002372])
    MAGNETOMETER_NOISE_STDS = np.array([3.275843, 2.365798, 5.232685])
    MAGNETOMETER_Z_AVG = -39.8594
    MAGNETOMETER_XY_AVG = 6.0712
    ORIENTATION_NOISE_STD = 0.31083
    MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS
    MAX_ANGULAR_VELOCITY = (
        2 * (WHEEL_RADIUS / ROBOT_DIAMETER) * (MAX_LINEAR_VELOCITY / WHEEL_RADIUS)
    )
    # Older shim spellings (aliases; hidden in strict mode).
    NUMBER_OF_DISTANCE_SENSORS = 7
    DISTANCE_SENSOR_NOISE = DISTANCE_SENSOR_ERROR
    DISTANCE_SENSOR_DROPOUT = DISTANCE_SENSOR_DROPOUT_PROB
    DISTANCE_SENSOR_OUTLIER = DISTANCE_SENSOR_OUTLIER_PROB
    DISTANCE_SENSOR_MOUNTS = DISTANCE_SENSOR_MOUNTS
    ENCODER_COUNTS_PER_REV = ENCODER_COUNTS_PER_REV
    ENCODER_GEAR_RATIO = ENCODER_GEAR_RATIO

    def __init__(self, **kwargs) -> None:
        """Validate the keyword arguments, seat the robots and open the figure (no drive)."""
        unknown = sorted(set(kwargs) - set(_KWARGS_DEFAULTS))
        if unknown:
            raise TypeError(
                f"Robotarium() got unexpected keyword argument(s) {unknown}; expected some of "
                f"{sorted(_KWARGS_DEFAULTS)}"
            )
        opts = {**_KWARGS_DEFAULTS, **kwargs}
        settings = current_settings()
        self._settings: ShimSettings = settings
        self._profile = get_profile(settings.arena)
        self.BOUNDARIES = np.array(self._profile.boundaries, dtype=float)

        number_of_robots = opts["number_of_robots"]
        initial_conditions = opts["initial_conditions"]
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
        show_figure = _require_bool("show_figure", opts["show_figure"])
        self.sim_in_real_time = _require_bool("sim_in_real_time", opts["sim_in_real_time"])
        self.use_distance_sensors = _require_bool(
            "use_distance_sensors", opts["use_distance_sensors"]
        )
        self.skip_initialization = _require_bool("skip_initialization", opts["skip_initialization"])
        layers = {
            k: _require_bool(k, opts[k])
            for k in (
                "show_arena_boundaries",
                "show_robot_patches",
                "show_distance_endpoints",
                "show_distance_rays",
                "show_obstacles",
            )
        }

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

        self._rng = np.random.default_rng(settings.seed)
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
            ic = self._profile.random_poses(n, self._rng)
        self.initial_conditions = ic
        self.obstacles = self._check_obstacles(opts["obstacles"])

        self.velocities = np.zeros((2, n))
        self._errors = ErrorCounts()
        self._last_step_errors = StepErrors()
        self._iterations = 0
        self._startup_iterations: int | None = None
        self._startup_error: str | None = None
        self._pending_qp_failures = 0
        self._initializing = False
        self._called_step_already = True
        self._checked_poses_already = False
        self._warned_v1 = False
        self._previous_step_time = time.perf_counter()

        if self.skip_initialization or n == 0:
            self.poses = ic.copy()
        else:
            self.poses = self._profile.charger_poses(n, self._rng, self.ROBOT_DIAMETER)
        self.poses[2] = wrap_angle(self.poses[2])

        self._sensors = SensorSuite(n, self._rng, self, self.obstacles)
        if self.use_distance_sensors:
            self._sensors.update_distances(self.poses)

        self.show_figure = show_figure if settings.show_figure is None else settings.show_figure
        self._figure = None
        self._fig = None
        self._axes_handle = None
        self._layers = layers
        if self.show_figure:
            self._initialize_visualization()

        _active_robotarium.set(weakref.ref(self))

    @abstractmethod
    def get_poses(self) -> np.ndarray:
        """3 x N poses [x; y; theta]."""

    @abstractmethod
    def initialize(self, initial_conditions: np.ndarray) -> None:
        """Drive the robots from the chargers to ``initial_conditions``."""

    @abstractmethod
    def step(self) -> None:
        """Advance one ``TIME_STEP``."""

    @abstractmethod
    def debug(self):
        """Print the verdict."""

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

    def _validate(self, errors: dict) -> dict:
        """Count this step's errors into ``errors`` (the testbed's dict keys) and return it.

        Keys as the public simulator's: ``robots_too_close`` (pair counts),
        ``robots_outside_boundaries`` (steps), ``exceeded_actuator_limits`` (steps); a key is
        present only once its count is non-zero.
        """
        n_close, n_out, n_act = self._step_counts()
        for key, count in (
            ("robots_too_close", n_close),
            ("robots_outside_boundaries", int(n_out > 0)),
            ("exceeded_actuator_limits", int(n_act > 0)),
        ):
            if count:
                errors[key] = errors.get(key, 0) + count
        return errors

    def _step_counts(self) -> tuple[int, int, int]:
        """(too-close pairs, robots outside, robots over the wheel limit) at this step."""
        p = self.poses
        x0, x1, y0, y1 = self.BOUNDARIES
        outside = (p[0] < x0) | (p[0] > x1) | (p[1] < y0) | (p[1] > y1)
        n_out = int(np.count_nonzero(outside))
        v, w = self.velocities
        r, L = self.WHEEL_RADIUS, self.BASE_LENGTH
        left = (1 / (2 * r)) * (2 * v - L * w)
        right = (1 / (2 * r)) * (2 * v + L * w)
        limit = self.MAX_WHEEL_VELOCITY
        n_act = int(np.count_nonzero((np.abs(left) > limit) | (np.abs(right) > limit)))
        n_close = 0
        n = self.number_of_robots
        if n > 1:
            c = p[:2] + self.COLLISION_OFFSET * np.vstack([np.cos(p[2]), np.sin(p[2])])
            iu, ju = np.triu_indices(n, 1)
            d = np.hypot(c[0, iu] - c[0, ju], c[1, iu] - c[1, ju])
            n_close = int(np.count_nonzero(d <= self.COLLISION_DIAMETER))
        return n_close, n_out, n_act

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

    def robot_colormap(self):
        """A ``ScalarMappable`` whose ``to_rgba(k)`` is robot ``k``'s colour (figure colours)."""
        from robotarium_shim.figure import robot_scalar_mappable

        return robot_scalar_mappable(self.number_of_robots)

    def _calculate_endpoints(self, distances: np.ndarray) -> np.ndarray:
        """2 x 7 x N world points of ``distances`` (7 x N, -1 for none) at the current poses."""
        from robotarium_shim.utilities.sensors import distance_endpoints

        return distance_endpoints(self.poses, distances, self.CENTER_OFFSET)

    # ------------------------------------------------------------------ figure
    def _initialize_visualization(self) -> None:
        """Open the arena figure (``_fig``, ``_axes_handle``) with the chosen layers."""
        from robotarium_shim.figure import ArenaFigure

        self._figure = ArenaFigure(
            self.BOUNDARIES,
            self.poses,
            self.ROBOT_DIAMETER,
            self.obstacles,
            **self._layers,
        )
        self._fig = self._figure.fig
        self._axes_handle = self._figure.axes

    def _draw_robots(self) -> None:
        """Redraw robots (and distance readings) at the current poses."""
        if self._figure is None:
            return
        if self.use_distance_sensors:
            from robotarium_shim.sensors import sensor_rays

            origins, _ = sensor_rays(self.poses, self.CENTER_OFFSET)
            self._figure.update(self.poses, self._sensors.endpoints(self.poses), origins)
        else:
            self._figure.update(self.poses)

    def _draw_distance_rays(self, endpoints: np.ndarray) -> None:
        """Draw the distance rays ending at ``endpoints`` (2 x 7 x N)."""
        if self._figure is not None:
            from robotarium_shim.sensors import sensor_rays

            origins, _ = sensor_rays(self.poses, self.CENTER_OFFSET)
            self._figure.update(self.poses, endpoints, origins)

    def _draw_distance_endpoints(self, endpoints: np.ndarray) -> None:
        """Draw the distance readings' ``endpoints`` (2 x 7 x N)."""
        self._draw_distance_rays(endpoints)

    def _uni_to_diff(self, dxu: np.ndarray) -> np.ndarray:
        """Unicycle [v; omega] to wheel speeds [left; right] in rad/s (the testbed's arithmetic)."""
        r, L = self.WHEEL_RADIUS, self.BASE_LENGTH
        return np.vstack(
            [
                (1 / (2 * r)) * (2 * dxu[0] - L * dxu[1]),
                (1 / (2 * r)) * (2 * dxu[0] + L * dxu[1]),
            ]
        )

    def _diff_to_uni(self, dxdd: np.ndarray) -> np.ndarray:
        """Wheel speeds [left; right] to unicycle [v; omega]."""
        r, L = self.WHEEL_RADIUS, self.BASE_LENGTH
        return np.vstack([r / 2 * (dxdd[0] + dxdd[1]), r / L * (dxdd[1] - dxdd[0])])

    def _threshold(self, dxu: np.ndarray) -> np.ndarray:
        """Clip each wheel of ``dxu`` to +-``MAX_WHEEL_VELOCITY`` and map back to [v; omega]."""
        limit = self.MAX_WHEEL_VELOCITY
        return self._diff_to_uni(np.clip(self._uni_to_diff(dxu), -limit, limit))


def _require_bool(name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise RobotariumTypeError(f"{name}={value!r} must be a bool, got {type(value).__name__}")
    return bool(value)


_KWARGS_DEFAULTS: dict[str, object] = {
    "number_of_robots": -1,
    "show_figure": False,
    "sim_in_real_time": True,
    "initial_conditions": None,
    "use_distance_sensors": False,
    "obstacles": None,
    "skip_initialization": False,
    "show_arena_boundaries": True,
    "show_robot_patches": True,
    "show_distance_endpoints": True,
    "show_distance_rays": False,
    "show_obstacles": True,
}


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
        if not self._initializing:
            self._count_errors()
        else:
            self._last_step_errors = StepErrors()
            self._pending_qp_failures = 0

        wheels = np.clip(
            self._uni_to_diff(self.velocities), -self.MAX_WHEEL_VELOCITY, self.MAX_WHEEL_VELOCITY
        )
        applied = self._diff_to_uni(wheels)
        p = self.poses
        th = p[2]
        dt = self.TIME_STEP
        p[0] = p[0] + dt * applied[0] * np.cos(th)
        p[1] = p[1] + dt * applied[0] * np.sin(th)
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

    def _count_errors(self) -> None:
        n_close, n_out, n_act = self._step_counts()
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

    def _record_qp_failure(self, count: int) -> None:
        if self._initializing:
            return
        self._errors.qp_failures += count
        self._pending_qp_failures += count

    # ------------------------------------------------------------------ start-up drive
    def initialize(self, initial_conditions: np.ndarray) -> None:
        """Drive the robots from the chargers to ``initial_conditions`` (the testbed's drive).

        See :mod:`robotarium_shim.startup`. No errors are counted meanwhile; the iterations
        count toward the run time. With the ``startup_limit`` setting (read at call time), a
        drive that needs more iterations stops there and records the hard error "never
        reaches its initial conditions" (shown by :meth:`debug`).
        """
        from robotarium_shim.startup import drive_to_initial_conditions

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
        _last_report.set(report)
        if self._settings.report_path is not None:
            self._write_report(report, self._settings.report_path)
        return report

    def _write_report(self, report: DebugReport, path: str) -> None:
        """Write ``report`` (plus how the Robotarium was built) as JSON, atomically."""
        import json
        import os
        import tempfile

        doc = dataclasses.asdict(report)
        doc["reasons"] = list(report.reasons)
        doc["lines"] = list(report.lines)
        doc["too_close_pairs"] = report.too_close
        doc["skip_initialization"] = self.skip_initialization
        doc["sim_in_real_time"] = self.sim_in_real_time
        doc["strict"] = self._settings.strict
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
        """The :class:`DebugReport` that :meth:`debug` would print, without printing (shim only)."""
        return self._assess(declared_duration, declared_robots)

    def _assess(self, declared_duration: float | None, declared_robots: int | None) -> DebugReport:
        e = self._errors
        iters = self._iterations
        seconds = iters * self.TIME_STEP
        fatal: list[str] = []
        if e.too_close:
            fatal.append(
                f"\t Simulation had {e.too_close} time steps where robots were too close "
                "(potential collision)."
            )
        if e.out_of_bounds:
            fatal.append(
                f"\t Simulation had {e.out_of_bounds} time steps where robots were outside "
                "boundaries."
            )
        # The shim's own checks (the public simulator's debug() does not make these).
        if self._startup_error is not None:
            fatal.append(f"\t Simulation {NEVER_REACHES} ({self._startup_error}).")
        if self.number_of_robots > MAX_TESTBED_ROBOTS:
            fatal.append(
                f"\t Simulation used {self.number_of_robots} robots (the testbed runs at most "
                f"{MAX_TESTBED_ROBOTS})."
            )
        if declared_robots is not None and declared_robots != self.number_of_robots:
            fatal.append(
                f"\t Simulation used {self.number_of_robots} robots but {declared_robots} "
                "were declared."
            )
        if declared_duration is not None and seconds > MAX_DURATION_RATIO * declared_duration:
            fatal.append(
                f"\t Simulation ran {seconds:.1f} s, over {MAX_DURATION_RATIO} x the declared "
                f"{declared_duration:.1f} s."
            )
        blocks: list[list[str]] = [
            [f"Your simulation took approximately {seconds:.2f} real seconds to execute."]
        ]
        warn: list[str] = []
        if fatal:
            verdict = "will_not_run"
            blocks += [
                ["Errors detected, your script will NOT run on the Robotarium!"],
                ["Errors:", *fatal],
                [
                    "Please fix the noted errors in your simulation; otherwise, your experiment "
                    "will be rejected."
                ],
            ]
        elif e.actuator:
            verdict = "warnings"
            pct = 100.0 * e.actuator / max(iters, 1)
            warn.append(
                f"WARNING: {e.actuator} out of {iters} (~{pct:.0f}%) timesteps had velocity "
                "command(s) exceed actuator limits."
            )
            blocks += [
                ["No hard errors detected, your script will run on the Robotarium!"],
                [
                    *warn,
                    "         A large percentage of exceeded actuator commands will cause "
                    "noticeable",
                    "         differences between this simulation and the physical Robotarium.",
                ],
            ]
        else:
            verdict = "ok"
            blocks += [
                [
                    "No errors or warnings in your simulation!  Your script will run on the "
                    "Robotarium!"
                ]
            ]
        # The public simulator ends its no-error verdict with one blank line more.
        tail = "\n\n" if verdict == "ok" else "\n"
        stdout = "\n\n".join("\n".join(b) for b in blocks) + tail
        notes = []
        if e.qp_failures:
            notes.append(
                f"{e.qp_failures} barrier QP failure(s) (the certificate commanded zeros; "
                "counted by the shim only)"
            )
        return DebugReport(
            iterations=iters,
            estimated_seconds=seconds,
            too_close=e.too_close,
            out_of_bounds=e.out_of_bounds,
            actuator=e.actuator,
            qp_failures=e.qp_failures,
            n_robots=self.number_of_robots,
            verdict=verdict,
            reasons=tuple(line.strip() for line in fatal + warn) + tuple(notes),
            too_close_iterations=e.too_close_iterations,
            lines=tuple(line for line in stdout.splitlines() if line),
            stdout=stdout,
            startup_iterations=self._startup_iterations,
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
    ref = _active_robotarium.get()
    return ref() if ref is not None else None
