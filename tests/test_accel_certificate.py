"""The compiled certificate QP against numpy's: qp_rows solved by the shim's solve_qp_exact."""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_shim.utilities._barrier_qp import solve_qp_exact
from robotarium_shim.utilities.barrier_certificates import _solve_qp
from rps_pivot.model.safety import CertificateParams, StaticPointCertificate, qp_rows

BOUNDS = (-1.5, 1.5, -1.5, 1.5)


def _kernel():
    pytest.importorskip("numba")
    from rps_pivot.accel import kernel

    return kernel("certificate")


@pytest.mark.parametrize("n", [1, 2, 5, 16, 40])
def test_kernel_is_the_numpy_projection(n):
    """Crowds (pairs inside their radius: negative bounds, infeasible QPs), spread teams, robots
    beyond the arena's walls, coincident points (zero rows), static robots and wall points,
    posed and floored, cold and warm-started."""
    kernel, rng = _kernel(), np.random.default_rng(n)
    seen = dict.fromkeys(["kept", "projected", "infeasible", "relaxes", "warm"], 0)
    warm = np.zeros(0, np.int64)
    for k in range(300 if n < 40 else 60):
        params = CertificateParams() if k % 3 else CertificateParams(barrier_gain=40.0)
        spread = rng.choice([0.15, 0.4, 1.0, 1.6])
        points = rng.uniform(-spread, spread, (2, n))
        if n > 1 and k % 10 == 0:
            points[:, 1] = points[:, 0]
        static = rng.uniform(-spread, spread, (2, int(rng.integers(0, 3))))
        walls = None if k % 2 else rng.uniform(-spread, spread, (2, int(rng.integers(4))))
        vhat = rng.normal(0.0, rng.choice([0.05, 0.15, 0.4]), (2, n))
        floor = bool(rng.random() < 0.3)
        got = kernel(points, vhat, static, walls, BOUNDS, params, floor, warm)
        a, b = qp_rows(points, static, BOUNDS, params, walls)
        barrier = b.size - 8 * n
        assert got.relaxes == (not (b[:barrier] >= 0.0).all())
        if floor:
            b[:barrier] = np.maximum(b[:barrier], 0.0)
        want = solve_qp_exact(n, vhat, a, b)
        if not got.settled:  # then the numpy path answers: allowed, but rare
            seen["unsettled"] = seen.get("unsettled", 0) + 1
            continue
        assert (got.v is None) == (want is None), k
        seen["infeasible"] += want is None
        if want is not None:
            np.testing.assert_allclose(got.v, want, rtol=0.0, atol=1e-9, err_msg=f"case {k}")
            seen["kept" if np.array_equal(got.v, vhat) else "projected"] += 1
            seen["relaxes"] += got.relaxes
            seen["warm"] += warm.size > 0
            warm = got.active if k % 2 else warm[:0]  # half the solves start from the last rows
    assert seen.pop("unsettled", 0) <= 3
    exempt = ({"infeasible"} if n == 1 else set()) | ({"kept"} if n > 5 else set())
    assert all(count > 0 for branch, count in seen.items() if branch not in exempt), seen


def test_certificate_with_the_kernel_gives_the_numpy_commands():
    """The same commands, relaxed mode and counters either way."""
    rng = np.random.default_rng(1)
    plain, fast = (
        StaticPointCertificate(_solve_qp, BOUNDS),
        StaticPointCertificate(_solve_qp, BOUNDS),
    )
    fast.kernel = _kernel()
    for _ in range(200):
        x = np.vstack([rng.uniform(-0.3, 0.3, (2, 8)), rng.uniform(-np.pi, np.pi, 8)])
        dxu = np.vstack([rng.uniform(-0.2, 0.2, 8), rng.uniform(-2.0, 2.0, 8)])
        static = rng.uniform(-0.3, 0.3, (2, 1))
        np.testing.assert_allclose(fast(dxu, x, static), plain(dxu, x, static), atol=1e-8)
    counts = [(c.calls, c.fallbacks, c.failures) for c in (fast, plain)]
    assert counts[0] == counts[1] and plain.fallbacks > 0
