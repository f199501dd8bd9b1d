"""What a planet sees that ends or resumes its search (docs/paper.md, *Ending the search*).

Both read one robot's own observation only (its row of the stacked batch): the spill of the
packing in its sight, and the robots in sight with their light signals.
"""

from __future__ import annotations

import numpy as np

from .geometry import radial_function
from .params import ControllerParams
from .sensing import PIVOT_SIGNAL, ObservationBatch


def robot_in_the_way(batch: ObservationBatch, spacing: float) -> np.ndarray:
    """(n,) a robot in sight (not the pivot) lies right ahead on the way to the pivot: nearer
    than 1.25 spacings along the pivot's direction and less than 0.6 spacing off that line."""
    own, nb = batch.neighbour_owner, batch.neighbours
    out = np.zeros(len(batch), bool)
    if own.size == 0:
        return out
    to_pivot = batch.pivot[own]
    rho = np.maximum(np.hypot(to_pivot[:, 0], to_pivot[:, 1]), 1e-9)
    along = (nb[:, 0] * to_pivot[:, 0] + nb[:, 1] * to_pivot[:, 1]) / rho
    off = np.abs(nb[:, 0] * to_pivot[:, 1] - nb[:, 1] * to_pivot[:, 0]) / rho
    way = (batch.neighbour_signals != PIVOT_SIGNAL) & (along > 0) & (along < 1.25 * spacing)
    way &= (off < 0.6 * spacing) & (along < rho)
    out[np.unique(own[way])] = True
    return out


def worth_resuming(
    batch: ObservationBatch,
    p: ControllerParams,
    shape: str,
    radius: float,
    speck_area: float,
    spill_seen: np.ndarray,
) -> list[bool]:
    """Per row: the spill of the packing in sight is at least ``resume_factor`` x the speck
    area (the hysteresis of "detects dS" for a robot in State 2)."""
    seen = spill_seen.tolist()
    if p.resume_factor <= 1.0 or not any(seen) or batch.vision_x.shape[1] == 0:
        return seen
    rows = np.flatnonzero(spill_seen)
    vx, vy = batch.vision_x[rows], batch.vision_y[rows]
    px, py = batch.pivot[rows, :1], batch.pivot[rows, 1:]
    rel_x, rel_y = vx - px, vy - py
    r2 = rel_x * rel_x + rel_y * rel_y
    if shape == "circle":
        inside = r2 <= radius**2
    else:
        ang = batch.compass[rows, None] + np.arctan2(rel_y, rel_x)
        inside = r2 <= radial_function(shape, radius, 0.0, ang) ** 2
    area = np.count_nonzero(batch.vision_spill[rows] & inside, axis=1) * p.vision_resolution**2
    ok = area >= p.resume_factor * speck_area
    out = [False] * len(seen)
    for r, good in zip(rows.tolist(), ok.tolist(), strict=True):
        out[r] = good
    return out
