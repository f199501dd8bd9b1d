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
live Robotarium (:func:`robotarium_shim._sim.errors.record_qp_failure`) and commands zeros.

Solvers (setting ``solver`` / ``RPS_SHIM_SOLVER``, read when a certificate is built):

``"osqp"`` (default)
    The shim's OSQP backend (:mod:`._barrier_osqp`): one OSQP problem per certificate and agent
    count, set up once and updated in place, warm-started, on scaled rows; pair rows only for
    pairs that can be active. Bounds are backed off slightly so a solution accurate to OSQP's
    tolerance meets the exact constraints. A primal-infeasible QP is a failure (zeros), like the
    testbed's. The module function ``_solve_qp(N, vhat, A, b)``, which takes a dense QP of any
    rows, solves it exactly instead (:func:`._barrier_qp.solve_qp_exact`: Lawson and Hanson's
    least-distance method on ``scipy.optimize.nnls``); None when it is infeasible.
``"testbed"``
    The testbed's own: dense ``A, b`` in the row order above and ``cvxopt.solvers.qp`` with
    ``reltol = feastol = 1e-2``, ``maxiters = 50``, no progress output, passed per call as
    ``options=`` (the testbed sets these as cvxopt's *global* options at import; the shim
    leaves cvxopt's globals alone). A status other than ``optimal`` is a failure.

The pieces live in private modules: the QP's rows and the cvxopt call (:mod:`._barrier_qp`), the
OSQP backend (:mod:`._barrier_osqp`) and the certificate objects (:mod:`._certificates`); their
public names are importable from here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robotarium_shim._sim.barrier_qp import TESTBED_CVXOPT_OPTIONS as TESTBED_CVXOPT_OPTIONS
from robotarium_shim._sim.barrier_qp import BarrierStats as BarrierStats
from robotarium_shim._sim.barrier_qp import solve_qp_cvxopt, solve_qp_exact
from robotarium_shim._sim.barrier_qp import testbed_rows as testbed_rows
from robotarium_shim._sim.certificates import (
    BarrierCertificate,
    UnicycleBarrierCertificate,
    selected_solver,
)
from robotarium_shim._sim.certificates import arena_boundaries as arena_boundaries
from robotarium_shim._sim.deprecation import warn_once

from .misc import check_positive as _positive


def _solve_qp(N: int, vhat: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Solve ``min ||v - vhat||^2 s.t. A v <= b`` over 2N velocities; 2 x N, or None if it fails.

    Uses the selected solver (setting ``solver``): ``"testbed"`` is the testbed's call
    (``cvxopt.solvers.qp`` with ``H = 2 I``, ``f = -2 vhat`` column by column, its options),
    ``"osqp"`` (the default) its exact solution (:func:`._barrier_qp.solve_qp_exact`). ``vhat``
    is 2 x N (or 2N long, robot by robot).
    """
    n = int(N)
    v = np.asarray(vhat, dtype=float)
    if v.size != 2 * n:
        raise ValueError(f"vhat has {v.size} entries; expected 2*N = {2 * n}")
    v = v.reshape((2, n), order="F") if v.ndim == 1 else v.reshape(2, n)
    if selected_solver() == "testbed":
        return solve_qp_cvxopt(n, v, A, b)
    return solve_qp_exact(n, v, A, b)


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
