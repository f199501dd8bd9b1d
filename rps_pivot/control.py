"""The pivot-based coverage controller: Algorithm 1 and the potential-field laws of eqs. 6-17.

A :class:`PlanetController` maps one robot's :class:`~rps_pivot.sensing.Observation` (local and
relative, body frame) to a single-integrator velocity in its body frame. Its hybrid mode is
explicit (:class:`Mode`) and changes only inside :meth:`PlanetController.step`.

Readings of the paper this module makes (``shared/paper/reading-notes.md``):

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

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .config import ControllerParams
from .geometry import radial_function
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, Observation, sensor_hit_points


class Mode(IntEnum):
    """Hybrid state of a planet robot (Fig. 3); ``STOPPED`` is the failure mode of Algorithm 1."""

    STOPPED = 0
    DEPLOY = 1
    TO_PIVOT = 2
    TRACK_PACKING = 3
    TRACK_SPILL = 4


CLEANING_MODES = (Mode.TRACK_PACKING, Mode.TRACK_SPILL)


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


def _rot90(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


# ---------------------------------------------------------------------------------------------
# Perception helpers (body frame)


@dataclass(frozen=True)
class EdgeEstimate:
    """Where the spill edge is ahead of the robot, as a radius about the pivot.

    ``radius`` is ``None`` when no spill is seen on the radial band ahead.
    """

    radius: float | None
    robot_in_spill: bool


def edge_ahead(
    radii: np.ndarray,
    in_spill: np.ndarray,
    rho: float,
    bin_width: float,
    reach: float,
) -> EdgeEstimate:
    """Edge of the spill run on the radial band ahead of a robot at radius ``rho``.

    ``radii`` are the band samples' distances to the pivot and ``in_spill`` their
    spill-in-packing flags. The robot is "in" the spill when the band is spill at its own
    radius; the edge is then the top of that run. Otherwise it is the top of the nearest run
    below it, or failing that the top of the nearest run above.
    """
    r = radii
    if r.size == 0:
        return EdgeEstimate(None, False)
    lo = rho - reach
    nbins = math.ceil(2 * reach / bin_width) + 1
    idx = np.clip(((r - lo) / bin_width).astype(np.int64), 0, nbins - 1)
    total = np.bincount(idx, minlength=nbins).astype(float)
    spilled = np.bincount(idx, weights=in_spill.astype(float), minlength=nbins)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = spilled / total
    valid = total > 0
    centres = lo + (np.arange(nbins) + 0.5) * bin_width
    is_s = valid & (frac >= 0.5)
    k0 = min(max(int((rho - lo) // bin_width), 0), nbins - 1)

    def top_of_run(k: int) -> float:
        # walk up from spill bin k to the first non-spill (or unseen) bin; interpolate the edge
        while k + 1 < nbins and is_s[k + 1]:
            k += 1
        if k + 1 >= nbins or not valid[k + 1]:
            return float(centres[k] + 0.5 * bin_width)
        f0, f1 = frac[k], frac[k + 1]
        return float(centres[k] + bin_width * (f0 - 0.5) / max(f0 - f1, 1e-9))

    if is_s[k0]:
        return EdgeEstimate(top_of_run(k0), True)
    below = np.flatnonzero(is_s[:k0])
    if below.size:
        return EdgeEstimate(top_of_run(int(below[-1])), False)
    above = np.flatnonzero(is_s[k0 + 1 :])
    if above.size:
        return EdgeEstimate(top_of_run(k0 + 1 + int(above[0])), False)
    return EdgeEstimate(None, False)


# ---------------------------------------------------------------------------------------------
# The controller


@dataclass
class PlanetMemory:
    """The explicit hybrid state of one planet controller."""

    mode: Mode = Mode.DEPLOY
    was_in_spill: bool = False
    gathered: bool = False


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

    def stop(self) -> None:
        """Enter the failure mode: stop and act as an obstacle (Algorithm 1's last branch)."""
        self.memory.mode = Mode.STOPPED

    def packing_radius(self, angle: np.ndarray | float) -> np.ndarray | float:
        """r_P at packing-frame angle(s)."""
        return radial_function(self.shape, self.radius, 0.0, angle)

    def step(self, obs: Observation) -> np.ndarray:
        """One control step: update the mode from ``obs`` and return the body-frame velocity."""
        mem = self.memory
        if mem.mode == Mode.STOPPED:
            return np.zeros(2)
        if not obs.vision_ok:
            self.stop()
            return np.zeros(2)
        p = self.params
        pivot = np.asarray(obs.pivot, float)
        rho = math.hypot(pivot[0], pivot[1])
        e_r = -pivot / max(rho, 1e-9)
        e_t = _rot90(e_r)
        phi = obs.compass + math.atan2(e_r[1], e_r[0])
        circle = self.shape == "circle"
        r_here = self.radius if circle else float(self.packing_radius(phi))

        # Vision samples relative to the pivot: packing membership and spill in the packing.
        rel = obs.vision_xy - pivot
        r2 = np.einsum("ij,ij->i", rel, rel)
        if circle:
            in_packing = r2 <= self.radius**2
        else:
            ang = obs.compass + np.arctan2(rel[:, 1], rel[:, 0])
            in_packing = r2 <= self.packing_radius(ang) ** 2
        spill_in_p = obs.vision_spill & in_packing
        # Specks smaller than min_spill_area are ignored: chasing them costs more than they hold.
        sample_area = p.vision_resolution**2
        spill_seen = np.count_nonzero(spill_in_p) * sample_area >= p.min_spill_area
        in_spill = obs.spill_here and rho <= r_here

        hits = self._obstacle_points(obs)

        if mem.mode == Mode.DEPLOY:
            traversed_out = mem.was_in_spill and not in_spill and rho < r_here
            mem.was_in_spill = in_spill
            goal = pivot + r_here * e_r  # goal relative to the robot
            if traversed_out:
                mem.mode = Mode.TRACK_SPILL
            elif math.hypot(goal[0], goal[1]) <= p.goal_tolerance:
                mem.mode = Mode.TRACK_PACKING if spill_seen else Mode.TO_PIVOT
            else:
                u = attractive_velocity(np.zeros(2), goal, p.xi1)
                u = u + self._repulsion(obs, pivot, hits)
                return saturate(u, p.v_travel)

        if mem.mode == Mode.TO_PIVOT and not (
            in_spill or (spill_seen and bool((in_packing & ~obs.vision_spill).any()))
        ):
            mem.gathered = mem.gathered or rho <= self.epsilon - 0.5 * p.epsilon_margin
            return self._to_pivot(obs, pivot, rho, e_t, hits)
        mem.gathered = False

        if not spill_seen:
            mem.mode = Mode.TO_PIVOT
            return self._to_pivot(obs, pivot, rho, e_t, hits)

        # Coverage operation: measure the spill edge on the band just ahead of the robot.
        along = obs.vision_xy @ e_t
        band = np.flatnonzero((along >= p.edge_band[0]) & (along <= p.edge_band[1]))
        band_radii = np.sqrt(r2[band])
        band_spill = spill_in_p[band]
        edge = edge_ahead(band_radii, band_spill, rho, p.edge_bin, p.r_vision)
        speed = min(
            self._speed_bound(band_radii, band_spill, rho),
            p.xi3 * rho,
            self._spacing_speed(obs, pivot, rho),
        )
        if edge.radius is None:
            # Spill in sight but not on the band ahead. Spill further ahead: hold its radius and
            # move on until the band reaches it. Spill only behind: head for the pivot, where the
            # rest of the spill lies (moving clockwise would go against the team's flow).
            pts = np.flatnonzero(spill_in_p)
            xy = obs.vision_xy[pts]
            nearest = pts[np.argmin(np.einsum("ij,ij->i", xy, xy))]
            if along[nearest] <= 0:
                mem.mode = Mode.TO_PIVOT
                return self._to_pivot(obs, pivot, rho, e_t, hits)
            edge_radius = math.sqrt(r2[nearest])
        else:
            edge_radius = edge.radius
        if mem.mode == Mode.TRACK_PACKING:
            on_packing = edge_radius >= r_here - p.packing_hysteresis
        else:
            on_packing = edge_radius >= r_here - p.packing_tolerance
        mem.mode = Mode.TRACK_PACKING if on_packing else Mode.TRACK_SPILL
        if on_packing:
            target_r = r_here + p.boundary_offset
            # eq. 13 direction, bent along a polygon's edge by the slope of r_P(theta)
            h = 1e-3
            slope = (float(self.packing_radius(phi + h)) - float(self.packing_radius(phi - h))) / (
                2 * h
            )
            tangent = slope * e_r + rho * e_t
            tangent = tangent / math.hypot(tangent[0], tangent[1])
        else:
            target_r = edge_radius + p.boundary_offset
            tangent = e_t
        # The radial term may turn the robot at most max_turn off the boundary tangent, so it
        # keeps moving on (and its strip keeps sweeping ahead) while it changes lanes.
        limit = speed * math.sin(p.max_turn)
        u_radial = min(max(p.k_radial * (target_r - rho), -limit), limit)
        u_tangent = math.sqrt(max(speed**2 - u_radial**2, 0.0))
        u = u_tangent * tangent + u_radial * e_r
        return saturate(u + self._repulsion(obs, pivot, hits, cleaning=True), p.v_travel)

    # -- internals ---------------------------------------------------------------------------

    def _to_pivot(
        self, obs: Observation, pivot: np.ndarray, rho: float, e_t: np.ndarray, hits: np.ndarray
    ) -> np.ndarray:
        """State 2, eq. 12. Near the gathering ring a counter-clockwise slide is added so that
        a robot arriving behind gathered ones moves round them into a free gap instead of
        stalling head-on."""
        p = self.params
        u = attractive_velocity(np.zeros(2), pivot, p.xi3)
        if self.memory.gathered:
            # Inside the ring: keep closing in gently so late arrivals find room.
            u = u * (p.v_clean / max(math.hypot(u[0], u[1]), 1e-9))
        elif rho <= self.epsilon + p.d0:
            u = u + p.gather_slide * math.hypot(u[0], u[1]) * e_t
        return saturate(u + self._repulsion(obs, pivot, hits), p.v_travel)

    def _obstacle_points(self, obs: Observation) -> np.ndarray:
        """Distance-sensor hits not explained by a robot in sight (unknown obstacles)."""
        if obs.distances is None:
            return np.zeros((0, 2))
        hits = sensor_hit_points(np.asarray(obs.distances, float))
        if hits.size and obs.neighbours.size:
            gap = hits[:, None, :] - obs.neighbours[None, :, :]
            near_robot = (np.einsum("ijk,ijk->ij", gap, gap) <= 0.09**2).any(axis=1)
            hits = hits[~near_robot]
        return hits

    def _repulsion(
        self, obs: Observation, pivot: np.ndarray, hits: np.ndarray, cleaning: bool = False
    ) -> np.ndarray:
        """Eq. 9's repulsive sum (eq. 7 terms within d0).

        Robots in States 1/2 yield to the pivot and to robots in States 3/4 and, with
        ``repel_equal_priority``, also to each other (eq. 7: "higher or equal priority").
        Cleaning robots (States 3/4, top priority) yield only to obstacles and stopped robots.
        """
        p = self.params
        sig = obs.neighbour_signals
        if cleaning:
            mask = sig == FAILED_SIGNAL
        elif p.repel_equal_priority:
            # eq. 7's text: robots in States 1/2 yield to robots of higher *or equal* priority
            mask = sig != PIVOT_SIGNAL
        else:
            mask = (sig == Mode.TRACK_PACKING) | (sig == Mode.TRACK_SPILL) | (sig == FAILED_SIGNAL)
        sources = [obs.neighbours[mask], hits]
        if not cleaning:
            sources.append(pivot[None, :])
        sources = np.concatenate(sources)
        if sources.shape[0] == 0:
            return np.zeros(2)
        return repulsive_velocity(np.zeros(2), sources, p.xi2, p.d0)

    def _speed_bound(self, band_radii: np.ndarray, band_spill: np.ndarray, rho: float) -> float:
        """Speed bound while in a cleaning state.

        ``V/d`` when the strip about to be swept (the band ahead, between the robot and d to its
        left) is all spill. With ``capacity_speed`` the bound is the processing capacity
        ``V / w`` for the width ``w`` of spill under that strip, up to ``v_travel``: a robot
        crossing clean ground is not cleaning and may travel as fast as it can.
        """
        p = self.params
        if not p.capacity_speed:
            return p.v_clean
        strip = (band_radii <= rho) & (band_radii >= rho - p.d)
        n = np.count_nonzero(strip)
        if n == 0:
            return p.v_clean
        width = p.d * np.count_nonzero(strip & band_spill) / n
        capacity = p.v_clean * p.d
        return min(max(capacity / max(width, 1e-9), p.v_clean), p.v_travel)

    def _spacing_speed(self, obs: Observation, pivot: np.ndarray, rho: float) -> float:
        """Eqs. 14-17: ``xi_4 (l* - gap)`` with l* the arc length to the leader (eq. 15 cap)."""
        p = self.params
        sig = obs.neighbour_signals
        # Leaders are cleaning robots; a stopped robot is an obstacle to go round, not a leader.
        lead = (sig == Mode.TRACK_PACKING) | (sig == Mode.TRACK_SPILL)
        if not lead.any():
            l_star = p.r_vision
        else:
            w_self = -pivot
            w = obs.neighbours[lead] - pivot[None, :]
            cross = w_self[0] * w[:, 1] - w_self[1] * w[:, 0]
            dot = w @ w_self
            dphi = np.arctan2(cross, dot)
            radial_gap = np.abs(np.hypot(w[:, 0], w[:, 1]) - rho)
            ahead = (dphi > 0) & (dphi < math.pi / 2) & (radial_gap < p.lane_width)
            arcs = rho * dphi[ahead]
            l_star = min(float(arcs.min()), p.r_vision) if arcs.size else p.r_vision
        return p.xi4 * max(l_star - p.spacing_gap, 0.0)


class PivotController:
    """The pivot holds its station (or drives to a new one when herding).

    The pivot is placed by its operator, so unlike the planets it is given its own global pose.
    """

    def __init__(self, gain: float = 1.0, speed_limit: float = 0.1, tolerance: float = 0.01):
        self.gain = gain
        self.speed_limit = speed_limit
        self.tolerance = tolerance

    def step(self, position: np.ndarray, station: np.ndarray) -> np.ndarray:
        """Global single-integrator velocity toward ``station``."""
        err = np.asarray(station, float) - np.asarray(position, float)
        if float(np.hypot(*err)) <= self.tolerance:
            return np.zeros(2)
        return saturate(self.gain * err, self.speed_limit)
