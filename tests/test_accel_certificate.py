"""The compiled QP of the mission's certificate gives project's and qp_rows' floats, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from rps_pivot.accel import ENV_VAR, certificate_kernel
from rps_pivot.model.safety import CertificateParams, StaticPointCertificate, project, qp_rows

BOUNDS = (-1.5, 1.5, -1.5, 1.5)


def _case(rng: np.random.Generator, n: int, m: int, w: int, spread: float):
    points = rng.uniform(-spread, spread, (2, n))
    if n > 2 and rng.random() < 0.5:
        points[:, 1] = points[:, 0] + rng.normal(0.0, 0.05, 2)  # a close pair
    static = rng.uniform(-spread, spread, (2, m))
    walls = None if w < 0 else points[:, rng.integers(0, n, w)] + rng.normal(0.0, 0.1, (2, w))
    return points, static, walls


@pytest.mark.parametrize("n", [1, 2, 6, 16])
def test_kernel_is_project_then_qp_rows(n):
    """Random teams, crowded and spread out, with and without static robots and wall points,
    near the arena's walls and beyond them, for two parameter sets."""
    pytest.importorskip("numba")
    kernel = certificate_kernel()
    assert kernel is not None
    rng = np.random.default_rng(n)
    binding = 0
    for step in range(300):
        params = CertificateParams() if step % 2 else CertificateParams(wall_clearance=0.2)
        m, w = int(rng.integers(0, 4)), int(rng.integers(-1, 8))
        spread = [0.3, 1.0, 1.6][step % 3]
        centres, static, walls = _case(rng, n, m, w, spread)
        x = np.vstack([centres, rng.uniform(-np.pi, np.pi, n)])
        dxu = np.vstack([rng.uniform(-0.2, 0.2, n), rng.uniform(-2.0, 2.0, n)])
        points, vhat = project(x, dxu, params.projection_distance)
        a, b = qp_rows(points, static, BOUNDS, params, walls)
        c, s = np.cos(x[2]), np.sin(x[2])
        kv, ka, kb = kernel(x, dxu, c, s, static, walls, BOUNDS, params)
        for got, want in ((kv, vhat), (ka, a), (kb, b)):  # the same bits (signed zeros too)
            assert got.shape == want.shape and got.tobytes() == want.tobytes()
        assert ka.dtype == a.dtype and ka.flags.c_contiguous
        binding += a.shape[0] - (n * (n - 1) // 2 + 12 * n)
    assert binding > 50  # static-point rows were in play


def test_certificate_with_the_kernel_certifies_as_without():
    pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    from robotarium_shim.utilities._barrier_qp import solve_qp_exact

    plain = StaticPointCertificate(solve_qp_exact, BOUNDS)
    fast = StaticPointCertificate(solve_qp_exact, BOUNDS)
    fast.kernel = certificate_kernel()
    for _ in range(100):
        points, static, walls = _case(rng, 8, 2, 5, 0.5)
        x = np.vstack([points, rng.uniform(-np.pi, np.pi, 8)])
        dxu = np.vstack([rng.uniform(-0.2, 0.2, 8), rng.uniform(-2.0, 2.0, 8)])
        np.testing.assert_array_equal(fast(dxu, x, static, walls), plain(dxu, x, static, walls))
    assert (fast.calls, fast.fallbacks, fast.failures) == (
        plain.calls,
        plain.fallbacks,
        plain.failures,
    )


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "off")
    assert certificate_kernel() is None
