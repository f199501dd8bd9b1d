"""Distance-sensor helpers of ``rps.utilities.sensors`` (API v2).

Re-exports the shim's sensor geometry and adds the conversions scripts need: readings (7xN,
-1 for no hit) to world points, and to a mask of valid readings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotarium_shim.sensors import DISTANCE_SENSOR_MOUNTS, sensor_rays

from .misc import as_matrix

__all__ = [
    "DISTANCE_SENSOR_MOUNTS",
    "distance_endpoints",
    "sensor_rays",
    "valid_distances",
]

# CENTER_OFFSET of the testbed: the pose is shifted this far forward before the mounts apply.
_CENTER_OFFSET = 0.01


def valid_distances(distances: Any) -> np.ndarray:
    """Boolean 7xN mask of readings that hit something (the testbed reports -1 otherwise)."""
    d = np.asarray(distances, dtype=float)
    if d.ndim != 2 or d.shape[0] != DISTANCE_SENSOR_MOUNTS.shape[0]:
        raise ValueError(f"distances must be a 7xN array, got shape {d.shape}")
    if np.any(np.isnan(d)):
        raise ValueError("distances must not contain NaN (no hit reads -1)")
    return d >= 0


def distance_endpoints(
    poses: Any, distances: Any, center_offset: float = _CENTER_OFFSET
) -> np.ndarray:
    """World points (2x7xN) of distance readings; NaN where a reading is -1."""
    p = as_matrix("poses", poses, 3)
    d = np.asarray(distances, dtype=float)
    if d.shape != (DISTANCE_SENSOR_MOUNTS.shape[0], p.shape[1]):
        raise ValueError(f"distances must be 7x{p.shape[1]} for these poses, got shape {d.shape}")
    ok = valid_distances(d)
    origins, directions = sensor_rays(p, center_offset)
    return origins + directions * np.where(ok, d, np.nan)
