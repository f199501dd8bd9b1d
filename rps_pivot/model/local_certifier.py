"""Every planet's decentralized certificate with its memory of the previous step (``cbf-local``).

:class:`LocalCertifier` runs each planet's :class:`~rps_pivot.model.local_safety.LocalSafety`
filter on its own observation and adds what needs memory:

Credit (:class:`LocalCertifier`): a robot remembers the neighbours it saw and the command it
sent, matches each neighbour to where the one seen a step ago would be now, and credits half of
its measured retreat (or charges half of its measured approach) to the row.

Deadlock breaker (:class:`LocalCertifier`): a robot cleaning (States 3-4), or in State 2
outside the gathered radius, whose certified command stays below ``BLOCKED_SHARE`` of its
nominal one for ``BLOCKED_STEPS`` steps sidesteps round the pivot for ``SIDESTEP_STEPS`` steps
(certified like any command), turning round if the sidestep is blocked too; counted.

:func:`certify_team` applies it to the team; the arena walls reach each robot relative to itself
(:func:`walls_in_body_frame`, map knowledge every robot has).
"""

from __future__ import annotations

import numpy as np

from .filters import FilterSetup, FilterStep
from .local_safety import LocalSafety
from .modes import CLEANING_MODES, Mode
from .sensing import ObservationBatch

#: a neighbour within this of where one seen a step ago would be is the same robot, m
MATCH_RADIUS = 0.05


#: a neighbour's measured retreat is credited less this many of its noise std
CREDIT_K = 3.0


#: share of a neighbour's measured retreat (or approach) credited to (or charged on) a robot
CREDIT_SHARE = 0.5


#: a certified command below this share of the nominal one is blocked
BLOCKED_SHARE = 0.25


#: a robot blocked this many steps in a row (cleaning, or gathering outside the ring) sidesteps
BLOCKED_STEPS = 30


#: steps a sidestep lasts
SIDESTEP_STEPS = 60


#: speed of the certified point while sidestepping, m/s; and its outward share
SIDESTEP_SPEED = 0.1


SIDESTEP_OUTWARD = 0.3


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


class LocalFilter:
    """``cbf-local``: each moving planet certifies its own command from its own observation
    (:class:`LocalCertifier`, :func:`certify_team`); the pivot and held robots are not
    filtered."""

    def __init__(self, setup: FilterSetup) -> None:
        self.certifier = LocalCertifier.for_params(setup.params, setup.dt, setup.n_planets)
        self.walls = arena_walls(setup.bounds)
        self.failures = 0

    def certify(self, step: FilterStep) -> np.ndarray:
        dxu, failed = certify_team(
            self.certifier, step.dxu, step.x, step.obs, ~step.still, self.walls, step.signals
        )
        self.failures += failed
        return dxu

    def sent(self, dxu: np.ndarray, robots: np.ndarray) -> None:
        self.certifier.sent(dxu[:, robots])

    def counts(self) -> dict[str, int | None]:
        return {
            "local_qp_failures": self.failures,
            "local_sidesteps": self.certifier.sidesteps,
            "local_sidestep_steps": self.certifier.sidestep_steps,
        }
