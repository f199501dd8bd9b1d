"""The compiled kernels (rps_pivot.accel) against the numpy code they replace, on random input
that reaches their branches: the sweep, the observations and the perception (the certificate's
QP: test_accel_certificate.py)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from shapely.geometry import Point

from rps_pivot.accel import ENV_VAR, kernels, sweep_kernel
from rps_pivot.model import geometry
from rps_pivot.model.world import SpillWorld


def _kernel(name):
    pytest.importorskip("numba")
    kernel = kernels()[name]
    assert kernel is not None
    return kernel


def _close(got, want, name, rtol=1e-12, atol=1e-12):
    """Floats to the tolerance, everything else equal."""
    assert type(got) is type(want) or isinstance(want, np.ndarray), name
    if isinstance(want, np.ndarray) and want.dtype.kind == "f":
        assert got.dtype == want.dtype, name
        np.testing.assert_allclose(got, want, rtol=rtol, atol=atol, err_msg=name)
    elif isinstance(want, np.ndarray):
        np.testing.assert_array_equal(got, want, err_msg=name, strict=True)
    else:
        assert got == pytest.approx(want, rel=rtol, abs=atol), name


@pytest.mark.parametrize("n", [1, 3, 12])
def test_sweep_kernel_is_the_numpy_sweep(n):
    """Random steps: jitter, sharp turns (bow-tie strips: scanlines with two intervals), pile-ups
    (cells shared by several robots), strips off the raster, inactive robots, long wide strips
    over thousands of cells, with and without the capacity (nearest-first rationing), on a
    packing that holds part of the spill."""
    kernel = _kernel("sweep")
    rng = np.random.default_rng(n)
    packing = geometry.Packing("circle", 0.6, (0.2, 0.0))
    plain = SpillWorld.from_geometry((-1.5, 1.5, -1.5, 1.5), Point(0, 0).buffer(0.9), packing)
    fast = copy.deepcopy(plain)
    fast.kernel = kernel
    pose = np.vstack([rng.uniform(-0.6, 0.6, (2, n)), rng.uniform(-3, 3, n)])
    rationed = 0
    for step in range(300):
        nxt = pose.copy()
        nxt[:2] = np.clip(nxt[:2] + rng.normal(0.0, 0.02, (2, n)), -0.6, 0.6)
        nxt[2] += rng.normal(0.0, 1.0 if step % 2 else 0.2, n)
        if step % 25 == 0 and n > 1:
            nxt[:2, 1:] = nxt[:2, :1] + rng.normal(0.0, 0.005, (2, n - 1))  # a pile-up
        if step % 47 == 0:
            nxt[:2, 0] = [1.49, -1.6]  # half off the raster
        d = 0.08 if step % 30 else 0.6  # now and then a wide strip
        active = rng.random(n) < 0.85
        capacity = None if step % 3 == 0 else float(rng.choice([1e-5, 4e-5, 1e-3]))
        want = plain.sweep(pose, nxt, active, d, capacity)
        got = fast.sweep(pose, nxt, active, d, capacity)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        for field in ("remaining", "swept"):
            _close(getattr(fast, field), getattr(plain, field), field, atol=1e-12)
        np.testing.assert_array_equal(fast.spill, plain.spill)
        _close(fast.remaining_area(), plain.remaining_area(), "A(t)", atol=1e-12)
        _close(fast.total_remaining_area(), plain.total_remaining_area(), "total", atol=1e-12)
        rationed += capacity is not None and bool(np.isclose(want.max(), capacity, rtol=1e-9))
        pose = nxt
    assert rationed > 5  # the capacity did bind
    assert 0.0 < plain.remaining_area() < plain.total_remaining_area()


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "0")
    assert sweep_kernel() is None
    monkeypatch.setenv(ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="RPS_PIVOT_ACCEL='maybe' is not a boolean"):
        sweep_kernel()
