"""The testbed-semantics certificates against what the public v2 simulator returned.

``tests/data/golden/certificates.npz`` (see ``PROVENANCE.md`` there): 360 recorded calls of
``create_uni_barrier_certificate_with_boundary()`` and ``create_uni_barrier_certificate()`` at
their defaults, failed QPs (all-zero outputs) included.

Tolerances
----------
- ``solver="testbed"`` (cvxopt at the testbed's options): the recorded outputs to 1e-4.
- ``solver="osqp"``: the same failed cases give zeros; elsewhere the velocity of each robot's
  projected point is within ``OSQP_TOLERANCE`` = 0.015 m/s of the recorded one, and every
  constraint holds to 1e-6 m/s. The recorded answers are themselves loose: cvxopt stops at
  reltol = feastol = 1e-2, and on these cases its answer is up to 0.0105 m/s from the QP's exact
  optimum (measured against cvxopt at 1e-12), while OSQP lands within 2e-4 m/s of that optimum.
  The tolerance is that measured looseness plus a margin, 7.5 % of the 0.2 m/s speed limit.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from robotarium_shim._sim.settings import use_settings
from robotarium_shim.utilities import barrier_certificates as bc

GOLDEN = Path(__file__).parent / "data" / "golden" / "certificates.npz"
OSQP_TOLERANCE = 0.015
CASES = [(kind, n) for kind in ("uni_boundary", "uni") for n in (2, 6, 16)]

pytest.importorskip("cvxopt")


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN) as z:
        return {k: z[k] for k in z.files}


def _certificate(kind: str, solver: str):
    with use_settings(solver=solver):
        if kind == "uni_boundary":
            return bc.create_uni_barrier_certificate_with_boundary()
        return bc.create_uni_barrier_certificate()


def _cases(golden, kind: str, n: int):
    x, dxu, out = (golden[f"{kind}_n{n}_{s}"] for s in ("x", "dxu", "out"))
    obstacles = golden.get(f"{kind}_n{n}_obstacles")
    for k in range(x.shape[0]):
        obs = None
        if obstacles is not None and not np.all(np.isnan(obstacles[k])):
            obs = obstacles[k]
        yield x[k], dxu[k], obs, out[k]


def _call(cert, x, dxu, obs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if obs is None:
            return cert(dxu.copy(), x.copy())
        return cert(dxu.copy(), x.copy(), obs)


def _point_velocity(dxu: np.ndarray, x: np.ndarray, ell: float) -> np.ndarray:
    c, s = np.cos(x[2]), np.sin(x[2])
    return np.vstack([c * dxu[0] - ell * s * dxu[1], s * dxu[0] + ell * c * dxu[1]])


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_testbed_solver_reproduces_the_recorded_outputs(golden, kind, n):
    cert = _certificate(kind, "testbed")
    failed = 0
    for x, dxu, obs, out in _cases(golden, kind, n):
        got = _call(cert, x, dxu, obs)
        np.testing.assert_allclose(got, out, atol=1e-4)
        failed += int(np.all(out == 0))
    assert cert.stats.failures == failed


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_osqp_fails_where_recorded_and_is_feasible_and_close_elsewhere(golden, kind, n):
    cert = _certificate(kind, "osqp")
    si = cert.si
    ell = cert.projection_distance
    worst = 0.0
    for x, dxu, obs, out in _cases(golden, kind, n):
        got = _call(cert, x, dxu, obs)
        if np.all(out == 0):
            np.testing.assert_array_equal(got, 0.0)
            continue
        assert not np.all(got == 0)
        worst = max(worst, float(np.max(np.abs(_point_velocity(got - out, x, ell)))))
        # Feasibility: the full answer (robots and obstacle agents) against every row.
        points = x[:2] + ell * np.vstack([np.cos(x[2]), np.sin(x[2])])
        nominal = _point_velocity(dxu, x, ell)
        if obs is not None:
            points = np.hstack([points, obs])
            nominal = np.hstack([nominal, np.zeros_like(obs)])
        v = si._solve(points, nominal)
        A, b = bc.testbed_rows(
            points, si.safety_radius, si.barrier_gain, si.magnitude_limit, si.boundary_points
        )
        viol = (A @ v.T.reshape(-1) - b) / np.linalg.norm(A, axis=1)
        assert np.max(viol) <= 1e-6
    assert worst <= OSQP_TOLERANCE


def test_solve_qp_uses_the_selected_solver_and_returns_none_on_failure():
    x = np.array([[0.0, 0.3], [0.0, 0.0]])
    vhat = np.array([[0.2, -0.2], [0.0, 0.0]])
    A, b = bc.testbed_rows(x, 0.15, 100.0, 0.2, None)
    with use_settings(solver="testbed"):
        v_cvx = bc._solve_qp(2, vhat, A, b)
    with use_settings(solver="osqp"):
        v_osqp = bc._solve_qp(2, vhat, A, b)
    assert v_cvx.shape == v_osqp.shape == (2, 2)
    np.testing.assert_allclose(v_osqp, v_cvx, atol=1e-2)
    assert np.all(A @ v_osqp.T.reshape(-1) <= b + 1e-6)
    # Two agents inside the radius that must separate faster than the octagon allows.
    A_bad, b_bad = bc.testbed_rows(np.array([[0.0, 0.05], [0.0, 0.0]]), 0.15, 1e5, 0.2, None)
    for solver in ("testbed", "osqp"):
        with use_settings(solver=solver):
            assert bc._solve_qp(2, vhat, A_bad, b_bad) is None


def test_row_order_and_octagon_bounds():
    x = np.array([[0.0, 0.5, -0.5], [0.0, 0.1, 0.2]])
    A, b = bc.testbed_rows(x, 0.15, 100.0, 0.2, None)
    assert A.shape == (3 + 8 * 3, 6)
    np.testing.assert_allclose(A[0, :4], [1.0, 0.2, -1.0, -0.2])  # pair (0, 1): -2e, +2e
    np.testing.assert_allclose(A[2, 2:], [-2.0, 0.2, 2.0, -0.2])  # pair (1, 2)
    oct_b = b[3:].reshape(3, 8)
    np.testing.assert_allclose(oct_b[:, 0], 0.2)
    np.testing.assert_allclose(oct_b[:, 1:], 0.2 * np.cos(np.pi / 8))
    Ab, bb = bc.testbed_rows(x, 0.15, 100.0, 0.2, np.array([-1.6, 1.6, -1.0, 1.0]))
    assert Ab.shape == (3 + 4 * 3 + 8 * 3, 6)
    np.testing.assert_allclose(Ab[3, :2], [0.0, 1.0])  # robot 0, +y wall
    np.testing.assert_allclose(bb[3], 0.4 * 100.0 * (1.0 - 0.075 - 0.0) ** 3)
    np.testing.assert_allclose(bb[15:], 0.2 * np.cos(np.pi / 8))


def _drive_at_obstacle(cert, steps: int = 200):
    """One robot (of two; the other far away) driving at 0.2 m/s straight at an obstacle point."""
    x = np.array([[-0.6, 1.2], [0.0, 0.8], [0.0, 0.0]])
    obstacle = np.array([[0.0], [0.0]])
    ell = cert.projection_distance
    trace = []
    for _ in range(steps):
        dxu = cert(np.array([[0.2, 0.0], [0.0, 0.0]]), x, obstacle)
        gap = float(np.hypot(x[0, 0] + ell * np.cos(x[2, 0]), x[1, 0] + ell * np.sin(x[2, 0])))
        trace.append((gap, float(dxu[0, 0])))
        x = x + 0.033 * np.vstack([dxu[0] * np.cos(x[2]), dxu[0] * np.sin(x[2]), dxu[1]])
    return np.array(trace)


@pytest.mark.parametrize("solver", ["osqp", "testbed"])
def test_obstacle_points_are_free_agents(solver):
    cert = _certificate("uni_boundary", solver)
    trace = _drive_at_obstacle(cert)
    gap, speed = trace[:, 0], trace[:, 1]
    # About half the nominal speed survives down to a projected gap of ~0.19 m (the QP moves
    # the obstacle "away" by the other half), and the robot does not stop there.
    approach = np.arange(gap.size) < np.flatnonzero(gap < 0.19)[0]
    band = approach & (gap <= 0.25)
    assert band.sum() >= 10
    np.testing.assert_allclose(speed[band & (gap >= 0.21)], 0.1, atol=0.015)
    assert np.all(speed[band] > 0.09)
    # Unprotected: the projected point goes inside the certified radius (0.18 m).
    assert gap.min() < cert.si.safety_radius
    # A certificate holding the point still stops the robot there instead: the same QP with the
    # obstacle's velocity fixed at zero.
    ell = cert.projection_distance
    r = cert.si.safety_radius
    point = np.array([0.19 - ell, 0.0])  # robot pose; its projected point is 0.19 m from (0, 0)
    e = point + np.array([ell, 0.0])
    h = e @ e - r * r
    closing_max = cert.si.barrier_gain * h**3 / (2 * np.linalg.norm(e))
    assert closing_max < 1e-4  # held still: the robot may close at most this fast


def test_solver_setting_and_env(monkeypatch):
    from robotarium_shim._sim.settings import current_settings

    monkeypatch.setenv("RPS_SHIM_SOLVER", "testbed")
    assert current_settings().solver == "testbed"
    assert bc.create_uni_barrier_certificate().si.solver == "testbed"
    monkeypatch.setenv("RPS_SHIM_SOLVER", "quadprog")
    with pytest.raises(ValueError, match="RPS_SHIM_SOLVER"):
        current_settings()
    monkeypatch.delenv("RPS_SHIM_SOLVER")
    assert bc.create_uni_barrier_certificate().si.solver == "osqp"


def test_current_solver_is_the_settings_solver(monkeypatch):
    """The solver read alone (on every _solve_qp call) is the one the settings resolve."""
    from robotarium_shim._sim.settings import current_settings, current_solver, use_settings

    for raw in (None, "", " TESTBED ", "osqp"):
        if raw is None:
            monkeypatch.delenv("RPS_SHIM_SOLVER", raising=False)
        else:
            monkeypatch.setenv("RPS_SHIM_SOLVER", raw)
        assert current_solver() == current_settings().solver
        with use_settings(solver="testbed"):
            assert current_solver() == current_settings().solver == "testbed"
    monkeypatch.setenv("RPS_SHIM_SOLVER", "quadprog")
    with pytest.raises(ValueError, match="RPS_SHIM_SOLVER='quadprog' is not a barrier solver"):
        current_solver()
    assert current_solver({"RPS_SHIM_SOLVER": "testbed"}) == "testbed"
