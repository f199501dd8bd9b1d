"""Perception: what each planet makes of its own observation, for a stack of them at once.

:func:`perceive` turns an :class:`~rps_pivot.model.sensing.ObservationBatch` (every planet's
local, body-frame observation) into :class:`Percepts`: the spill edge ahead on its radial band
(:func:`edge_radii`), the leader and its gap on the boundary (eqs. 14-15), the repulsion
sources (eq. 7: robots in States 3/4, the pivot within ``d0``, distance-sensor hits). The same
per-robot arithmetic as one robot's, vectorised over robots; the controller's laws
(:mod:`rps_pivot.model.control`) act on the result.

The passes over the vision samples and the point sources (:func:`_passes`) may be replaced by a
compiled kernel held to them at stated tolerances (``accel.kernel("perception")``,
local runs only); what needs ``arctan2`` or ``hypot`` on arrays stays here, in numpy, for both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .geometry import Packing, radial_function
from .modes import Mode
from .params import ControllerParams
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBatch

#: a distance-sensor hit this close to a robot in sight is that robot (its disc has radius 0.055)
ROBOT_HIT_RADIUS = 0.09
# plain ints for comparisons with signal arrays (an IntEnum operand makes numpy slow)
S3, S4 = int(Mode.TRACK_PACKING), int(Mode.TRACK_SPILL)


def edge_radii(
    owner: np.ndarray,
    radii: np.ndarray,
    spill: np.ndarray,
    rho: np.ndarray,
    bin_width: float,
    reach: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Spill edge on each robot's radial band ahead, as a radius about the pivot.

    Parameters
    ----------
    owner : (B,) robot (row) of each band sample.
    radii : (B,) distances of the band samples to the pivot.
    spill : (B,) spill-in-packing flags of the band samples.
    rho : (n,) each robot's distance to the pivot.

    Returns
    -------
    edge : (n,) radius of the edge (NaN where the band shows no spill).
    in_spill : (n,) whether the band is spill at the robot's own radius.

    The band is binned radially around ``rho``; a bin is spill when at least half its samples
    are. If the robot's bin is spill the edge is the top of that run; otherwise the top of the
    nearest run below, or failing that of the nearest run above. The edge is interpolated
    between the last spill bin and the next one.
    """
    n = rho.shape[0]
    nbins, k0 = edge_bins(bin_width, reach)
    idx = ((radii - (rho - reach)[owner]) / bin_width).astype(np.int64)
    idx = np.minimum(np.maximum(idx, 0), nbins - 1)
    flat = owner * nbins + idx
    total = np.bincount(flat, minlength=n * nbins).reshape(n, nbins).astype(float)
    spilled = np.bincount(flat, weights=spill, minlength=n * nbins).reshape(n, nbins)
    frac = spilled / np.where(total > 0, total, 1.0)  # 0 where no samples (spilled is 0)
    is_s = (total > 0) & (frac >= 0.5)
    cols = np.arange(nbins)
    # next_off[r, j]: first bin >= j that is not spill (nbins if none)
    off = np.where(is_s, nbins, cols[None, :])
    next_off = np.minimum.accumulate(off[:, ::-1], axis=1)[:, ::-1]
    here = is_s[:, k0]
    below = is_s[:, :k0]
    has_below = below.any(axis=1)
    last_below = k0 - 1 - np.argmax(below[:, ::-1], axis=1)
    above = is_s[:, k0 + 1 :]
    has_above = above.any(axis=1)
    first_above = k0 + 1 + np.argmax(above, axis=1)
    start = np.where(here, k0, np.where(has_below, last_below, first_above))
    found = here | has_below | has_above
    rows = np.arange(n)
    top = next_off[rows, start] - 1
    nxt = np.minimum(top + 1, nbins - 1)
    f0, f1 = frac[rows, top], frac[rows, nxt]
    interp = (top + 1 < nbins) & (total[rows, nxt] > 0)
    centre = rho - reach + (top + 0.5) * bin_width
    step = np.where(interp, bin_width * (f0 - 0.5) / np.maximum(f0 - f1, 1e-9), 0.5 * bin_width)
    edge = np.where(found, centre + step, np.nan)
    return edge, here


def edge_bins(bin_width: float, reach: float) -> tuple[int, int]:
    """:func:`edge_radii`'s number of radial bins and the bin of the robot's own radius."""
    nbins = math.ceil(2 * reach / bin_width) + 1
    return nbins, min(int(reach // bin_width), nbins - 1)


class Sources(NamedTuple):
    """Distances and angles of the point sources of the spacing and repulsion laws (numpy's
    ``arctan2`` and ``hypot``, for both paths)."""

    lead_owner: np.ndarray  # (L,) row of each cleaning robot in sight (eq. 14's candidates)
    lead_angle: np.ndarray  # (L,) its angle about the pivot ahead of the robot
    lead_range: np.ndarray  # (L,) its distance to the pivot
    neighbour_range: np.ndarray  # (M,) each neighbour's distance to its robot
    hits: np.ndarray  # (H, 2) distance-sensor hits of unknown obstacles (_obstacle_hits)
    hit_owner: np.ndarray  # (H,)
    hit_range: np.ndarray  # (H,) their distances to the robot


class Passes(NamedTuple):
    """What :func:`perceive` takes from the vision samples and the point sources (arrays over
    the robots)."""

    spill_seen: np.ndarray  # more than speck_area of spill in the packing in sight
    boundary_seen: np.ndarray  # spill and clean ground of the packing both in sight
    edge: np.ndarray  # spill edge on the bands ahead (NaN: none)
    nearest_ahead: np.ndarray  # the nearest spill sample lies ahead (where edge is NaN)
    nearest_radius: np.ndarray  # its distance to the pivot
    speed_bound: np.ndarray  # cleaning speed bound
    spacing_speed: np.ndarray  # eq. 17 speed from the leader in sight
    repulsion_travel: np.ndarray  # (n, 2) eq. 9 repulsion for States 1/2
    repulsion_clean: np.ndarray  # (n, 2) repulsion for States 3/4 (obstacles only)


#: a compiled body of :func:`_passes` (``rps_pivot.accel.kernel("perception")``):
#: ``kernel(batch, params, radius, pivot, rho, e_t, in_packing, speck_area, sources)``,
#: with ``in_packing`` the (n, K) flags of a polygon (None: a circle of ``radius``), ``sources``
#: the :class:`Sources`; it returns :func:`_passes`'s :class:`Passes`
PerceptionKernel = Callable[..., Passes]


@dataclass(frozen=True, eq=False)
class Percepts:
    """What each robot makes of its own observation (arrays over the stacked robots)."""

    rho: np.ndarray  # distance to the pivot
    e_r: np.ndarray  # (n, 2) unit vector from the pivot to the robot (body frame)
    e_t: np.ndarray  # (n, 2) e_r turned a quarter turn counter-clockwise
    phi: np.ndarray  # robot's angle about the pivot in the packing frame
    r_here: np.ndarray  # r_P at that angle
    in_spill: np.ndarray  # spill under the robot, inside the packing
    spill_seen: np.ndarray  # more than min_spill_area of spill in the packing in sight
    boundary_seen: np.ndarray  # spill and clean ground of the packing both in sight
    edge: np.ndarray  # spill edge on the band ahead (NaN: none)
    nearest_ahead: np.ndarray  # the nearest spill sample lies ahead of the robot
    nearest_radius: np.ndarray  # its distance to the pivot
    speed_bound: np.ndarray  # cleaning speed bound
    spacing_speed: np.ndarray  # eq. 17 speed from the leader in sight
    repulsion_travel: np.ndarray  # (n, 2) eq. 9 repulsion for States 1/2
    repulsion_clean: np.ndarray  # (n, 2) repulsion for States 3/4 (obstacles only)
    blocked: np.ndarray  # an unknown obstacle seen on the way to the pivot


def perceive(
    batch: ObservationBatch,
    params: ControllerParams,
    shape: str,
    radius: float,
    speck_area: float | None = None,
    kernel: PerceptionKernel | None = None,
) -> Percepts:
    """Percepts of every row of ``batch``; row ``r`` depends on row ``r``'s observation only.

    ``speck_area`` is the spill area below which what a robot sees is ignored (default:
    ``params.speck_area`` of the packing). ``kernel`` (e.g. ``accel.kernel("perception")``)
    replaces the numpy passes over the vision samples and the point sources (:func:`_passes`),
    compiled and held to them at stated tolerances (None: numpy).
    """
    p = params
    n = len(batch)
    pivot = batch.pivot
    rho = np.hypot(pivot[:, 0], pivot[:, 1])
    e_r = -pivot / np.maximum(rho, 1e-9)[:, None]
    e_t = np.empty_like(e_r)
    np.negative(e_r[:, 1], out=e_t[:, 0])
    e_t[:, 1] = e_r[:, 0]
    phi = batch.compass + np.arctan2(e_r[:, 1], e_r[:, 0])
    circle = shape == "circle"
    r_here = np.full(n, radius) if circle else radial_function(shape, radius, 0.0, phi)
    in_spill = batch.spill_here & (rho <= r_here)
    if speck_area is None:
        speck_area = p.speck_area(Packing(shape, radius).area)
    sources = _sources(batch, pivot)
    if kernel is None:
        r2, in_packing = _in_packing(batch, pivot, shape, radius)
        out = _passes(batch, p, rho, e_t, r2, in_packing, speck_area, sources)
    else:
        # the kernel tests a circle itself; a polygon's r_P (arctan2) stays numpy's
        in_packing = None if circle else _in_packing(batch, pivot, shape, radius)[1]
        out = kernel(batch, p, radius, pivot, rho, e_t, in_packing, speck_area, sources)
    # The way to the pivot is blocked: a hit within 45 degrees of the pivot's bearing, nearer
    # than the pivot and than r_vision - 0.09 (a robot with a point that near is in sight, so
    # its hits were dropped: the hit is an unknown obstacle, not a robot out of sight).
    blocked = np.zeros(n, bool)
    hits, hit_owner, hit_range = sources.hits, sources.hit_owner, sources.hit_range
    if hits.shape[0]:
        cos_off = np.einsum("ij,ij->i", hits, pivot[hit_owner]) / np.maximum(
            hit_range * rho[hit_owner], 1e-12
        )
        near = hit_range < np.minimum(rho[hit_owner], p.r_vision - ROBOT_HIT_RADIUS)
        on_way = (cos_off >= math.cos(math.pi / 4)) & near
        blocked = np.bincount(hit_owner[on_way], minlength=n) > 0
    return Percepts(
        rho=rho,
        e_r=e_r,
        e_t=e_t,
        phi=phi,
        r_here=r_here,
        in_spill=in_spill,
        **out._asdict(),
        blocked=blocked,
    )


def _in_packing(
    batch: ObservationBatch, pivot: np.ndarray, shape: str, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances (n, K) of the vision samples to the pivot, in the samples' dtype, and
    whether each lies in the packing."""
    vx, vy = batch.vision_x, batch.vision_y
    p32 = pivot.astype(vx.dtype)
    rel_x = vx - p32[:, :1]
    rel_y = vy - p32[:, 1:]
    r2 = rel_x * rel_x + rel_y * rel_y
    if shape == "circle":
        return r2, r2 <= radius**2
    ang = batch.compass[:, None] + np.arctan2(rel_y, rel_x)
    return r2, r2 <= radial_function(shape, radius, 0.0, ang) ** 2


def _vision_passes(
    batch: ObservationBatch,
    p: ControllerParams,
    rho: np.ndarray,
    e_t: np.ndarray,
    r2: np.ndarray,
    in_packing: np.ndarray,
    speck_area: float,
) -> tuple[np.ndarray, ...]:
    """The passes over the (n, K) vision samples (``r2`` and ``in_packing`` of
    :func:`_in_packing`): spill in sight, the edge on the bands ahead, the nearest spill sample
    of a robot whose bands show none, the capacity speed bound."""
    n = rho.shape[0]
    vx, vy = batch.vision_x, batch.vision_y
    has_vision = vx.shape[1] > 0
    spill = batch.vision_spill & in_packing
    count = np.count_nonzero(spill, axis=1)
    # min_spill_area = 0: every spill sample in sight counts (but nothing seen is not spill)
    spill_seen = (count > 0) & (count * p.vision_resolution**2 >= speck_area)
    # clean ground of the packing in sight as well: the spill boundary is seen
    boundary_seen = spill_seen & (np.count_nonzero(in_packing, axis=1) > count)

    t32 = e_t.astype(vx.dtype)
    along = vx * t32[:, :1] + vy * t32[:, 1:]
    # Two bands ahead: the near one measures the edge; the far one (up to edge_lookahead) lets
    # a robot see an outward step coming and climb to it before it gets there (inward steps
    # are taken only once reached).
    reach = max(p.edge_band[1], p.edge_lookahead)
    sample = np.flatnonzero((along >= p.edge_band[0]) & (along <= reach))
    owner = sample // along.shape[1]
    is_far = along.reshape(-1)[sample] > p.edge_band[1]
    owner = owner + n * is_far
    band_radii = np.sqrt(r2.reshape(-1)[sample])
    band_spill = spill.reshape(-1)[sample]
    edges, _ = edge_radii(
        owner, band_radii, band_spill, np.concatenate([rho, rho]), p.edge_bin, p.r_vision
    )
    near_band = ~is_far
    band_owner, band_radii, band_spill = (
        owner[near_band],
        band_radii[near_band],
        band_spill[near_band],
    )
    near, far = edges[:n], edges[n:]
    edge = np.where(np.isnan(near) | (far > near), np.where(np.isnan(far), near, far), near)

    # The nearest spill sample matters only where the band ahead shows no spill.
    nearest_ahead, nearest_radius = np.zeros(n, bool), np.zeros(n)
    lost = np.flatnonzero(np.isnan(edge) & spill_seen) if has_vision else np.zeros(0, int)
    if lost.size:
        d2 = np.where(spill[lost], vx[lost] ** 2 + vy[lost] ** 2, np.inf)
        nearest = np.argmin(d2, axis=1)
        nearest_ahead[lost] = along[lost, nearest] > 0
        nearest_radius[lost] = np.sqrt(r2[lost, nearest])

    # Speed bound: V/d on a full strip; with capacity_speed, the speed at which the strip sweeps
    # spill at capacity_target x V: a point of the strip at radius r about the pivot moves at
    # r / rho of the robot's speed, so the swept rate is v d mean(wet r / rho) (eq. 3 on a turn).
    speed_bound = np.full(n, p.v_clean)
    if p.capacity_speed:
        lo = (rho - p.d)[band_owner]
        strip = (band_radii <= rho[band_owner]) & (band_radii >= lo)
        m = np.bincount(band_owner[strip], minlength=n)
        wet = strip & band_spill
        reach = band_radii[wet] / np.maximum(rho[band_owner[wet]], 1e-9)
        width = p.d * np.bincount(band_owner[wet], weights=reach, minlength=n) / np.maximum(m, 1)
        rate = p.capacity_target * p.v_clean * p.d
        bound = np.maximum(rate / np.maximum(width, 1e-9), p.capacity_target * p.v_clean)
        bound = np.minimum(bound, p.v_travel)
        speed_bound = np.where(m > 0, bound, p.v_clean)
    return spill_seen, boundary_seen, edge, nearest_ahead, nearest_radius, speed_bound


def _passes(
    batch: ObservationBatch,
    p: ControllerParams,
    rho: np.ndarray,
    e_t: np.ndarray,
    r2: np.ndarray,
    in_packing: np.ndarray,
    speck_area: float,
    sources: Sources,
) -> Passes:
    """The numpy passes: over the vision samples (:func:`_vision_passes`), the spacing speeds
    and the repulsions from ``sources``."""
    return Passes(
        *_vision_passes(batch, p, rho, e_t, r2, in_packing, speck_area),
        _spacing_speeds(sources, rho, p),
        *_repulsions(batch, sources, rho, p),
    )


def _spacing_speeds(sources: Sources, rho: np.ndarray, p: ControllerParams) -> np.ndarray:
    """Eqs. 14-17: ``xi_4 (l* - gap)``, l* the arc length to the leader ahead (eq. 15 cap).

    Leaders are cleaning robots ahead (counter-clockwise, within a quarter turn) on the same
    lane (radial gap below ``lane_width``); a stopped robot is an obstacle, not a leader.
    """
    l_star = np.full(rho.shape[0], p.r_vision)
    own, dphi = sources.lead_owner, sources.lead_angle
    if own.size:
        gap = np.abs(sources.lead_range - rho[own])
        ahead = (dphi > 0) & (dphi < math.pi / 2) & (gap < p.lane_width)
        np.minimum.at(l_star, own[ahead], rho[own[ahead]] * dphi[ahead])
    return p.xi4 * np.maximum(l_star - p.spacing_gap, 0.0)


def _obstacle_hits(batch: ObservationBatch) -> tuple[np.ndarray, np.ndarray]:
    """Distance-sensor hits not explained by a robot in sight: points (H, 2) and owner rows."""
    if batch.distances is None:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    pts, owner = [], []
    for r in range(len(batch)):
        hits = batch.hit_points(r)
        mine = batch.neighbours[batch.neighbour_owner == r]
        if hits.size and mine.size:
            gap = hits[:, None, :] - mine[None, :, :]
            hits = hits[~(np.einsum("ijk,ijk->ij", gap, gap) <= ROBOT_HIT_RADIUS**2).any(axis=1)]
        pts.append(hits)
        owner.append(np.full(hits.shape[0], r))
    return np.concatenate(pts), np.concatenate(owner)


def _sources(batch: ObservationBatch, pivot: np.ndarray) -> Sources:
    """The :class:`Sources` of every row: leaders in sight (cleaning robots, eq. 14), the
    neighbours' and obstacle hits' distances."""
    sig = batch.neighbour_signals
    nb, own = batch.neighbours, batch.neighbour_owner
    lead = (sig == S3) | (sig == S4)
    if lead.any():
        lead_owner = own[lead]
        w_self = -pivot[lead_owner]
        w = nb[lead] - pivot[lead_owner]
        cross = w_self[:, 0] * w[:, 1] - w_self[:, 1] * w[:, 0]
        lead_angle = np.arctan2(cross, w[:, 0] * w_self[:, 0] + w[:, 1] * w_self[:, 1])
        lead_range = np.hypot(w[:, 0], w[:, 1])
    else:
        lead_owner, lead_angle, lead_range = own[:0], np.zeros(0), np.zeros(0)
    hits, hit_owner = _obstacle_hits(batch)
    return Sources(
        lead_owner,
        lead_angle,
        lead_range,
        np.hypot(nb[:, 0], nb[:, 1]),
        hits,
        hit_owner,
        np.hypot(hits[:, 0], hits[:, 1]),
    )


def _repulsions(
    batch: ObservationBatch, sources: Sources, rho: np.ndarray, p: ControllerParams
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 9's repulsive sums (eq. 7 terms within d0) for both priority classes.

    Robots in States 1/2 yield to the pivot and to robots in States 3/4 and, with
    ``repel_equal_priority``, also to each other (eq. 7: "higher or equal priority"). Cleaning
    robots (States 3/4, top priority) yield only to obstacles and stopped robots.
    """
    n = rho.shape[0]
    sig = batch.neighbour_signals
    if p.repel_equal_priority:
        travel_mask = sig != PIVOT_SIGNAL
    else:
        travel_mask = (sig == S3) | (sig == S4) | (sig == FAILED_SIGNAL)
    clean_mask = sig == FAILED_SIGNAL

    def summed(points: np.ndarray, owner: np.ndarray, dist: np.ndarray) -> np.ndarray:
        out = np.zeros((n, 2))
        if points.shape[0] == 0:
            return out
        near = (dist <= p.d0) & (dist > 1e-9)
        r = dist[near]
        mag = p.xi2 * (1.0 / r - 1.0 / p.d0) / r**2
        push, who = -(mag / r)[:, None] * points[near], owner[near]
        # bincount sums in input order from zero, as np.add.at would (same floats, faster)
        out[:, 0] = np.bincount(who, weights=push[:, 0], minlength=n)
        out[:, 1] = np.bincount(who, weights=push[:, 1], minlength=n)
        return out

    nb, own, nb_range = batch.neighbours, batch.neighbour_owner, sources.neighbour_range
    s = sources
    # without hits (no distance sensors, or nothing hit) the sums skip the empty arrays
    extra = ([s.hits], [s.hit_owner], [s.hit_range]) if s.hits.shape[0] else ([], [], [])
    travel = summed(
        np.concatenate([nb[travel_mask], *extra[0], batch.pivot]),
        np.concatenate([own[travel_mask], *extra[1], np.arange(n)]),
        np.concatenate([nb_range[travel_mask], *extra[2], rho]),
    )
    clean = summed(
        np.concatenate([nb[clean_mask], *extra[0]]),
        np.concatenate([own[clean_mask], *extra[1]]),
        np.concatenate([nb_range[clean_mask], *extra[2]]),
    )
    return travel, clean
