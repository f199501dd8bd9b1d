"""Decentralized barrier certificate (``safety = "cbf-local"``): each planet certifies itself.

The Robotarium's certificate (``create_uni_barrier_certificate_with_boundary``) solves one QP over
every robot's global pose. Here each planet solves its own 2-D QP, built from nothing but its own
:class:`~rps_pivot.model.sensing.Observation` (body frame: x forward, y left), its own state and
last command, and the arena walls, which are map knowledge every robot has (given to it relative to
itself by :func:`walls_in_body_frame`: the one world-side input, a stand-in for localisation
against the map).

Per robot, with ``u`` the body-frame velocity of the point ``l`` ahead of the robot (the testbed's
unicycle projection, ``u = (v, l omega)``, ``l = 0.03``) and ``u_hat`` that of the nominal command:

    minimise ||u - u_hat||^2  subject to
    - every neighbour j in sight at ``c_j``, ``e = (l, 0) - c_j``, ``h = |e|^2 - R^2``:
      ``-2 e . u <= s gamma h^p + credit_j``; ``s = 1/2`` for a moving robot (it takes the
      other half, as in decentralized barrier certificates), ``s = 1`` for the pivot and
      stopped robots (their light signal says so), which hold still;
    - the pivot's radio fix when the pivot is not in sight, and distance-sensor hits not on a
      robot in sight: held still, ``s = 1``;
    - every wall ``n . x <= b`` at distance ``dist`` from the robot centre:
      ``n . u <= 0.4 gamma_w (dist - n . (l, 0) - r / 2)^3``, ``r = 0.12 + 2 l``, ``gamma_w =
      150``: the testbed's boundary rows;
    - the testbed's octagonal speed limit (8 half-planes, bound ``0.2 cos(pi / 8)``), here in
      the body frame.

Radius: a neighbour's heading is not sensed, so its centre stands for its projection point,
``R = r = 0.18``; then the collision centres (0.025 m ahead of the poses) stay at least
``R - 0.005 - 0.025 = 0.15 m`` apart, above the testbed's 0.135 m, whatever the headings. The
pivot's certified point is its centre moved ``l`` along its heading, known from its compass
reading sent with its beacon (``Observation.pivot_heading``), as the testbed projects it.
A robot that is not cleaning keeps ``YIELD_MARGIN`` more from a cleaning neighbour (priority
to States 3-4, as the paper's repulsion gives it): a cleaning robot closing in pushes it aside.
An idle robot (nominal speed below ``IDLE_SPEED``) keeps that margin from every moving neighbour.

Noise margin: ``R`` of the neighbours (and of the pivot fix) grows by
``k sqrt(sigma_r^2 + (R sigma_theta)^2)``, ``k = NOISE_MARGIN_K``: the std of a measured
distance at ``R`` under range noise ``sigma_r`` and bearing noise ``sigma_theta``. Two robots
measure each other independently, so their two views of a pair differ by about sqrt(2) times
that; one robot's margin covers its own error, and each step moves a robot by at most
``v_max dt = 6.6 mm``, so a single bad sample costs at most that much.

Class-K function: linear, ``gamma h`` with ``gamma = 10`` (``p = 1``). The testbed's cubic
``gamma h^3`` is almost flat at 0.2-0.3 m; in a centralized QP the neighbours make room, but a
local filter that only controls its own robot then stalls trains and gatherings (measured).

Credit (:class:`LocalCertifier`): a robot remembers the neighbours it saw and the command it
sent, matches each neighbour to where the one seen a step ago would be now, and credits half of
its measured retreat (or charges half of its measured approach) to the row.

The QP has two unknowns, so it is solved exactly by enumeration (:func:`solve_qp_2d`): the
optimum is the nominal point or lies on one or two active constraints, so the feasible candidate
of least cost among the nominal point, its projections onto each constraint line and the
pairwise intersections is the solution. Numpy only (it runs inside a testbed bundle), vectorised
over robots. A robot whose QP is infeasible (even with the credit and the yield margin dropped)
holds every row that asks for a retreat at rate 0 ("do not approach"; then ``u = 0`` is
feasible) and is counted.

Deadlock breaker (:class:`LocalCertifier`): a robot cleaning (States 3-4), or in State 2
outside the gathered radius, whose certified command stays below ``BLOCKED_SHARE`` of its
nominal one for ``BLOCKED_STEPS`` steps sidesteps round the pivot for ``SIDESTEP_STEPS`` steps
(certified like any command), turning round if the sidestep is blocked too; counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .control import CLEANING_MODES, Mode
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBatch, sensor_hit_points

#: k of the noise margin ``k * sigma`` on robot-robot and pivot radii
NOISE_MARGIN_K = 1.0
#: a distance-sensor hit this close to a neighbour's centre is that neighbour (disc radius 0.055)
HIT_ON_NEIGHBOUR = 0.09
#: boundary rows use this share of the barrier gain, as the testbed's certificate
BOUNDARY_SHARE = 0.4
#: a robot that is not cleaning keeps this much further from a cleaning neighbour, m
YIELD_MARGIN = 0.05
#: a robot whose nominal certified-point speed is below this is idle and yields to all, m/s
IDLE_SPEED = 0.01
#: a neighbour at least this much nearer the pivot has the way over a robot of its class, m
YIELD_GAP = 0.05
#: a neighbour within this of where one seen a step ago would be is the same robot, m
MATCH_RADIUS = 0.05
#: a neighbour's measured retreat is credited less this many of its noise std
CREDIT_K = 3.0
#: share of a neighbour's measured retreat (or approach) credited to (or charged on) a robot
CREDIT_SHARE = 0.5
#: feasibility tolerance of the exact QP (relative to 1 + |b|)
FEAS_TOL = 1e-9
#: a certified command below this share of the nominal one is blocked
BLOCKED_SHARE = 0.25
#: a robot blocked this many steps in a row (cleaning, or gathering outside the ring) sidesteps
BLOCKED_STEPS = 30
#: steps a sidestep lasts
SIDESTEP_STEPS = 60
#: speed of the certified point while sidestepping, m/s; and its outward share
SIDESTEP_SPEED = 0.1
SIDESTEP_OUTWARD = 0.3


@dataclass(frozen=True)
class LocalSafety:
    """The decentralized barrier certificate; radius, projection, speed limit and wall gain are
    those of the testbed's ``create_uni_barrier_certificate_with_boundary``.

    Attributes
    ----------
    barrier_gain : gamma of the robot-robot and held-still rows: a pair's budget; a moving
        robot takes half of it, so its own bound is the testbed's rate at ``gamma / 2``.
    boundary_gain : gamma of the wall rows (the testbed's certificate default).
    safety_radius : radius r0; the projected radius is ``r = r0 + 2 l``.
    projection_distance : l, how far ahead of the robot the certified point sits.
    magnitude_limit : speed limit of the certified point (octagon).
    neighbour_margin : added to ``r`` for neighbours seen by vision.
    pivot_margin : added to ``r`` for the pivot's radio fix.
    """

    barrier_gain: float = 10.0
    barrier_power: int = 1
    boundary_gain: float = 150.0
    safety_radius: float = 0.12
    projection_distance: float = 0.03
    magnitude_limit: float = 0.2
    neighbour_margin: float = 0.0
    pivot_margin: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "barrier_gain",
            "boundary_gain",
            "safety_radius",
            "projection_distance",
            "magnitude_limit",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("neighbour_margin", "pivot_margin"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")

    @property
    def radius(self) -> float:
        """Radius between the projected point and an obstacle point, ``r0 + 2 l``."""
        return self.safety_radius + 2.0 * self.projection_distance

    @classmethod
    def from_params(cls, params) -> LocalSafety:
        """The filter for a robot with the sensing noise of ``params`` (ControllerParams).

        Neighbour noise reads ``neighbour_range_noise`` / ``neighbour_bearing_noise`` (0 when
        the parameters do not define them), the pivot fix ``pivot_range_noise`` /
        ``pivot_bearing_noise``.
        """
        r = cls().radius

        def margin(range_noise: float, bearing_noise: float) -> float:
            return NOISE_MARGIN_K * math.hypot(range_noise, r * bearing_noise)

        return cls(
            neighbour_margin=margin(
                float(getattr(params, "neighbour_range_noise", 0.0)),
                float(getattr(params, "neighbour_bearing_noise", 0.0)),
            ),
            pivot_margin=margin(params.pivot_range_noise, params.pivot_bearing_noise),
        )

    # -- constraints ------------------------------------------------------------------------

    def constraints(
        self,
        obs: ObservationBatch,
        wall_normals: np.ndarray,
        wall_distances: np.ndarray,
        credit: np.ndarray | None = None,
        own_signals: np.ndarray | None = None,
        idle: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Halfspaces ``A u <= b`` of every row of ``obs``: ``A`` (n, M, 2), ``b`` (n, M).

        ``own_signals`` (n,) are the rows' own states: a robot that is not cleaning keeps
        ``YIELD_MARGIN`` further from a cleaning neighbour (priority to the cleaning states,
        as the paper's repulsion gives it), so that a cleaning robot coming closer pushes it
        aside. A row flagged ``idle`` (n,) (its own nominal command is all but zero) keeps
        that margin from every moving neighbour: a robot with nowhere to go makes room for
        one that has. ``credit`` (M,) is added to the bound of each neighbour's row (see
        :class:`LocalCertifier`). Rows implied by the speed limit are dropped (padded with
        ``0 . u <= 1``).
        """
        n = len(obs)
        ell = self.projection_distance
        gamma = self.barrier_gain
        point = np.array([ell, 0.0])
        rows_a: list[np.ndarray] = []  # each (k, 2)
        rows_b: list[np.ndarray] = []
        rows_i: list[np.ndarray] = []  # owner row of each constraint

        def add_points(owner: np.ndarray, pts: np.ndarray, radius, share, extra=0.0) -> None:
            e = point[None, :] - pts
            h = (e**2).sum(axis=1) - np.asarray(radius) ** 2
            rows_a.append(-2.0 * e)
            rows_b.append(share * gamma * h**self.barrier_power + extra)
            rows_i.append(owner)

        owner = obs.neighbour_owner
        sig = obs.neighbour_signals
        held = (sig == PIVOT_SIGNAL) | (sig == FAILED_SIGNAL)
        seen = np.array(obs.neighbours, float, copy=True).reshape(-1, 2)
        fix = np.array(obs.pivot, float, copy=True).reshape(-1, 2)
        if obs.pivot_heading is not None:
            # the pivot's certified point sits l ahead of it, as the testbed projects it
            ahead = ell * np.stack([np.cos(obs.pivot_heading), np.sin(obs.pivot_heading)], axis=1)
            is_pivot = sig == PIVOT_SIGNAL
            seen[is_pivot] += ahead[owner[is_pivot]]
            fix += ahead
        radius = np.full(owner.size, self.radius + self.neighbour_margin)
        if own_signals is not None:
            mine = np.isin(np.asarray(own_signals)[owner], CLEANING_MODES)
            theirs = np.isin(sig, CLEANING_MODES)
            # Within a class: cleaning, the robot nearer the pivot has the way (the last spill
            # lies there); gathering, the one further out (it has yet to come in).
            pv = obs.pivot[owner]
            gap = np.hypot(*(seen - pv).T) - np.hypot(*pv.T)
            ahead = np.where(mine, gap < -YIELD_GAP, gap > YIELD_GAP)
            yields = (~mine & theirs) | ((mine == theirs) & ahead & ~held)
        else:
            yields = np.zeros(owner.size, bool)
        if idle is not None:
            yields |= np.asarray(idle, bool)[owner] & ~held
        radius += YIELD_MARGIN * yields
        add_points(
            owner,
            seen,
            radius,
            np.where(held, 1.0, 0.5),
            0.0 if credit is None else np.where(held, 0.0, credit),
        )
        # the radio fix of the pivot, when it is heard and not in sight
        seen_pivot = np.zeros(n, bool)
        seen_pivot[owner[sig == PIVOT_SIGNAL]] = True
        rows = np.flatnonzero(np.isfinite(fix).all(axis=1) & ~seen_pivot)
        add_points(rows, fix[rows], self.radius + self.pivot_margin, 1.0)
        if obs.distances is not None:
            for r in range(n):
                hits = sensor_hit_points(obs.distances[r])
                mine = obs.neighbours[owner == r]
                if hits.size and mine.size:
                    gap = hits[:, None, :] - mine[None, :, :]
                    hits = hits[((gap**2).sum(axis=2) > HIT_ON_NEIGHBOUR**2).all(axis=1)]
                add_points(np.full(hits.shape[0], r), hits, self.radius, 1.0)
        # walls: (n, W)
        wn = np.asarray(wall_normals, float).reshape(n, -1, 2)
        wd = np.asarray(wall_distances, float).reshape(n, -1)
        gap = wd - wn @ point - self.radius / 2.0
        w = wn.shape[1]
        rows_a.append(wn.reshape(-1, 2))
        rows_b.append((BOUNDARY_SHARE * self.boundary_gain * gap**3).reshape(-1))
        rows_i.append(np.repeat(np.arange(n), w))

        a = np.concatenate(rows_a)
        b = np.concatenate(rows_b)
        own = np.concatenate(rows_i).astype(np.int64)
        # a row with b >= |a| * limit holds for every u inside the octagon (|u| <= limit)
        needed = b < np.hypot(a[:, 0], a[:, 1]) * self.magnitude_limit
        a, b, own = a[needed], b[needed], own[needed]
        counts = np.bincount(own, minlength=n)
        width = int(counts.max()) if counts.size else 0
        order = np.argsort(own, kind="stable")
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        slot = np.arange(own.size) - start[own[order]]
        big_a = np.zeros((n, width + 8, 2))
        big_b = np.ones((n, width + 8))
        big_a[own[order], slot] = a[order]
        big_b[own[order], slot] = b[order]
        angles = np.arange(8) * (math.pi / 4)
        big_a[:, width:] = np.stack([np.cos(angles), np.sin(angles)], axis=1)[None]
        big_b[:, width:] = self.magnitude_limit * math.cos(math.pi / 8)
        return big_a, big_b

    def filter(
        self,
        dxu: np.ndarray,
        obs: ObservationBatch,
        wall_normals: np.ndarray,
        wall_distances: np.ndarray,
        credit: np.ndarray | None = None,
        own_signals: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Certified unicycle commands (2, n) of the rows of ``obs`` and the rows whose QP failed.

        Parameters
        ----------
        dxu : (2, n) nominal (v, omega) of each row.
        obs : the rows' observations (only relative quantities are read).
        wall_normals, wall_distances : (n, W, 2) and (n, W) walls in each robot's frame
            (see :func:`walls_in_body_frame`).
        credit : (M,) measured retreat of each neighbour (see :class:`LocalCertifier`).
            A row infeasible with it is solved again with the charges (negative credit) left
            out, then without any credit, then also without the yield margin; a row
            infeasible even so holds every retreat row at rate 0 ("do not approach"). The
            second output flags the rows that needed that last fallback.
        own_signals : (n,) the rows' own states (see :meth:`constraints`).
        """
        dxu = np.asarray(dxu, float)
        ell = self.projection_distance
        target = np.stack([dxu[0], ell * dxu[1]], axis=1)
        idle = np.hypot(target[:, 0], target[:, 1]) < IDLE_SPEED
        a, b = self.constraints(obs, wall_normals, wall_distances, credit, own_signals, idle)
        u, ok = solve_qp_2d(target, a, b)
        fallbacks = [(None, own_signals, idle), (None, None, None)]
        if credit is not None:
            fallbacks.insert(0, (np.maximum(credit, 0.0), own_signals, idle))
        for fb_credit, fb_signals, fb_idle in fallbacks:
            if ok.all():
                break
            a, b = self.constraints(
                obs, wall_normals, wall_distances, fb_credit, fb_signals, fb_idle
            )
            u2, ok2 = solve_qp_2d(target, a, b)
            u[~ok], ok[~ok] = u2[~ok], ok2[~ok]
        failed = ~ok
        if failed.any():
            # Do not approach: every row that asks for a retreat (b < 0) is held at rate 0.
            # Then u = 0 is feasible, so the robot keeps every gap from closing and may still
            # slide along its neighbours instead of standing wedged.
            u2, ok2 = solve_qp_2d(target[failed], a[failed], np.maximum(b[failed], 0.0))
            u[failed], ok[failed] = u2, ok2
        out = np.stack([u[:, 0], u[:, 1] / ell])
        out[:, ~ok] = 0.0
        return out, failed


class LocalCertifier:
    """Every planet's :class:`LocalSafety` filter with its memory of the previous step.

    A robot remembers the neighbours it saw and the command it sent. Matching each neighbour
    now to the nearest one seen a step ago (moved into the current body frame by the robot's
    own sent motion), it measures how fast the neighbour retreats from its certified point,
    ``rho = -2 e . w`` (``w`` the neighbour's velocity). That retreat, less ``CREDIT_K`` times
    its noise std and at most ``2 |e| magnitude_limit``, is credited to the bound of the shared
    row: a robot may follow a neighbour that drives away instead of taking half of a budget
    the neighbour does not use. If the neighbour stops, the credit lapses one step later (at
    most ``magnitude_limit * dt`` of closing beyond the barrier's). Under measurement noise
    the std term cancels the credit: the filter falls back to the plain half share.

    Parameters
    ----------
    safety : the filter.
    dt : time step, s.
    range_noise, bearing_noise : std of the neighbour measurements (m, rad).
    gather_threshold : the controller's gathered radius, m; with it a cleaning robot, or one
        in State 2 outside that radius, that stays blocked sidesteps round the pivot (the
        deadlock breaker, counted in ``sidesteps`` and ``sidestep_steps``); ``None``: off.
    """

    def __init__(
        self,
        safety: LocalSafety,
        dt: float,
        range_noise: float = 0.0,
        bearing_noise: float = 0.0,
        gather_threshold: float | None = None,
    ) -> None:
        self.safety = safety
        self.dt = float(dt)
        self.range_noise = float(range_noise)
        self.bearing_noise = float(bearing_noise)
        self.gather_threshold = gather_threshold
        self._seen: tuple[np.ndarray, np.ndarray] | None = None  # neighbours, owners
        self._sent: np.ndarray | None = None  # (2, n) commands sent last step
        # per robot id: steps blocked in a row, steps of sidestep left, its direction (+1 ccw)
        self._blocked = np.zeros(0, np.int64)
        self._sidestep = np.zeros(0, np.int64)
        self._side = np.zeros(0)
        #: robot-steps spent sidestepping (the deadlock breaker), and sidesteps started
        self.sidestep_steps = 0
        self.sidesteps = 0

    @classmethod
    def for_params(cls, params, dt: float, n_planets: int | None = None) -> LocalCertifier:
        """The certifier for a robot with the sensing noise of ``params`` (ControllerParams).

        With ``n_planets`` the deadlock breaker is on; in State 2 only outside the radius at
        which the controller counts a planet as gathered (``epsilon - epsilon_margin / 2``).
        """
        threshold = None
        if n_planets is not None:
            threshold = params.gather_radius(n_planets) - 0.5 * params.epsilon_margin
        return cls(
            LocalSafety.from_params(params),
            dt,
            float(getattr(params, "neighbour_range_noise", 0.0)),
            float(getattr(params, "neighbour_bearing_noise", 0.0)),
            threshold,
        )

    def credit(self, obs: ObservationBatch) -> np.ndarray | None:
        """The measured retreat (M,) credited to each neighbour row of ``obs``."""
        if self._seen is None or self._sent is None:
            return None
        before, owner_before = self._seen
        owner = obs.neighbour_owner
        if before.shape[0] == 0 or owner.size == 0 or self._sent.shape[1] != len(obs):
            return None
        dt = self.dt
        v, w = self._sent[:, owner_before]
        # where the neighbours seen a step ago would be now, in the moved body frame
        sx, sy = before[:, 0] - v * dt, before[:, 1]
        c, s = np.cos(w * dt), np.sin(w * dt)
        pred = np.stack([c * sx + s * sy, -s * sx + c * sy], axis=1)
        now = obs.neighbours
        gap = np.hypot(now[:, None, 0] - pred[None, :, 0], now[:, None, 1] - pred[None, :, 1])
        gap = np.where(owner[:, None] == owner_before[None, :], gap, np.inf)
        best = np.argmin(gap, axis=1)
        sigma_pos = np.hypot(self.range_noise, np.hypot(*now.T) * self.bearing_noise)
        matched = gap[np.arange(now.shape[0]), best] <= MATCH_RADIUS + 3 * sigma_pos
        vel = (now - pred[best]) / dt
        e = np.array([self.safety.projection_distance, 0.0])[None, :] - now
        norm_e = np.hypot(*e.T)
        retreat = -2.0 * (e * vel).sum(axis=1)
        noise = 2.0 * norm_e * np.sqrt(2.0) * sigma_pos / dt
        cap = 2.0 * norm_e * self.safety.magnitude_limit
        shrunk = np.sign(retreat) * np.maximum(np.abs(retreat) - CREDIT_K * noise, 0.0)
        return np.where(matched, np.clip(CREDIT_SHARE * shrunk, -cap, cap), 0.0)

    def filter(
        self,
        dxu: np.ndarray,
        obs: ObservationBatch,
        wall_normals: np.ndarray,
        wall_distances: np.ndarray,
        own_signals: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`LocalSafety.filter` with the credit and the deadlock breaker;
        remembers what it saw and sent."""
        dxu = np.array(dxu, float, copy=True)
        side = self._sidestepping(obs, own_signals)
        if side.any():
            dxu[:, side] = self._sidestep_command(obs, side)
        out, failed = self.safety.filter(
            dxu, obs, wall_normals, wall_distances, self.credit(obs), own_signals
        )
        self._update_blocked(obs, own_signals, dxu, out, side)
        self._seen = (obs.neighbours.copy(), obs.neighbour_owner.copy())
        self._sent = out.copy()
        return out, failed

    # -- deadlock breaker -----------------------------------------------------------

    def _grow(self, ids: np.ndarray) -> None:
        size = int(ids.max()) + 1 if ids.size else 0
        if size > self._blocked.size:
            extra = size - self._blocked.size
            self._blocked = np.concatenate([self._blocked, np.zeros(extra, np.int64)])
            self._sidestep = np.concatenate([self._sidestep, np.zeros(extra, np.int64)])
            self._side = np.concatenate([self._side, np.ones(extra)])

    def _may_sidestep(self, obs: ObservationBatch, own_signals) -> np.ndarray:
        """Rows that hear the pivot and are cleaning (States 3-4), or in State 2 with the
        pivot fix outside the gathered radius."""
        if self.gather_threshold is None or own_signals is None:
            return np.zeros(len(obs), bool)
        rho = np.hypot(obs.pivot[:, 0], obs.pivot[:, 1])
        heard = np.isfinite(rho)
        sig = np.asarray(own_signals)
        outside = heard & (np.where(heard, rho, 0.0) > self.gather_threshold)
        return ((sig == Mode.TO_PIVOT) & outside) | (np.isin(sig, CLEANING_MODES) & heard)

    def _sidestepping(self, obs: ObservationBatch, own_signals) -> np.ndarray:
        ids = np.asarray(obs.robots)
        self._grow(ids)
        side = (self._sidestep[ids] > 0) & self._may_sidestep(obs, own_signals)
        self._sidestep[ids[~side]] = 0
        return side

    def _sidestep_command(self, obs: ObservationBatch, side: np.ndarray) -> np.ndarray:
        """(v, omega) that moves the certified point round the pivot, a little outward."""
        ids = np.asarray(obs.robots)[side]
        p = obs.pivot[side]
        p_hat = p / np.hypot(p[:, 0], p[:, 1])[:, None]
        # counter-clockwise round the pivot (seen from the robot at -p): rot90(-p)
        tangent = np.stack([p_hat[:, 1], -p_hat[:, 0]], axis=1) * self._side[ids, None]
        u = SIDESTEP_SPEED * (tangent - SIDESTEP_OUTWARD * p_hat)
        u *= SIDESTEP_SPEED / np.hypot(u[:, 0], u[:, 1])[:, None]
        return np.stack([u[:, 0], u[:, 1] / self.safety.projection_distance])

    def _update_blocked(self, obs, own_signals, nominal, out, side) -> None:
        ids = np.asarray(obs.robots)
        ell = self.safety.projection_distance
        want = np.hypot(nominal[0], ell * nominal[1])
        got = np.hypot(out[0], ell * out[1])
        blocked = self._may_sidestep(obs, own_signals) & (want > 1e-3)
        blocked &= got < BLOCKED_SHARE * want
        # a sidestep that is itself blocked turns round
        turn = side & blocked & (self._sidestep[ids] < SIDESTEP_STEPS - 10)
        self._side[ids[turn]] *= -1.0
        self._sidestep[ids[turn]] = SIDESTEP_STEPS
        self._sidestep[ids[side]] -= 1
        self.sidestep_steps += int(np.count_nonzero(side))
        count = np.where(blocked & ~side, self._blocked[ids] + 1, 0)
        start = count >= BLOCKED_STEPS
        self._sidestep[ids[start]] = SIDESTEP_STEPS
        self.sidesteps += int(np.count_nonzero(start))
        count[start] = 0
        self._blocked[ids] = count

    def sent(self, dxu: np.ndarray) -> None:
        """Record the commands (2, n) the rows really sent (after any further scaling)."""
        self._sent = np.array(dxu, float, copy=True)


def solve_qp_2d(target: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``argmin ||u - target||^2 s.t. a u <= b`` for many 2-D problems at once.

    Parameters
    ----------
    target : (n, 2).
    a, b : (n, M, 2), (n, M); rows with ``a = 0`` and ``b >= 0`` are padding.

    Returns
    -------
    u : (n, 2) the minimisers (zeros where infeasible).
    ok : (n,) whether a feasible point exists.
    """
    target = np.asarray(target, float)
    n, m = b.shape
    norm2 = (a**2).sum(axis=2)  # (n, M)
    live = norm2 > 1e-18
    # projections of the target onto each constraint line
    excess = np.einsum("nmk,nk->nm", a, target) - b
    proj = target[:, None, :] - (excess / np.where(live, norm2, 1.0))[..., None] * a
    cands = [target[:, None, :], proj]
    valid = [np.ones((n, 1), bool), live]
    if m >= 2:
        i, j = np.triu_indices(m, k=1)
        ai, aj = a[:, i], a[:, j]
        det = ai[..., 0] * aj[..., 1] - ai[..., 1] * aj[..., 0]
        scale = np.sqrt(norm2[:, i] * norm2[:, j])
        good = np.abs(det) > 1e-9 * np.maximum(scale, 1e-300)
        d = np.where(good, det, 1.0)
        bi, bj = b[:, i], b[:, j]
        x = (bi * aj[..., 1] - bj * ai[..., 1]) / d
        y = (ai[..., 0] * bj - aj[..., 0] * bi) / d
        cands.append(np.stack([x, y], axis=2))
        valid.append(good)
    pts = np.concatenate(cands, axis=1)  # (n, C, 2)
    ok_c = np.concatenate(valid, axis=1)
    lhs = np.einsum("nmk,nck->ncm", a, pts)
    feasible = ok_c & (lhs <= (b + FEAS_TOL * (1.0 + np.abs(b)))[:, None, :]).all(axis=2)
    cost = np.where(feasible, ((pts - target[:, None, :]) ** 2).sum(axis=2), np.inf)
    best = np.argmin(cost, axis=1)
    ok = np.isfinite(cost[np.arange(n), best])
    u = pts[np.arange(n), best]
    u[~ok] = 0.0
    return u, ok


def arena_walls(bounds: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The four walls of ``(x_min, x_max, y_min, y_max)`` as halfspaces ``n . x <= b``.

    Order +y, -y, +x, -x (as the testbed's boundary rows). Returns normals (4, 2) and b (4,).
    """
    x_min, x_max, y_min, y_max = (float(v) for v in bounds)
    normals = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
    return normals, np.array([y_max, -y_min, x_max, -x_min])


def walls_in_body_frame(
    poses: np.ndarray, normals: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World side: the walls as each robot knows them from the map, relative to itself.

    Parameters
    ----------
    poses : (3, n) global poses of the robots.
    normals, offsets : (W, 2), (W,) world-frame halfspaces ``n . x <= b`` (inside).

    Returns
    -------
    (n, W, 2) body-frame normals and (n, W) distances from each robot centre to each wall.
    """
    x, y, th = np.asarray(poses, float)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    nx, ny = normals[None, :, 0], normals[None, :, 1]
    body = np.stack([c * nx + s * ny, -s * nx + c * ny], axis=2)
    dist = offsets[None, :] - (nx * x[:, None] + ny * y[:, None])
    return body, dist


def certify_team(
    certifier: LocalCertifier,
    dxu: np.ndarray,
    poses: np.ndarray,
    obs: ObservationBatch,
    moving: np.ndarray,
    walls: tuple[np.ndarray, np.ndarray],
    signals: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Mission glue: filter the moving planets' commands, each from its own observation.

    ``poses`` only places the map's walls relative to each robot (:func:`walls_in_body_frame`);
    the filter itself reads ``obs`` and those relative walls. Returns the commands (2, N) and
    the number of robots whose QP was infeasible (they do not approach anything).
    """
    rows = obs.robots
    go = np.asarray(moving, bool)[rows]
    out = np.array(dxu, float, copy=True)
    normals, dist = walls_in_body_frame(poses[:, rows], *walls)
    own = None if signals is None else np.asarray(signals)[rows]
    cert, failed = certifier.filter(out[:, rows], obs, normals, dist, own)
    out[:, rows[go]] = cert[:, go]
    return out, int(np.count_nonzero(failed & go))
