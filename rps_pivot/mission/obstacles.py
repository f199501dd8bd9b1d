"""Unknown obstacles on the world side: where they are, what they hide, what they make unreachable.

A scenario's obstacles (:class:`~rps_pivot.model.config.ObstacleEvent`) are line segments that
"appear" at a given step. Before that the distance sensors must not see them
(:func:`mask_pending`); once they are there, the cells a robot cannot reach next to them leave
the evaluated area (:func:`unreachable_cells`).
"""

from __future__ import annotations

import numpy as np

#: cells nearer than this to an obstacle segment count as unreachable (robot radius + margin)
OBSTACLE_CLEARANCE = 0.12


def segment_clearance(
    points: np.ndarray, segments: np.ndarray, per_point: bool = False
) -> np.ndarray | float:
    """Distance from points (2, P) to the nearest of the segments (M, 2, 2).

    Returns the per-point distances with ``per_point``, else their minimum.
    """
    pts = np.asarray(points, float).T  # (P, 2)
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    t = np.einsum("pmk,mk->pm", pts[:, None, :] - a[None], ab) / np.maximum((ab**2).sum(1), 1e-12)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    dist = np.sqrt(((pts[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1)
    return dist if per_point else float(dist.min())


def segments_of(events, on: np.ndarray) -> np.ndarray:
    """The segments (M, 2, 2) of the obstacle events flagged in ``on``."""
    segs = [s for j, e in enumerate(events) if on[j] for s in e.segments]
    return np.asarray(segs, float).reshape(-1, 2, 2)


def unreachable_cells(world, segments) -> np.ndarray:
    """Cells of ``world`` too close to the segments for a robot to reach (raster-shaped mask)."""
    gx, gy = np.meshgrid(world.xs, world.ys)
    pts = np.stack([gx.ravel(), gy.ravel()])
    segs = np.asarray(segments, float).reshape(-1, 2, 2)
    near = segment_clearance(pts, segs, per_point=True) <= OBSTACLE_CLEARANCE
    return near.reshape(world.in_packing.shape)


def mask_pending(distances: np.ndarray, endpoints: np.ndarray, pending: np.ndarray) -> np.ndarray:
    """Readings (7, N) with the hits on obstacles not yet "appeared" turned into no-hits (-1).

    ``endpoints`` (2, 7, N) are the rays' end points (``get_distance_endpoints``); ``pending``
    the segments (M, 2, 2) that are not there yet. Readings explained by robots are kept.
    """
    pts = np.asarray(endpoints, float).reshape(2, -1)
    on_pending = segment_clearance(np.nan_to_num(pts, nan=1e9), pending, per_point=True)
    d = distances.copy()
    d.reshape(-1)[on_pending < 1e-6] = -1.0
    return d
