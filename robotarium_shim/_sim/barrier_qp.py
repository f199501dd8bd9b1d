"""The barrier QP as the testbed poses it: its rows, its cvxopt solve, the certificates' counters.

The QP, over the stacked single-integrator velocities ``v`` (2N) with nominal ``v_hat``, is
``minimise ||v - v_hat||^2 subject to A v <= b``: pair rows, boundary rows, speed-octagon rows,
in the order and with the bounds that :mod:`robotarium_shim.utilities.barrier_certificates`
states. :func:`testbed_rows` builds the dense ``(A, b)``; :func:`solve_qp_cvxopt` is the testbed's
``cvxopt.solvers.qp`` call on them (see :mod:`robotarium_shim.utilities.barrier_certificates`),
:func:`solve_qp_exact` the exact solution of any such dense QP (the shim's ``_solve_qp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "COS_PI_8",
    "EXACT_TOLERANCE",
    "OCTAGON",
    "TESTBED_CVXOPT_OPTIONS",
    "BarrierStats",
    "QpFailure",
    "check_qp",
    "solve_qp_cvxopt",
    "solve_qp_exact",
    "testbed_rows",
]

#: cvxopt options of the testbed (set globally there at import of barrier_certificates).
TESTBED_CVXOPT_OPTIONS = {"show_progress": False, "reltol": 1e-2, "feastol": 1e-2, "maxiters": 50}
COS_PI_8 = float(np.cos(np.pi / 8.0))
#: Unit normals of the speed octagon's rows, at k pi/4 (k = 0..7).
OCTAGON = np.array([[np.cos(k * np.pi / 4), np.sin(k * np.pi / 4)] for k in range(8)])


class QpFailure(Exception):
    """A barrier QP that failed; the message says why (the certificate then commands zeros)."""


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
        A[base + k, 2 * agents] = OCTAGON[k, 0]
        A[base + k, 2 * agents + 1] = OCTAGON[k, 1]
    b[npair + nb :] = magnitude_limit * COS_PI_8
    if boundary_points is None:
        b[base] = magnitude_limit
    return A, b


def check_qp(
    n: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``vhat`` (2n,) robot by robot, ``A`` (rows, 2n) and ``b`` (rows,) as float arrays.

    Raises
    ------
    ValueError
        A shape that does not fit ``n`` robots, or a value that is not finite (NaN leaves a
        least-distance problem without rows; inf, rows no solver can weigh).
    """
    u = np.asarray(vhat, dtype=float)
    if u.size != 2 * n:
        raise ValueError(f"vhat has {u.size} entries; expected 2*N = {2 * n}")
    u = np.reshape(u, 2 * n, order="F") if u.ndim == 2 else u.reshape(-1)
    a = np.asarray(A, dtype=float)
    rhs = np.asarray(b, dtype=float).reshape(-1)
    if a.ndim != 2 or a.shape[1] != 2 * n:
        raise ValueError(f"A has shape {a.shape}; expected (rows, 2*N) = (rows, {2 * n})")
    if a.shape[0] != rhs.size:
        raise ValueError(f"A has {a.shape[0]} rows but b has {rhs.size} entries")
    for name, value in (("vhat", u), ("A", a), ("b", rhs)):
        if not np.isfinite(value).all():
            bad = value[~np.isfinite(value)].reshape(-1)[0]
            raise ValueError(f"{name} must be finite, got {bad} in {name}")
    return u, a, rhs


def solve_qp_cvxopt(n: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The testbed's solve of ``min ||v - vhat||^2 s.t. A v <= b``: 2 x n, or None if not optimal.

    ``cvxopt.solvers.qp`` with ``H = 2 I``, ``f = -2 vhat`` column by column and the testbed's
    options (passed per call: cvxopt's global options are left alone).
    """
    from cvxopt import matrix, solvers, sparse

    u, a, rhs = check_qp(n, vhat, A, b)
    H = sparse(matrix(2.0 * np.identity(2 * n)))
    try:
        res = solvers.qp(
            H, matrix(-2.0 * u), matrix(a), matrix(rhs), options=dict(TESTBED_CVXOPT_OPTIONS)
        )
    except (ValueError, ArithmeticError, TypeError):
        return None
    if res["status"] != "optimal":
        return None
    return np.reshape(np.array(res["x"]), (2, n), order="F")


#: Largest row violation (m/s, rows scaled to unit norm) of an exact solution: rounding only.
EXACT_TOLERANCE = 1e-9


def solve_qp_exact(n: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The exact solution of ``min ||v - vhat||^2 s.t. A v <= b``: 2 x n, or None if infeasible.

    The QP is the Euclidean projection of ``vhat`` onto the polyhedron; with ``x = v - vhat`` it
    is the least-distance problem ``min ||x|| s.t. -A x >= A vhat - b``, which Lawson and
    Hanson solve through one non-negative least-squares problem (``scipy.optimize.nnls``, an
    active-set method that ends on the exact active rows): minimise ``||E y - f||`` over
    ``y >= 0`` with ``E = [-A^T; (A vhat - b)^T]`` and ``f = (0, ..., 0, 1)``; then
    ``x = -r[:-1] / r[-1]`` with ``r = E y - f``, and the constraints are incompatible when
    ``r = 0``. Rows are scaled to unit norm first (same set, better conditioned); an all-zero
    row is dropped when its bound is >= 0 and makes the QP infeasible otherwise. When every bound
    is >= 0 (``v = 0`` feasible), rows whose slack at ``vhat`` exceeds ``||vhat||`` cannot be
    active and are left out. The answer is kept only if it meets every row to
    :data:`EXACT_TOLERANCE`. Bad shapes and values raise ``ValueError`` (:func:`check_qp`).
    """
    u0, a, b = check_qp(n, vhat, A, b)
    norms = np.sqrt(np.einsum("ij,ij->i", a, a))
    if not norms.all():  # an all-zero row
        zero = norms == 0.0
        if (b[zero] < 0.0).any():
            return None
        a, b, norms = a[~zero], b[~zero], norms[~zero]
    if a.shape[0] == 0:
        return np.reshape(u0.copy(), (2, n), order="F")
    # unit rows: a_i . x <= s_i, the slack of vhat in each row
    unit = a / norms[:, None]
    slack = b / norms - unit @ u0
    if slack.min() >= 0.0:
        return np.reshape(u0.copy(), (2, n), order="F")  # vhat is feasible: its own projection
    unit_t = unit.T  # the columns of E
    if b.min() >= 0.0:
        # v = 0 is feasible, so the projection lies within ||vhat|| of vhat: a unit row with more
        # slack than that holds strictly there and is left out (the same projection, fewer rows)
        keep = (slack <= math.sqrt(float(u0 @ u0))).nonzero()[0]
        unit_t, slack = unit_t[:, keep], slack[keep]
    from scipy.optimize import nnls

    e = np.empty((2 * n + 1, slack.size))
    e[:-1] = unit_t
    e[-1] = slack
    np.negative(e, out=e)
    f = np.zeros(2 * n + 1)
    f[-1] = 1.0
    try:
        y, _ = nnls(e, f)
    except RuntimeError:  # its iteration limit
        return None
    r = e @ y - f
    if not abs(r[-1]) > 0.0:
        return None
    v = u0 + r[:-1] / -r[-1]
    if not (np.isfinite(v).all() and ((a @ v - b) / norms).max() <= EXACT_TOLERANCE):
        return None  # every row, those left out included
    return np.reshape(v, (2, n), order="F")
