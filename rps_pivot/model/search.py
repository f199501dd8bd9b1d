"""What a planet sees that ends or resumes its search (docs/paper.md, *Ending the search*).

Both read one robot's own observation only (its row of the stacked batch): the spill of the
packing in its sight, and the robots in sight with their light signals.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import radial_function
from .params import ControllerParams
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBatch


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


#: spill at least this far clockwise about the pivot from a cleaning robot is behind it, rad
BEHIND = 0.15


def worth_resuming(
    batch: ObservationBatch,
    p: ControllerParams,
    shape: str,
    radius: float,
    speck_area: float,
    spill_seen: np.ndarray,
) -> tuple[list[bool], np.ndarray, np.ndarray]:
    """What a robot sees of the spill of its packing: per row, whether it is at least
    ``resume_factor`` x the speck area (the hysteresis of "detects dS" for a robot in State 2);
    where it lies; and where the part it leaves behind lies (behind it counter-clockwise and
    farther out than itself, so neither its strip nor its later laps reach it), each as its
    sample nearest to its centroid, relative to the pivot in the compass frame, (n, 2), NaN
    where there is none worth resuming for."""
    seen = spill_seen.tolist()
    n = len(batch)
    where, behind = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    if not any(seen) or batch.vision_x.shape[1] == 0:
        return seen, where, behind
    rows = np.flatnonzero(spill_seen)
    px, py = batch.pivot[rows, :1], batch.pivot[rows, 1:]
    rel_x, rel_y = batch.vision_x[rows] - px, batch.vision_y[rows] - py
    r2 = rel_x * rel_x + rel_y * rel_y
    if shape == "circle":
        inside = r2 <= radius**2
    else:
        ang = batch.compass[rows, None] + np.arctan2(rel_y, rel_x)
        inside = r2 <= radial_function(shape, radius, 0.0, ang) ** 2
    spill = batch.vision_spill[rows] & inside
    enough = p.resume_factor * speck_area / p.vision_resolution**2  # samples
    cells = np.count_nonzero(spill, axis=1)
    ok = (cells >= enough) | (p.resume_factor <= 1.0)
    rho = np.hypot(px, py)
    # behind: clockwise about the pivot from the robot by more than BEHIND rad (and less than a
    # quarter turn), from the cross and dot products of the robot's and the sample's positions
    cross = -px * rel_y + py * rel_x
    dot = -px * rel_x - py * rel_y
    left = spill & (r2 > (rho + 0.05) ** 2) & (dot > 0)
    left &= cross < -math.sin(BEHIND) * rho * np.sqrt(r2)
    c, s = np.cos(batch.compass[rows]), np.sin(batch.compass[rows])
    for part, out in ((spill, where), (left, behind)):
        count = np.count_nonzero(part, axis=1)
        good = (count >= max(enough, 1)) & ok
        if not good.any():
            continue
        # the sample nearest to the part's centroid (a point of it, however it is spread)
        mx = np.where(part, rel_x, 0.0).sum(axis=1) / np.maximum(count, 1)
        my = np.where(part, rel_y, 0.0).sum(axis=1) / np.maximum(count, 1)
        gap = np.where(part, (rel_x - mx[:, None]) ** 2 + (rel_y - my[:, None]) ** 2, np.inf)
        pick = np.argmin(gap, axis=1)[:, None]
        cx = np.take_along_axis(rel_x, pick, axis=1)[:, 0]
        cy = np.take_along_axis(rel_y, pick, axis=1)[:, 0]
        out[rows[good], 0] = (c * cx - s * cy)[good]
        out[rows[good], 1] = (s * cx + c * cy)[good]
    flags = [False] * n
    for r, g in zip(rows.tolist(), ok.tolist(), strict=True):
        flags[r] = g
    return flags, where, behind


def gathering_slots(
    batch: ObservationBatch, ring: float, count: int, r_vision: float, own: np.ndarray
) -> np.ndarray:
    """(n, 2) body-frame position of each row's gathering slot (NaN: no free slot in sight).

    The slots are ``count`` points spaced evenly on the ring of radius ``ring`` about the pivot,
    at fixed compass angles (every robot knows the packing's compass frame). A slot is taken
    when a robot in sight (the pivot aside) is within 1.2 half slot spacings of it. A row goes
    to the slot ``own`` the pivot gave it (-1: none), wherever it is, unless a failed robot in
    sight takes it; otherwise to the nearest free slot within its sight.
    """
    n = len(batch)
    out = np.full((n, 2), np.nan)
    if n == 0:
        return out
    angles = 2.0 * np.pi * np.arange(count) / count
    rel = angles[None, :] - batch.compass[:, None]  # (n, S) slot angles in each body frame
    sx = batch.pivot[:, :1] + ring * np.cos(rel)
    sy = batch.pivot[:, 1:] + ring * np.sin(rel)
    mine = np.hypot(sx, sy)  # (n, S) this robot's distance to each slot
    free = mine <= r_vision
    owner, nb = batch.neighbour_owner, batch.neighbours
    others = batch.neighbour_signals != PIVOT_SIGNAL
    blocked = np.zeros_like(free)
    failed = np.zeros_like(free)
    if owner.size and others.any():
        signals = batch.neighbour_signals[others]
        owner, nb = owner[others], nb[others]
        gap = np.hypot(sx[owner] - nb[:, :1], sy[owner] - nb[:, 1:])  # (M, S)
        half = ring * math.sin(math.pi / count) if count > 1 else ring
        near = gap < 1.2 * half
        np.logical_or.at(blocked, owner, near)
        np.logical_or.at(failed, owner, near & (signals == FAILED_SIGNAL)[:, None])
        free &= ~blocked
    dist = np.where(free, mine, np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(n)
    given = own >= 0
    mine_ok = given & ~failed[rows, np.where(given, own, 0)]
    # the slot the pivot gave it, wherever it is, unless taken in its sight
    best[mine_ok] = own[mine_ok]
    dist[rows[mine_ok], own[mine_ok]] = 0.0
    ok = np.isfinite(dist[np.arange(n), best])
    out[ok, 0] = sx[ok, best[ok]]
    out[ok, 1] = sy[ok, best[ok]]
    return out
