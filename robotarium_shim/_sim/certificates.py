"""The certificate objects the factories of ``barrier_certificates`` return.

:class:`BarrierCertificate` (single integrator, ``f(dxi, x)``) solves the barrier QP of
:mod:`._barrier_qp` per call with the selected solver: the testbed's cvxopt call on the dense
rows, or the shim's OSQP backend (:mod:`._barrier_osqp`). :class:`UnicycleBarrierCertificate`
maps unicycle commands to the point ahead of each robot and back. A failed QP warns, is counted
on the live Robotarium (:func:`robotarium_shim._sim.errors.record_qp_failure`) and commands zeros.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from robotarium_shim._sim import errors as _errors
from robotarium_shim._sim.arena import get_profile
from robotarium_shim._sim.settings import current_settings, current_solver
from robotarium_shim.utilities.misc import as_matrix
from robotarium_shim.utilities.misc import check_positive as _positive

from .barrier_osqp import OsqpBackend
from .barrier_qp import BarrierStats, QpFailure, solve_qp_cvxopt, testbed_rows

__all__ = [
    "BarrierCertificate",
    "UnicycleBarrierCertificate",
    "arena_boundaries",
    "selected_solver",
]


def _report_failure(message: str) -> None:
    warnings.warn(message, RuntimeWarning, stacklevel=4)
    _errors.record_qp_failure()


def selected_solver() -> str:
    """The ``solver`` setting in force (``"osqp"`` or ``"testbed"``)."""
    return current_solver()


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
        self.solver = selected_solver() if solver is None else solver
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
        self._osqp = (
            OsqpBackend(
                self.safety_radius,
                self.barrier_gain,
                self.magnitude_limit,
                self.boundary_points,
                self.boundary_gain_factor,
                self.stats,
            )
            if self.solver == "osqp"
            else None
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
            out = solve_qp_cvxopt(n, dxi, A, b)
            if out is None:
                return self._fail(t0, n, "cvxopt status not optimal")
        else:
            try:
                out = self._osqp.solve(x, dxi)
            except QpFailure as exc:
                return self._fail(t0, n, str(exc))
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        return out

    def _fail(self, t0: float, n: int, why: str) -> np.ndarray:
        """Count and report a failed QP; the zero command (2 x n) to return."""
        self.stats.failures += 1
        dt = time.perf_counter() - t0
        self.stats.solve_seconds += dt
        self.stats.last_solve_seconds = dt
        _report_failure(f"barrier certificate QP failed ({why}); returning zero velocities")
        return np.zeros((2, n))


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
        points, dxi, cs, turn = buf
        ell = self.projection_distance
        np.cos(x[2], out=cs[0])
        np.sin(x[2], out=cs[1])
        # turn = [-sin; cos]: the heading turned by pi/2 (a sign flip is exact, so the rows
        # below are c v - s w and s v + c w to the bit).
        np.negative(cs[1], out=turn[0])
        turn[1] = cs[0]
        # Point ell ahead and its velocity (agents n.. are obstacle points, nominal 0).
        pts, vel = points[:, :n], dxi[:, :n]
        np.multiply(cs, ell, out=pts)
        pts += x[:2]
        np.multiply(cs, dxu[0], out=vel)
        vel += turn * (dxu[1] * ell)
        if m:
            points[:, n:] = obs
        safe = self.si._solve(points, dxi)
        sx, sy = safe[0, :n], safe[1, :n]
        out = cs * sx
        out[0] += cs[1] * sy
        np.multiply(cs[0], sy, out=out[1])
        out[1] += turn[0] * sx
        out[1] /= ell
        return out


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
    """Boundaries [x_min, x_max, y_min, y_max] of the active arena profile (read at call time)."""
    return _boundary(get_profile(current_settings().arena).boundaries)
