"""Barrier certificates of ``rps.utilities.barrier_certificates`` (API v2 + v1 aliases), on OSQP.

Every factory returns a callable certificate ``f(dx, x)`` that solves, per call, the testbed's QP
over the stacked single-integrator velocities ``v`` (2N):

    minimise ||v - v_hat||^2
    s.t.  -2 e_ij . (v_i - v_j) <= gamma h_ij^3,  e_ij = x_i - x_j, h_ij = ||e_ij||^2 - r^2, i < j
          -2 e_ik . v_i <= gamma h_ik^3  (static obstacle points o_k; unicycle + boundary only)
          v_y <= 0.4 gamma (y_max - r/2 - y)^3,  -v_y <= 0.4 gamma (y - y_min - r/2)^3, same in x
          n_k . v_i <= magnitude_limit cos(pi/8),  n_k every 45 degrees (octagon)

``v_hat`` is the nominal command with each robot's speed first clipped to ``magnitude_limit``
(as the testbed does). Internally every row is divided by its norm and velocities by
``magnitude_limit``; this is the same feasible set and minimiser, just better conditioned.

One OSQP solver is kept per certificate and problem size (N robots, M obstacles) and updated in
place every call (q, A data, l, u; fixed sparsity pattern), warm-started from the last solution.
Pair rows are provably redundant beyond an activation distance (their bound exceeds what the
octagon lets any pair reach), so the pattern holds only pairs within that distance plus a
margin; it is rebuilt (one new OSQP setup, counted in ``stats.setups``) only when a pair
without a row comes within the activation distance. Bounds are backed off by a small amount so
that a solution accurate to OSQP's tolerance meets the exact constraints.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from ._deprecation import warn_once
from .misc import as_matrix
from .misc import check_positive as _positive

# Bounds are clipped to +-10 for conditioning: a unit-norm row can reach at most sqrt(2) when
# every robot's scaled speed is at most 1 (the octagon's circumradius), so this changes nothing.
_BOUND_CAP = 10.0
# Back-off (scaled units) on every bound so a solution accurate to the solver tolerance still
# satisfies the unshifted constraints.
_BACKOFF = 3e-5
_OSQP_SETTINGS = {
    "verbose": False,
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "eps_prim_inf": 1e-6,
    "eps_dual_inf": 1e-6,
    "rho": 1.0,
    "max_iter": 4000,
    "polishing": False,
    "warm_starting": True,
    "adaptive_rho": True,
    "check_termination": 10,
}
# Candidate pairs reach this much beyond the activation distance: at 0.2 m/s per robot a pair
# needs at least 0.5 s (about 15 steps) to close it, so new OSQP setups are rare.
_PAIR_MARGIN = 0.2
_OK_STATUS = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_COS_PI_8 = float(np.cos(np.pi / 8.0))
_INV_SQRT2 = float(1.0 / np.sqrt(2.0))


@dataclass
class BarrierStats:
    """Per-certificate counters.

    Attributes
    ----------
    calls
        Calls that solved a QP (calls with N < 2 and no obstacles are not counted).
    failures
        Calls whose QP failed or was infeasible (the certificate returned zeros).
    solve_seconds
        Total wall time spent assembling, updating and solving the QPs.
    last_solve_seconds
        Wall time of the latest QP call.
    iterations
        Total OSQP iterations.
    setups
        OSQP setups (one per problem size seen).
    """

    calls: int = 0
    failures: int = 0
    solve_seconds: float = 0.0
    last_solve_seconds: float = 0.0
    iterations: int = 0
    setups: int = 0

    @property
    def mean_solve_seconds(self) -> float:
        """Mean wall time per QP call (0 before the first call)."""
        return self.solve_seconds / self.calls if self.calls else 0.0

    def reset(self) -> None:
        """Zero every counter."""
        self.calls = self.failures = self.iterations = self.setups = 0
        self.solve_seconds = self.last_solve_seconds = 0.0


def _report_failure(message: str) -> None:
    warnings.warn(message, RuntimeWarning, stacklevel=4)
    try:
        from robotarium_shim import robotarium as _robotarium
    except ImportError:
        return
    record = getattr(_robotarium, "record_qp_failure", None)
    if callable(record):
        record()


class _Problem:
    """OSQP problem of one size (N robots, M obstacle points) with its fixed sparsity pattern.

    Row layout: one row per candidate pair (``sel`` indexes ``np.triu_indices(N, 1)``), then
    N*M obstacle rows, then 4 rows per robot (x, y, two diagonals): the octagon's opposite
    half-planes share a row with lower and upper bounds, and the boundary half-planes are
    intersected into the x and y rows.
    """

    def __init__(self, n: int, m: int, sel: np.ndarray) -> None:
        self.n, self.m = n, m
        iu, ju = np.triu_indices(n, k=1)
        self.sel = sel
        self.in_set = np.zeros(iu.size, dtype=bool)
        self.in_set[sel] = True
        self.ii, self.jj = iu[sel], ju[sel]
        npair = sel.size
        self.npair = npair
        self.oi = np.repeat(np.arange(n), m)  # obstacle rows: robot index
        self.ok = np.tile(np.arange(m), n)  # obstacle rows: obstacle index
        nobs = self.oi.size
        self.nobs = nobs
        self.row_robot = npair + nobs  # first per-robot row
        self.n_rows = self.row_robot + 4 * n

        pr = np.arange(npair)
        orow = npair + np.arange(nobs)
        rb = self.row_robot + 4 * np.arange(n)
        robot = np.arange(n)
        rows_a = np.concatenate(
            [pr, pr, pr, pr, orow, orow, rb, rb + 1, rb + 2, rb + 2, rb + 3, rb + 3]
        )
        cols_a = np.concatenate(
            [
                2 * self.ii,
                2 * self.ii + 1,
                2 * self.jj,
                2 * self.jj + 1,
                2 * self.oi,
                2 * self.oi + 1,
                2 * robot,
                2 * robot + 1,
                2 * robot,
                2 * robot + 1,
                2 * robot,
                2 * robot + 1,
            ]
        )
        self.n_var_nz = 4 * npair + 2 * nobs
        self.coo_values = np.empty(rows_a.size)
        # Fixed entries, in the order above: x row, y row, d1 = (1, 1)/sqrt2, d2 = (-1, 1)/sqrt2.
        h = _INV_SQRT2
        self.coo_values[self.n_var_nz :] = np.repeat([1.0, 1.0, h, h, -h, h], n)
        # Map COO order to CSC data order once, by converting entry ids.
        ids = sp.csc_matrix(
            (np.arange(1, rows_a.size + 1, dtype=float), (rows_a, cols_a)),
            shape=(self.n_rows, 2 * n),
        )
        ids.sort_indices()
        self.perm = ids.data.astype(np.int64) - 1
        self.indices = ids.indices.copy()
        self.indptr = ids.indptr.copy()
        self.solver: osqp.OSQP | None = None

    def matrix(self, coo_values: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix(
            (coo_values[self.perm], self.indices, self.indptr), shape=(self.n_rows, 2 * self.n)
        )


class BarrierCertificate:
    """Single-integrator barrier certificate; call as ``f(dxi, x)`` (2xN each) -> 2xN.

    Use the factories (:func:`create_si_barrier_certificate` and friends) to build one.
    ``stats`` (:class:`BarrierStats`) counts calls, failures and solve time.
    """

    def __init__(
        self,
        safety_radius: float,
        barrier_gain: float,
        magnitude_limit: float,
        boundary_points: Any,
        boundary_gain_factor: float = 0.4,
    ) -> None:
        self.safety_radius = _positive("safety_radius", safety_radius)
        self.barrier_gain = _positive("barrier_gain", barrier_gain)
        self.magnitude_limit = _positive("magnitude_limit", magnitude_limit)
        self.boundary_points = None if boundary_points is None else _boundary(boundary_points)
        self.boundary_gain_factor = float(boundary_gain_factor)
        self.stats = BarrierStats()
        self._problems: dict[tuple[int, int], _Problem] = {}
        self._triu_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._d_need = _activation_distance(
            self.safety_radius, self.barrier_gain, self.magnitude_limit
        )

    def __call__(self, dxi: Any, x: Any) -> np.ndarray:
        x = as_matrix("x", x, (2, 3))[:2]
        n = x.shape[1]
        dxi_in = dxi
        dxi = as_matrix("dxi", dxi, 2, n)
        if n < 2:
            return dxi_in if isinstance(dxi_in, np.ndarray) else dxi
        return self._solve(x, dxi, np.zeros((2, 0)))

    def _candidates(self, d: np.ndarray, key: tuple[int, int]) -> _Problem:
        """The problem for this size whose pair set holds every pair that can be active.

        A unit-norm pair row can be active only if its bound is below sqrt(2) (each robot's
        scaled speed is at most 1 under the octagon), i.e. only if the pair is closer than
        ``self._d_need``. Pairs up to ``_d_need + _PAIR_MARGIN`` get rows; the pattern is rebuilt
        (one new OSQP setup) only when a pair without a row comes within ``_d_need``.
        """
        prob = self._problems.get(key)
        need = d < self._d_need
        if prob is not None and not np.any(need & ~prob.in_set):
            return prob
        sel = np.flatnonzero(d < self._d_need + _PAIR_MARGIN)
        prob = _Problem(key[0], key[1], sel)
        self._problems[key] = prob
        return prob

    def _triu(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        cached = self._triu_cache.get(n)
        if cached is None:
            cached = np.triu_indices(n, k=1)
            self._triu_cache[n] = cached
        return cached

    def _solve(self, x: np.ndarray, dxi: np.ndarray, obs: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        n, m = x.shape[1], obs.shape[1]
        scale = self.magnitude_limit
        gamma = self.barrier_gain
        r = self.safety_radius
        iu, ju = self._triu(n)
        e_all = x[:, iu] - x[:, ju]
        d2_all = e_all[0] * e_all[0] + e_all[1] * e_all[1]
        d_all = np.sqrt(d2_all)
        prob = self._candidates(d_all, (n, m))

        # Nominal: clip each robot's speed to the limit, then scale to units of the limit.
        norms = np.sqrt(dxi[0] * dxi[0] + dxi[1] * dxi[1])
        shrink = np.minimum(1.0, scale / np.maximum(norms, 1e-300))
        q = -(dxi * (shrink / scale)).ravel(order="F")

        vals = prob.coo_values
        lower = np.full(prob.n_rows, -np.inf)
        upper = np.empty(prob.n_rows)
        # Pairs: -2e.(v_i - v_j) <= gamma h^3, divided by its norm 2 sqrt(2) ||e|| and by scale.
        sel = prob.sel
        npair = prob.npair
        dn = np.maximum(d_all[sel], 1e-12)
        upper[:npair] = gamma * (d2_all[sel] - r * r) ** 3 / (2.0 * np.sqrt(2.0) * dn * scale)
        c = e_all[:, sel] / (np.sqrt(2.0) * dn)
        vals[0:npair] = -c[0]
        vals[npair : 2 * npair] = -c[1]
        vals[2 * npair : 3 * npair] = c[0]
        vals[3 * npair : 4 * npair] = c[1]
        # Obstacle points: -2e.v_i <= gamma h^3, divided by 2 ||e|| and by scale.
        if m:
            eo = x[:, prob.oi] - obs[:, prob.ok]
            do2 = eo[0] * eo[0] + eo[1] * eo[1]
            do = np.maximum(np.sqrt(do2), 1e-12)
            nobs = prob.nobs
            off = 4 * npair
            vals[off : off + nobs] = -eo[0] / do
            vals[off + nobs : off + 2 * nobs] = -eo[1] / do
            upper[npair : npair + nobs] = gamma * (do2 - r * r) ** 3 / (2.0 * do * scale)
        # Per robot: octagon (bound cos(pi/8) in scaled units) intersected with the boundary.
        rb = prob.row_robot
        lo = np.full((n, 4), -_COS_PI_8)
        hi = np.full((n, 4), _COS_PI_8)
        if self.boundary_points is not None:
            xmin, xmax, ymin, ymax = self.boundary_points
            kb = self.boundary_gain_factor * gamma / scale
            half = r / 2.0
            hi[:, 0] = np.minimum(hi[:, 0], kb * (xmax - half - x[0]) ** 3)
            lo[:, 0] = np.maximum(lo[:, 0], -kb * (x[0] - xmin - half) ** 3)
            hi[:, 1] = np.minimum(hi[:, 1], kb * (ymax - half - x[1]) ** 3)
            lo[:, 1] = np.maximum(lo[:, 1], -kb * (x[1] - ymin - half) ** 3)
        lower[rb:] = lo.ravel()
        upper[rb:] = hi.ravel()
        np.minimum(upper, _BOUND_CAP, out=upper)
        upper -= _BACKOFF
        lower += _BACKOFF
        np.maximum(lower, -_BOUND_CAP, out=lower)

        self.stats.calls += 1
        if not np.all(lower <= upper):
            return self._fail(t0, n, "the QP is infeasible (conflicting bounds)")

        Ax = vals[prob.perm]
        if prob.solver is None:
            solver = osqp.OSQP()
            solver.setup(
                sp.identity(2 * n, format="csc"),
                q,
                sp.csc_matrix((Ax, prob.indices, prob.indptr), shape=(prob.n_rows, 2 * n)),
                lower,
                upper,
                **_OSQP_SETTINGS,
            )
            prob.solver = solver
            self.stats.setups += 1
        else:
            prob.solver.update(q=q, Ax=Ax, l=lower, u=upper)
        res = prob.solver.solve(raise_error=False)
        info = res.info
        self.stats.iterations += int(info.iter)
        status = info.status_val
        w = res.x
        if status not in _OK_STATUS or w is None or not np.all(np.isfinite(w)):
            return self._fail(t0, n, f"OSQP status {info.status!r}")
        if status != osqp.SolverStatus.OSQP_SOLVED:
            # Accept an inaccurate solution only if it still meets the constraints.
            Aw = prob.matrix(vals) @ w
            if np.max(Aw - upper - _BACKOFF) > 0.0 or np.max(lower - _BACKOFF - Aw) > 0.0:
                return self._fail(t0, n, f"OSQP status {info.status!r}")
        out = (w * scale).reshape((2, n), order="F")
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        return out

    def _fail(self, t0: float, n: int, why: str) -> np.ndarray:
        self.stats.failures += 1
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        _report_failure(f"barrier certificate QP failed ({why}); returning zero velocities")
        return np.zeros((2, n))


def _activation_distance(r: float, gamma: float, scale: float) -> float:
    """Distance beyond which a pair's unit-norm row bound exceeds sqrt(2) (so it is redundant)."""

    def bound(d: float) -> float:
        return gamma * (d * d - r * r) ** 3 / (2.0 * np.sqrt(2.0) * d * scale)

    lo, hi = r, max(2.0 * r, 1.0)
    while bound(hi) < np.sqrt(2.0):
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if bound(mid) < np.sqrt(2.0):
            lo = mid
        else:
            hi = mid
    return hi * (1.0 + 1e-9) + 1e-9


class UnicycleBarrierCertificate:
    """Unicycle barrier certificate; call as ``f(dxu, x)`` or ``f(dxu, x, obstacles)``.

    Maps [v; omega] to the velocity of the point ``projection_distance`` ahead of each robot,
    certifies that with the inner :class:`BarrierCertificate`, and maps back.
    ``stats`` is the inner certificate's :class:`BarrierStats`.
    """

    def __init__(
        self,
        si_certificate: BarrierCertificate,
        projection_distance: float,
        accepts_obstacles: bool,
    ) -> None:
        self.si = si_certificate
        self.projection_distance = _positive("projection_distance", projection_distance)
        self.accepts_obstacles = accepts_obstacles

    @property
    def stats(self) -> BarrierStats:
        return self.si.stats

    def __call__(self, dxu: Any, x: Any, obstacles: Any = None) -> np.ndarray:
        if obstacles is not None and not self.accepts_obstacles:
            raise ValueError(
                "obstacles are accepted only by create_uni_barrier_certificate_with_boundary, "
                f"got obstacles={obstacles!r}"
            )
        x = as_matrix("x", x, 3)
        n = x.shape[1]
        dxu_in = dxu
        dxu = as_matrix("dxu", dxu, 2, n)
        obs = np.zeros((2, 0)) if obstacles is None else as_matrix("obstacles", obstacles, 2)
        if n == 0 or (n < 2 and obs.shape[1] == 0):
            return dxu_in if isinstance(dxu_in, np.ndarray) else dxu
        ell = self.projection_distance
        c, s = np.cos(x[2]), np.sin(x[2])
        points = x[:2] + ell * np.vstack([c, s])
        dxi = np.vstack([c * dxu[0] - ell * s * dxu[1], s * dxu[0] + ell * c * dxu[1]])
        safe = self.si._solve(points, dxi, obs)
        return np.vstack([c * safe[0] + s * safe[1], (-s * safe[0] + c * safe[1]) / ell])


def _boundary(points: Any) -> np.ndarray:
    try:
        b = np.asarray(points, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"boundary_points must be [x_min, x_max, y_min, y_max], got {points!r}"
        ) from exc
    if b.size != 4 or not np.all(np.isfinite(b)) or b[0] >= b[1] or b[2] >= b[3]:
        raise ValueError(
            f"boundary_points must be finite [x_min, x_max, y_min, y_max] with min < max, "
            f"got {points!r}"
        )
    return b


def arena_boundaries() -> np.ndarray:
    """Boundaries [x_min, x_max, y_min, y_max] of the active arena profile (read at call time).

    Falls back to the testbed's [-1.6, 1.6, -1, 1] if the shim's settings are not importable.
    """
    try:
        from robotarium_shim.arena import get_profile
        from robotarium_shim.settings import current_settings
    except ImportError:
        return np.array([-1.6, 1.6, -1.0, 1.0])
    return _boundary(get_profile(current_settings().arena).boundaries)


# ---------------------------------------------------------------- v2 factories


def create_si_barrier_certificate(
    safety_radius: float = 0.15, barrier_gain: float = 100.0, magnitude_limit: float = 0.2
) -> Callable[..., np.ndarray]:
    """Single-integrator certificate ``f(dxi, x)`` (2xN each) without boundary."""
    return BarrierCertificate(safety_radius, barrier_gain, magnitude_limit, None)


def create_si_barrier_certificate_with_boundary(
    safety_radius: float = 0.15,
    barrier_gain: float = 100.0,
    magnitude_limit: float = 0.2,
    boundary_points: Any = None,
) -> Callable[..., np.ndarray]:
    """Single-integrator certificate ``f(dxi, x)`` that also keeps robots inside a boundary.

    ``boundary_points=None`` means the active arena grown by 0.1 m on every side
    (testbed: [-1.7, 1.7, -1.1, 1.1]).
    """
    if boundary_points is None:
        boundary_points = arena_boundaries() + np.array([-0.1, 0.1, -0.1, 0.1])
    return BarrierCertificate(safety_radius, barrier_gain, magnitude_limit, boundary_points)


def create_uni_barrier_certificate(
    barrier_gain: float = 100.0,
    safety_radius: float = 0.15,
    projection_distance: float = 0.05,
    velocity_magnitude_limit: float = 0.2,
) -> Callable[..., np.ndarray]:
    """Unicycle certificate ``f(dxu, x)`` (2xN, 3xN); SI radius ``safety_radius + 2 l``."""
    d = _positive("projection_distance", projection_distance)
    si = BarrierCertificate(
        _positive("safety_radius", safety_radius) + 2.0 * d,
        barrier_gain,
        velocity_magnitude_limit,
        None,
    )
    return UnicycleBarrierCertificate(si, d, accepts_obstacles=False)


def create_uni_barrier_certificate_with_boundary(
    safety_radius: float = 0.12,
    barrier_gain: float = 150.0,
    projection_distance: float = 0.03,
    velocity_magnitude_limit: float = 0.2,
    boundary_points: Any = None,
) -> Callable[..., np.ndarray]:
    """Unicycle certificate ``f(dxu, x, obstacles=None)`` with boundary and static obstacles.

    ``obstacles`` is a 2xM array of points treated as robots that do not move.
    ``boundary_points=None`` means the active arena (testbed: [-1.6, 1.6, -1, 1]).
    """
    d = _positive("projection_distance", projection_distance)
    if boundary_points is None:
        boundary_points = arena_boundaries()
    si = BarrierCertificate(
        _positive("safety_radius", safety_radius) + 2.0 * d,
        barrier_gain,
        velocity_magnitude_limit,
        boundary_points,
    )
    return UnicycleBarrierCertificate(si, d, accepts_obstacles=True)


# ---------------------------------------------------------------- v1 aliases


def create_single_integrator_barrier_certificate(
    barrier_gain: float = 100, safety_radius: float = 0.17, magnitude_limit: float = 0.2
) -> Callable[..., np.ndarray]:
    """v1 name of :func:`create_si_barrier_certificate` (v1 defaults)."""
    warn_once("create_single_integrator_barrier_certificate", "create_si_barrier_certificate")
    return BarrierCertificate(safety_radius, barrier_gain, magnitude_limit, None)


def create_single_integrator_barrier_certificate_with_boundary(
    barrier_gain: float = 100,
    safety_radius: float = 0.17,
    magnitude_limit: float = 0.2,
    boundary_points: Any = None,
) -> Callable[..., np.ndarray]:
    """v1 name of :func:`create_si_barrier_certificate_with_boundary` (v1 defaults).

    ``boundary_points=None`` means the active arena (v1 used the arena itself).
    """
    warn_once(
        "create_single_integrator_barrier_certificate_with_boundary",
        "create_si_barrier_certificate_with_boundary",
    )
    if boundary_points is None:
        boundary_points = arena_boundaries()
    return BarrierCertificate(safety_radius, barrier_gain, magnitude_limit, boundary_points)


def create_unicycle_barrier_certificate(
    barrier_gain: float = 100,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
) -> Callable[..., np.ndarray]:
    """v1 name of :func:`create_uni_barrier_certificate` (v1 defaults; SI radius r + d)."""
    warn_once("create_unicycle_barrier_certificate", "create_uni_barrier_certificate")
    d = _positive("projection_distance", projection_distance)
    si = BarrierCertificate(
        _positive("safety_radius", safety_radius) + d, barrier_gain, magnitude_limit, None
    )
    return UnicycleBarrierCertificate(si, d, accepts_obstacles=False)


def create_unicycle_barrier_certificate_with_boundary(
    barrier_gain: float = 100,
    safety_radius: float = 0.12,
    projection_distance: float = 0.05,
    magnitude_limit: float = 0.2,
    boundary_points: Any = None,
) -> Callable[..., np.ndarray]:
    """v1 name of :func:`create_uni_barrier_certificate_with_boundary`.

    v1 defaults; the SI radius is ``safety_radius + projection_distance``.

    ``boundary_points=None`` means the active arena.
    """
    warn_once(
        "create_unicycle_barrier_certificate_with_boundary",
        "create_uni_barrier_certificate_with_boundary",
    )
    d = _positive("projection_distance", projection_distance)
    if boundary_points is None:
        boundary_points = arena_boundaries()
    si = BarrierCertificate(
        _positive("safety_radius", safety_radius) + d,
        barrier_gain,
        magnitude_limit,
        boundary_points,
    )
    return UnicycleBarrierCertificate(si, d, accepts_obstacles=False)
