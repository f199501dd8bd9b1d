"""The shim's OSQP solution of the barrier QP (:mod:`._barrier_qp`): same feasible set, faster.

One OSQP problem per certificate and agent count, set up once and updated in place (q, A data,
l, u), warm-started. Rows are divided by their norms and velocities by ``magnitude_limit``
(same feasible set and minimiser, better conditioned); opposite octagon half-planes share a row
with lower and upper bounds and the boundary rows are intersected into them. Pair rows are
provably redundant beyond an activation distance (their bound then exceeds what the octagon
lets any pair reach), so only pairs within it plus a margin get rows; the pattern grows (a new
OSQP setup) only when a pair without a row comes within that distance. Bounds are backed off
slightly so a solution accurate to OSQP's tolerance meets the exact constraints. A
primal-infeasible QP is a failure, like the testbed's.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .barrier_qp import COS_PI_8, BarrierStats, QpFailure

__all__ = ["OSQP_SETTINGS", "OsqpBackend", "activation_distance"]

# Bounds are clipped to +-10 for conditioning: a unit-norm row can reach at most about 1.5 when
# every agent's scaled speed is within the octagon, so this changes nothing.
_BOUND_CAP = 10.0
# Back-off (scaled units) on every bound so a solution accurate to the solver tolerance still
# satisfies the unshifted constraints.
_BACKOFF = 3e-5
OSQP_SETTINGS = {
    "verbose": False,
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "eps_prim_inf": 1e-6,
    "eps_dual_inf": 1e-6,
    # OSQP's own default step: on the certificates' warm-started problems it needs about a
    # third fewer iterations than 1.0 at N = 11-20 (benchmarks/barrier.py workloads).
    "rho": 0.1,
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
_INV_SQRT2 = float(1.0 / np.sqrt(2.0))
# Wall rows of the OSQP form: t_k = sign_k * x[axis_k] + offset_k for +x, -x, +y, -y.
_WALL_AXES = np.array([0, 0, 1, 1])
_WALL_SIGNS = np.array([[-1.0], [1.0], [-1.0], [1.0]])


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
        # Views written in place every call: the pair rows' values ([0]: of v_i, [1]: of v_j;
        # each 2 x npair, x then y) and the bounds of the x and y rows (2 x n) of every agent.
        self.coo_pairs = self.coo_values[: 4 * npair].reshape(2, 2, npair)
        self.wall_upper = self.upper[npair:].reshape(n, 4)[:, :2].T
        self.wall_lower = self.lower[npair:].reshape(n, 4)[:, :2].T
        self.q = np.empty(2 * n)
        self.solver = None
        self.ext = None

    def matrix(self) -> sp.csc_matrix:
        """The constraint matrix with the current values."""
        return sp.csc_matrix((self.Ax, self.indices, self.indptr), shape=(self.n_rows, 2 * self.n))


def activation_distance(r: float, gamma: float, scale: float, reach: float = 1.0) -> float:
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


class OsqpBackend:
    """The OSQP solve of one certificate's QP (its problems per agent count, its gains).

    Parameters
    ----------
    safety_radius, barrier_gain, magnitude_limit : float
        The certificate's (checked positive by it).
    boundary_points : numpy.ndarray or None
        [x_min, x_max, y_min, y_max] (checked by the certificate), or None: no wall rows.
    boundary_gain_factor : float
        Gain of the wall rows relative to ``barrier_gain`` (0.4 on the testbed).
    stats : BarrierStats
        The certificate's counters: OSQP iterations and setups are added to it.
    """

    def __init__(
        self,
        safety_radius: float,
        barrier_gain: float,
        magnitude_limit: float,
        boundary_points: np.ndarray | None,
        boundary_gain_factor: float,
        stats: BarrierStats,
    ) -> None:
        self.magnitude_limit = magnitude_limit
        self.has_boundary = boundary_points is not None
        self.stats = stats
        self._problems: dict[int, _Problem] = {}
        self._triu_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # The scaled octagon reaches 1 (all rows at cos(pi/8)); relaxing the v_x row to the full
        # limit (no boundary) moves its two vertices out to sqrt(1 + (sqrt2 cos(pi/8) - 1)^2).
        reach = 1.0 if self.has_boundary else float(np.hypot(1.0, np.sqrt(2.0) * COS_PI_8 - 1.0))
        self._d_need = activation_distance(safety_radius, barrier_gain, magnitude_limit, reach)
        self._d_need2 = self._d_need * self._d_need
        self._r2 = safety_radius * safety_radius
        # Scaled gains of the OSQP rows (pair rows divided by 2 sqrt(2) ||e|| and the limit).
        self._pair_gain = barrier_gain / (2.0 * np.sqrt(2.0) * magnitude_limit)
        self._wall_gain = boundary_gain_factor * barrier_gain / magnitude_limit
        if boundary_points is not None:
            xmin, xmax, ymin, ymax = boundary_points
            half = safety_radius / 2.0
            self._wall_offsets = np.array(
                [[xmax - half], [-xmin - half], [ymax - half], [-ymin - half]]
            )

    def _candidates(self, d2: np.ndarray, n: int) -> _Problem:
        """The problem for ``n`` agents whose pair set holds every pair that can be active.

        ``d2`` are the squared distances of all pairs (``np.triu_indices(n, 1)`` order).
        """
        prob = self._problems.get(n)
        if prob is not None and (
            not prob.out_set.size or not (d2.take(prob.out_set) < self._d_need2).any()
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
        block_u[:] = COS_PI_8 - _BACKOFF
        prob.lower[prob.npair :] = _BACKOFF - COS_PI_8
        if not self.has_boundary:
            block_u[:, 0] = 1.0 - _BACKOFF
        self._problems[n] = prob
        return prob

    def _triu(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        cached = self._triu_cache.get(n)
        if cached is None:
            cached = np.triu_indices(n, k=1)
            self._triu_cache[n] = cached
        return cached

    def solve(self, x: np.ndarray, dxi: np.ndarray) -> np.ndarray:
        """Certified velocities (2 x n) for agents at ``x`` (2 x n) with nominal ``dxi``.

        Raises
        ------
        QpFailure
            The QP is infeasible or OSQP did not solve it to tolerance.
        """
        n = x.shape[1]
        scale = self.magnitude_limit
        iu, ju = self._triu(n)
        # take() rather than fancy indexing: the same values, a few microseconds less per call.
        e = x.take(iu, axis=1) - x.take(ju, axis=1)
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
            d2s = d2.take(sel)
            dn = np.sqrt(d2s)
            dn += 1e-12
            h = d2s - self._r2
            up = upper[:npair]
            np.divide(h * h * (h * self._pair_gain), dn, out=up)
            np.minimum(up, _BOUND_CAP, out=up)
            up -= _BACKOFF
            # Row values of v_j (+c), then of v_i (-c): c = e / (sqrt 2 ||e||).
            c = prob.coo_pairs
            np.multiply(e.take(sel, axis=1), _INV_SQRT2 / dn, out=c[1])
            np.negative(c[1], out=c[0])
        if self.has_boundary:
            # Walls, already scaled and backed off, written straight into the x and y rows of
            # each agent's block (bounds of the wall rows are rewritten every call).
            t = x.take(_WALL_AXES, axis=0) * _WALL_SIGNS + self._wall_offsets
            tb = t * t * t * self._wall_gain - _BACKOFF
            hi = prob.wall_upper
            lo = prob.wall_lower
            np.minimum(tb[0::2], COS_PI_8 - _BACKOFF, out=hi)
            np.negative(tb[1::2], out=lo)
            np.maximum(lo, _BACKOFF - COS_PI_8, out=lo)
            if (lo > hi).any():
                raise QpFailure("the QP is infeasible (conflicting bounds)")
        vals.take(prob.perm, out=prob.Ax, mode="clip")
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
            return self._inaccurate(prob, status, info.status, w, n, scale)
        if prob.solver is None:
            import osqp

            solver = osqp.OSQP()
            solver.setup(
                sp.identity(2 * n, format="csc"),
                q,
                prob.matrix(),
                lower,
                upper,
                **OSQP_SETTINGS,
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
        return self._inaccurate(prob, info.status_val, info.status, res.x, n, scale)

    def _inaccurate(
        self, prob: _Problem, status: int, name: str, w, n: int, scale: float
    ) -> np.ndarray:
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
        raise QpFailure(f"OSQP status {name!r}")
