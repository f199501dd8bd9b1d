"""Simulated robot sensors (pure vectorised numpy).

Distance sensors (the testbed's model): 7 rays per robot from body-frame mounts; a ray hits
the nearest line-segment obstacle or other robot (disc of ``ROBOT_DIAMETER``) closer than the
range. Only a ray that hits gets noise: a dropout (-1) with probability ``0.035``, else an
outlier (uniform in ``[0, range]``) with probability ``0.014``, else the true distance plus
Gaussian noise of sigma ``0.03 x distance``, clipped to ``[0, range]``. A ray that hits nothing
reads exactly -1, every step. Before the first ``step()`` every reading is NaN. Encoders,
accelerometer, gyro, magnetometer and heading readings are derived from the applied unicycle
motion with Gaussian noise. Every draw uses the
Generator passed in (one per Robotarium).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DISTANCE_SENSOR_MOUNTS",
    "ENCODER_COUNTS_PER_REV",
    "ENCODER_GEAR_RATIO",
    "SensorSuite",
    "apply_distance_noise",
    "ray_disc_distances",
    "ray_segment_distances",
    "sensor_rays",
    "true_distances",
]

#: Body-frame mounts (x, y, heading) of the 7 distance sensors, relative to the pose shifted
#: ``CENTER_OFFSET`` forward.
DISTANCE_SENSOR_MOUNTS = np.array(
    [
        [-0.04, 0.04, np.pi],
        [0.0, 0.06, np.pi / 2],
        [0.04, 0.05, np.pi / 4],
        [0.05, 0.0, 0.0],
        [0.04, -0.05, -np.pi / 4],
        [0.0, -0.06, -np.pi / 2],
        [-0.04, -0.04, -np.pi],
    ]
)
ENCODER_COUNTS_PER_REV = 28
ENCODER_GEAR_RATIO = 100.37
GRAVITY = 9.81
#: Earth field in the world frame (microtesla); +x is taken as magnetic north.
EARTH_FIELD_UT = np.array([20.0, 0.0, -45.0])
# The shim's own IMU model (not the testbed's noise constants, which ARobotarium lists).
ACCEL_NOISE_SIGMA = 0.05  # m/s^2
GYRO_NOISE_SIGMA = 0.01  # rad/s
MAG_NOISE_SIGMA = 0.5  # microtesla
HEADING_NOISE_SIGMA = 0.01  # rad


def sensor_rays(
    poses: np.ndarray, center_offset: float, mounts: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame ray origins and unit directions of all sensors.

    Parameters
    ----------
    poses : numpy.ndarray
        3 x N poses.
    center_offset : float
        Forward shift of the pose before the mounts apply.
    mounts : numpy.ndarray, optional
        K x 3 body-frame mounts (x, y, heading); default :data:`DISTANCE_SENSOR_MOUNTS`.

    Returns
    -------
    origins, directions : numpy.ndarray
        Both 2 x K x N.
    """
    m = DISTANCE_SENSOR_MOUNTS if mounts is None else mounts
    x, y, th = poses[0], poses[1], poses[2]
    c, s = np.cos(th), np.sin(th)
    mx = m[:, 0:1] + center_offset  # K x 1
    my = m[:, 1:2]
    ox = x + c * mx - s * my
    oy = y + s * mx + c * my
    ang = th + m[:, 2:3]
    return np.stack([ox, oy]), np.stack([np.cos(ang), np.sin(ang)])


def ray_segment_distances(
    origins: np.ndarray, directions: np.ndarray, segments: np.ndarray
) -> np.ndarray:
    """Distance along each ray to the nearest segment (inf when none is hit).

    Parameters
    ----------
    origins, directions : numpy.ndarray
        2 x ... ray origins and unit directions.
    segments : numpy.ndarray
        M x 2 x 2 segments (``segments[k, 0]`` start, ``segments[k, 1]`` end).

    Returns
    -------
    numpy.ndarray
        Array of shape ``origins.shape[1:]``.
    """
    shape = origins.shape[1:]
    if segments is None or len(segments) == 0:
        return np.full(shape, np.inf)
    ox, oy = origins[0][..., None], origins[1][..., None]
    ux, uy = directions[0][..., None], directions[1][..., None]
    px, py = segments[:, 0, 0], segments[:, 0, 1]
    ex, ey = segments[:, 1, 0] - px, segments[:, 1, 1] - py
    denom = ux * ey - uy * ex
    wx, wy = px - ox, py - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denom
        s = (wx * uy - wy * ux) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.where(hit, t, np.inf).min(axis=-1)


def ray_disc_distances(
    origins: np.ndarray,
    directions: np.ndarray,
    centres: np.ndarray,
    radius: float,
    max_range: float = np.inf,
) -> np.ndarray:
    """Distance along each robot's rays to the nearest *other* robot disc (inf when none).

    As the testbed: a disc counts when the foot of its centre on the ray lies within
    ``[0, max_range]`` of the origin and the near crossing is ahead of the origin (a ray
    starting inside a disc does not see it).

    Parameters
    ----------
    origins, directions : numpy.ndarray
        2 x 7 x N rays of N robots.
    centres : numpy.ndarray
        2 x N disc centres, robot ``j``'s disc is skipped for robot ``j``'s own rays.
    radius : float
        Disc radius.
    max_range : float
        Ray length.

    Returns
    -------
    numpy.ndarray
        7 x N.
    """
    n = centres.shape[1]
    if n < 2:
        return np.full(origins.shape[1:], np.inf)
    # w[k, i, j]: from disc j's centre to ray (k, i)'s origin.
    wx = origins[0][..., None] - centres[0]
    wy = origins[1][..., None] - centres[1]
    foot = -(directions[0][..., None] * wx + directions[1][..., None] * wy)
    c = wx * wx + wy * wy - radius * radius
    disc = foot * foot - c
    t_near = foot - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (foot >= 0) & (foot <= max_range) & (t_near >= 0)
    hit &= ~np.eye(n, dtype=bool)[None, :, :]
    return np.where(hit, t_near, np.inf).min(axis=-1)


def true_distances(
    poses: np.ndarray,
    obstacles: np.ndarray | None,
    *,
    center_offset: float,
    robot_diameter: float | None,
    sensor_range: float,
    mounts: np.ndarray | None = None,
) -> np.ndarray:
    """Noise-free readings: K x N distances closer than the range, -1 where nothing is hit.

    ``robot_diameter=None`` ignores the other robots (only the segments are seen).
    """
    origins, directions = sensor_rays(poses, center_offset, mounts)
    d = ray_segment_distances(origins, directions, obstacles)
    if robot_diameter is not None:
        centres = poses[:2] + center_offset * np.vstack([np.cos(poses[2]), np.sin(poses[2])])
        d = np.minimum(
            d, ray_disc_distances(origins, directions, centres, robot_diameter / 2, sensor_range)
        )
    return np.where(d < sensor_range, d, -1.0)


def apply_distance_noise(
    distances: np.ndarray,
    rng: np.random.Generator,
    *,
    sensor_range: float,
    noise_ratio: float,
    dropout: float,
    outlier: float,
) -> np.ndarray:
    """The testbed's noise on noise-free readings (-1: no hit).

    A reading that hits (``>= 0``) is a dropout (-1) with probability ``dropout``; else an
    outlier (uniform in ``[0, sensor_range]``) with probability ``outlier``; else the hit
    distance plus noise of sigma ``noise_ratio x distance``, clipped to ``[0, sensor_range]``.
    A reading of -1 (nothing hit) stays exactly -1. The draws are made for every ray (four
    arrays of ``distances.shape``), so the generator advances the same way whatever is hit.
    """
    d = np.asarray(distances, dtype=float)
    hit = d >= 0
    drop = rng.random(d.shape) < dropout
    is_outlier = rng.random(d.shape) < outlier
    outliers = rng.uniform(0.0, sensor_range, size=d.shape)
    noisy = np.clip(d + noise_ratio * d * rng.standard_normal(d.shape), 0.0, sensor_range)
    noisy = np.where(is_outlier, outliers, noisy)
    return np.where(hit & ~drop, noisy, -1.0)


class SensorSuite:
    """Sensor state of one Robotarium (readings refreshed by :meth:`update`).

    Parameters
    ----------
    n : int
        Number of robots.
    rng : numpy.random.Generator
        The Robotarium's generator.
    constants : object
        Anything with the ``ARobotarium`` constant attributes.
    obstacles : numpy.ndarray or None
        M x 2 x 2 segments.
    """

    def __init__(self, n: int, rng: np.random.Generator, constants, obstacles) -> None:
        self.n = n
        self.rng = rng
        self.c = constants
        self.obstacles = obstacles
        self.distances = np.full((7, n), np.nan)  # no reading before the first step
        self.wheel_angles = np.zeros((2, n))
        self.applied = np.zeros((2, n))
        self.previous_applied = np.zeros((2, n))

    def record_motion(self, applied: np.ndarray, wheel_speeds: np.ndarray) -> None:
        """Integrate wheel angles and remember the applied commands of this step.

        ``applied`` is kept as it is (not copied): pass an array nobody changes afterwards.
        """
        self.previous_applied = self.applied
        self.applied = applied
        self.wheel_angles += wheel_speeds * self.c.TIME_STEP

    def update_distances(self, poses: np.ndarray) -> None:
        """Recompute the noisy distance readings for ``poses``."""
        c = self.c
        d = true_distances(
            poses,
            self.obstacles,
            center_offset=c.CENTER_OFFSET,
            robot_diameter=c.ROBOT_DIAMETER,
            sensor_range=c.DISTANCE_SENSOR_RANGE,
        )
        self.distances = apply_distance_noise(
            d,
            self.rng,
            sensor_range=c.DISTANCE_SENSOR_RANGE,
            noise_ratio=c.DISTANCE_SENSOR_ERROR,
            dropout=c.DISTANCE_SENSOR_DROPOUT_PROB,
            outlier=c.DISTANCE_SENSOR_OUTLIER_PROB,
        )

    def endpoints(self, poses: np.ndarray) -> np.ndarray:
        """2 x 7 x N world points of the current readings (NaN where nothing is detected)."""
        origins, directions = sensor_rays(poses, self.c.CENTER_OFFSET)
        d = np.where(self.distances >= 0, self.distances, np.nan)
        return origins + directions * d

    def encoders(self) -> np.ndarray:
        """2 x N cumulative (left, right) encoder counts at the motor shaft, int64."""
        counts = self.wheel_angles / (2 * np.pi) * ENCODER_COUNTS_PER_REV * ENCODER_GEAR_RATIO
        return np.round(counts).astype(np.int64)

    def accelerations(self) -> np.ndarray:
        """3 x N body-frame accelerations (forward, left, up) in m/s^2 with noise."""
        v, w = self.applied
        forward = (v - self.previous_applied[0]) / self.c.TIME_STEP
        lateral = v * w
        a = np.vstack([forward, lateral, np.full(self.n, GRAVITY)])
        return a + self.rng.normal(0.0, ACCEL_NOISE_SIGMA, a.shape)

    def gyros(self) -> np.ndarray:
        """3 x N body-frame angular rates in rad/s with noise (yaw rate in row 2)."""
        g = np.vstack([np.zeros(self.n), np.zeros(self.n), self.applied[1]])
        return g + self.rng.normal(0.0, GYRO_NOISE_SIGMA, g.shape)

    def magnetic_fields(self, poses: np.ndarray) -> np.ndarray:
        """3 x N body-frame magnetic field in microtesla with noise."""
        th = poses[2]
        bx, by, bz = EARTH_FIELD_UT
        m = np.vstack(
            [
                np.cos(th) * bx + np.sin(th) * by,
                -np.sin(th) * bx + np.cos(th) * by,
                np.full(self.n, bz),
            ]
        )
        return m + self.rng.normal(0.0, MAG_NOISE_SIGMA, m.shape)

    def orientations(self, poses: np.ndarray) -> np.ndarray:
        """Length-N headings in (-pi, pi] with noise."""
        th = poses[2] + self.rng.normal(0.0, HEADING_NOISE_SIGMA, self.n)
        return wrap_angle(th)


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Wrap angles (an array) to (-pi, pi]."""
    w = np.arctan2(np.sin(theta), np.cos(theta))
    np.add(w, 2 * np.pi, out=w, where=w <= -np.pi)  # -pi to pi, in place
    return w
