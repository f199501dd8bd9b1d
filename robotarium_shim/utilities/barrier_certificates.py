"""Barrier certificates of ``rps.utilities.barrier_certificates`` (API v2 + v1 aliases).

Every factory returns a callable certificate ``f(dx, x)`` that solves, per call, the testbed's QP
over the stacked single-integrator velocities ``v`` (2N), nominal ``v_hat`` as given (no clipping):

    minimise ||v - v_hat||^2  subject to ``A v <= b`` with rows, in this order,
    - every pair i < j (i outer): ``-2 e_ij . (v_i - v_j) <= gamma h_ij^3``, ``e_ij = x_i - x_j``,
      ``h_ij = ||e_ij||^2 - r^2``;
    - with a boundary, 4 rows per agent: ``v_y <= 0.4 gamma (y_max - r/2 - y)^3``,
      ``-v_y <= 0.4 gamma (y - y_min - r/2)^3``, then the same for x;
    - 8 octagon rows per agent, normals at k pi/4 (k = 0..7), bound ``magnitude_limit cos(pi/8)``;
      without a boundary the first (``v_x``) row is bounded by ``magnitude_limit`` itself.

The unicycle versions certify the point ``projection_distance`` ahead of each robot with radius
``safety_radius + 2 projection_distance``. ``create_uni_barrier_certificate_with_boundary()(dxu,
x, obstacles)`` appends the obstacle points as extra agents with nominal velocity 0 and their own
boundary and octagon rows, solves over all of them, and drops their columns: the obstacles'
velocities are free, as on the testbed, so an obstacle point is **not** held still. With N < 2
robots the input is returned unchanged, obstacles or not. A failed QP warns, is counted on the
live Robotarium (:func:`robotarium_shim.robotarium.record_qp_failure`) and commands zeros.

Solvers (setting ``solver`` / ``RPS_SHIM_SOLVER``, read when a certificate is built):

``"osqp"`` (default)
    One OSQP problem per certificate and agent count, set up once and updated in place (q, A
    data, l, u), warm-started. Rows are divided by their norms and velocities by
    ``magnitude_limit`` (same feasible set and minimiser, better conditioned); opposite octagon
    half-planes share a row with lower and upper bounds and the boundary rows are intersected
    into them. Pair rows are provably redundant beyond an activation distance (their bound then
    exceeds what the octagon lets any pair reach), so only pairs within it plus a margin get
    rows; the pattern grows (a new OSQP setup) only when a pair without a row comes within that
    distance.
    Bounds are backed off slightly so a solution accurate to OSQP's tolerance meets the exact
    constraints. A primal-infeasible QP is a failure (zeros), like the testbed's.
``"testbed"``
    The testbed's own: dense ``A, b`` in the row order above and ``cvxopt.solvers.qp`` with
    ``reltol = feastol = 1e-2``, ``maxiters = 50``, no progress output, passed per call as
    ``options=`` (the testbed sets these as cvxopt's *global* options at import; the shim
    leaves cvxopt's globals alone). A status other than ``optimal`` is a failure.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from ._deprecation import warn_once
from .misc import as_matrix
from .misc import check_positive as _positive

#: cvxopt options of the testbed (set globally there at import of barrier_certificates).
TESTBED_CVXOPT_OPTIONS = {"show_progress": False, "reltol": 1e-2, "feastol": 1e-2, "maxiters": 50}

# Bounds are clipped to +-10 for conditioning: a unit-norm row can reach at most about 1.5 when
# every agent's scaled speed is within the octagon, so this changes nothing.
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
    # Rows are unit-norm and velocities in units of the limit already: OSQP's own scaling only
    # costs time.
    "scaling": 0,
}
# Candidate pairs reach this much beyond the activation distance: at 0.2 m/s per robot a pair
# needs at least 1.25 s (about 38 steps) to close it, so new OSQP setups are rare.
_PAIR_MARGIN = 0.5
_SOLVED = 1  # osqp.SolverStatus.OSQP_SOLVED
_COS_PI_8 = float(np.cos(np.pi / 8.0))
_INV_SQRT2 = float(1.0 / np.sqrt(2.0))
# Wall rows of the OSQP form: t_k = sign_k * x[axis_k] + offset_k for +x, -x, +y, -y.
_WALL_AXES = np.array([0, 0, 1, 1])
_WALL_SIGNS = np.array([[-1.0], [1.0], [-1.0], [1.0]])
_OCTAGON = np.array([[np.cos(k * np.pi / 4), np.sin(k * np.pi / 4)] for k in range(8)])


@dataclass
class BarrierStats:
    """Per-certificate counters.

    Attributes
    ----------
    calls
        Calls that solved a QP (calls with N < 2 are not counted).
    failures
        Calls whose QP failed or was infeasible (the certificate returned zeros).
    solve_seconds
        Total wall time spent assembling, updating and solving the QPs.
    last_solve_seconds
        Wall time of the latest QP call.
    iterations
        Total solver iterations (OSQP only).
    setups
        OSQP setups (one per agent count and pair pattern).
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


def _selected_solver() -> str:
    try:
        from robotarium_shim.settings import current_settings
    except ImportError:
        return "osqp"
    return current_settings().solver


def testbed_rows(
    points: np.ndarray,
    safety_radius: float,
    barrier_gain: float,
    magnitude_limit: float,
    boundary_points: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``(A, b)`` of the testbed's QP over ``points`` (2 x N agents), rows in its order.

    Pairs (i < j, i outer), then 4 boundary rows per agent (+y, -y, +x, -x; only with
    ``boundary_points``), then 8 octagon rows per agent (the first bounded by
    ``magnitude_limit`` when there is no boundary).
    """
    n = points.shape[1]
    r, gamma = safety_radius, barrier_gain
    iu, ju = np.triu_indices(n, 1)
    npair = iu.size
    nb = 4 * n if boundary_points is not None else 0
    A = np.zeros((npair + nb + 8 * n, 2 * n))
    b = np.empty(npair + nb + 8 * n)
    e = points[:, iu] - points[:, ju]
    rows = np.arange(npair)
    A[rows, 2 * iu] = -2 * e[0]
    A[rows, 2 * iu + 1] = -2 * e[1]
    A[rows, 2 * ju] = 2 * e[0]
    A[rows, 2 * ju + 1] = 2 * e[1]
    b[:npair] = gamma * (e[0] * e[0] + e[1] * e[1] - r * r) ** 3
    agents = np.arange(n)
    if boundary_points is not None:
        xmin, xmax, ymin, ymax = boundary_points
        base = npair + 4 * agents
        A[base, 2 * agents + 1] = 1.0
        A[base + 1, 2 * agents + 1] = -1.0
        A[base + 2, 2 * agents] = 1.0
        A[base + 3, 2 * agents] = -1.0
        k = 0.4 * gamma
        b[base] = k * (ymax - r / 2 - points[1]) ** 3
        b[base + 1] = k * (points[1] - ymin - r / 2) ** 3
        b[base + 2] = k * (xmax - r / 2 - points[0]) ** 3
        b[base + 3] = k * (points[0] - xmin - r / 2) ** 3
    base = npair + nb + 8 * agents
    for k in range(8):
        A[base + k, 2 * agents] = _OCTAGON[k, 0]
        A[base + k, 2 * agents + 1] = _OCTAGON[k, 1]
    b[npair + nb :] = magnitude_limit * _COS_PI_8
    if boundary_points is None:
        b[base] = magnitude_limit
    return A, b


def _solve_qp_cvxopt(n: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    from cvxopt import matrix, solvers, sparse

    H = sparse(matrix(2.0 * np.identity(2 * n)))
    f = matrix(-2.0 * np.reshape(vhat, 2 * n, order="F"))
    try:
        res = solvers.qp(
            H,
            f,
            matrix(np.asarray(A, dtype=float)),
            matrix(np.asarray(b, dtype=float).reshape(-1)),
            options=dict(TESTBED_CVXOPT_OPTIONS),
        )
    except (ValueError, ArithmeticError, TypeError):
        return None
    if res["status"] != "optimal":
        return None
    return np.reshape(np.array(res["x"]), (2, n), order="F")


#: Largest row violation (A v - b) of a stalled OSQP iterate that _solve_qp still returns.
_STALLED_TOLERANCE = 1e-6


def _solve_qp_osqp(n: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    import osqp

    solver = osqp.OSQP()
    solver.setup(
        sp.identity(2 * n, format="csc"),
        -np.reshape(vhat, 2 * n, order="F"),
        sp.csc_matrix(np.asarray(A, dtype=float)),
        np.full(len(b), -np.inf),
        np.asarray(b, dtype=float).reshape(-1),
        **{**_OSQP_SETTINGS, "eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 20000},
    )
    res = solver.solve(raise_error=False)
    if res.x is None or not np.all(np.isfinite(res.x)):
        return None
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        # A feasible but degenerate QP (many rows active at once, e.g. a crowd round a still
        # point) can stall short of the tight tolerance; its last iterate is kept when it meets
        # every row to _STALLED_TOLERANCE (cvxopt, the testbed's solver, answers such QPs).
        # Otherwise the robots would get zero commands, stay put, and stall on the same QP.
        if np.max(np.asarray(A, dtype=float) @ res.x - np.reshape(b, -1)) > _STALLED_TOLERANCE:
            return None
    return np.reshape(res.x, (2, n), order="F")


def _solve_qp(N: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Solve ``min ||v - vhat||^2 s.t. A v <= b`` over 2N velocities; 2 x N, or None if it fails.

    Uses the selected solver (setting ``solver``): ``"testbed"`` is the testbed's call
    (``cvxopt.solvers.qp`` with ``H = 2 I``, ``f = -2 vhat`` column by column, its options),
    ``"osqp"`` an OSQP solve of the same QP. ``vhat`` is 2 x N (or 2N long, robot by robot).
    """
    n = int(N)
    v = np.asarray(vhat, dtype=float)
    if v.size != 2 * n:
        raise ValueError(f"vhat has {v.size} entries; expected 2*N = {2 * n}")
    v = v.reshape((2, n), order="F") if v.ndim == 1 else v.reshape(2, n)
    if _selected_solver() == "testbed":
        return _solve_qp_cvxopt(n, v, A, b)
    return _solve_qp_osqp(n, v, A, b)


class _Problem:
    """OSQP problem of one agent count with its fixed sparsity pattern and work buffers.

    Row layout: one row per candidate pair (``sel`` indexes ``np.triu_indices(n, 1)``), then 4
    rows per agent (x, y, two diagonals): the octagon's opposite half-planes share a row with
    lower and upper bounds, and the boundary half-planes are intersected into the x and y rows.
    """

    def __init__(self, n: int, sel: np.ndarray) -> None:
        self.n = n
        iu, ju = np.triu_indices(n, k=1)
        self.sel = sel
        self.in_set = np.zeros(iu.size, dtype=bool)
        self.in_set[sel] = True
        self.out_set = np.flatnonzero(~self.in_set)
        self.ii, self.jj = iu[sel], ju[sel]
        npair = sel.size
        self.npair = npair
        self.n_rows = npair + 4 * n
        pr = np.arange(npair)
        rb = npair + 4 * np.arange(n)
        agent = np.arange(n)
        rows_a = np.concatenate([pr, pr, pr, pr, rb, rb + 1, rb + 2, rb + 2, rb + 3, rb + 3])
        cols_a = np.concatenate(
            [
                2 * self.ii,
                2 * self.ii + 1,
                2 * self.jj,
                2 * self.jj + 1,
                2 * agent,
                2 * agent + 1,
                2 * agent,
                2 * agent + 1,
                2 * agent,
                2 * agent + 1,
            ]
        )
        self.coo_values = np.empty(rows_a.size)
        h = _INV_SQRT2
        self.coo_values[4 * npair :] = np.repeat([1.0, 1.0, h, h, -h, h], n)
        ids = sp.csc_matrix(
            (np.arange(1, rows_a.size + 1, dtype=float), (rows_a, cols_a)),
            shape=(self.n_rows, 2 * n),
        )
        ids.sort_indices()
        self.perm = ids.data.astype(np.int64) - 1
        self.indices = ids.indices.copy()
        self.indptr = ids.indptr.copy()
        self.Ax = np.empty(self.perm.size)
        self.lower = np.empty(self.n_rows)
        self.upper = np.empty(self.n_rows)
        self.q = np.empty(2 * n)
        self.solver = None
        self.ext = None

    def matrix(self) -> sp.csc_matrix:
        return sp.csc_matrix((self.Ax, self.indices, self.indptr), shape=(self.n_rows, 2 * self.n))


class BarrierCertificate:
    """Single-integrator barrier certificate; call as ``f(dxi, x)`` (2xN each) -> 2xN.

    Use the factories (:func:`create_si_barrier_certificate` and friends) to build one.
    ``stats`` (:class:`BarrierStats`) counts calls, failures and solve time; ``solver`` is
    ``"osqp"`` or ``"testbed"`` (default: the ``solver`` setting when built).
    """

    def __init__(
        self,
        safety_radius: float,
        barrier_gain: float,
        magnitude_limit: float,
        boundary_points: Any,
        boundary_gain_factor: float = 0.4,
        solver: str | None = None,
    ) -> None:
        self.safety_radius = _positive("safety_radius", safety_radius)
        self.barrier_gain = _positive("barrier_gain", barrier_gain)
        self.magnitude_limit = _positive("magnitude_limit", magnitude_limit)
        self.boundary_points = None if boundary_points is None else _boundary(boundary_points)
        self.boundary_gain_factor = float(boundary_gain_factor)
        self.solver = _selected_solver() if solver is None else solver
        if self.solver not in ("osqp", "testbed"):
            raise ValueError(f"solver={self.solver!r}; expected 'osqp' or 'testbed'")
        if self.solver == "testbed":
            try:
                import cvxopt  # noqa: F401
            except ImportError as exc:
                raise ImportError(
                    "solver='testbed' needs cvxopt (pip install 'rps-pivot[testbed]')"
                ) from exc
        self.stats = BarrierStats()
        self._problems: dict[int, _Problem] = {}
        self._triu_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # The scaled octagon reaches 1 (all rows at cos(pi/8)); relaxing the v_x row to the full
        # limit (no boundary) moves its two vertices out to sqrt(1 + (sqrt2 cos(pi/8) - 1)^2).
        reach = (
            1.0
            if self.boundary_points is not None
            else float(np.hypot(1.0, np.sqrt(2.0) * _COS_PI_8 - 1.0))
        )
        self._d_need = _activation_distance(
            self.safety_radius, self.barrier_gain, self.magnitude_limit, reach
        )
        self._d_need2 = self._d_need * self._d_need
        self._r2 = self.safety_radius * self.safety_radius
        # Scaled gains of the OSQP rows (pair rows divided by 2 sqrt(2) ||e|| and the limit).
        self._pair_gain = self.barrier_gain / (2.0 * np.sqrt(2.0) * self.magnitude_limit)
        self._wall_gain = self.boundary_gain_factor * self.barrier_gain / self.magnitude_limit
        if self.boundary_points is not None:
            xmin, xmax, ymin, ymax = self.boundary_points
            half = self.safety_radius / 2.0
            self._wall_offsets = np.array(
                [[xmax - half], [-xmin - half], [ymax - half], [-ymin - half]]
            )

    def __call__(self, dxi: Any, x: Any) -> np.ndarray:
        x = as_matrix("x", x, (2, 3))[:2]
        n = x.shape[1]
        dxi_in = dxi
        dxi = as_matrix("dxi", dxi, 2, n)
        if n < 2:
            return dxi_in if isinstance(dxi_in, np.ndarray) else dxi
        return self._solve(x, dxi)

    def _solve(self, x: np.ndarray, dxi: np.ndarray) -> np.ndarray:
        """Certified velocities (2 x n) for agents at ``x`` (2 x n) with nominal ``dxi``."""
        t0 = time.perf_counter()
        self.stats.calls += 1
        n = x.shape[1]
        if self.solver == "testbed":
            A, b = testbed_rows(
                x, self.safety_radius, self.barrier_gain, self.magnitude_limit, self.boundary_points
            )
            out = _solve_qp_cvxopt(n, dxi, A, b)
            if out is None:
                return self._fail(t0, n, "cvxopt status not optimal")
        else:
            out = self._solve_osqp(x, dxi, t0)
            if out is None:
                return np.zeros((2, n))
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        return out

    def _candidates(self, d2: np.ndarray, n: int) -> _Problem:
        """The problem for ``n`` agents whose pair set holds every pair that can be active.

        ``d2`` are the squared distances of all pairs (``np.triu_indices(n, 1)`` order).
        """
        prob = self._problems.get(n)
        if prob is not None and (
            not prob.out_set.size or not (d2[prob.out_set] < self._d_need2).any()
        ):
            return prob
        reach = self._d_need + _PAIR_MARGIN
        wanted = d2 < reach * reach
        if prob is not None:
            # Grow the pair set (never shrink it): each rebuild is a new OSQP setup.
            wanted |= prob.in_set
        prob = _Problem(n, np.flatnonzero(wanted))
        # Constant bounds, scaled and backed off: pair rows from below, the octagon rows (the
        # first at the full limit without a boundary); wall rows are refreshed every call.
        prob.lower[: prob.npair] = -_BOUND_CAP
        block_u = prob.upper[prob.npair :].reshape(n, 4)
        block_u[:] = _COS_PI_8 - _BACKOFF
        prob.lower[prob.npair :] = _BACKOFF - _COS_PI_8
        if self.boundary_points is None:
            block_u[:, 0] = 1.0 - _BACKOFF
        self._problems[n] = prob
        return prob

    def _triu(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        cached = self._triu_cache.get(n)
        if cached is None:
            cached = np.triu_indices(n, k=1)
            self._triu_cache[n] = cached
        return cached

    def _solve_osqp(self, x: np.ndarray, dxi: np.ndarray, t0: float) -> np.ndarray | None:
        import osqp

        n = x.shape[1]
        scale = self.magnitude_limit
        iu, ju = self._triu(n)
        e = x[:, iu] - x[:, ju]
        ex, ey = e
        d2 = ex * ex + ey * ey
        prob = self._candidates(d2, n)
        npair = prob.npair
        q = prob.q
        np.multiply(dxi.T, -1.0 / scale, out=q.reshape(n, 2))
        vals, upper, lower = prob.coo_values, prob.upper, prob.lower
        if npair:
            # -2e.(v_i - v_j) <= gamma h^3, divided by its norm 2 sqrt(2) ||e|| and by scale.
            sel = prob.sel
            d2s = d2[sel]
            dn = np.sqrt(d2s) + 1e-12
            h = d2s - self._r2
            up = upper[:npair]
            np.divide(h * h * (h * self._pair_gain), dn, out=up)
            np.minimum(up, _BOUND_CAP, out=up)
            up -= _BACKOFF
            c = e[:, sel] * (_INV_SQRT2 / dn)
            vals[: 2 * npair] = -c.ravel()
            vals[2 * npair : 4 * npair] = c.ravel()
        if self.boundary_points is not None:
            # Walls, already scaled and backed off: rows x then y of the per-agent block.
            t = x[_WALL_AXES] * _WALL_SIGNS + self._wall_offsets
            tb = t * t * t * self._wall_gain - _BACKOFF
            hi = np.minimum(tb[0::2], _COS_PI_8 - _BACKOFF)
            lo = np.maximum(-tb[1::2], _BACKOFF - _COS_PI_8)
            if np.any(lo > hi):
                return self._fail(t0, n, "the QP is infeasible (conflicting bounds)")
            block_u = upper[npair:].reshape(n, 4)
            block_l = lower[npair:].reshape(n, 4)
            block_u[:, :2] = hi.T
            block_l[:, :2] = lo.T
        np.take(vals, prob.perm, out=prob.Ax)
        if prob.solver is not None and prob.ext is not None:
            # The compiled solver directly: the Python wrapper's update() copies and caches.
            ext = prob.ext
            ext.update_data_vec(q=q, l=lower, u=upper)
            ext.update_data_mat(P_x=None, P_i=None, A_x=prob.Ax, A_i=None)
            ext.solve()
            info = ext.info
            status = info.status_val
            self.stats.iterations += int(info.iter)
            if status == _SOLVED:
                return (ext.solution.x * scale).reshape((n, 2)).T
            w = np.array(ext.solution.x)
            return self._osqp_fallback(prob, status, info.status, w, t0, n, scale)
        if prob.solver is None:
            solver = osqp.OSQP()
            solver.setup(
                sp.identity(2 * n, format="csc"),
                q,
                prob.matrix(),
                lower,
                upper,
                **_OSQP_SETTINGS,
            )
            prob.solver = solver
            ext = getattr(solver, "_solver", None)
            if all(
                hasattr(ext, name)
                for name in ("update_data_vec", "update_data_mat", "solve", "info", "solution")
            ):
                prob.ext = ext
            self.stats.setups += 1
        else:
            prob.solver.update(q=q, Ax=prob.Ax, l=lower, u=upper)
        res = prob.solver.solve(raise_error=False)
        info = res.info
        self.stats.iterations += int(info.iter)
        if info.status_val == _SOLVED:
            return (res.x * scale).reshape((n, 2)).T
        return self._osqp_fallback(prob, info.status_val, info.status, res.x, t0, n, scale)

    def _osqp_fallback(
        self, prob: _Problem, status: int, name: str, w, t0: float, n: int, scale: float
    ) -> np.ndarray | None:
        """Accept an inaccurate OSQP solution only if it meets the constraints; else fail."""
        import osqp

        if (
            status == osqp.SolverStatus.OSQP_SOLVED_INACCURATE
            and w is not None
            and np.all(np.isfinite(w))
        ):
            Aw = prob.matrix() @ w
            if (
                np.max(Aw - prob.upper - _BACKOFF) <= 0.0
                and np.max(prob.lower - _BACKOFF - Aw) <= 0.0
            ):
                return (w * scale).reshape((n, 2)).T
        return self._fail(t0, n, f"OSQP status {name!r}")

    def _fail(self, t0: float, n: int, why: str) -> np.ndarray | None:
        self.stats.failures += 1
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        _report_failure(f"barrier certificate QP failed ({why}); returning zero velocities")
        return None if self.solver == "osqp" else np.zeros((2, n))


def _activation_distance(r: float, gamma: float, scale: float, reach: float = 1.0) -> float:
    """Distance beyond which a pair's unit-norm row bound exceeds ``sqrt(2) reach`` (redundant).

    ``reach`` is the largest scaled speed the per-agent rows allow, so a unit pair row is at
    most ``2 reach / sqrt(2)`` on any feasible point.
    """
    top = np.sqrt(2.0) * reach

    def bound(d: float) -> float:
        return gamma * (d * d - r * r) ** 3 / (2.0 * np.sqrt(2.0) * d * scale)

    lo, hi = r, max(2.0 * r, 1.0)
    while bound(hi) < top:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if bound(mid) < top:
            lo = mid
        else:
            hi = mid
    return hi * (1.0 + 1e-9) + 1e-9


class UnicycleBarrierCertificate:
    """Unicycle barrier certificate; call as ``f(dxu, x)`` or ``f(dxu, x, obstacles)``.

    Maps [v; omega] to the velocity of the point ``projection_distance`` ahead of each robot,
    certifies that with the inner :class:`BarrierCertificate` (obstacle points appended as free
    agents with nominal velocity 0), and maps back. ``stats`` is the inner certificate's.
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
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

    @property
    def stats(self) -> BarrierStats:
        return self.si.stats

    def __call__(self, dxu: Any, x: Any, obstacles: Any = None) -> np.ndarray:
        if obstacles is not None and not self.accepts_obstacles:
            raise ValueError(
                "obstacles are accepted only by create_uni_barrier_certificate_with_boundary, "
                f"got obstacles={obstacles!r}"
            )
        dxu_in = dxu
        x, dxu = _checked_pair(x, dxu)
        n = x.shape[1]
        if n < 2:
            if obstacles is not None:
                as_matrix("obstacles", obstacles, 2)
            return dxu_in if isinstance(dxu_in, np.ndarray) else dxu
        obs = None if obstacles is None else as_matrix("obstacles", obstacles, 2)
        m = 0 if obs is None else obs.shape[1]
        buf = self._buffers.get((n, m))
        if buf is None:
            buf = (np.zeros((2, n + m)), np.zeros((2, n + m)), np.empty((2, n)), np.empty((2, n)))
            self._buffers[(n, m)] = buf
        points, dxi, cs, out = buf
        ell = self.projection_distance
        np.cos(x[2], out=cs[0])
        np.sin(x[2], out=cs[1])
        c, s = cs
        # Point ell ahead and its velocity (agents n.. are obstacle points, nominal 0).
        np.multiply(cs, ell, out=points[:, :n])
        points[:, :n] += x[:2]
        v, w = dxu[0], dxu[1] * ell
        dxi[0, :n] = c * v - s * w
        dxi[1, :n] = s * v + c * w
        if m:
            points[:, n:] = obs
        safe = self.si._solve(points, dxi)
        sx, sy = safe[0, :n], safe[1, :n]
        out[0] = c * sx + s * sy
        out[1] = (c * sy - s * sx) / ell
        return out.copy()


def _checked_pair(x: Any, dxu: Any) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (3 x N) and ``dxu`` (2 x N) as finite float arrays, or ValueError naming them."""
    if (
        type(x) is np.ndarray
        and type(dxu) is np.ndarray
        and x.dtype == np.float64
        and dxu.dtype == np.float64
        and x.ndim == 2
        and x.shape[0] == 3
        and dxu.shape == (2, x.shape[1])
        and np.isfinite(x.sum() + dxu.sum())
    ):
        return x, dxu
    x = as_matrix("x", x, 3)
    return x, as_matrix("dxu", dxu, 2, x.shape[1])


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
    """Unicycle certificate ``f(dxu, x, obstacles=None)`` with boundary and obstacle points.

    ``obstacles`` is a 2xM array of points appended as free agents (nominal velocity 0, their
    velocities free in the QP, as on the testbed: they are not held still).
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
