"""Barrier certificates (robotarium_shim.utilities.barrier_certificates) against the QP's math."""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest

from robotarium_shim._sim.deprecation import reset_warned
from robotarium_shim.utilities import barrier_certificates as bc
from robotarium_shim.utilities.controllers import create_uni_position_controller

BOUNDARY = np.array([-1.2, 1.2, -0.9, 0.9])
R = 0.15
GAMMA = 100.0
LIMIT = 0.2
OCT_NORMALS = np.array([[np.cos(k * np.pi / 4), np.sin(k * np.pi / 4)] for k in range(8)])


def _feasible_positions(n: int, gen: np.random.Generator, min_gap: float) -> np.ndarray:
    """Dart throwing: n points inside BOUNDARY shrunk by r/2 + 1 cm, pairwise > r + min_gap."""
    lo = BOUNDARY[[0, 2]] + R / 2 + 0.01
    hi = BOUNDARY[[1, 3]] - R / 2 - 0.01
    pts = np.empty((0, 2))
    for _ in range(100_000):
        p = gen.uniform(lo, hi)
        if pts.shape[0] == 0 or np.min(np.linalg.norm(pts - p, axis=1)) > R + min_gap:
            pts = np.vstack([pts, p])
            if pts.shape[0] == n:
                return pts.T
    raise AssertionError("test configuration generator did not place every robot")


def _nominal(n: int, gen: np.random.Generator) -> np.ndarray:
    """Random commands; about a quarter of the robots ask for more than the speed limit."""
    ang = gen.uniform(-np.pi, np.pi, n)
    speed = LIMIT * np.where(gen.random(n) < 0.25, gen.uniform(1.0, 2.0, n), gen.random(n))
    return speed * np.vstack([np.cos(ang), np.sin(ang)])


class _CvxpyQP:
    """The QP written from its definition, as a parametrised cvxpy problem (Clarabel)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.I, self.J = np.triu_indices(n, 1)
        self.V = cp.Variable((2, n))
        self.vhat = cp.Parameter((2, n))
        self.ex = cp.Parameter(self.I.size)
        self.ey = cp.Parameter(self.I.size)
        self.b = cp.Parameter(self.I.size)
        self.ux = cp.Parameter(n)
        self.lx = cp.Parameter(n)
        self.uy = cp.Parameter(n)
        self.ly = cp.Parameter(n)
        V = self.V
        dvx = V[0, self.I] - V[0, self.J]
        dvy = V[1, self.I] - V[1, self.J]
        cons = [
            -2 * (cp.multiply(self.ex, dvx) + cp.multiply(self.ey, dvy)) <= self.b,
            V[1] <= self.uy,
            -V[1] <= self.ly,
            V[0] <= self.ux,
            -V[0] <= self.lx,
        ]
        cons += [OCT_NORMALS[k] @ V <= LIMIT * np.cos(np.pi / 8) for k in range(8)]
        self.prob = cp.Problem(cp.Minimize(cp.sum_squares(V - self.vhat)), cons)

    def solve(self, x: np.ndarray, vhat: np.ndarray) -> np.ndarray:
        e = x[:, self.I] - x[:, self.J]
        h = np.sum(e * e, axis=0) - R**2
        self.ex.value, self.ey.value = e[0], e[1]
        self.b.value = GAMMA * h**3
        xmin, xmax, ymin, ymax = BOUNDARY
        self.uy.value = 0.4 * GAMMA * (ymax - R / 2 - x[1]) ** 3
        self.ly.value = 0.4 * GAMMA * (x[1] - ymin - R / 2) ** 3
        self.ux.value = 0.4 * GAMMA * (xmax - R / 2 - x[0]) ** 3
        self.lx.value = 0.4 * GAMMA * (x[0] - xmin - R / 2) ** 3
        self.vhat.value = vhat
        self.prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        assert self.prob.status == cp.OPTIMAL
        return self.V.value


def _max_violation(x: np.ndarray, v: np.ndarray) -> float:
    """Largest violation of any constraint, each divided by the norm of its normal (m/s)."""
    n = x.shape[1]
    viol = []
    if n > 1:
        i, j = np.triu_indices(n, 1)
        e = x[:, i] - x[:, j]
        d = np.linalg.norm(e, axis=0)
        h = d**2 - R**2
        lhs = -2 * np.sum(e * (v[:, i] - v[:, j]), axis=0)
        viol.append((lhs - GAMMA * h**3) / (2 * np.sqrt(2) * d))
    xmin, xmax, ymin, ymax = BOUNDARY
    viol += [
        v[1] - 0.4 * GAMMA * (ymax - R / 2 - x[1]) ** 3,
        -v[1] - 0.4 * GAMMA * (x[1] - ymin - R / 2) ** 3,
        v[0] - 0.4 * GAMMA * (xmax - R / 2 - x[0]) ** 3,
        -v[0] - 0.4 * GAMMA * (x[0] - xmin - R / 2) ** 3,
        (OCT_NORMALS @ v - LIMIT * np.cos(np.pi / 8)).ravel(),
    ]
    return float(np.max(np.concatenate(viol)))


def _clip(v: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(v, axis=0)
    return v * np.minimum(1.0, LIMIT / np.maximum(norms, 1e-300))


@pytest.mark.parametrize("n", [2, 6, 16, 50])
def test_si_with_boundary_matches_cvxpy_and_meets_constraints(n: int) -> None:
    gen = np.random.default_rng(1000 + n)
    cert = bc.create_si_barrier_certificate_with_boundary(
        safety_radius=R, barrier_gain=GAMMA, magnitude_limit=LIMIT, boundary_points=BOUNDARY
    )
    ref = _CvxpyQP(n)
    worst_diff = worst_viol = 0.0
    active = 0
    for _ in range(200):
        x = _feasible_positions(n, gen, min_gap=gen.uniform(0.002, 0.03 if n >= 50 else 0.1))
        dxi = _nominal(n, gen)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            v = cert(dxi, x)
        # The testbed puts the nominal into the QP as it is (no clipping first).
        v_ref = ref.solve(x, dxi)
        worst_diff = max(worst_diff, float(np.max(np.abs(v - v_ref))))
        worst_viol = max(worst_viol, _max_violation(x, v))
        active += int(np.max(np.abs(v - _clip(dxi))) > 1e-3)
    assert worst_viol <= 1e-5 * LIMIT
    assert worst_diff <= 1e-3
    # The configurations exercise the constraints (not just the unconstrained optimum).
    assert active >= 50
    assert cert.stats.calls == 200 and cert.stats.failures == 0
    assert cert.stats.solve_seconds > 0.0


def test_si_without_boundary_matches_projection_for_two_robots() -> None:
    # Two robots approaching head-on: the only active constraint is the pair row, so the
    # solution is the projection of v_hat onto that half-plane (closed form).
    cert = bc.create_si_barrier_certificate(safety_radius=R, barrier_gain=GAMMA)
    x = np.array([[0.0, 0.2], [0.0, 0.0]])
    vhat = np.array([[0.1, -0.1], [0.0, 0.0]])
    v = cert(vhat, x)
    e = x[:, 0] - x[:, 1]
    a = np.concatenate([-2 * e, 2 * e])
    b = GAMMA * (e @ e - R**2) ** 3
    w = vhat.ravel(order="F")
    w_star = w - max(0.0, a @ w - b) / (a @ a) * a
    # within the certificate's bound back-off (3e-5 x the speed limit)
    np.testing.assert_allclose(v.ravel(order="F"), w_star, atol=1e-5)
    assert a @ v.ravel(order="F") <= b


def _swap_run(steps: int, cert, n: int = 20):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = np.vstack([1.3 * np.cos(t), 0.8 * np.sin(t), t + np.pi])
    goals = -x[:2]
    ctrl = create_uni_position_controller()
    i, j = np.triu_indices(n, 1)
    too_close = out_of_bounds = 0
    start = np.linalg.norm(goals - x[:2], axis=0).mean()
    for _ in range(steps):
        dxu = cert(ctrl(x, goals), x)
        th = x[2]
        x = x + 0.033 * np.vstack([dxu[0] * np.cos(th), dxu[0] * np.sin(th), dxu[1]])
        centres = x[:2] + 0.025 * np.vstack([np.cos(x[2]), np.sin(x[2])])
        d = np.linalg.norm(centres[:, i] - centres[:, j], axis=0)
        too_close += int(np.sum(d <= 0.135))
        outside = (np.abs(x[0]) > 1.6) | (np.abs(x[1]) > 1.0)
        out_of_bounds += int(np.any(outside))
    end = np.linalg.norm(goals - x[:2], axis=0).mean()
    return too_close, out_of_bounds, start, end


def test_twenty_robot_antipodal_swap_has_no_collisions_or_exits() -> None:
    cert = bc.create_uni_barrier_certificate_with_boundary()
    too_close, out_of_bounds, start, end = _swap_run(3000, cert)
    assert too_close == 0
    assert out_of_bounds == 0
    assert end < 0.25 * start  # the swap makes progress rather than freezing
    assert cert.stats.failures == 0


def test_fewer_than_two_robots_returns_input_unchanged() -> None:
    for f in (
        bc.create_si_barrier_certificate(),
        bc.create_si_barrier_certificate_with_boundary(),
    ):
        dxi = np.array([[0.3], [-0.1]])
        out = f(dxi, np.array([[0.0], [0.0]]))
        assert out is dxi
        np.testing.assert_array_equal(out, [[0.3], [-0.1]])
        empty = np.zeros((2, 0))
        assert f(empty, np.zeros((2, 0))) is empty
    for f in (
        bc.create_uni_barrier_certificate(),
        bc.create_uni_barrier_certificate_with_boundary(),
    ):
        dxu = np.array([[0.5], [4.0]])
        assert f(dxu, np.zeros((3, 1))) is dxu
        assert f.stats.calls == 0


def test_single_robot_with_obstacle_is_returned_unchanged() -> None:
    # The testbed returns the input for N < 2 robots, also when obstacle points are given.
    cert = bc.create_uni_barrier_certificate_with_boundary()
    dxu = np.array([[0.2], [0.0]])
    assert cert(dxu, np.zeros((3, 1)), np.array([[0.2], [0.0]])) is dxu
    assert cert.stats.calls == 0
    with pytest.raises(ValueError, match="obstacles"):
        bc.create_uni_barrier_certificate()(np.zeros((2, 2)), np.zeros((3, 2)), dxu)


def _count_failures(monkeypatch) -> list[int]:
    from robotarium_shim._sim import errors

    calls: list[int] = []
    monkeypatch.setattr(errors, "record_qp_failure", lambda count=1: calls.append(count))
    return calls


def test_conflicting_bounds_warn_and_return_zeros(monkeypatch) -> None:
    calls = _count_failures(monkeypatch)
    cert = bc.create_si_barrier_certificate_with_boundary(boundary_points=BOUNDARY)
    x = np.array([[0.0, 2.5], [0.0, 0.0]])  # robot 1 far outside: must leave faster than allowed
    with pytest.warns(RuntimeWarning, match="QP failed"):
        out = cert(np.full((2, 2), 0.1), x)
    np.testing.assert_array_equal(out, np.zeros((2, 2)))
    assert cert.stats.failures == 1
    assert calls == [1]


def test_infeasible_qp_detected_by_osqp_warns_and_returns_zeros(monkeypatch) -> None:
    calls = _count_failures(monkeypatch)
    # Too close with a huge gain: the pair must separate faster than the octagon allows.
    cert = bc.create_si_barrier_certificate(safety_radius=R, barrier_gain=1e5)
    x = np.array([[0.0, 0.1, 1.0], [0.0, 0.0, 0.0]])
    with pytest.warns(RuntimeWarning, match="OSQP status"):
        out = cert(np.zeros((2, 3)), x)
    np.testing.assert_array_equal(out, np.zeros((2, 3)))
    assert cert.stats.failures == 1
    assert calls == [1]
    # The same certificate recovers on a feasible problem.
    ok = cert(np.zeros((2, 3)), np.array([[0.0, 0.5, 1.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(ok, 0.0, atol=1e-6)


def test_solver_is_set_up_once_per_size_and_stats_count() -> None:
    cert = bc.create_uni_barrier_certificate_with_boundary()
    gen = np.random.default_rng(3)
    x = np.vstack([_feasible_positions(8, gen, 0.2), gen.uniform(-np.pi, np.pi, 8)])
    for _ in range(20):
        cert(gen.uniform(-0.1, 0.1, (2, 8)), x)
    assert cert.stats.setups == 1
    cert(np.zeros((2, 5)), x[:, :5])
    assert cert.stats.setups == 2
    assert cert.stats.calls == 21
    assert cert.stats.mean_solve_seconds > 0
    assert cert.stats.last_solve_seconds > 0
    cert.stats.reset()
    assert cert.stats.calls == 0 and cert.stats.solve_seconds == 0.0


def test_bad_inputs_raise_value_error_naming_the_value() -> None:
    cert = bc.create_si_barrier_certificate()
    x = np.zeros((2, 3))
    with pytest.raises(ValueError, match="dxi"):
        cert(np.zeros((2, 4)), x)
    with pytest.raises(ValueError, match="x must be finite"):
        cert(np.zeros((2, 3)), np.array([[0.0, np.nan, 1.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="x must be"):
        cert(np.zeros((2, 3)), np.zeros(6))
    uni = bc.create_uni_barrier_certificate_with_boundary()
    with pytest.raises(ValueError, match="dxu"):
        uni(np.full((2, 3), np.nan), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="obstacles"):
        uni(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="safety_radius"):
        bc.create_si_barrier_certificate(safety_radius=-0.1)
    with pytest.raises(ValueError, match="boundary_points"):
        bc.create_si_barrier_certificate_with_boundary(boundary_points=[1.0, -1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="barrier_gain"):
        bc.create_uni_barrier_certificate(barrier_gain=float("nan"))


def test_default_boundaries_follow_the_active_arena() -> None:
    from robotarium_shim._sim.arena import get_profile
    from robotarium_shim._sim.settings import use_settings

    np.testing.assert_allclose(
        bc.create_si_barrier_certificate_with_boundary().boundary_points, [-1.7, 1.7, -1.1, 1.1]
    )
    np.testing.assert_allclose(
        bc.create_uni_barrier_certificate_with_boundary().si.boundary_points, [-1.6, 1.6, -1, 1]
    )
    with use_settings(arena="paper"):
        paper = np.array(get_profile("paper").boundaries)
        uni = bc.create_uni_barrier_certificate_with_boundary()
        si = bc.create_si_barrier_certificate_with_boundary()
    np.testing.assert_allclose(uni.si.boundary_points, paper)
    np.testing.assert_allclose(si.boundary_points, paper + np.array([-0.1, 0.1, -0.1, 0.1]))
    np.testing.assert_allclose(paper, [-1.5, 1.5, -1.5, 1.5])


def test_v2_defaults() -> None:
    si = bc.create_si_barrier_certificate()
    assert (si.safety_radius, si.barrier_gain, si.magnitude_limit) == (0.15, 100.0, 0.2)
    uni = bc.create_uni_barrier_certificate()
    assert uni.projection_distance == 0.05
    assert uni.si.safety_radius == pytest.approx(0.15 + 2 * 0.05)
    ub = bc.create_uni_barrier_certificate_with_boundary()
    assert (ub.si.barrier_gain, ub.projection_distance) == (150.0, 0.03)
    assert ub.si.safety_radius == pytest.approx(0.12 + 2 * 0.03)


def test_v1_aliases_warn_once_and_keep_v1_defaults() -> None:
    reset_warned()
    names = [
        "create_single_integrator_barrier_certificate",
        "create_single_integrator_barrier_certificate_with_boundary",
        "create_unicycle_barrier_certificate",
        "create_unicycle_barrier_certificate_with_boundary",
    ]
    for name in names:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            first = getattr(bc, name)()
            getattr(bc, name)()
        dep = [w for w in caught if issubclass(w.category, DeprecationWarning)]
        assert len(dep) == 1 and name in str(dep[0].message)
        si = first.si if hasattr(first, "si") else first
        assert si.barrier_gain == 100 and si.magnitude_limit == 0.2
        if "unicycle" in name:
            assert first.projection_distance == 0.05
            assert si.safety_radius == pytest.approx(0.12 + 0.05)  # v1: SI radius r + d
        else:
            assert si.safety_radius == 0.17
        assert (si.boundary_points is not None) == name.endswith("with_boundary")


def test_qp_failure_is_counted_by_the_live_robotarium() -> None:
    from robotarium_shim.robotarium import Robotarium

    x0 = np.array([[0.0, 0.1, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    r = Robotarium(
        number_of_robots=3,
        show_figure=False,
        sim_in_real_time=False,
        initial_conditions=x0,
        skip_initialization=True,
    )
    cert = bc.create_si_barrier_certificate(safety_radius=R, barrier_gain=1e5)
    x = r.get_poses()
    with pytest.warns(RuntimeWarning, match="QP failed"):
        cert(np.zeros((2, 3)), x[:2])
    assert r.errors.qp_failures == 1
    r.set_velocities(np.arange(3), np.zeros((2, 3)))
    r.step()
    assert r.last_step_errors.qp_failures == 1


def test_solve_qp_is_exact_by_its_optimality_conditions() -> None:
    """_solve_qp's default answer is the projection: feasible, and KKT holds to rounding."""
    from robotarium_shim._sim.barrier_qp import solve_qp_exact

    rng = np.random.default_rng(12)
    active_total = 0
    for _ in range(60):
        n, m = int(rng.integers(1, 12)), int(rng.integers(1, 80))
        a = rng.normal(size=(m, 2 * n)) * (rng.random((m, 2 * n)) < 0.3)
        b = rng.random(m) + 0.1  # v = 0 is feasible
        vhat = rng.normal(size=(2, n))
        active_total += _assert_projection(vhat, a, b, solve_qp_exact(n, vhat, a, b))
    assert active_total >= 60  # the draws do reach the constraints


def _assert_projection(vhat: np.ndarray, a: np.ndarray, b: np.ndarray, v) -> int:
    """Assert that ``v`` is the projection of ``vhat`` on ``a x <= b`` by the KKT conditions
    (feasible; ``x - vhat = -A_act^T lam``, ``lam >= 0`` on the rows that hold with equality);
    return how many rows are active."""
    from robotarium_shim._sim.barrier_qp import EXACT_TOLERANCE

    assert v is not None
    x = v.reshape(-1, order="F")
    norms = np.linalg.norm(a, axis=1)
    norms[norms == 0] = 1.0
    gap = (a @ x - b) / norms
    assert gap.max() <= EXACT_TOLERANCE
    act = np.flatnonzero(gap >= -1e-9)
    step = x - vhat.reshape(-1, order="F")
    if act.size == 0:
        assert np.abs(step).max() <= 1e-12
        return 0
    lam, *_ = np.linalg.lstsq(a[act].T, -step, rcond=None)
    assert np.abs(a[act].T @ lam + step).max() <= 1e-9
    assert lam.min() >= -1e-9
    return int(act.size)


def test_solve_qp_exact_agrees_with_cvxopt_at_tight_tolerance_and_flags_infeasible() -> None:
    pytest.importorskip("cvxopt")
    from cvxopt import matrix, solvers

    from robotarium_shim._sim.barrier_qp import solve_qp_exact

    # cvxopt's interior point may stop short of 1e-10 (status "unknown", its build and CPU
    # decide): each answer is held to the KKT conditions, and compared with cvxopt at the
    # tightest of these tolerances that cvxopt reports optimal
    tolerances = (1e-10, 1e-9, 1e-8)
    rng = np.random.default_rng(3)
    reached = []
    for _ in range(20):
        n, m = int(rng.integers(2, 8)), int(rng.integers(4, 40))
        a = rng.normal(size=(m, 2 * n))
        b = rng.random(m)
        vhat = rng.normal(size=(2, n))
        v = solve_qp_exact(n, vhat, a, b)
        _assert_projection(vhat, a, b, v)
        for tol in tolerances:
            res = solvers.qp(
                matrix(2.0 * np.eye(2 * n)),
                matrix(-2.0 * vhat.reshape(-1, order="F")),
                matrix(a),
                matrix(b),
                options={"show_progress": False, "abstol": tol, "reltol": tol, "feastol": tol},
            )
            if res["status"] == "optimal":
                reached.append(tol)
                want = np.reshape(np.array(res["x"]), (2, n), order="F")
                np.testing.assert_allclose(v, want, atol=1e4 * tol)
                break
        else:
            raise AssertionError(f"cvxopt reached none of {tolerances} on a feasible QP")
    assert reached.count(1e-10) >= 15  # most draws are compared at the tightest tolerance
    # x0 <= -1 and -x0 <= -1: no point meets both; an all-zero row with a negative bound
    a = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert solve_qp_exact(1, np.zeros((2, 1)), a, np.array([-1.0, -1.0])) is None
    assert solve_qp_exact(1, np.zeros((2, 1)), np.zeros((1, 2)), np.array([-0.1])) is None
    # a feasible vhat is its own projection, exactly
    vhat = np.array([[0.3], [-0.2]])
    np.testing.assert_array_equal(solve_qp_exact(1, vhat, a, np.array([1.0, 1.0])), vhat)
