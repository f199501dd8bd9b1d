"""The mission's barrier certificate: the testbed's unicycle QP, with obstacle points held still.

The testbed's ``create_uni_barrier_certificate_with_boundary()(dxu, x, obstacles)`` appends
obstacle points to the robots as extra agents whose velocities are free decision variables, so
a robot-obstacle constraint is shared between the two and an obstacle "moves away": it does not
protect a robot from a pivot, a stopped robot or a wall. :class:`StaticPointCertificate` builds
the same QP for the moving robots and holds every static point still:

- each robot's command (v, omega) maps to the velocity of the point ``projection_distance`` ahead
  of it, ``dx_i = R(theta_i) [v_i; l omega_i]``, certified with the single-integrator radius
  ``r = safety_radius + 2 projection_distance``, and mapped back;
- robot pairs i < j (i outer), e = p_i - p_j, h = ||e||^2 - r^2:
  ``-2 e . (v_i - v_j) <= gamma h^3``;
- robot i and static point o_k, e = p_i - o_k: ``-2 e . v_i <= gamma h^3`` (the point's velocity
  is zero, so the robot takes the whole budget); a static robot (the pivot, a stopped planet)
  keeps the robot-pair radius r, a wall point (a distance-sensor hit on an obstacle) the wall
  radius ``r_w = wall_clearance + projection_distance``: a wall is not a robot, so only the moving
  robot's disc and the shift of its own projected point count, not a second disc and a second
  shift. ``wall_clearance`` (0.10 m: robot radius 0.055 + a 0.045 margin for the wall between
  the rays of the sensors and for the step) is the nearest a robot centre comes to a wall point.
  With the robot-pair radius r = 0.18 a robot centre kept 0.15 m from a wall: a planet riding
  its lane past the end of a wall 0.18 m away stalled against it;
- 4 boundary rows per robot (+y, -y, +x, -x walls, margin r/2):
  ``v_y <= 0.4 gamma (y_max - r/2 - y)^3``, ``-v_y <= 0.4 gamma (y - y_min - r/2)^3``, same in x;
- 8 octagon rows per robot, normals at k pi/4 (k = 0..7), bound ``magnitude_limit cos(pi/8)``.

Rows come in that order (pairs, static robots then wall points, boundary, octagon); robot-pair,
boundary and octagon rows are the testbed's. A static-point row is left out when it cannot bind:
the octagon keeps every speed <= ``magnitude_limit``, so ``-2 e . v_i <= 2 ||e|| magnitude_limit``,
and a row whose bound ``gamma h^3`` is at least that changes nothing. The QP
``min ||v - v_hat||^2, A v <= b`` (v stacked robot by robot: x_0, y_0, x_1, ...) is solved by
the rps API's
``barrier_certificates._solve_qp(N, vhat, A, b)`` (cvxopt on the testbed, the shim's solver
locally), so no solver is imported here. A QP infeasible as posed is solved with every barrier
bound floored at 0 ("do not approach"; counted in :attr:`StaticPointCertificate.fallbacks`), and
so are the calls after it while a bound stays negative; a failed relaxed QP (``None``) stops the
moving robots (zero commands) and is counted in :attr:`StaticPointCertificate.failures`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .filters import FilterSetup, FilterStep
from .perception import ROBOT_HIT_RADIUS

#: solve_qp(N, vhat (2, N), A (rows, 2N), b (rows,)) -> (2, N) array or None
SolveQP = Callable[[int, np.ndarray, np.ndarray, np.ndarray], "np.ndarray | None"]

OCTAGON = np.array([[math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)] for k in range(8)])
BOUNDARY = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])


@dataclass(frozen=True)
class CertificateParams:
    """Parameters of the certificate (defaults: the testbed's unicycle-with-boundary factory).

    Attributes
    ----------
    safety_radius : robot radius term, m (the SI radius adds ``2 projection_distance``).
    wall_clearance : nearest distance of a robot centre to a wall point, m (the wall radius
        adds ``projection_distance``).
    barrier_gain : gamma.
    projection_distance : distance of the certified point ahead of each robot, m.
    magnitude_limit : speed limit of the certified point, m/s.
    boundary_gain : factor on gamma in the boundary rows.
    """

    safety_radius: float = 0.12
    wall_clearance: float = 0.10
    barrier_gain: float = 150.0
    projection_distance: float = 0.03
    magnitude_limit: float = 0.2
    boundary_gain: float = 0.4

    def __post_init__(self) -> None:
        for name in (
            "safety_radius",
            "wall_clearance",
            "barrier_gain",
            "projection_distance",
            "magnitude_limit",
            "boundary_gain",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    @property
    def radius(self) -> float:
        """Single-integrator safety radius between projected points, m."""
        return self.safety_radius + 2.0 * self.projection_distance

    @property
    def wall_radius(self) -> float:
        """Single-integrator safety radius between a projected point and a wall point, m."""
        return self.wall_clearance + self.projection_distance


def project(
    x: np.ndarray, dxu: np.ndarray, ell: float, cs: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Projected points (2, N) ``ell`` ahead of poses ``x`` and their velocities under ``dxu``
    (``cs``: the headings' cos and sin, when known)."""
    c, s = (np.cos(x[2]), np.sin(x[2])) if cs is None else cs
    points = np.empty((2, x.shape[1]))
    np.add(x[0], ell * c, out=points[0])
    np.add(x[1], ell * s, out=points[1])
    dxi = np.empty((2, x.shape[1]))
    np.subtract(c * dxu[0], ell * s * dxu[1], out=dxi[0])
    np.add(s * dxu[0], ell * c * dxu[1], out=dxi[1])
    return points, dxi


def unproject(
    x: np.ndarray, dxi: np.ndarray, ell: float, cs: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Unicycle commands (2, N) whose projected points move at ``dxi`` (``cs`` as for
    :func:`project`)."""
    c, s = (np.cos(x[2]), np.sin(x[2])) if cs is None else cs
    out = np.empty((2, x.shape[1]))
    np.add(c * dxi[0], s * dxi[1], out=out[0])
    # (c v_y - s v_x) / ell: the same float as (-s v_x + c v_y) / ell
    np.subtract(c * dxi[1], s * dxi[0], out=out[1])
    out[1] /= ell
    return out


def qp_rows(
    points: np.ndarray,
    static: np.ndarray,
    bounds: tuple[float, float, float, float],
    params: CertificateParams,
    walls: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (rows, 2N) and ``b`` of the certificate for projected points (2, N).

    ``static`` (2, M) are static robots (robot-pair radius), ``walls`` (2, W) wall points (wall
    radius). See the module docstring for the rows and their order.
    """
    n = points.shape[1]
    r, gamma = params.radius, params.barrier_gain
    iu, ju, pair_at = _pair_layout(n)
    npair = iu.size
    e = points.take(iu, axis=1) - points.take(ju, axis=1)  # (2, P)

    ri = es = b_static = None
    others = static if walls is None else np.concatenate([static, walls], axis=1)
    if others.shape[1]:
        radii = np.full(others.shape[1], params.wall_radius)
        radii[: static.shape[1]] = r
        gap = points[:, :, None] - others[:, None, :]  # (2, N, M + W)
        d2 = (gap**2).sum(axis=0)
        bound = gamma * (d2 - radii * radii) ** 3
        binding = bound < 2.0 * np.sqrt(d2) * params.magnitude_limit
        ri, _ = np.nonzero(binding)
        es = gap[:, binding]  # (2, S), robot-major order
        b_static = bound[binding]
    nstat = 0 if ri is None else ri.size
    top = npair + nstat  # barrier rows above the per-robot block

    a = np.zeros((top + 12 * n, 2 * n))
    b = np.empty(top + 12 * n)
    flat = a.reshape(-1)
    if npair:  # pair rows: -2e at v_i, +2e at v_j (x then y)
        flat.put(pair_at, np.concatenate([-2.0 * e[0], -2.0 * e[1], 2.0 * e[0], 2.0 * e[1]]))
        b[:npair] = gamma * ((e**2).sum(axis=0) - r * r) ** 3
    if nstat:
        at = (npair + np.arange(nstat)) * (2 * n) + 2 * ri
        flat.put(np.concatenate([at, at + 1]), np.concatenate([-2.0 * es[0], -2.0 * es[1]]))
        b[npair:top] = b_static
    a[top:] = _per_robot_block(n)
    x_min, x_max, y_min, y_max = bounds
    half, kb = r / 2.0, params.boundary_gain * gamma
    px, py = points
    to_walls = b[top : top + 4 * n].reshape(n, 4)  # per robot: +y, -y, +x, -x walls
    to_walls[:, 0] = y_max - half - py
    to_walls[:, 1] = py - y_min - half
    to_walls[:, 2] = x_max - half - px
    to_walls[:, 3] = px - x_min - half
    to_walls **= 3
    to_walls *= kb
    b[top + 4 * n :] = params.magnitude_limit * math.cos(math.pi / 8)
    return a, b


@functools.lru_cache(maxsize=8)
def _pair_layout(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs i < j (i outer) and the flat positions in ``A`` (P, 2n) of their four entries."""
    iu, ju = np.triu_indices(n, k=1)
    row = np.arange(iu.size) * (2 * n)
    at = np.concatenate([row + 2 * iu, row + 2 * iu + 1, row + 2 * ju, row + 2 * ju + 1])
    return iu, ju, at


@functools.lru_cache(maxsize=8)
def _per_robot_block(n: int) -> np.ndarray:
    """The boundary rows then the octagon rows of every robot (12 n, 2 n), read-only."""
    block = np.vstack([_per_robot_rows(BOUNDARY, n), _per_robot_rows(OCTAGON, n)])
    block.flags.writeable = False
    return block


def _per_robot_rows(normals: np.ndarray, n: int) -> np.ndarray:
    """Rows ``normal . v_i`` of every normal (K, 2) for every robot i: (K n, 2 n), robot-major."""
    k = normals.shape[0]
    robot = np.repeat(np.arange(n), k)
    tiled = np.tile(normals, (n, 1))
    a = np.zeros((k * n, 2 * n))
    rows = np.arange(k * n)
    a[rows, 2 * robot] = tiled[:, 0]
    a[rows, 2 * robot + 1] = tiled[:, 1]
    return a


class StaticPointCertificate:
    """Certify moving robots against each other, the arena walls and static points.

    Call as ``f(dxu, x, static, walls=None)``: commands (2, N) and poses (3, N) of the moving
    robots, static robots (2, M) (pass ``np.zeros((2, 0))`` for none) and wall points (2, W).
    Returns certified commands (2, N). A QP infeasible as posed is solved again with every
    barrier row at "do not approach" (counted in :attr:`fallbacks`), and later calls go straight
    to that relaxed QP until no barrier bound is negative; zeros when the relaxed QP fails too
    (counted in :attr:`failures`; :attr:`calls` counts the certificate's calls).

    Parameters
    ----------
    solve_qp : the rps API's ``barrier_certificates._solve_qp``.
    bounds : arena (x_min, x_max, y_min, y_max), m.
    params : the certificate's parameters.
    """

    def __init__(
        self,
        solve_qp: SolveQP,
        bounds: tuple[float, float, float, float],
        params: CertificateParams | None = None,
    ) -> None:
        if not callable(solve_qp):
            raise TypeError(f"solve_qp must be callable, got {solve_qp!r}")
        b = tuple(float(v) for v in bounds)
        if len(b) != 4 or not (b[0] < b[1] and b[2] < b[3]):
            raise ValueError(f"bounds must be (x_min, x_max, y_min, y_max), got {bounds!r}")
        self.solve_qp = solve_qp
        self.bounds = b
        self.params = params if params is not None else CertificateParams()
        self.calls = 0
        self.fallbacks = 0
        self.failures = 0
        self._relaxing = False
        #: a compiled solve of the certificate's QP (``rps_pivot.accel.kernel("certificate")``);
        #: ``None``: :func:`qp_rows` and ``solve_qp``
        self.kernel: CertificateKernel | None = None
        self._warm = np.zeros(0, np.int64)  # the kernel's rows active in its last answer

    def __call__(
        self, dxu: np.ndarray, x: np.ndarray, static: np.ndarray, walls: np.ndarray | None = None
    ) -> np.ndarray:
        dxu = np.asarray(dxu, float)
        x = np.asarray(x, float)
        static = np.asarray(static, float).reshape(2, -1)
        walls = None if walls is None else np.asarray(walls, float).reshape(2, -1)
        n = x.shape[1]
        if dxu.shape != (2, n) or x.shape[0] != 3:
            raise ValueError(f"expected dxu (2, N) and x (3, N), got {dxu.shape} and {x.shape}")
        if n == 0:
            return dxu.copy()
        ell = self.params.projection_distance
        cs = np.cos(x[2]), np.sin(x[2])  # for project and unproject
        points, vhat = project(x, dxu, ell, cs)
        self.calls += 1
        rows: list = []  # qp_rows' (A, b), once built
        qp = (points, vhat, static, walls, rows)
        # While relaxing, the relaxed QP is the one posed: without a negative bound the two are
        # one QP, and with one, proving infeasibility again each step is the expensive part.
        v, relaxes = self._solve_qp(*qp, floor=self._relaxing)
        if self._relaxing:
            if v is not None and relaxes:
                self.fallbacks += 1
            elif v is not None:
                self._relaxing = False
        elif v is None and relaxes:
            # Infeasible as posed (e.g. a crowd wedged round the still pivot, every pair a
            # hair inside its radius). Solve with every barrier row at "do not approach"
            # (bound floored at 0, the speed octagon kept): feasible, and robots may still
            # slide along each other instead of freezing for good. The certificate stays in
            # this mode while any bound is negative.
            v, _ = self._solve_qp(*qp, floor=True)
            if v is not None:
                self.fallbacks += 1
                self._relaxing = True
        if v is None:  # the relaxed QP failed, or there was nothing to relax
            self.failures += 1
            return np.zeros((2, n))
        return unproject(x, v, ell, cs)

    def _solve_qp(self, points, vhat, static, walls, rows: list, floor: bool):
        """The certified velocities (2, N) or None, and whether a barrier bound is below 0:
        by the kernel, or by :func:`qp_rows` (cached in ``rows``) and ``solve_qp``."""
        n = points.shape[1]
        if self.kernel is not None and not rows:
            got = self.kernel(
                points, vhat, static, walls, self.bounds, self.params, floor, self._warm
            )
            if got.settled:
                self._warm = got.active
                return got.v, got.relaxes
        if not rows:
            rows.append(qp_rows(points, static, self.bounds, self.params, walls))
        a, b = rows[0]
        barrier = b.size - 8 * n
        relaxes = not bool((b[:barrier] >= 0.0).all())  # a bound below 0 (or NaN)
        if floor and relaxes:
            b = b.copy()
            np.maximum(b[:barrier], 0.0, out=b[:barrier])
        return self._solve(n, vhat, a, b), relaxes

    def _solve(self, n: int, vhat: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        try:
            v = self.solve_qp(n, vhat, a, b)
        except (ArithmeticError, ValueError):
            return None
        if v is None:
            return None
        v = np.asarray(v, float)
        return v.reshape(2, n) if np.isfinite(v).all() else None


class KernelAnswer(NamedTuple):
    """A :data:`CertificateKernel`'s answer."""

    v: np.ndarray | None  # (2, N) certified velocities; None: the QP is infeasible
    relaxes: bool  # some barrier bound (pair, static point or wall) is below 0 (or NaN)
    settled: bool  # False: the answer misses a row by more than rounding (the numpy path then)
    active: np.ndarray  # the kernel's keys of the rows active in ``v``, to start from next time


#: ``kernel(points, vhat, static, walls, bounds, params, floor, warm) -> KernelAnswer``: the
#: projection of ``vhat`` onto the certificate's rows (:func:`qp_rows`, every barrier bound
#: floored at 0 with ``floor``), solved exactly, starting from the rows ``warm`` (the last
#: answer's ``active``)
CertificateKernel = Callable[..., KernelAnswer]


#: the pivot's collision centre sits this far ahead of its pose (as the certificate projects)
PIVOT_PROJECTION = 0.03


class CentralFilter:
    """``cbf``: the barrier certificate over the moving robots (:class:`StaticPointCertificate`).

    The pivot (holding its station; certified with the planets while it is led on) and held
    robots are static points for the certificate, held still (the testbed's own certificate
    would let them "move away"), so it never pushes them; so are the points where the distance
    sensors see unknown obstacles, as wall points (a wall is not a robot: the certificate's
    smaller wall radius). A failed QP stops the moving robots (counted).
    """

    def __init__(self, setup: FilterSetup) -> None:
        if setup.solve_qp is None:
            raise ValueError("safety='cbf' needs the rps API's solve_qp (RpsApi.solve_qp)")
        self.certificate = StaticPointCertificate(setup.solve_qp, setup.bounds)
        self.certificate.kernel = setup.kernel

    def certify(self, step: FilterStep) -> np.ndarray:
        dxu, x = step.dxu, step.x
        moving = ~step.still
        moving[0] = step.herding  # the pivot (robot 0) on the move is certified too
        certified = moving.nonzero()[0]
        if not certified.size:
            return dxu
        held = x.take((~moving).nonzero()[0], axis=1)
        static = np.empty((2, held.shape[1]))
        np.add(held[0], PIVOT_PROJECTION * np.cos(held[2]), out=static[0])
        np.add(held[1], PIVOT_PROJECTION * np.sin(held[2]), out=static[1])
        walls = None
        if step.distances is not None and step.endpoints is not None:
            ends = np.asarray(step.endpoints, float)  # (2, 7, N)
            pts = ends[:, np.isfinite(ends).all(axis=0) & (step.distances >= 0)]
            # hits on robots are the robots themselves, already in the certificate
            gap = pts[:, :, None] - x[:2, None, :]
            on_robot = ((gap**2).sum(axis=0) <= ROBOT_HIT_RADIUS**2).any(axis=1)
            walls = pts[:, ~on_robot]
        out = dxu.copy()
        out[:, certified] = self.certificate(
            dxu.take(certified, axis=1), x.take(certified, axis=1), static, walls
        )
        return out

    def sent(self, dxu: np.ndarray, robots: np.ndarray) -> None:
        return None

    def counts(self) -> dict[str, int | None]:
        return {
            "qp_failures": self.certificate.failures,
            "qp_fallbacks": self.certificate.fallbacks,
        }
