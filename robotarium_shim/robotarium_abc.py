"""``rps.robotarium_abc``: the abstract Robotarium with the testbed's constants (API v2).

:class:`ARobotarium` holds the v2 constants, the keyword-argument checks and the seating of
the robots, ``set_velocities``, the per-step error counts (``_validate``), the sensor getters,
the figure and the unit conversions. :class:`robotarium_shim.robotarium.Robotarium` adds the
step, the start-up drive and the verdict.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod

import numpy as np

from robotarium_shim._sim.arena import MAX_ROBOTS, get_profile
from robotarium_shim._sim.errors import (
    ErrorCounts,
    RobotariumTypeError,
    RobotariumValueError,
    StepErrors,
    set_active,
)
from robotarium_shim._sim.sensor_model import (
    DISTANCE_SENSOR_MOUNTS,
    ENCODER_COUNTS_PER_REV,
    ENCODER_GEAR_RATIO,
    SensorSuite,
    wrap_angle,
)
from robotarium_shim._sim.settings import ShimSettings, current_settings

__all__ = ["ARobotarium"]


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
        settings = current_settings()
        hardware = settings.hardware
        if "hardware" in kwargs and not settings.strict:  # the shim's own keyword
            hardware = kwargs.pop("hardware")
        unknown = sorted(set(kwargs) - set(_KWARGS_DEFAULTS))
        if unknown:
            raise TypeError(
                f"Robotarium() got unexpected keyword argument(s) {unknown}; expected some of "
                f"{sorted(_KWARGS_DEFAULTS)}"
                + ("" if settings.strict else " (or the shim's hardware=)")
            )
        opts = {**_KWARGS_DEFAULTS, **kwargs}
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

        # the readings are NaN until the first step() simulates them, as on the testbed
        self._sensors = SensorSuite(n, self._rng, self, self.obstacles)
        self._hardware = _hardware_state(hardware, n, settings, self.poses)
        self._compute_times: list[float] = []  # the script's own seconds per step (not drive)
        self._min_pair_distance = np.inf  # collision centres, over the counted steps
        self._min_wall_margin = np.inf  # poses inside BOUNDARIES (negative: outside)

        self.show_figure = show_figure if settings.show_figure is None else settings.show_figure
        self._figure = None
        self._fig = None
        self._axes_handle = None
        self._layers = layers
        if self.show_figure:
            self._initialize_visualization()

        set_active(self)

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
        if idx.ndim != 1 or not (idx.size == 0 or idx.dtype.kind in "iu"):  # integer dtypes
            raise RobotariumValueError(
                f"ids={ids!r} must be a 1-D sequence of integer robot indices"
            )
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            bad = idx[(idx < 0) | (idx >= n)]
            raise RobotariumValueError(
                f"ids contains {bad.tolist()!r}; expected indices 0..{n - 1}"
            )
        vel = _float_array("velocities", velocities, "a numeric 2 x M array")
        if vel.ndim == 1 and vel.shape == (2,) and idx.size == 1:
            vel = vel.reshape(2, 1)
        if vel.shape != (2, idx.size):
            raise RobotariumValueError(
                f"velocities has shape {vel.shape}; expected (2, {idx.size}) for {idx.size} ids"
            )
        if np.count_nonzero(np.isfinite(vel)) != vel.size:  # as .all(), at half the cost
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
        n_close, n_out, n_act = self._step_counts(*self._step_inputs())
        for key, count in (
            ("robots_too_close", n_close),
            ("robots_outside_boundaries", int(n_out > 0)),
            ("exceeded_actuator_limits", int(n_act > 0)),
        ):
            if count:
                errors[key] = errors.get(key, 0) + count
        return errors

    def _step_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """This step's commanded wheel speeds (2, N) and the cosines and sines (2, N) of the
        headings, which the error counts and the motion share."""
        th = self.poses[2]
        heading = np.empty((2, self.number_of_robots))  # [cos; sin]
        np.cos(th, out=heading[0])
        np.sin(th, out=heading[1])
        return self._uni_to_diff(self.velocities), heading

    def _step_counts(self, wheels: np.ndarray, heading: np.ndarray) -> tuple[int, int, int]:
        """(too-close pairs, robots outside, robots over the wheel limit) at this step.

        ``wheels`` and ``heading`` are :meth:`_step_inputs`.
        """
        p = self.poses
        bounds = self.BOUNDARIES.reshape(2, 2)  # [[x_min, x_max], [y_min, y_max]]
        # (2, N) coordinates out of range / wheels over the limit; robots counted only if any
        low, high = p[:2] - bounds[:, :1], bounds[:, 1:] - p[:2]
        outside = (low < 0) | (high < 0)
        n_out = int(np.count_nonzero(outside[0] | outside[1])) if np.count_nonzero(outside) else 0
        over = np.abs(wheels) > self.MAX_WHEEL_VELOCITY
        n_act = int(np.count_nonzero(over[0] | over[1])) if np.count_nonzero(over) else 0
        n_close = 0
        n = self.number_of_robots
        if n > 1:
            # the collision centres, COLLISION_OFFSET ahead
            cx, cy = p[:2] + self.COLLISION_OFFSET * heading
            pairs = self.__dict__.get("_pair_index")
            if pairs is None or pairs[0].size != n * (n - 1) // 2:
                pairs = self._pair_index = np.triu_indices(n, 1)
            iu, ju = pairs
            d = np.hypot(cx[iu] - cx[ju], cy[iu] - cy[ju])  # 1-D takes: cheaper than 2-D
            n_close = int(np.count_nonzero(d <= self.COLLISION_DIAMETER))
            self._min_pair_distance = min(self._min_pair_distance, float(d.min()))
        if n:
            margin = float(min(low.min(), high.min()))
            self._min_wall_margin = min(self._min_wall_margin, margin)
        return n_close, n_out, n_act

    # ------------------------------------------------------------------ sensors
    def _need_distance_sensors(self) -> None:
        if not self.use_distance_sensors:
            raise RuntimeError(
                "distance sensors are off; construct the Robotarium with use_distance_sensors=True"
            )

    def get_distances(self) -> np.ndarray:
        """7 x N distance readings in metres (-1: nothing detected; NaN before the first step)."""
        self._need_distance_sensors()
        return self._sensors.distances.copy()

    def get_distance_endpoints(self) -> np.ndarray:
        """2 x 7 x N world points of the readings (NaN where nothing is detected)."""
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
        from robotarium_shim._sim.figure import robot_scalar_mappable

        return robot_scalar_mappable(self.number_of_robots)

    def _calculate_endpoints(self, distances: np.ndarray) -> np.ndarray:
        """2 x 7 x N world points of ``distances`` (7 x N, -1 for none) at the current poses."""
        from robotarium_shim.utilities.sensors import distance_endpoints

        return distance_endpoints(self.poses, distances, self.CENTER_OFFSET)

    # ------------------------------------------------------------------ figure
    def _initialize_visualization(self) -> None:
        """Open the arena figure (``_fig``, ``_axes_handle``) with the chosen layers."""
        from robotarium_shim._sim.figure import ArenaFigure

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
            from robotarium_shim._sim.sensor_model import sensor_rays

            origins, _ = sensor_rays(self.poses, self.CENTER_OFFSET)
            self._figure.update(self.poses, self._sensors.endpoints(self.poses), origins)
        else:
            self._figure.update(self.poses)

    def _draw_distance_rays(self, endpoints: np.ndarray) -> None:
        """Draw the distance rays ending at ``endpoints`` (2 x 7 x N)."""
        if self._figure is not None:
            from robotarium_shim._sim.sensor_model import sensor_rays

            origins, _ = sensor_rays(self.poses, self.CENTER_OFFSET)
            self._figure.update(self.poses, endpoints, origins)

    def _draw_distance_endpoints(self, endpoints: np.ndarray) -> None:
        """Draw the distance readings' ``endpoints`` (2 x 7 x N)."""
        self._draw_distance_rays(endpoints)

    def _uni_to_diff(self, dxu: np.ndarray) -> np.ndarray:
        """Unicycle [v; omega] to wheel speeds [left; right] in rad/s (the testbed's arithmetic)."""
        r, L = self.WHEEL_RADIUS, self.BASE_LENGTH
        v2, turn = 2 * dxu[0], L * dxu[1]
        out = np.empty((2, dxu.shape[1]))
        np.subtract(v2, turn, out=out[0])
        np.add(v2, turn, out=out[1])
        return np.multiply(1 / (2 * r), out, out=out)

    def _diff_to_uni(self, dxdd: np.ndarray) -> np.ndarray:
        """Wheel speeds [left; right] to unicycle [v; omega]."""
        r, L = self.WHEEL_RADIUS, self.BASE_LENGTH
        out = np.empty((2, dxdd.shape[1]))
        np.multiply(r / 2, dxdd[0] + dxdd[1], out=out[0])
        np.multiply(r / L, dxdd[1] - dxdd[0], out=out[1])
        return out

    def _threshold(self, dxu: np.ndarray) -> np.ndarray:
        """Clip each wheel of ``dxu`` to +-``MAX_WHEEL_VELOCITY`` and map back to [v; omega]."""
        limit = self.MAX_WHEEL_VELOCITY
        return self._diff_to_uni(np.clip(self._uni_to_diff(dxu), -limit, limit))

    @staticmethod
    def _check_obstacles(obstacles) -> np.ndarray | None:
        if obstacles is None:
            return None
        obs = _float_array("obstacles", obstacles, "an M x 2 x 2 array of segments")
        if obs.size == 0:
            return np.zeros((0, 2, 2))
        if obs.ndim != 3 or obs.shape[1:] != (2, 2):
            raise RobotariumValueError(
                f"obstacles has shape {obs.shape}; expected (M, 2, 2) segments"
            )
        if not np.all(np.isfinite(obs)):
            raise RobotariumValueError("obstacles contains non-finite values")
        return obs


#: Mixed into the shim seed for the hardware model's own generator ("GTER").
_HARDWARE_STREAM = 0x47544552


def _hardware_state(hardware: object, n: int, settings: ShimSettings, poses: np.ndarray):
    """The run's :class:`~robotarium_shim._sim.hardware.HardwareState`, or None (model off)."""
    from robotarium_shim._sim.hardware import HardwareState, resolve_hardware

    try:
        model = resolve_hardware(hardware)
    except ValueError as exc:
        raise RobotariumValueError(str(exc)) from None
    if model is None:
        return None
    rng = np.random.default_rng([settings.seed, settings.hardware_draw, _HARDWARE_STREAM])
    return HardwareState(model, n, rng, poses)


def _float_array(name: str, value: object, expected: str) -> np.ndarray:
    """``value`` as a float array, or RobotariumTypeError naming it and what was ``expected``."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotariumTypeError(f"{name}={value!r} must be {expected}") from None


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
