"""The compiled certificate QP against numpy's: qp_rows solved by the shim's solve_qp_exact."""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_shim.utilities._barrier_qp import solve_qp_exact
from rps_pivot.model.safety import CertificateParams, StaticPointCertificate, qp_rows

BOUNDS = (-1.5, 1.5, -1.5, 1.5)
NO_WARM = np.zeros(0, np.int64)


def _numpy(points, vhat, static, walls, params, floor):
    a, b = qp_rows(points, static, BOUNDS, params, walls)
    barrier = b.size - 8 * points.shape[1]
    relaxes = not (b[:barrier] >= 0.0).all()
    if floor:
        b = b.copy()
        b[:barrier] = np.maximum(b[:barrier], 0.0)
    return solve_qp_exact(points.shape[1], vhat, a, b), relaxes


def _case(rng, n):
    """Crowds (pairs inside their radius: negative bounds, infeasible QPs), spread teams, robots
    on and beyond the arena's walls, coincident points, static robots and wall points."""
    spread = rng.choice([0.15, 0.4, 1.0, 1.6])
    points = rng.uniform(-spread, spread, (2, n))
    if n > 1 and rng.random() < 0.1:
        points[:, 1] = points[:, 0]  # a zero row (and a negative bound)
    static = rng.uniform(-spread, spread, (2, int(rng.integers(0, 3))))
    walls = None if rng.random() < 0.5 else rng.uniform(-spread, spread, (2, int(rng.integers(4))))
    vhat = rng.normal(0.0, rng.choice([0.05, 0.15, 0.4]), (2, n))
    return points, vhat, static, walls


@pytest.mark.parametrize("n", [1, 2, 5, 16, 40])
def test_kernel_is_the_numpy_projection(n):
    pytest.importorskip("numba")
    from rps_pivot.accel import certificate_kernel

    kernel = certificate_kernel()
    assert kernel is not None
    rng = np.random.default_rng(n)
    seen = {"projected": 0, "feasible vhat": 0, "infeasible": 0, "relaxes": 0, "warm": 0}
    warm = NO_WARM
    for k in range(300 if n < 40 else 60):
        params = CertificateParams() if k % 3 else CertificateParams(barrier_gain=40.0)
        points, vhat, static, walls = _case(rng, n)
        floor = bool(rng.random() < 0.3)
        got = kernel(points, vhat, static, walls, BOUNDS, params, floor, warm)
        want, relaxes = _numpy(points, vhat, static, walls, params, floor)
        assert got.relaxes == relaxes
        if not got.settled:  # the numpy path answers instead: allowed, but rare
            seen["unsettled"] = seen.get("unsettled", 0) + 1
            continue
        assert (got.v is None) == (want is None), k
        if want is None:
            seen["infeasible"] += 1
            continue
        np.testing.assert_allclose(got.v, want, rtol=0.0, atol=1e-9, err_msg=f"case {k}")
        seen["feasible vhat" if np.array_equal(got.v, vhat) else "projected"] += 1
        seen["relaxes"] += relaxes
        seen["warm"] += warm.size > 0
        warm = got.active if k % 2 else NO_WARM  # half the solves start from the last rows
    assert seen.get("unsettled", 0) <= 3, seen
    for branch, count in seen.items():
        exempt = {"unsettled"} | ({"infeasible"} if n == 1 else set())
        if branch not in exempt | ({"feasible vhat"} if n > 5 else set()):  # big teams: never
            assert count > 0, (branch, seen)


def test_certificate_with_the_kernel_gives_the_numpy_commands():
    """The certificate's relaxed mode and counters are the same either way."""
    pytest.importorskip("numba")
    from robotarium_shim.utilities.barrier_certificates import _solve_qp
    from rps_pivot.accel import certificate_kernel

    rng = np.random.default_rng(1)
    plain = StaticPointCertificate(_solve_qp, BOUNDS)
    fast = StaticPointCertificate(_solve_qp, BOUNDS)
    fast.kernel = certificate_kernel()
    for _ in range(200):
        x = np.vstack([rng.uniform(-0.3, 0.3, (2, 8)), rng.uniform(-np.pi, np.pi, 8)])
        dxu = np.vstack([rng.uniform(-0.2, 0.2, 8), rng.uniform(-2.0, 2.0, 8)])
        static = rng.uniform(-0.3, 0.3, (2, 1))
        np.testing.assert_allclose(fast(dxu, x, static), plain(dxu, x, static), atol=1e-8)
    assert (fast.calls, fast.fallbacks, fast.failures) == (
        plain.calls,
        plain.fallbacks,
        plain.failures,
    )
    assert plain.fallbacks > 0
