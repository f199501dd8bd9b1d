"""The compiled sweep kernel (rps_pivot.accel) gives the numpy sweep's results, bit for bit."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from shapely.geometry import Point

from rps_pivot.accel import ENV_VAR, sweep_kernel
from rps_pivot.model import geometry, raster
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


def _second_intervals(world: SpillWorld, prev: np.ndarray, pose: np.ndarray, d: float) -> bool:
    """Whether some scanline crosses a strip four times (a second even-odd interval)."""
    qx, qy = raster._quad_vertices(prev, pose, np.arange(pose.shape[1]), d)
    m = world.lines_per_cell
    _, _, x_cut, span, _, _ = raster._scanlines(
        qx, qy, world.bounds[2], world.resolution / m, world.ny * m
    )
    return bool(np.isfinite(raster._sort4(np.where(span, x_cut, np.inf))[3]).any())


def test_kernel_many_strips_mixed_capacity():
    """A crowd on one spill: strips overlapping each other, bow-tie strips (reversing while
    turning: scanlines with a second interval), column-major poses, and a capacity that binds
    for some robots of a step and not for others."""
    pytest.importorskip("numba")
    kernel = sweep_kernel()
    rng = np.random.default_rng(7)
    n = 12
    packing = geometry.Packing("circle", 1.0, (0.0, 0.0))
    plain = SpillWorld.from_geometry((-1.0, 1.0, -1.0, 1.0), Point(0, 0).buffer(0.7), packing)
    fast = copy.deepcopy(plain)
    fast.kernel = kernel
    pose = np.vstack([rng.uniform(-0.15, 0.15, (2, n)), rng.uniform(-3, 3, n)])
    mixed = bowties = shared = 0
    for _ in range(150):
        nxt = pose.copy()
        nxt[:2] = np.clip(nxt[:2] + rng.normal(0.0, 0.015, (2, n)), -0.3, 0.3)
        nxt[2] += rng.normal(0.0, 1.0, n)  # sharp turns: bow-ties
        capacity = float(rng.choice([2e-4, 6e-4]))
        d = 0.12
        active = rng.random(n) < 0.9
        want = plain.sweep(pose, nxt, active, d, capacity)
        got = fast.sweep(np.asfortranarray(pose), np.asfortranarray(nxt), active, d, capacity)
        np.testing.assert_array_equal(got, want)
        for a, b in zip(_state(fast), _state(plain), strict=True):
            np.testing.assert_array_equal(a, b)
        at_cap = np.isclose(want, capacity, rtol=1e-9)
        mixed += bool(at_cap.any() and ((want > 0.0) & ~at_cap).any())
        bowties += _second_intervals(plain, pose[:, active], nxt[:, active], d)
        robot, cell, _ = raster.sweep_coverage(
            pose,
            nxt,
            active,
            d,
            (plain.bounds[0], plain.bounds[2]),
            plain.resolution,
            plain.remaining.shape,
        )
        shared += np.unique(robot * (cell.max() + 1) + cell).size > np.unique(cell).size
        pose = nxt
    assert mixed > 50 and bowties > 50 and shared > 100


def test_kernel_long_strips_sum_mass_as_numpy():
    """Wide strips over long steps change thousands of cells at once, a packing holds part of
    them: the mass changes are numpy's pairwise sums (its split of long runs included)."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(3)
    packing = geometry.Packing("circle", 0.45, (0.2, 0.0))
    plain = SpillWorld.from_geometry((-1.5, 1.5, -1.5, 1.5), Point(0, 0).buffer(0.9), packing)
    fast = copy.deepcopy(plain)
    fast.kernel = sweep_kernel()
    most = 0
    for _ in range(30):
        n = int(rng.integers(1, 4))
        pose = np.vstack([rng.uniform(-0.8, 0.8, (2, n)), rng.uniform(-3, 3, n)])
        nxt = pose + np.vstack([rng.uniform(-0.3, 0.3, (2, n)), rng.normal(0.0, 0.2, n)])
        d = float(rng.uniform(0.2, 0.9))
        left = plain.remaining.copy()
        want = plain.sweep(pose, nxt, np.ones(n, dtype=bool), d)
        got = fast.sweep(pose, nxt, np.ones(n, dtype=bool), d)
        np.testing.assert_array_equal(got, want)
        for a, b in zip(_state(fast), _state(plain), strict=True):
            np.testing.assert_array_equal(a, b)
        most = max(most, int(np.count_nonzero(plain.remaining != left)))
    assert most > 2000
    assert 0.0 < plain.remaining_area() < plain.total_remaining_area()


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "0")
    assert sweep_kernel() is None
    monkeypatch.setenv(ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="RPS_PIVOT_ACCEL='maybe' is not a boolean"):
        sweep_kernel()
