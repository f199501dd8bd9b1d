"""The compiled sweep kernel (rps_pivot.accel) gives the numpy sweep's results, bit for bit."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from shapely.geometry import Point

from rps_pivot.accel import ENV_VAR, sweep_kernel
from rps_pivot.model import geometry
from rps_pivot.model.world import SpillWorld


def _state(world: SpillWorld) -> tuple:
    return (
        world.remaining.copy(),
        world.swept.copy(),
        world.spill.copy(),
        world._mass_total,
        world._mass_in,
    )


@pytest.mark.parametrize("n", [1, 2, 6])
def test_kernel_sweeps_exactly_as_numpy(n):
    """Random steps: jitter, turns in place, robots on top of one another, off-raster strips,
    inactive robots, with and without the capacity (its nearest-first rationing included)."""
    pytest.importorskip("numba")
    kernel = sweep_kernel()
    assert kernel is not None
    rng = np.random.default_rng(n)
    packing = geometry.Packing("circle", 1.0, (0.0, 0.0))
    plain = SpillWorld.from_geometry((-1.5, 1.5, -1.5, 1.5), Point(0, 0).buffer(0.9), packing)
    fast = copy.deepcopy(plain)
    fast.kernel = kernel
    pose = np.vstack([rng.uniform(-0.6, 0.6, (2, n)), rng.uniform(-3, 3, n)])
    rationed = 0
    for step in range(400):
        nxt = pose.copy()
        nxt[:2] = np.clip(nxt[:2] + rng.normal(0.0, 0.02, (2, n)), -0.6, 0.6)
        nxt[2] += rng.normal(0.0, 0.3, n)
        if step % 25 == 0 and n > 1:
            nxt[:2, 1:] = nxt[:2, :1] + rng.normal(0.0, 0.005, (2, n - 1))  # a pile-up
        if step % 97 == 0:
            nxt[:2, 0] = [1.49, -1.6]  # half off the raster
        active = rng.random(n) < 0.85
        capacity = None if step % 3 == 0 else float(rng.choice([1e-5, 4e-5, 1e-3]))
        want = plain.sweep(pose, nxt, active, 0.08, capacity)
        got = fast.sweep(pose, nxt, active, 0.08, capacity)
        np.testing.assert_array_equal(got, want)
        for a, b in zip(_state(fast), _state(plain), strict=True):
            np.testing.assert_array_equal(a, b)
        if capacity is not None and np.isclose(want.max(), capacity, rtol=1e-6):
            rationed += 1
        pose = nxt
    assert rationed > 20  # the capacity did bind


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "0")
    assert sweep_kernel() is None
    monkeypatch.setenv(ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="RPS_PIVOT_ACCEL='maybe' is not a boolean"):
        sweep_kernel()
