"""The pivot-based coverage controller: Algorithm 1 and the potential-field laws of eqs. 6-17.

A :class:`PlanetController` maps one robot's :class:`~rps_pivot.model.sensing.Observation` (local
and relative, body frame) to a single-integrator velocity in its body frame. Its hybrid mode is
explicit (:class:`Mode`) and changes only inside :meth:`PlanetController.step`.

Readings of the paper this module makes (``docs/paper.md``):

* Deployment goal (State 1): ``q_pv + r_P(theta) (q - q_pv) / |q - q_pv|``.
* Cleaning (States 3 and 4) moves counter-clockwise about the pivot with the spill on the left.
  The robot rides the outer edge of the spill *ahead* of it, measured along the radial line a
  few centimetres ahead (its own strip behind it does not count). When that edge is the packing
  boundary the robot is in State 3 (eq. 13 plus a radial term holding r_P); otherwise it tracks
  the spill boundary in State 4 (the same tangential law, holding the spill edge).
* The speed along the boundary is ``min(V/d, xi_3 |q - q_pv|)`` (eq. 13) and, with a leader in
  sight, eq. 17 ``xi_4 (l* - gap)`` where ``l`` is the arc length to the leading robot (eq. 14)
  and ``l* = r_vision`` when none is seen (eq. 15). The leader rule applies in State 3 too, so a
  queue on the packing boundary keeps its spacing.
* Robots in States 1 and 2 are repelled (eq. 7) by robots in States 3/4 and by the pivot within
  ``d0``; all robots are repelled by what their distance sensors hit (unknown obstacles).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .config import ControllerParams
from .geometry import Packing, radial_function
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, Observation, ObservationBatch, sensor_hit_points


class Mode(IntEnum):
    """Hybrid state of a planet robot: States 1-4 of Fig. 3, ``STOPPED`` (the failure mode of
    Algorithm 1) and ``HERD`` (being led to the next packing)."""

    STOPPED = 0
    DEPLOY = 1
    TO_PIVOT = 2
    TRACK_PACKING = 3
    TRACK_SPILL = 4
    HERD = 5  # following the pivot to the next packing (Sec. II-D); not a coverage state


CLEANING_MODES = (Mode.TRACK_PACKING, Mode.TRACK_SPILL)
#: a distance-sensor hit this close to a robot in sight is that robot (its disc has radius 0.055)
ROBOT_HIT_RADIUS = 0.09
# plain ints for comparisons with signal arrays (an IntEnum operand makes numpy slow)
_S3, _S4 = int(Mode.TRACK_PACKING), int(Mode.TRACK_SPILL)


# ---------------------------------------------------------------------------------------------
# Potentials (pure functions; positions are relative vectors in any common frame)


def attractive_potential(q: np.ndarray, goal: np.ndarray, gain: float) -> float:
    """Eqs. 6 / 10 / 16: ``U = gain/2 |q - goal|^2``."""
    diff = np.asarray(q, float) - np.asarray(goal, float)
    return 0.5 * gain * float(diff @ diff)


def attractive_velocity(q: np.ndarray, goal: np.ndarray, gain: float) -> np.ndarray:
    """``-grad U`` of :func:`attractive_potential`: ``gain (goal - q)``."""
    return gain * (np.asarray(goal, float) - np.asarray(q, float))


def repulsive_potential(q: np.ndarray, sources: np.ndarray, gain: float, d0: float) -> float:
    """Eq. 7 summed over ``sources`` (M, 2): ``gain/2 (1/rho - 1/d0)^2`` for ``rho <= d0``."""
    rho = np.hypot(*(np.asarray(q, float)[None, :] - np.asarray(sources, float)).T)
    near = rho <= d0
    return float(0.5 * gain * np.sum((1.0 / rho[near] - 1.0 / d0) ** 2))


def repulsive_velocity(q: np.ndarray, sources: np.ndarray, gain: float, d0: float) -> np.ndarray:
    """``-grad U`` of :func:`repulsive_potential` (the sum term of eq. 9)."""
    sources = np.asarray(sources, float).reshape(-1, 2)
    if sources.shape[0] == 0:
        return np.zeros(2)
    diff = np.asarray(q, float)[None, :] - sources
    rho = np.hypot(diff[:, 0], diff[:, 1])
    near = (rho <= d0) & (rho > 1e-9)
    if not near.any():
        return np.zeros(2)
    r = rho[near]
    mag = gain * (1.0 / r - 1.0 / d0) / r**2
    return (mag[:, None] * diff[near] / r[:, None]).sum(axis=0)


def saturate(u: np.ndarray, limit: float) -> np.ndarray:
    """Scale ``u`` down to norm ``limit`` if it is longer."""
    norm = math.hypot(u[0], u[1])
    return u * (limit / norm) if norm > limit else u


# ---------------------------------------------------------------------------------------------
# Perception: the same per-robot arithmetic, done for a stack of observations at once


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
    nbins = math.ceil(2 * reach / bin_width) + 1
    k0 = min(int(reach // bin_width), nbins - 1)
    idx = ((radii - (rho - reach)[owner]) / bin_width).astype(np.int64)
    idx = np.minimum(np.maximum(idx, 0), nbins - 1)
    flat = owner * nbins + idx
    total = np.bincount(flat, minlength=n * nbins).reshape(n, nbins).astype(float)
    spilled = np.bincount(flat, weights=spill, minlength=n * nbins).reshape(n, nbins)
    frac = np.divide(spilled, total, out=np.zeros_like(spilled), where=total > 0)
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
) -> Percepts:
    """Percepts of every row of ``batch``; row ``r`` depends on row ``r``'s observation only.

    ``speck_area`` is the spill area below which what a robot sees is ignored (default:
    ``params.speck_area`` of the packing).
    """
    p = params
    n = len(batch)
    pivot = batch.pivot
    rho = np.hypot(pivot[:, 0], pivot[:, 1])
    e_r = -pivot / np.maximum(rho, 1e-9)[:, None]
    e_t = np.stack([-e_r[:, 1], e_r[:, 0]], axis=1)
    phi = batch.compass + np.arctan2(e_r[:, 1], e_r[:, 0])
    circle = shape == "circle"
    r_here = np.full(n, radius) if circle else radial_function(shape, radius, 0.0, phi)

    vx, vy = batch.vision_x, batch.vision_y
    has_vision = vx.shape[1] > 0
    p32 = pivot.astype(vx.dtype)
    rel_x = vx - p32[:, :1]
    rel_y = vy - p32[:, 1:]
    r2 = rel_x * rel_x + rel_y * rel_y
    if circle:
        in_packing = r2 <= radius**2
    else:
        ang = batch.compass[:, None] + np.arctan2(rel_y, rel_x)
        in_packing = r2 <= radial_function(shape, radius, 0.0, ang) ** 2
    spill = batch.vision_spill & in_packing
    count = np.count_nonzero(spill, axis=1)
    if speck_area is None:
        speck_area = p.speck_area(Packing(shape, radius).area)
    # min_spill_area = 0: every spill sample in sight counts (but nothing seen is not spill)
    spill_seen = (count > 0) & (count * p.vision_resolution**2 >= speck_area)
    # clean ground of the packing in sight as well: the spill boundary is seen
    boundary_seen = spill_seen & (np.count_nonzero(in_packing, axis=1) > count)
    in_spill = batch.spill_here & (rho <= r_here)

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

    spacing = _spacing_speeds(batch, pivot, rho, p)
    hits, hit_owner = _obstacle_hits(batch)
    rep_travel, rep_clean = _repulsions(batch, pivot, p, hits, hit_owner)
    # The way to the pivot is blocked: a hit within 45 degrees of the pivot's bearing, nearer
    # than the pivot and than r_vision - 0.09 (a robot with a point that near is in sight, so
    # its hits were dropped: the hit is an unknown obstacle, not a robot out of sight).
    hit_range = np.hypot(hits[:, 0], hits[:, 1])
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
        spill_seen=spill_seen,
        boundary_seen=boundary_seen,
        edge=edge,
        nearest_ahead=nearest_ahead,
        nearest_radius=nearest_radius,
        speed_bound=speed_bound,
        spacing_speed=spacing,
        repulsion_travel=rep_travel,
        repulsion_clean=rep_clean,
        blocked=blocked,
    )


def _spacing_speeds(
    batch: ObservationBatch, pivot: np.ndarray, rho: np.ndarray, p: ControllerParams
) -> np.ndarray:
    """Eqs. 14-17: ``xi_4 (l* - gap)``, l* the arc length to the leader ahead (eq. 15 cap).

    Leaders are cleaning robots ahead (counter-clockwise, within a quarter turn) on the same
    lane (radial gap below ``lane_width``); a stopped robot is an obstacle, not a leader.
    """
    n = rho.shape[0]
    sig = batch.neighbour_signals
    lead = (sig == _S3) | (sig == _S4)
    l_star = np.full(n, p.r_vision)
    if lead.any():
        own = batch.neighbour_owner[lead]
        w_self = -pivot[own]
        w = batch.neighbours[lead] - pivot[own]
        cross = w_self[:, 0] * w[:, 1] - w_self[:, 1] * w[:, 0]
        dot = np.einsum("ij,ij->i", w, w_self)
        dphi = np.arctan2(cross, dot)
        gap = np.abs(np.hypot(w[:, 0], w[:, 1]) - rho[own])
        ahead = (dphi > 0) & (dphi < math.pi / 2) & (gap < p.lane_width)
        np.minimum.at(l_star, own[ahead], rho[own[ahead]] * dphi[ahead])
    return p.xi4 * np.maximum(l_star - p.spacing_gap, 0.0)


def _obstacle_hits(batch: ObservationBatch) -> tuple[np.ndarray, np.ndarray]:
    """Distance-sensor hits not explained by a robot in sight: points (H, 2) and owner rows."""
    if batch.distances is None:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    pts, owner = [], []
    for r in range(len(batch)):
        hits = sensor_hit_points(batch.distances[r])
        mine = batch.neighbours[batch.neighbour_owner == r]
        if hits.size and mine.size:
            gap = hits[:, None, :] - mine[None, :, :]
            hits = hits[~(np.einsum("ijk,ijk->ij", gap, gap) <= ROBOT_HIT_RADIUS**2).any(axis=1)]
        pts.append(hits)
        owner.append(np.full(hits.shape[0], r))
    return np.concatenate(pts), np.concatenate(owner)


def _repulsions(
    batch: ObservationBatch,
    pivot: np.ndarray,
    p: ControllerParams,
    hits: np.ndarray,
    hit_owner: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 9's repulsive sums (eq. 7 terms within d0) for both priority classes.

    Robots in States 1/2 yield to the pivot and to robots in States 3/4 and, with
    ``repel_equal_priority``, also to each other (eq. 7: "higher or equal priority"). Cleaning
    robots (States 3/4, top priority) yield only to obstacles and stopped robots. ``hits``
    and ``hit_owner`` are :func:`_obstacle_hits`.
    """
    n = pivot.shape[0]
    sig = batch.neighbour_signals
    if p.repel_equal_priority:
        travel_mask = sig != PIVOT_SIGNAL
    else:
        travel_mask = (sig == _S3) | (sig == _S4) | (sig == FAILED_SIGNAL)
    clean_mask = sig == FAILED_SIGNAL

    def summed(points: np.ndarray, owner: np.ndarray) -> np.ndarray:
        out = np.zeros((n, 2))
        if points.shape[0] == 0:
            return out
        rho = np.hypot(points[:, 0], points[:, 1])
        near = (rho <= p.d0) & (rho > 1e-9)
        r = rho[near]
        mag = p.xi2 * (1.0 / r - 1.0 / p.d0) / r**2
        np.add.at(out, owner[near], -(mag / r)[:, None] * points[near])
        return out

    nb, own = batch.neighbours, batch.neighbour_owner
    # without hits (no distance sensors, or nothing hit) the sums skip the empty arrays
    extra, extra_owner = ([hits], [hit_owner]) if hits.shape[0] else ([], [])
    travel = summed(
        np.concatenate([nb[travel_mask], *extra, pivot]),
        np.concatenate([own[travel_mask], *extra_owner, np.arange(n)]),
    )
    clean = summed(
        np.concatenate([nb[clean_mask], *extra]), np.concatenate([own[clean_mask], *extra_owner])
    )
    return travel, clean


# ---------------------------------------------------------------------------------------------
# The controller


@dataclass
class PlanetMemory:
    """The explicit hybrid state of one planet controller."""

    mode: Mode = Mode.DEPLOY
    was_in_spill: bool = False
    gathered: bool = False
    sees_spill: bool = False
    #: compass bearing (packing frame) at which the pivot was last heard; None: never
    pivot_bearing: float | None = None


class PlanetController:
    """Algorithm 1 for one planet robot.

    Parameters
    ----------
    params : controller parameters.
    shape : packing shape (known to every robot, as is the packing's compass orientation).
    radius : packing circumradius r_P.
    n_planets : team size, which sizes the gathering threshold epsilon.
    """

    def __init__(self, params: ControllerParams, shape: str, radius: float, n_planets: int) -> None:
        self.params = params
        self.shape = shape
        self.radius = float(radius)
        self.epsilon = params.gather_radius(n_planets)
        self.speck_area = params.speck_area(Packing(shape, radius).area)
        self.memory = PlanetMemory()

    # -- public API ------------------------------------------------------------------------

    @property
    def mode(self) -> Mode:
        return self.memory.mode

    @property
    def gathered(self) -> bool:
        return self.memory.gathered

    def reset(self) -> None:
        """Start a new round (next packing): back to deployment."""
        self.memory = PlanetMemory()

    def herd(self) -> None:
        """Follow the pivot to the next packing (unless stopped)."""
        if self.memory.mode != Mode.STOPPED:
            self.memory = PlanetMemory(
                mode=Mode.HERD, gathered=True, pivot_bearing=self.memory.pivot_bearing
            )

    def without_fix(self, compass: float, repulsion: np.ndarray) -> np.ndarray:
        """Velocity of a planet that does not hear the pivot (beyond r_comm).

        It enters State 2 (it cleans nothing) and drives at travel speed along the compass
        bearing at which it last heard the pivot, yielding like any State 1/2 robot, until the
        pivot is heard again; a planet that has never heard the pivot holds still (apart from
        yielding). Herding robots keep their mode.
        """
        mem = self.memory
        if mem.mode != Mode.HERD:
            mem.mode = Mode.TO_PIVOT
        mem.gathered = False
        mem.was_in_spill = False
        if mem.pivot_bearing is None:
            return saturate(np.asarray(repulsion, float).copy(), self.params.v_travel)
        a = mem.pivot_bearing - compass
        u = self.params.v_travel * np.array([math.cos(a), math.sin(a)]) + repulsion
        return saturate(u, self.params.v_travel)

    def stop(self) -> None:
        """Enter the failure mode: stop and act as an obstacle (Algorithm 1's last branch)."""
        self.memory.mode = Mode.STOPPED

    def packing_radius(self, angle: np.ndarray | float) -> np.ndarray | float:
        """r_P at packing-frame angle(s)."""
        return radial_function(self.shape, self.radius, 0.0, angle)

    def step(self, obs: Observation) -> np.ndarray:
        """One control step: update the mode from ``obs`` and return the body-frame velocity."""
        return step_team([self], ObservationBatch.stack([obs]))[0]

    def decide(self, k: Percepts, r: int) -> np.ndarray:
        """Mode update and velocity of Algorithm 1 from this robot's percepts (row ``r``)."""
        mem = self.memory
        p = self.params
        rho = float(k.rho[r])
        e_r = k.e_r[r]
        e_t = k.e_t[r]
        r_here = float(k.r_here[r])
        in_spill = bool(k.in_spill[r])
        spill_seen = bool(k.spill_seen[r])
        mem.sees_spill = spill_seen

        if mem.mode == Mode.HERD:
            # Follow the pivot, whatever spill is in sight: close in while outside the gathering
            # ring, inside it only make way (the pivot repels within d0, eq. 7).
            mem.gathered = rho <= self.epsilon - 0.5 * p.epsilon_margin
            if mem.gathered:
                return saturate(k.repulsion_travel[r].copy(), p.v_travel)
            return self._to_pivot(k, r, rho, e_r, e_t)

        if mem.mode == Mode.DEPLOY:
            traversed_out = mem.was_in_spill and not in_spill and rho < r_here
            mem.was_in_spill = in_spill
            goal = (r_here - rho) * e_r  # the goal on dP, relative to the robot
            if traversed_out:
                mem.mode = Mode.TRACK_SPILL
            elif abs(r_here - rho) <= p.goal_tolerance:
                mem.mode = Mode.TRACK_PACKING if spill_seen else Mode.TO_PIVOT
            else:
                u = attractive_velocity(np.zeros(2), goal, p.xi1) + k.repulsion_travel[r]
                return saturate(u, p.v_travel)

        if mem.mode == Mode.TO_PIVOT and not (in_spill or bool(k.boundary_seen[r])):
            mem.gathered = mem.gathered or rho <= self.epsilon - 0.5 * p.epsilon_margin
            return self._to_pivot(k, r, rho, e_r, e_t)
        mem.gathered = False
        came_from = mem.mode

        if not spill_seen:
            return self._leave_coverage(k, r, rho, e_r, e_t)

        # Coverage operation, riding the spill edge measured just ahead of the strip.
        speed = min(float(k.speed_bound[r]), p.xi3 * rho, float(k.spacing_speed[r]))
        edge_radius = float(k.edge[r])
        if math.isnan(edge_radius):
            # Spill in sight but not on the band ahead. Spill further ahead: hold its radius and
            # move on until the band reaches it. Spill only behind: head for the pivot, where the
            # rest of the spill lies (moving clockwise would go against the team's flow).
            if not k.nearest_ahead[r]:
                return self._leave_coverage(k, r, rho, e_r, e_t)
            edge_radius = float(k.nearest_radius[r])
        tolerance = p.packing_hysteresis if mem.mode == Mode.TRACK_PACKING else p.packing_tolerance
        on_packing = edge_radius >= r_here - tolerance
        mem.mode = Mode.TRACK_PACKING if on_packing else Mode.TRACK_SPILL
        if came_from == Mode.TO_PIVOT and not p.state_2_3_transitions:
            mem.mode = Mode.TRACK_SPILL  # Fig. 3: from State 2 only to State 4 (then 4 -> 3)
        if on_packing:
            target_r = r_here + p.boundary_offset
            tangent = e_t
            if self.shape != "circle":
                # eq. 13 direction, bent along a polygon's edge by the slope of r_P(theta)
                phi, h = float(k.phi[r]), 1e-3
                slope = (self.packing_radius(phi + h) - self.packing_radius(phi - h)) / (2 * h)
                tangent = slope * e_r + rho * e_t
                tangent = tangent / math.hypot(tangent[0], tangent[1])
        else:
            target_r = edge_radius + p.boundary_offset
            tangent = e_t
        # Inward, the radial term turns the robot at most max_turn off the boundary tangent, so
        # it keeps moving on (and its strip keeps sweeping ahead) while it changes lanes.
        # Outward steps (the spill reaches further out ahead) are taken steeply: a shallow
        # ramp would leave a sliver between the robot and the outer edge on its right.
        inward = speed * math.sin(p.max_turn)
        outward = speed * math.sin(p.max_turn_out)
        u_radial = min(max(p.k_radial * (target_r - rho), -inward), outward)
        u_tangent = math.sqrt(max(speed**2 - u_radial**2, 0.0))
        u = u_tangent * tangent + u_radial * e_r + k.repulsion_clean[r]
        return saturate(u, p.v_travel)

    def _leave_coverage(
        self, k: Percepts, r: int, rho: float, e_r: np.ndarray, e_t: np.ndarray
    ) -> np.ndarray:
        """Coverage is over for this robot: State 2. Without ``state_2_3_transitions`` (Fig. 3
        has no 3 -> 2) a robot in State 3 first passes through State 4 (one step, holding
        still), from which it enters State 2 at its next step."""
        mem = self.memory
        if mem.mode == Mode.TRACK_PACKING and not self.params.state_2_3_transitions:
            mem.mode = Mode.TRACK_SPILL
            return saturate(k.repulsion_clean[r].copy(), self.params.v_travel)
        mem.mode = Mode.TO_PIVOT
        return self._to_pivot(k, r, rho, e_r, e_t)

    def _to_pivot(
        self, k: Percepts, r: int, rho: float, e_r: np.ndarray, e_t: np.ndarray
    ) -> np.ndarray:
        """State 2, eq. 12. Near the gathering ring a counter-clockwise slide is added so that
        a robot arriving behind gathered ones moves round them into a free gap instead of
        stalling head-on. Farther out, a robot whose distance sensors see an unknown obstacle
        on its way to the pivot (a hit within 45 degrees of the pivot's bearing, nearer than
        the pivot and within sight) moves counter-clockwise about the pivot instead, at the
        same speed (``obstacle_slide``): behind a wall, eq. 12's pull, the wall's repulsion
        (eq. 7) and the certificate cancel; moving round the pivot takes it along the wall and
        past its end, after which eq. 12 applies again."""
        p = self.params
        u = attractive_velocity(rho * e_r, np.zeros(2), p.xi3)
        if self.memory.gathered:
            # Inside the ring: keep closing in gently so late arrivals find room.
            u = u * (p.v_clean / max(math.hypot(u[0], u[1]), 1e-9))
        elif rho <= self.epsilon + p.d0:
            u = u + p.gather_slide * math.hypot(u[0], u[1]) * e_t
        elif p.obstacle_slide and k.blocked[r]:
            u = math.hypot(u[0], u[1]) * e_t
        return saturate(u + k.repulsion_travel[r], p.v_travel)


def step_team(controllers: list[PlanetController], batch: ObservationBatch) -> list[np.ndarray]:
    """Step every controller on its own row of ``batch``; returns body-frame velocities.

    The perception arithmetic runs once for the stacked rows (each row only sees its own
    observation); the mode logic then runs per controller. All controllers must share
    parameters and packing.
    """
    out: list[np.ndarray] = [np.zeros(2) for _ in controllers]
    if not controllers:
        return out
    lead = controllers[0]
    for r, ctrl in enumerate(controllers):
        if ctrl.mode != Mode.STOPPED and not batch.vision_ok[r]:
            ctrl.stop()
    live = [r for r, ctrl in enumerate(controllers) if ctrl.mode != Mode.STOPPED]
    if not live:
        return out
    fix = np.ones(len(batch), bool) if batch.pivot_fix is None else batch.pivot_fix
    if not fix.all():
        # rows without a fix: a far placeholder keeps the shared arithmetic finite (unused)
        pivot = np.where(fix[:, None], batch.pivot, np.array([1e3, 0.0]))
        batch = dataclasses.replace(batch, pivot=pivot)
    k = perceive(batch, lead.params, lead.shape, lead.radius, lead.speck_area)
    bearing = batch.compass + np.arctan2(batch.pivot[:, 1], batch.pivot[:, 0])
    for r in live:
        ctrl = controllers[r]
        if fix[r]:
            ctrl.memory.pivot_bearing = float(bearing[r])
            out[r] = ctrl.decide(k, r)
        else:
            out[r] = ctrl.without_fix(float(batch.compass[r]), k.repulsion_travel[r])
    return out


class PivotController:
    """The pivot holds its station (or drives to a new one when herding).

    The pivot is placed by its operator, so unlike the planets it is given its own global pose.
    """

    def __init__(self, gain: float = 1.0, speed_limit: float = 0.1, tolerance: float = 0.002):
        self.gain = gain
        self.speed_limit = speed_limit
        self.tolerance = tolerance

    def step(
        self, position: np.ndarray, station: np.ndarray, speed: float | None = None
    ) -> np.ndarray:
        """Global single-integrator velocity toward ``station`` (at most ``speed``)."""
        err = np.asarray(station, float) - np.asarray(position, float)
        if math.hypot(err[0], err[1]) <= self.tolerance:
            return np.zeros(2)
        return saturate(self.gain * err, self.speed_limit if speed is None else speed)
