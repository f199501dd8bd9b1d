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

import numpy as np

from .geometry import Packing, radial_function
from .messages import COVER, HERD, SEEK, Command, Report
from .modes import Mode
from .params import ControllerParams
from .perception import PerceptionKernel, Percepts, perceive
from .search import gathering_slots, robot_in_the_way, worth_resuming
from .sensing import DistanceSensors, Observation, ObservationBatch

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
    return np.array(_saturated(u[0], u[1], limit))


def _saturated(ux: float, uy: float, limit: float) -> tuple[float, float]:
    """:func:`saturate` on the components of ``u``."""
    norm = math.hypot(ux, uy)
    if norm > limit:
        f = limit / norm
        return ux * f, uy * f
    return ux, uy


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
    #: the pivot's range at that time, metres (NaN: never heard)
    pivot_range: float = math.nan
    #: the pivot's round (its radio command) this robot is acting on
    command_round: int = 0
    #: it sees enough spill to leave State 2 for (``ControllerParams.resume_factor``)
    worth_resuming: bool = False
    #: consecutive cleaning steps in which it processed (almost) nothing
    idle: int = 0
    #: consecutive steps in State 2 with spill worth resuming for in sight
    seen_steps: int = 0
    #: a robot in sight lies right ahead on its way to the pivot (this step)
    way_blocked: bool = False
    #: body-frame position of its gathering slot (this step; None: none)
    slot: tuple[float, float] | None = None
    #: the gathering slot the pivot gave it (None: none yet)
    slot_index: int | None = None
    #: where the spill worth resuming for in its sight lies, relative to the pivot in the
    #: compass frame (this step; None: none in sight)
    spill_point: tuple[float, float] | None = None
    #: where the part of it that it leaves behind lies (this step; None: none)
    behind_point: tuple[float, float] | None = None
    #: where the pivot sent it to look for spill reported there (``SEEK``), relative to the
    #: pivot in the compass frame; None: not sent
    goal: tuple[float, float] | None = None
    #: released by the pivot (``MOP_UP``) to clean the spill it sees although gathered
    released: bool = False
    #: it has ended its search until the pivot's next command (``give_up_steps``, ``short_bouts``)
    search_over: bool = False
    #: steps in coverage since it last resumed from State 2 (0: not in a resumed bout)
    bout: int = 0
    #: bouts of coverage that ended within ``short_bout_steps`` since the pivot's last command
    short_bouts: int = 0


class PlanetController:
    """Algorithm 1 for one planet robot.

    Parameters
    ----------
    params : controller parameters.
    shape : packing shape (known to every robot, as is the packing's compass orientation).
    radius : packing circumradius r_P.
    n_planets : team size, which sizes the gathering threshold epsilon.
    sensors : where its distance sensors sit (the robot's own geometry), for :meth:`step` on a
        single observation with distance readings; a stacked batch brings its own.
    """

    def __init__(
        self,
        params: ControllerParams,
        shape: str,
        radius: float,
        n_planets: int,
        sensors: DistanceSensors | None = None,
        address: int = 1,
    ) -> None:
        self.params = params
        #: its radio address (its robot index; the pivot is robot 0)
        self.address = address
        self.sensors = sensors
        self.shape = shape
        self.radius = float(radius)
        self.epsilon = params.gather_radius(n_planets)
        #: the ring of gathering slots (``ControllerParams.gather_slots``)
        self.slot_ring, self.slots = params.gathering_slots(n_planets)
        self.speck_area = params.speck_area(Packing(shape, radius).area)
        self.memory = PlanetMemory()
        #: a compiled body of perception's passes (e.g. ``rps_pivot.accel.kernel("perception")``)
        #: with the results of the numpy passes (``perception._passes``); None: numpy.
        #: :func:`step_team` uses the first controller's
        self.kernel: PerceptionKernel | None = None

    # -- public API ------------------------------------------------------------------------

    @property
    def mode(self) -> Mode:
        return self.memory.mode

    @property
    def gathered(self) -> bool:
        return self.memory.gathered

    def reset(self) -> None:
        """Start a new round (next packing): back to deployment."""
        self.memory = PlanetMemory(command_round=self.memory.command_round)

    def herd(self) -> None:
        """Follow the pivot to the next packing (unless stopped)."""
        if self.memory.mode != Mode.STOPPED:
            self.memory = PlanetMemory(
                mode=Mode.HERD,
                gathered=True,
                pivot_bearing=self.memory.pivot_bearing,
                command_round=self.memory.command_round,
            )

    def hear(self, command: Command) -> bool:
        """The pivot's command, heard on its radio beacon; ``True`` if it is new and acted on.

        A new round of coverage sends a live robot back to deployment; ``HERD`` makes it follow
        the pivot to the next packing; ``MOP_UP`` lets a gathered robot leave the pivot again for
        spill worth resuming for in its sight. A failed robot only takes note of the round.
        """
        mem = self.memory
        if command.round <= mem.command_round:
            return False
        if mem.mode != Mode.STOPPED:
            if command.phase == HERD:
                self.herd()
            elif command.phase == COVER:
                self.reset()
            elif command.phase == SEEK:
                if self.address in command.to and command.target is not None:
                    # sent to where spill was reported: State 1 with that goal
                    mem.goal, mem.mode = command.target, Mode.DEPLOY
                    mem.gathered = mem.released = mem.search_over = mem.was_in_spill = False
                    mem.short_bouts = 0
            else:  # MOP_UP: a gathered robot may leave for spill in sight
                mem.released = True
                mem.search_over, mem.short_bouts = False, 0
        self.memory.command_round = command.round
        return True

    def hear_slot(self, slot: int | None) -> bool:
        """The gathering slot the pivot's beacon gives it; ``True`` if new."""
        if slot == self.memory.slot_index:
            return False
        self.memory.slot_index = slot
        return slot is not None

    def report(self, sender: int) -> Report:
        """What this robot tells the pivot over the radio (its own state, as it knows it)."""
        mem = self.memory
        at_pivot = mem.gathered and mem.mode in (Mode.TO_PIVOT, Mode.HERD)
        # spill it would leave State 2 for (worth it, ahead of it, seen for resume_steps)
        in_sight = mem.seen_steps >= self.params.resume_steps
        bearing = math.nan if mem.pivot_bearing is None else mem.pivot_bearing + math.pi
        return Report(
            sender,
            int(mem.mode),
            bool(at_pivot),
            bool(in_sight),
            mem.command_round,
            bearing,
            mem.pivot_range,
            # spill it leaves behind: any it sees on its way to the pivot, or, while cleaning,
            # spill behind it and farther out (``worth_resuming``)
            mem.spill_point if mem.mode == Mode.TO_PIVOT else mem.behind_point,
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
        return step_team([self], ObservationBatch.stack([obs], self.sensors))[0]

    def decide(
        self, k: PerceptRows, r: int, worth_resuming: bool = True, intake: float = math.nan
    ) -> tuple[float, float]:
        """Mode update and velocity of Algorithm 1 from this robot's percepts (row ``r``).

        ``worth_resuming``: enough spill in sight to leave State 2 for; ``intake``: what its
        own cleaning system processed in the last step, as a share of its capacity (NaN: not
        known, e.g. while the system has failed).

        The velocity's components are computed one by one in plain floats, with the same
        operations in the same order as the vector expressions in the comments.
        """
        mem = self.memory
        p = self.params
        rho = k.rho[r]
        e_r = k.e_r[r]
        r_here = k.r_here[r]
        in_spill = k.in_spill[r]
        spill_seen = k.spill_seen[r]
        mem.sees_spill = spill_seen

        if mem.mode == Mode.HERD:
            # Follow the pivot, whatever spill is in sight: close in while outside the gathering
            # ring, inside it only make way (the pivot repels within d0, eq. 7).
            mem.gathered = rho <= self.epsilon - 0.5 * p.epsilon_margin
            if mem.gathered:
                return _saturated(*k.repulsion_travel[r], p.v_travel)
            return self._to_pivot(k, r, rho)

        if mem.mode == Mode.DEPLOY and mem.goal is not None:
            return self._seek(k, r, rho, in_spill)
        if mem.mode == Mode.DEPLOY:
            traversed_out = mem.was_in_spill and not in_spill and rho < r_here
            mem.was_in_spill = in_spill
            if traversed_out:
                mem.mode = Mode.TRACK_SPILL
            elif abs(r_here - rho) <= p.goal_tolerance:
                mem.mode = Mode.TRACK_PACKING if spill_seen else Mode.TO_PIVOT
            else:
                # u = xi1 (goal - 0) + repulsion, goal = (r_P - rho) e_r on dP (eq. 6)
                gain, rep = r_here - rho, k.repulsion_travel[r]
                return _saturated(
                    p.xi1 * (gain * e_r[0] - 0.0) + rep[0],
                    p.xi1 * (gain * e_r[1] - 0.0) + rep[1],
                    p.v_travel,
                )

        mem.worth_resuming = worth_resuming and not mem.search_over
        # ... and only for spill it can follow counter-clockwise (on the band ahead, or ahead of
        # it): spill only behind would send it straight back to State 2
        ahead = not math.isnan(k.edge[r]) or k.nearest_ahead[r]
        seen_here = (in_spill or k.boundary_seen[r]) and worth_resuming and ahead
        # ... seen in resume_steps consecutive steps (what flickers with the heading does not);
        # a robot whose search is over still counts it (and reports it), but does not resume
        mem.seen_steps = mem.seen_steps + 1 if seen_here else 0
        seen_here = mem.seen_steps >= p.resume_steps and not mem.search_over
        # a gathered robot holds (gather_hold) unless the pivot has released it (MOP_UP)
        held = mem.gathered and p.gather_hold and not mem.released
        if mem.mode == Mode.TO_PIVOT and (held or not seen_here):
            # State 2 ends only at spill worth resuming for (resume_factor x specks in sight):
            # less than that is what the robot left behind as not worth cleaning
            # gathered once within epsilon - margin/2, and while within epsilon
            reach = (
                self.epsilon if mem.gathered else self.epsilon - p.gather_depth * p.epsilon_margin
            )
            if mem.way_blocked:
                reach = self.epsilon - 0.1 * p.epsilon_margin  # stopped by one gathered before it
            mem.gathered = rho <= reach
            return self._to_pivot(k, r, rho)
        mem.gathered = mem.released = False
        came_from = mem.mode
        if came_from == Mode.TO_PIVOT:
            mem.bout = 0  # a bout of coverage starts (resumed from State 2)
        mem.bout += 1
        if came_from in (Mode.TRACK_PACKING, Mode.TRACK_SPILL) and not math.isnan(intake):
            # the search ends when its cleaning has processed nothing for give_up_steps
            mem.idle = mem.idle + 1 if intake < p.idle_intake else 0
            if p.give_up_steps and mem.idle >= p.give_up_steps:
                mem.search_over, mem.idle = True, 0

        if not spill_seen or mem.search_over:
            return self._leave_coverage(k, r, rho)

        # Coverage operation, riding the spill edge measured just ahead of the strip.
        speed = min(k.speed_bound[r], p.xi3 * rho, k.spacing_speed[r])
        edge_radius = k.edge[r]
        if math.isnan(edge_radius):
            # Spill in sight but not on the band ahead. Spill further ahead: hold its radius and
            # move on until the band reaches it. Spill only behind: head for the pivot, where the
            # rest of the spill lies (moving clockwise would go against the team's flow).
            if not k.nearest_ahead[r]:
                return self._leave_coverage(k, r, rho)
            edge_radius = k.nearest_radius[r]
        tolerance = p.packing_hysteresis if mem.mode == Mode.TRACK_PACKING else p.packing_tolerance
        on_packing = edge_radius >= r_here - tolerance
        mem.mode = Mode.TRACK_PACKING if on_packing else Mode.TRACK_SPILL
        if came_from == Mode.TO_PIVOT and not p.state_2_3_transitions:
            mem.mode = Mode.TRACK_SPILL  # Fig. 3: from State 2 only to State 4 (then 4 -> 3)
        tx, ty = k.e_t[r]
        if on_packing:
            target_r = r_here + p.boundary_offset
            if self.shape != "circle":
                # eq. 13 direction, bent along a polygon's edge by the slope of r_P(theta)
                phi, h = k.phi[r], 1e-3
                slope = (self.packing_radius(phi + h) - self.packing_radius(phi - h)) / (2 * h)
                tx, ty = slope * e_r[0] + rho * tx, slope * e_r[1] + rho * ty
                norm = math.hypot(tx, ty)
                tx, ty = tx / norm, ty / norm
        else:
            # an edge nearer the pivot than d0 is held at d0 (min_track_radius): the strip
            # reaches d further in, and steering at it would drive the robot into the pivot
            target_r = max(edge_radius + p.boundary_offset, p.min_track_radius)
        # Inward, the radial term turns the robot at most max_turn off the boundary tangent, so
        # it keeps moving on (and its strip keeps sweeping ahead) while it changes lanes.
        # Outward steps (the spill reaches further out ahead) are taken steeply: a shallow
        # ramp would leave a sliver between the robot and the outer edge on its right.
        inward = speed * math.sin(p.max_turn)
        outward = speed * math.sin(p.max_turn_out)
        u_radial = min(max(p.k_radial * (target_r - rho), -inward), outward)
        u_tangent = math.sqrt(max(speed**2 - u_radial**2, 0.0))
        # u = u_tangent tangent + u_radial e_r + repulsion
        rep = k.repulsion_clean[r]
        return _saturated(
            u_tangent * tx + u_radial * e_r[0] + rep[0],
            u_tangent * ty + u_radial * e_r[1] + rep[1],
            p.v_travel,
        )

    def _seek(self, k: PerceptRows, r: int, rho: float, in_spill: bool) -> tuple[float, float]:
        """State 1 toward the goal the pivot sent it to (``SEEK``): eq. 6 with that goal, until
        it is in spill or sees spill worth resuming for near the goal (then State 4), or reaches
        the goal seeing none (then State 2)."""
        mem, p = self.memory, self.params
        e_r, phi = k.e_r[r], k.phi[r]
        # goal - own position in the compass frame, turned into the body frame (by -compass)
        dx, dy = mem.goal[0] - rho * math.cos(phi), mem.goal[1] - rho * math.sin(phi)
        turn = math.atan2(e_r[1], e_r[0]) - phi
        c, s = math.cos(turn), math.sin(turn)
        bx, by = c * dx - s * dy, s * dx + c * dy
        dist = math.hypot(bx, by)
        if in_spill or dist <= 0.5 * p.r_vision:
            # there (or the goal well in sight): clean what it sees, or go back
            mem.goal = None
            found = in_spill or mem.spill_point is not None
            mem.mode = Mode.TRACK_SPILL if found else Mode.TO_PIVOT
            return _saturated(*k.repulsion_travel[r], p.v_travel)
        rep = k.repulsion_travel[r]
        return _saturated(p.xi1 * bx + rep[0], p.xi1 * by + rep[1], p.v_travel)

    def _leave_coverage(self, k: PerceptRows, r: int, rho: float) -> tuple[float, float]:
        """Coverage is over for this robot: State 2. Without ``state_2_3_transitions`` (Fig. 3
        has no 3 -> 2) a robot in State 3 first passes through State 4 (one step, holding
        still), from which it enters State 2 at its next step."""
        mem, p = self.memory, self.params
        if mem.mode == Mode.TRACK_PACKING and not p.state_2_3_transitions:
            mem.mode = Mode.TRACK_SPILL
            return _saturated(*k.repulsion_clean[r], p.v_travel)
        if p.short_bouts and 0 < mem.bout < p.short_bout_steps:
            # back to State 2 soon after it resumed: after short_bouts of these its search is
            # over until the pivot's next command (no flipping between States 2 and 4)
            mem.short_bouts += 1
            if mem.short_bouts >= p.short_bouts:
                mem.search_over, mem.short_bouts = True, 0
        mem.bout = 0
        mem.mode = Mode.TO_PIVOT
        return self._to_pivot(k, r, rho)

    def _to_pivot(self, k: PerceptRows, r: int, rho: float) -> tuple[float, float]:
        """State 2, eq. 12. Near the gathering ring a counter-clockwise slide is added so that
        a robot arriving behind gathered ones moves round them into a free gap instead of
        stalling head-on. Farther out, a robot whose distance sensors see an unknown obstacle
        on its way to the pivot (a hit within 45 degrees of the pivot's bearing, nearer than
        the pivot and within sight) moves counter-clockwise about the pivot instead, at the
        same speed (``obstacle_slide``): behind a wall, eq. 12's pull, the wall's repulsion
        (eq. 7) and the certificate cancel; moving round the pivot takes it along the wall and
        past its end, after which eq. 12 applies again."""
        p = self.params
        e_r, e_t = k.e_r[r], k.e_t[r]
        # u = xi3 (0 - rho e_r)
        ux, uy = p.xi3 * (0.0 - rho * e_r[0]), p.xi3 * (0.0 - rho * e_r[1])
        slot = self.memory.slot if self.memory.mode == Mode.TO_PIVOT else None
        if p.obstacle_slide and k.blocked[r] and rho > self.epsilon + p.d0:
            slot = None  # an unknown obstacle on the way: round it first (below)
        orbit = self.slot_ring + 1.2 * p.safety_spacing
        if slot is not None:
            # the slot's angle about the pivot from the robot's: reached from outside the ring
            sx, sy = slot[0] + rho * e_r[0], slot[1] + rho * e_r[1]  # pivot -> slot
            off = math.atan2(e_r[0] * sy - e_r[1] * sx, e_r[0] * sx + e_r[1] * sy)
            if abs(off) > math.pi / self.slots:
                # spiral in to the orbit outside the ring, then round it to the slot's angle
                a = min(max(off, -0.6), 0.6)
                ca, sa = math.cos(a), math.sin(a)
                gx = orbit * (ca * e_r[0] - sa * e_r[1]) - rho * e_r[0]
                gy = orbit * (sa * e_r[0] + ca * e_r[1]) - rho * e_r[1]
                f = p.v_travel / max(math.hypot(gx, gy), 1e-9)
                ux, uy = gx * f, gy * f
            else:
                # eq. 12's attraction with the slot as its source
                ux, uy = p.xi3 * slot[0], p.xi3 * slot[1]
        elif (
            p.gather_slots
            and self.memory.mode == Mode.TO_PIVOT
            and not self.memory.gathered
            and rho <= orbit + 0.5 * p.safety_spacing
            and not (p.obstacle_slide and k.blocked[r])
        ):
            # every slot in sight is taken: round the ring, outside it, to a free one
            v = p.v_travel
            u_radial = min(max(p.k_radial * (orbit - rho), -0.5 * v), 0.5 * v)
            u_t = math.sqrt(v * v - u_radial * u_radial)
            ux = u_t * e_t[0] + u_radial * e_r[0]
            uy = u_t * e_t[1] + u_radial * e_r[1]
        elif self.memory.gathered:
            if rho <= self.epsilon - p.gather_depth * p.epsilon_margin:
                # Gathered: hold the place, only making way (eq. 7).
                ux, uy = 0.0, 0.0
            else:
                # pushed out of the ring: close in gently
                f = p.v_clean / max(math.hypot(ux, uy), 1e-9)
                ux, uy = ux * f, uy * f
        elif p.gather_slide > 0 and self.memory.way_blocked and rho <= self.epsilon + p.d0:
            # (outside epsilon: inside, a robot whose way is blocked is gathered)
            # a robot in sight right ahead on the way in: move round the ring to a free gap
            f = math.hypot(ux, uy)
            ux, uy = f * e_t[0], f * e_t[1]
        elif rho <= self.epsilon + p.d0:
            f = p.gather_slide * math.hypot(ux, uy)
            ux, uy = ux + f * e_t[0], uy + f * e_t[1]
        elif p.obstacle_slide and k.blocked[r]:
            f = math.hypot(ux, uy)
            ux, uy = f * e_t[0], f * e_t[1]
        rep = k.repulsion_travel[r]
        return _saturated(ux + rep[0], uy + rep[1], p.v_travel)


class PerceptRows:
    """:class:`~rps_pivot.model.perception.Percepts` as plain Python lists (row ``r`` of
    every field at index ``r``), for the per-robot mode logic: indexing a list is cheaper
    than indexing an array, and the floats are the same."""

    __slots__ = tuple(f.name for f in dataclasses.fields(Percepts))

    def __init__(self, k: Percepts) -> None:
        for name in self.__slots__:
            setattr(self, name, getattr(k, name).tolist())


def step_team(
    controllers: list[PlanetController],
    batch: ObservationBatch,
    intake: np.ndarray | None = None,
) -> np.ndarray:
    """Step every controller on its own row of ``batch``; returns body-frame velocities (n, 2).

    ``intake`` (n,): what each robot's own cleaning system processed in the last step, as a
    share of its capacity (NaN or ``None``: not known).

    The perception arithmetic runs once for the stacked rows (each row only sees its own
    observation); the mode logic then runs per controller. All controllers must share
    parameters and packing.
    """
    out = np.zeros((len(controllers), 2))
    if not controllers:
        return out
    lead = controllers[0]
    vision_ok = batch.vision_ok.tolist()
    for ctrl, ok in zip(controllers, vision_ok, strict=True):
        if not ok and ctrl.memory.mode != Mode.STOPPED:
            ctrl.stop()
    live = [r for r, ctrl in enumerate(controllers) if ctrl.memory.mode != Mode.STOPPED]
    if not live:
        return out
    fix = np.ones(len(batch), bool) if batch.pivot_fix is None else batch.pivot_fix
    if not fix.all():
        # rows without a fix: a far placeholder keeps the shared arithmetic finite (unused)
        pivot = np.where(fix[:, None], batch.pivot, np.array([1e3, 0.0]))
        batch = dataclasses.replace(batch, pivot=pivot)
    k = perceive(batch, lead.params, lead.shape, lead.radius, lead.speck_area, lead.kernel)
    bearing = (batch.compass + np.arctan2(batch.pivot[:, 1], batch.pivot[:, 0])).tolist()
    rows = PerceptRows(k)
    fixed = fix.tolist()
    p = lead.params
    worth, spill_at, left_at = worth_resuming(
        batch, lead.params, lead.shape, lead.radius, lead.speck_area, k.spill_seen
    )
    spill_at, left_at = spill_at.tolist(), left_at.tolist()
    took = [math.nan] * len(batch) if intake is None else np.asarray(intake, float).tolist()
    in_way = robot_in_the_way(batch, p.safety_spacing).tolist()
    slots = [None] * len(batch)
    if p.gather_slots:
        own = [c.memory.slot_index for c in controllers]
        own_slot = np.array([-1 if j is None else j for j in own])
        at = gathering_slots(batch, lead.slot_ring, lead.slots, p.r_vision, own_slot)
        slots = [None if math.isnan(x) else (x, y) for x, y in at.tolist()]
    for r in live:
        ctrl = controllers[r]
        ctrl.memory.way_blocked = in_way[r]
        ctrl.memory.slot = slots[r]
        ctrl.memory.spill_point = None if math.isnan(spill_at[r][0]) else tuple(spill_at[r])
        ctrl.memory.behind_point = None if math.isnan(left_at[r][0]) else tuple(left_at[r])
        if fixed[r]:
            ctrl.memory.pivot_bearing = bearing[r]
            ctrl.memory.pivot_range = rows.rho[r]
            out[r] = ctrl.decide(rows, r, worth[r], took[r])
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
