"""Distance-sensor helpers of ``rps.utilities.sensors`` (API v2).

Re-exports the shim's sensor geometry and adds the conversions scripts need: readings (7xN,
-1 for no hit) to world points, and to a mask of valid readings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotarium_shim._sim.errors import active_robotarium
from robotarium_shim._sim.sensor_model import (
    DISTANCE_SENSOR_MOUNTS,
    apply_distance_noise,
    sensor_rays,
    true_distances,
)

from .misc import as_matrix

__all__ = [
    "DISTANCE_SENSOR_MOUNTS",
    "distance_endpoints",
    "sensor_rays",
    "simulate_distance_sensors",
    "simulate_distance_sensors_without_robots",
    "valid_distances",
]

# CENTER_OFFSET of the testbed: the pose is shifted this far forward before the mounts apply.
_CENTER_OFFSET = 0.01


def valid_distances(distances: Any) -> np.ndarray:
    """Boolean 7xN mask of readings that hit something.

    The testbed reports -1 where nothing is detected and NaN before the first step; both are
    not valid.
    """
    d = np.asarray(distances, dtype=float)
    if d.ndim != 2 or d.shape[0] != DISTANCE_SENSOR_MOUNTS.shape[0]:
        raise ValueError(f"distances must be a 7xN array, got shape {d.shape}")
    return d >= 0


def distance_endpoints(
    poses: Any, distances: Any, center_offset: float = _CENTER_OFFSET
) -> np.ndarray:
    """World points (2x7xN) of distance readings; NaN where nothing is detected."""
    p = as_matrix("poses", poses, 3)
    d = np.asarray(distances, dtype=float)
    if d.shape != (DISTANCE_SENSOR_MOUNTS.shape[0], p.shape[1]):
        raise ValueError(f"distances must be 7x{p.shape[1]} for these poses, got shape {d.shape}")
    ok = valid_distances(d)
    origins, directions = sensor_rays(p, center_offset)
    return origins + directions * np.where(ok, d, np.nan)


def _noise_rng() -> np.random.Generator:
    """The live Robotarium's generator, else one seeded with the shim seed."""
    r = active_robotarium()
    if r is not None:
        return r._rng
    from .misc import resolve_rng

    return resolve_rng(None)


def _segments(obstacles: Any) -> np.ndarray | None:
    if obstacles is None:
        return None
    obs = np.asarray(obstacles, dtype=float)
    if obs.size == 0:
        return None
    if obs.ndim != 3 or obs.shape[1:] != (2, 2):
        raise ValueError(f"obstacles must be an M x 2 x 2 array of segments, got shape {obs.shape}")
    keep = np.all(np.isfinite(obs.reshape(obs.shape[0], -1)), axis=1)
    return obs[keep]


def _mounts(distance_sensors_orientation: Any) -> np.ndarray:
    m = np.asarray(distance_sensors_orientation, dtype=float)
    if m.ndim != 2 or m.shape[0] != 3:
        raise ValueError(
            f"distance_sensors_orientation must be 3 x K (x; y; heading), got shape {m.shape}"
        )
    return m.T


def simulate_distance_sensors(
    poses: np.ndarray,
    obstacles: np.ndarray,
    distance_sensors_orientation: np.ndarray,
    robot_diameter: float,
    robot_center_offset: float,
    distance_sensor_range: float,
    distance_sensor_error: float,
    distance_sensor_dropout_prob: float,
    distance_sensor_outlier_prob: float,
) -> np.ndarray:
    """Noisy K x N distance readings (-1: no hit or dropout) off segments and other robots.

    Rays start at the body-frame mounts (columns of ``distance_sensors_orientation``) of each
    pose shifted ``robot_center_offset`` forward; other robots are discs of ``robot_diameter``.
    Noise as the Robotarium's (sigma ``distance_sensor_error x distance``, dropouts, outliers),
    drawn from the live Robotarium's generator.
    """
    return _noisy_readings(
        poses,
        obstacles,
        distance_sensors_orientation,
        float(robot_center_offset),
        float(robot_diameter),
        (distance_sensor_range, distance_sensor_error),
        (distance_sensor_dropout_prob, distance_sensor_outlier_prob),
    )


def simulate_distance_sensors_without_robots(
    poses: np.ndarray,
    obstacles: np.ndarray,
    distance_sensors_orientation: np.ndarray,
    distance_sensor_range: float,
    distance_sensor_error: float,
    distance_sensor_dropout_prob: float,
    distance_sensor_outlier_prob: float,
) -> np.ndarray:
    """:func:`simulate_distance_sensors` seeing the segments only (no robots, no centre offset)."""
    return _noisy_readings(
        poses,
        obstacles,
        distance_sensors_orientation,
        0.0,
        None,
        (distance_sensor_range, distance_sensor_error),
        (distance_sensor_dropout_prob, distance_sensor_outlier_prob),
    )


def _noisy_readings(
    poses: np.ndarray,
    obstacles: np.ndarray,
    orientation: np.ndarray,
    center_offset: float,
    robot_diameter: float | None,
    range_error: tuple[float, float],
    dropout_outlier: tuple[float, float],
) -> np.ndarray:
    """True distances off the segments (and robot discs unless ``robot_diameter`` is None)."""
    sensor_range, error = (float(v) for v in range_error)
    dropout, outlier = (float(v) for v in dropout_outlier)
    d = true_distances(
        as_matrix("poses", poses, 3),
        _segments(obstacles),
        center_offset=center_offset,
        robot_diameter=robot_diameter,
        sensor_range=sensor_range,
        mounts=_mounts(orientation),
    )
    return apply_distance_noise(
        d,
        _noise_rng(),
        sensor_range=sensor_range,
        noise_ratio=error,
        dropout=dropout,
        outlier=outlier,
    )
