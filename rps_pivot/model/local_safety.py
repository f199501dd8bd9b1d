"""Decentralized barrier certificate (``safety = "cbf-local"``): each planet certifies itself.

The Robotarium's certificate (``create_uni_barrier_certificate_with_boundary``) solves one QP over
every robot's global pose. Here each planet solves its own 2-D QP, built from nothing but its own
:class:`~rps_pivot.model.sensing.Observation` (body frame: x forward, y left), its own state and
last command, and the arena walls, which are map knowledge every robot has (given to it relative
to itself by :func:`~rps_pivot.model.local_certifier.walls_in_body_frame`: the one world-side
input, a stand-in for localisation against the map).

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

The QP has two unknowns, so it is solved exactly by enumeration (:func:`solve_qp_2d`): the
optimum is the nominal point or lies on one or two active constraints, so the feasible candidate
of least cost among the nominal point, its projections onto each constraint line and the
pairwise intersections is the solution. Numpy only (it runs inside a testbed bundle), vectorised
over robots. A robot whose QP is infeasible (even with the credit and the yield margin dropped)
holds every row that asks for a retreat at rate 0 ("do not approach"; then ``u = 0`` is
feasible) and is counted.

The per-robot memory (credit, deadlock breaker) is :mod:`rps_pivot.model.local_certifier`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .modes import CLEANING_MODES
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBatch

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
#: feasibility tolerance of the exact QP (relative to 1 + |b|)
FEAS_TOL = 1e-9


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
                hits = obs.hit_points(r)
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
