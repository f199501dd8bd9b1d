"""The mission's certificate (obstacle points held still) and the wheel limit of its commands."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rps_pivot.mission.commands import WHEEL_MARGIN, limit_wheels, wheel_speeds
from rps_pivot.model.safety import CertificateParams, StaticPointCertificate, project, qp_rows

BOUNDS = (-1.6, 1.6, -1.0, 1.0)
WHEEL_RADIUS, BASE_LENGTH, MAX_WHEEL = 0.016, 0.11, 0.2 / 0.016


@pytest.fixture
def solve_qp():
    from robotarium_shim.utilities.barrier_certificates import _solve_qp

    return _solve_qp


def test_rows_match_a_hand_built_case():
    # robot 0 at the origin facing +x, robot 1 at (0.5, 0) facing +y; l = 0.03, r = 0.18
    x = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, math.pi / 2]])
    points, _ = project(x, np.zeros((2, 2)), 0.03)
    np.testing.assert_allclose(points, [[0.03, 0.5], [0.0, 0.03]], atol=1e-15)
    near, far = [0.03, 0.25], [1.5, -0.9]  # 0.25 m from robot 0's point; far from both
    a, b = qp_rows(points, np.array([near, far]).T, BOUNDS, CertificateParams())
    r, g = 0.18, 150.0
    assert a.shape == (1 + 1 + 8 + 16, 4)
    # the pair: e = p0 - p1 = (-0.47, -0.03)
    np.testing.assert_allclose(a[0], [0.94, 0.06, -0.94, -0.06], atol=1e-12)
    assert b[0] == pytest.approx(g * (0.47**2 + 0.03**2 - r * r) ** 3, rel=1e-12)
    # robot 0 against the near point, in full (its velocity held at zero): e = (0, -0.25)
    np.testing.assert_allclose(a[1], [0.0, 0.5, 0.0, 0.0], atol=1e-12)
    assert b[1] == pytest.approx(g * (0.25**2 - r * r) ** 3, rel=1e-12)
    # the far point and robot 1 vs the near point cannot bind (bound >= 2 |e| 0.2): no rows
    # boundary rows of robot 0 (+y, -y, +x, -x) with margin r/2 and gain 0.4 gamma
    np.testing.assert_allclose(a[2:6, :2], [[0, 1], [0, -1], [1, 0], [-1, 0]])
    assert not a[2:6, 2:].any()
    kb = 0.4 * g
    np.testing.assert_allclose(
        b[2:6], kb * np.array([1 - 0.09, 1 - 0.09, 1.6 - 0.09 - 0.03, 0.03 + 1.6 - 0.09]) ** 3
    )
    np.testing.assert_allclose(b[6:10], kb * np.array([0.97 - 0.09, 1.03 - 0.09, 1.01, 2.01]) ** 3)
    # octagon: normals every 45 degrees from +x, bound 0.2 cos(pi/8)
    angles = np.arange(8) * math.pi / 4
    np.testing.assert_allclose(a[10:18, :2], np.c_[np.cos(angles), np.sin(angles)], atol=1e-15)
    np.testing.assert_allclose(a[18:26, 2:], np.c_[np.cos(angles), np.sin(angles)], atol=1e-15)
    np.testing.assert_allclose(b[10:], 0.2 * math.cos(math.pi / 8))


def _drive_at_point(certify, steps: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """A robot at 0.2 m/s straight at a point: (projected gap, speed) per step."""
    x = np.array([[-0.5], [0.0], [0.0]])
    point = np.array([[0.3], [0.0]])
    gaps, speeds = [], []
    for _ in range(steps):
        u = certify(np.array([[0.2], [0.0]]), x)
        gaps.append(float(np.hypot(*(project(x, u, 0.03)[0] - point))[0]))
        speeds.append(float(u[0, 0]))
        x = x + 0.033 * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
    return np.array(gaps), np.array(speeds)


def test_static_point_stops_a_robot_before_the_radius_unlike_the_testbed_semantics(solve_qp):
    point = np.array([[0.3], [0.0]])
    ours = StaticPointCertificate(solve_qp, BOUNDS)
    gaps, speeds = _drive_at_point(lambda u, x: ours(u, x, point))
    r = CertificateParams().radius
    # it brakes hard well before the safety radius and creeps (< 1.5 cm/s) after 150 steps
    assert gaps.min() > r + 0.05
    assert speeds[np.argmax(gaps < 0.28)] < 0.04 and speeds[-1] < 0.015
    assert ours.failures == 0 and ours.calls == 150

    # The testbed's semantics: the point is one more agent whose velocity is free; the robot
    # keeps about half its speed down to a projected gap of 0.19 m, and on through the radius.
    def testbed(u, x):
        pts, vhat = project(x, u, 0.03)
        a, b = qp_rows(np.hstack([pts, point]), np.zeros((2, 0)), BOUNDS, CertificateParams())
        v = solve_qp(2, np.hstack([vhat, np.zeros((2, 1))]), a, b)
        c, s = math.cos(x[2, 0]), math.sin(x[2, 0])
        return np.array([[c * v[0, 0] + s * v[1, 0]], [(-s * v[0, 0] + c * v[1, 0]) / 0.03]])

    t_gaps, t_speeds = _drive_at_point(testbed)
    assert t_gaps.min() < r - 0.05
    assert t_speeds[np.argmax(t_gaps < 0.2)] > 0.08


def test_wall_points_take_the_smaller_wall_radius_after_the_static_robots(solve_qp):
    # robot at the origin facing +x: projected point (0.03, 0); a static robot and a wall point
    # both 0.2 m from it; the wall radius is wall_clearance + l = 0.13 (robot pairs: 0.18)
    params = CertificateParams()
    assert params.wall_radius == pytest.approx(0.10 + 0.03)
    x = np.array([[0.0], [0.0], [0.0]])
    points, _ = project(x, np.zeros((2, 1)), 0.03)
    robot, wall = np.array([[0.23], [0.0]]), np.array([[0.03], [0.2]])
    a, b = qp_rows(points, robot, BOUNDS, params, wall)
    g = params.barrier_gain
    assert a.shape == (2 + 4 + 8, 2)
    np.testing.assert_allclose(a[:2], [[0.4, 0.0], [0.0, 0.4]], atol=1e-12)
    np.testing.assert_allclose(b[:2], g * (0.2**2 - np.array([0.18, 0.13]) ** 2) ** 3, rtol=1e-12)
    # driven straight at a wall point, a robot stops outside the wall radius, nearer than it
    # stops before a static robot at the same place
    cert = StaticPointCertificate(solve_qp, BOUNDS)
    point = np.array([[0.3], [0.0]])
    wall_gaps, wall_speeds = _drive_at_point(lambda u, x: cert(u, x, np.zeros((2, 0)), point))
    robot_gaps, _ = _drive_at_point(lambda u, x: cert(u, x, point))
    assert params.wall_radius < wall_gaps.min() < robot_gaps.min() - 0.02
    assert wall_speeds[-1] < 0.015 and cert.failures == 0


def test_failed_qp_stops_the_robots_and_is_counted():
    calls = []

    def failing(n, vhat, a, b):
        calls.append((n, vhat.shape, a.shape, b.shape))
        return None

    cert = StaticPointCertificate(failing, BOUNDS)
    x = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 1.0]])
    out = cert(np.array([[0.1, 0.2], [0.5, -0.5]]), x, np.zeros((2, 0)))
    np.testing.assert_array_equal(out, np.zeros((2, 2)))
    assert cert.failures == 1 and cert.calls == 1 and cert.fallbacks == 0
    # every bound >= 0: nothing to relax, so the QP as posed is the only solve
    assert calls == [(2, (2, 2), (1 + 8 + 16, 4), (25,))]
    # a pair inside its radius (a negative bound): once more with "do not approach" rows
    calls.clear()
    near = np.array([[0.0, 0.1], [0.0, 0.0], [0.0, 1.0]])
    cert(np.array([[0.1, 0.2], [0.5, -0.5]]), near, np.zeros((2, 0)))
    assert len(calls) == 2 and cert.failures == 2


def test_a_stalled_feasible_qp_still_gets_an_answer():
    # Recorded from a Sc. 2 N = 16 run (paper profile, seed 0): 15 planets crowding the still
    # pivot, every bound > 0. A tight-tolerance OSQP solve stalled on it (20,000 iterations) and
    # the zero command kept the same QP for 10,000 steps; the exact solve answers it.
    from robotarium_shim._sim.barrier_qp import EXACT_TOLERANCE
    from robotarium_shim._sim.settings import use_settings
    from robotarium_shim.utilities.barrier_certificates import _solve_qp

    data = np.load(Path(__file__).parent / "data" / "osqp_stalled_qp.npz")
    n, vhat, a, b = int(data["n"]), data["vhat"], data["a"], data["b"]
    assert b.min() > 0.0
    with use_settings(solver="osqp"):
        v = _solve_qp(n, vhat, a, b)
    assert v is not None
    assert np.max((a @ v.reshape(-1, order="F") - b) / np.linalg.norm(a, axis=1)) <= EXACT_TOLERANCE
    with use_settings(solver="testbed"):
        w = _solve_qp(n, vhat, a, b)
    np.testing.assert_allclose(v, w, atol=1e-3)  # cvxopt's loose answer


def test_infeasible_qp_falls_back_to_do_not_approach(solve_qp):
    # two robots whose projected points are well inside the radius, and a static point
    # crowding one of them: separating at the barrier's rate is beyond the speed limit
    x = np.array([[0.0, 0.06], [0.0, 0.0], [0.0, math.pi]])
    static = np.array([[-0.08], [0.0]])
    params = CertificateParams()
    points, vhat = project(x, np.array([[0.2, 0.2], [0.0, 0.0]]), params.projection_distance)
    a, b = qp_rows(points, static, BOUNDS, params)
    assert solve_qp(2, vhat, a, b) is None  # infeasible as posed
    cert = StaticPointCertificate(solve_qp, BOUNDS)
    out = cert(np.array([[0.2, 0.2], [0.0, 0.0]]), x, static)
    assert cert.fallbacks == 1 and cert.failures == 0
    # no pair and no robot-static gap closes (first order): every barrier row holds with b = 0
    v = np.vstack([np.cos(x[2]) * out[0], np.sin(x[2]) * out[0]])
    v += params.projection_distance * out[1] * np.vstack([-np.sin(x[2]), np.cos(x[2])])
    flat = v.T.reshape(-1)
    barrier = a[: b.size - 16]
    assert np.all(barrier @ flat <= np.maximum(b[: b.size - 16], 0.0) + 1e-6)


def test_relaxed_mode_lasts_while_a_bound_is_negative(solve_qp):
    # after a fallback, calls with a negative barrier bound skip the (infeasible) QP as posed;
    # the first call with every bound >= 0 solves the QP as posed again
    seen = []

    def counting(n, vhat, a, b):
        seen.append(float(b.min()))
        return solve_qp(n, vhat, a, b)

    x = np.array([[0.0, 0.06], [0.0, 0.0], [0.0, math.pi]])
    static = np.array([[-0.08], [0.0]])
    cmd = np.array([[0.2, 0.2], [0.0, 0.0]])
    cert = StaticPointCertificate(counting, BOUNDS)
    cert(cmd, x, static)
    assert len(seen) == 2 and seen[0] < 0.0 and seen[1] >= 0.0  # as posed, then relaxed
    again = cert(cmd, x, static)
    assert len(seen) == 3 and seen[2] >= 0.0 and cert.fallbacks == 2  # relaxed only
    np.testing.assert_allclose(again, cert(cmd, x, static), atol=1e-9)
    far = np.array([[-0.6, 0.6], [0.0, 0.0], [0.0, math.pi]])
    cert(cmd, far, np.zeros((2, 0)))
    assert len(seen) == 5 and seen[4] >= 0.0 and cert.fallbacks == 3  # as posed (feasible)
    cert(cmd, x, static)
    assert len(seen) == 7 and seen[5] < 0.0  # out of the relaxed mode: as posed first again


def test_certificate_rejects_bad_input():
    with pytest.raises(ValueError, match="bounds"):
        StaticPointCertificate(lambda *a: None, (1.0, -1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="barrier_gain"):
        CertificateParams(barrier_gain=0.0)
    cert = StaticPointCertificate(lambda *a: None, BOUNDS)
    with pytest.raises(ValueError, match="expected dxu"):
        cert(np.zeros((2, 3)), np.zeros((3, 2)), np.zeros((2, 0)))


def _testbed_actuator_hits(dxu: np.ndarray) -> int:
    """Commands the testbed counts: its exact arithmetic, abs > MAX_WHEEL_VELOCITY."""
    v, w = dxu[0], dxu[1]
    left = (1 / (2 * WHEEL_RADIUS)) * (2 * v - BASE_LENGTH * w)
    right = (1 / (2 * WHEEL_RADIUS)) * (2 * v + BASE_LENGTH * w)
    return int(np.count_nonzero((np.abs(left) > MAX_WHEEL) | (np.abs(right) > MAX_WHEEL)))


def test_limit_wheels_stays_strictly_inside_the_testbed_limit():
    rng = np.random.default_rng(0)
    # commands far over the limit, near it, and exactly at it by another formula
    raw = np.vstack([rng.uniform(-0.4, 0.4, 200_000), rng.uniform(-8.0, 8.0, 200_000)])
    wheel = np.array([MAX_WHEEL, MAX_WHEEL])
    at_limit = np.vstack([(wheel.mean()) * WHEEL_RADIUS, np.zeros(1)])  # 0.2 m/s straight
    raw = np.hstack([raw, at_limit, raw * 1e-3])
    assert _testbed_actuator_hits(raw) > 1000
    out = limit_wheels(raw, MAX_WHEEL, WHEEL_RADIUS, BASE_LENGTH)
    assert _testbed_actuator_hits(out) == 0
    peak = np.abs(wheel_speeds(out, WHEEL_RADIUS, BASE_LENGTH)).max(axis=0)
    assert peak.max() <= WHEEL_MARGIN * MAX_WHEEL * (1 + 1e-12)
    # the curvature is kept; commands inside the margin are untouched
    inside = np.abs(wheel_speeds(raw, WHEEL_RADIUS, BASE_LENGTH)).max(axis=0) <= 0.98 * MAX_WHEEL
    np.testing.assert_array_equal(out[:, inside], raw[:, inside])
    scaled = ~inside & (np.abs(raw[0]) > 1e-9)
    np.testing.assert_allclose(
        out[1, scaled] / out[0, scaled], raw[1, scaled] / raw[0, scaled], rtol=1e-12
    )


GOLDEN = Path(__file__).parent / "data" / "golden" / "certificates.npz"


def test_rows_reproduce_the_testbed_certificate_without_obstacles():
    # The testbed's create_uni_barrier_certificate_with_boundary() outputs recorded on the public
    # simulator (cases without obstacle points): same rows + its cvxopt settings -> same answer.
    pytest.importorskip("cvxopt")
    from robotarium_shim._sim.settings import use_settings
    from robotarium_shim.utilities.barrier_certificates import _solve_qp

    data = np.load(GOLDEN)
    cert = StaticPointCertificate(_solve_qp, BOUNDS)
    checked = 0
    with use_settings(solver="testbed"):
        for n in (2, 6, 16):
            x, dxu = data[f"uni_boundary_n{n}_x"], data[f"uni_boundary_n{n}_dxu"]
            out, obstacles = data[f"uni_boundary_n{n}_out"], data[f"uni_boundary_n{n}_obstacles"]
            for c in range(x.shape[0]):
                if np.isnan(obstacles[c]).all():
                    got = cert(dxu[c], x[c], np.zeros((2, 0)))
                    np.testing.assert_allclose(got, out[c], atol=1e-4, err_msg=f"n={n} case {c}")
                    checked += 1
    assert checked == 120 and cert.failures == 0
