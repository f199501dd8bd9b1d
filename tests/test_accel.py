"""The compiled kernels (rps_pivot.accel) against the numpy code they replace, at stated
tolerances, on random input that reaches their branches."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from shapely.geometry import Point

from robotarium_shim._sim.barrier_qp import solve_qp_exact
from robotarium_shim.utilities.barrier_certificates import _solve_qp
from rps_pivot.accel import ENV_VAR, kernel, kernels
from rps_pivot.model import geometry
from rps_pivot.model.safety import CertificateParams, StaticPointCertificate, qp_rows
from rps_pivot.model.world import SpillWorld

ARENA = (-1.5, 1.5, -1.5, 1.5)


def _kernel(name):
    pytest.importorskip("numba")
    kernel = kernels()[name]
    assert kernel is not None
    return kernel


def _close(got, want, name, rtol=1e-12, atol=1e-12):
    """Floats to the tolerance (and dtype), everything else equal."""
    if isinstance(want, np.ndarray) and want.dtype.kind == "f":
        assert got.dtype == want.dtype, name
        np.testing.assert_allclose(got, want, rtol=rtol, atol=atol, err_msg=name)
    else:
        np.testing.assert_array_equal(got, want, err_msg=name, strict=True)


@pytest.mark.parametrize("n", [1, 3, 12])
def test_sweep_kernel_is_the_numpy_sweep(n):
    """Random steps: jitter, sharp turns (bow-tie strips: scanlines with two intervals), pile-ups
    (cells shared by several robots), strips off the raster, inactive robots, long wide strips
    over thousands of cells, with and without the capacity (nearest-first rationing), on a
    packing that holds part of the spill."""
    kernel = _kernel("sweep")
    rng = np.random.default_rng(n)
    packing = geometry.Packing("circle", 0.6, (0.2, 0.0))
    plain = SpillWorld.from_geometry(ARENA, Point(0, 0).buffer(0.9), packing)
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
        for field in ("remaining", "swept", "spill"):
            _close(getattr(fast, field), getattr(plain, field), field)
        for area in ("remaining_area", "total_remaining_area"):
            assert getattr(fast, area)() == pytest.approx(getattr(plain, area)(), abs=1e-12)
        rationed += capacity is not None and bool(np.isclose(want.max(), capacity, rtol=1e-9))
        pose = nxt
    assert rationed > 5  # the capacity did bind
    assert 0.0 < plain.remaining_area() < plain.total_remaining_area()


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "0")
    assert kernel("sweep") is None
    monkeypatch.setenv(ENV_VAR, "maybe")
    with pytest.raises(ValueError, match="RPS_PIVOT_ACCEL='maybe' is not a boolean"):
        kernel("sweep")


def _scene(rng, n, shape="circle"):
    """A blotchy spill (holes, islands, edges every way), a builder with random sensing
    options, and build's arguments: a pivot with planets near it, beyond r_comm and over the
    raster's edge, close pairs, random signals, distance readings and vision failures."""
    from shapely.ops import unary_union

    from robotarium_shim.robotarium_abc import ARobotarium
    from rps_pivot.mission.api import distance_sensors
    from rps_pivot.model.sensing import ObservationBuilder

    blobs = [Point(rng.uniform(-0.8, 0.8, 2)).buffer(rng.uniform(0.05, 0.45)) for _ in range(9)]
    holes = unary_union([Point(rng.uniform(-0.6, 0.6, 2)).buffer(0.1) for _ in range(3)])
    res = float(rng.choice([0.01, 0.013]))
    spill = unary_union(blobs).difference(holes)
    world = SpillWorld.from_geometry(ARENA, spill, geometry.Packing(shape, 1.0), resolution=res)
    choices = {"r_vision": (0.4, 0.17), "sample_spacing": (0.02, 0.01), "range_noise": (0, 0.01)}
    choices |= {"bearing_noise": (0, 0.05), "r_comm": (None, 1.0), "neighbour_dropout": (0, 0.3)}
    options = {key: pair[rng.integers(2)] for key, pair in choices.items()}
    options["neighbour_range_noise"] = options["range_noise"] * 2
    seed, sensors = int(rng.integers(1 << 30)), distance_sensors(ARobotarium)
    plain = ObservationBuilder(**options, sensors=sensors, rng=np.random.default_rng(seed))
    fast = ObservationBuilder(**options, sensors=sensors, rng=np.random.default_rng(seed))
    poses = np.zeros((3, n + 1))
    poses[:2, 0] = rng.uniform(-0.3, 0.3, 2)
    reach, ang = rng.uniform(0.0, 1.3, n), rng.uniform(-np.pi, np.pi, n)
    poses[0, 1:] = poses[0, 0] + reach * np.cos(ang)
    poses[1, 1:] = poses[1, 0] + reach * np.sin(ang)
    if n > 1:
        poses[:2, 2] = poses[:2, 1] + 0.03  # a close neighbour
        poses[:2, -1] = [1.45, -1.6]  # over the raster's edge
    poses[2] = rng.uniform(-np.pi, np.pi, n + 1)
    signals = np.concatenate([[0], rng.integers(-1, 5, n)])
    distances = np.where(rng.random((7, n + 1)) < 0.3, rng.uniform(0.0, 0.25, (7, n + 1)), -1.0)
    heading, ok = float(rng.uniform(-np.pi, np.pi)), rng.random(n + 1) > 0.2
    readings = distances if rng.random() < 0.5 else None
    args = (poses, 0, heading, world.spill, world.bounds, res, signals, readings, ok)
    return plain, fast, args


@pytest.mark.parametrize("n", [1, 6, 16, 50])
def test_observation_kernel_is_the_numpy_builder(n):
    kernel = _kernel("observation")
    rng = np.random.default_rng(100 + n)
    for _ in range(30):
        plain, fast, args = _scene(rng, n)
        fast.kernel = kernel
        want, got = plain.build(*args), fast.build(*args)
        for f in dataclasses.fields(want):
            a, b = getattr(got, f.name), getattr(want, f.name)
            if isinstance(b, np.ndarray):
                _close(a, b, f.name, rtol=1e-6 if b.dtype == np.float32 else 1e-12)
            else:
                assert a is b, f.name
        assert fast.rng.random() == plain.rng.random()  # the same draws


@pytest.mark.parametrize("shape", ["circle", "hexagon", "triangle"])
@pytest.mark.parametrize("n", [1, 6, 16])
def test_perception_kernel_is_the_numpy_passes(n, shape):
    """Random batches and parameters: the capacity speed, equal-priority repulsion, far bands
    on and off, strips of two widths, speck areas; rows with no fix, failed vision, leaders,
    distance-sensor hits. Every branch is reached over the cases (counted)."""
    from rps_pivot.model.config import ControllerParams
    from rps_pivot.model.perception import perceive

    kernel = _kernel("perception")
    rng = np.random.default_rng([n, len(shape)])
    seen = dict.fromkeys("lost edge unseen bounded led pushed".split(), 0)
    for trial in range(16):
        params = dataclasses.replace(
            ControllerParams(),
            capacity_speed=bool(trial % 2),
            repel_equal_priority=bool(trial // 2 % 2),
            edge_lookahead=[0.12, 0.0, 0.3][trial % 3],
            d=[0.33, 0.1][trial // 3 % 2],
        )
        builder, _, args = _scene(rng, n, shape)
        batch = builder.build(*args)
        pivot = np.where(batch.pivot_fix[:, None], batch.pivot, np.array([1e3, 0.0]))
        batch = dataclasses.replace(batch, pivot=pivot)  # step_team's placeholder
        speck = [None, 0.0, 0.02][trial % 3]
        want = perceive(batch, params, shape, 1.0, speck)
        got = perceive(batch, params, shape, 1.0, speck, kernel=kernel)
        for f in dataclasses.fields(want):
            _close(getattr(got, f.name), getattr(want, f.name), f.name, rtol=1e-9, atol=1e-9)
        free = params.xi4 * max(params.r_vision - params.spacing_gap, 0.0)
        for branch, rows in {
            "lost": np.isnan(want.edge) & want.spill_seen,
            "edge": ~np.isnan(want.edge),
            "unseen": ~want.spill_seen,
            "bounded": want.speed_bound != params.v_clean,
            "led": want.spacing_speed != free,
            "pushed": (want.repulsion_travel != 0).any(axis=1),
        }.items():
            seen[branch] += int(rows.sum())
    assert seen["edge"] > 0 and seen["unseen"] > 0
    if n >= 6:
        assert min(seen.values()) > 0, seen


@pytest.mark.parametrize("n", [1, 2, 5, 16, 40])
def test_certificate_kernel_is_the_numpy_projection(n):
    """Crowds (pairs inside their radius: negative bounds, infeasible QPs), spread teams, robots
    beyond the arena's walls, coincident points (zero rows), static robots and wall points,
    posed and floored, cold and warm-started."""
    kernel, rng = _kernel("certificate"), np.random.default_rng(n)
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
        got = kernel(points, vhat, static, walls, ARENA, params, floor, warm)
        a, b = qp_rows(points, static, ARENA, params, walls)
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
        StaticPointCertificate(_solve_qp, ARENA),
        StaticPointCertificate(_solve_qp, ARENA),
    )
    fast.kernel = _kernel("certificate")
    for _ in range(200):
        x = np.vstack([rng.uniform(-0.3, 0.3, (2, 8)), rng.uniform(-np.pi, np.pi, 8)])
        dxu = np.vstack([rng.uniform(-0.2, 0.2, 8), rng.uniform(-2.0, 2.0, 8)])
        static = rng.uniform(-0.3, 0.3, (2, 1))
        np.testing.assert_allclose(fast(dxu, x, static), plain(dxu, x, static), atol=1e-8)
    counts = [(c.calls, c.fallbacks, c.failures) for c in (fast, plain)]
    assert counts[0] == counts[1] and plain.fallbacks > 0
