"""The compiled passes of perceive (rps_pivot.accel: vision, spacing, repulsion) give numpy's
Percepts, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from shapely.geometry import Point
from shapely.ops import unary_union

from robotarium_shim.robotarium_abc import ARobotarium
from rps_pivot.mission.api import distance_sensors
from rps_pivot.model.config import ControllerParams
from rps_pivot.model.geometry import Packing
from rps_pivot.model.modes import Mode
from rps_pivot.model.perception import Percepts, perceive
from rps_pivot.model.sensing import (
    FAILED_SIGNAL,
    ObservationBatch,
    ObservationBuilder,
)
from rps_pivot.model.world import SpillWorld

SENSORS = distance_sensors(ARobotarium)  # the layout the rps API states, as the mission reads it
BOUNDS = (-1.5, 1.5, -1.5, 1.5)
RES = 0.01
PARAMS = ControllerParams()
FIELDS = [f.name for f in dataclasses.fields(Percepts)]
#: the planets' light signals: stopped, States 1-4
SIGNALS = np.array([FAILED_SIGNAL, *(int(m) for m in Mode if 1 <= int(m) <= 4)])


@pytest.fixture(scope="module")
def kernel():
    pytest.importorskip("numba")
    from rps_pivot.accel import perception_kernel

    k = perception_kernel()
    assert k is not None
    return k


def assert_same(batch, params, shape, radius, speck_area, kernel) -> Percepts:
    """perceive with and without the kernel: every field equal, dtypes and NaNs included."""
    want = perceive(batch, params, shape, radius, speck_area)
    got = perceive(batch, params, shape, radius, speck_area, kernel=kernel)
    for f in FIELDS:
        a, b = getattr(got, f), getattr(want, f)
        assert a.dtype == b.dtype, f
        assert a.shape == b.shape, f
        np.testing.assert_array_equal(a, b, err_msg=f)
    return want


def spill_world(rng: np.random.Generator, shape: str) -> SpillWorld:
    """A packing with a random blotchy spill (holes and islands: edges in every direction)."""
    blobs = [Point(rng.uniform(-0.8, 0.8, 2)).buffer(rng.uniform(0.05, 0.45)) for _ in range(9)]
    spill = unary_union(blobs).difference(
        unary_union([Point(rng.uniform(-0.6, 0.6, 2)).buffer(0.1) for _ in range(3)])
    )
    return SpillWorld.from_geometry(BOUNDS, spill, Packing(shape, 1.0), resolution=RES)


def placeholder(batch: ObservationBatch) -> ObservationBatch:
    """step_team's far pivot for rows without a fix."""
    fix = batch.pivot_fix
    pivot = np.where(fix[:, None], batch.pivot, np.array([1e3, 0.0]))
    return dataclasses.replace(batch, pivot=pivot)


@pytest.mark.parametrize("shape", ["circle", "square", "triangle", "hexagon"])
@pytest.mark.parametrize("n", [1, 2, 6, 16])
def test_random_batches(n, shape, kernel):
    """Random poses, signals, spill, parameters; no fix beyond r_comm, vision failures,
    distance-sensor hits."""
    rng = np.random.default_rng([n, len(shape)])
    world = spill_world(rng, shape)
    seen = dict.fromkeys("lost edge unseen bounded led pushed unfixed blind".split(), 0)
    for trial in range(12):
        params = dataclasses.replace(
            PARAMS,
            capacity_speed=bool(trial % 2),
            repel_equal_priority=bool(trial // 2 % 2),
            edge_lookahead=[0.12, 0.0, 0.3][trial % 3],
            d=[0.33, 0.1][trial // 3 % 2],
        )
        builder = ObservationBuilder(
            params.r_vision,
            params.vision_resolution,
            rng=rng,
            r_comm=None if trial % 4 else 1.0,
            sensors=SENSORS,
        )
        pivot_xy = rng.uniform(-0.3, 0.3, 2)
        radius = rng.uniform(0.0, 1.3, n)
        ang = rng.uniform(-np.pi, np.pi, n)
        poses = np.zeros((3, n + 1))
        poses[:2, 0] = pivot_xy
        poses[0, 1:] = pivot_xy[0] + radius * np.cos(ang)
        poses[1, 1:] = pivot_xy[1] + radius * np.sin(ang)
        poses[2] = rng.uniform(-np.pi, np.pi, n + 1)
        if n > 1 and trial % 5 == 0:
            poses[:2, 2] = poses[:2, 1] + 0.03  # a close neighbour
        signals = np.concatenate([[0], rng.choice(SIGNALS, n)])
        distances = np.where(rng.random((7, n + 1)) < 0.3, rng.uniform(0.0, 0.25, (7, n + 1)), -1.0)
        vision_ok = rng.random(n + 1) > (0.2 if trial % 3 == 0 else 0.0)
        batch = builder.build(
            poses,
            0,
            rng.uniform(-np.pi, np.pi),
            world.spill,
            world.bounds,
            RES,
            signals,
            distances=distances if trial % 2 else None,
            vision_ok=vision_ok,
        )
        seen["unfixed"] += int((~batch.pivot_fix).sum())
        seen["blind"] += int((~batch.vision_ok).sum())
        batch = placeholder(batch)
        area = Packing(shape, 1.0).area
        speck = [None, 0.0, params.speck_area(area), 0.02][trial % 4]
        k = assert_same(batch, params, shape, 1.0, speck, kernel)
        lost = np.isnan(k.edge) & k.spill_seen
        seen["lost"] += int(lost.sum())
        seen["edge"] += int((~np.isnan(k.edge)).sum())
        seen["unseen"] += int((~k.spill_seen).sum())
        seen["bounded"] += int((k.speed_bound != params.v_clean).sum())
        free = params.xi4 * max(params.r_vision - params.spacing_gap, 0.0)
        seen["led"] += int((k.spacing_speed != free).sum())
        seen["pushed"] += int((k.repulsion_travel != 0).any(axis=1).sum())
    assert seen["edge"] > 0 and seen["unseen"] > 0 and seen["pushed"] > 0
    if n >= 6:
        assert seen["lost"] > 0 and seen["bounded"] > 0 and seen["led"] > 0
        assert seen["unfixed"] > 0 and seen["blind"] > 0


def test_vision_failures_and_stacked_rows(kernel):
    """Stacked single observations (failed rows: zero samples), no samples at all (K = 0),
    float64 samples."""
    rng = np.random.default_rng(7)
    world = spill_world(rng, "circle")
    builder = ObservationBuilder(PARAMS.r_vision, PARAMS.vision_resolution, rng=rng)
    poses = np.vstack([rng.uniform(-0.7, 0.7, (2, 7)), rng.uniform(-3, 3, 7)])
    signals = np.array([0, 1, 2, 3, 4, 1, 3])
    for ok in (np.ones(7, bool), np.array([1, 0, 1, 0, 1, 1, 0], bool), np.zeros(7, bool)):
        batch = builder.build(poses, 0, 0.3, world.spill, world.bounds, RES, signals, vision_ok=ok)
        if ok[1:].any():
            stacked = ObservationBatch.stack([batch.row(r) for r in range(len(batch))])
        else:  # every row failed: K = 0 (as stack would make it)
            none = np.zeros((len(batch), 0))
            stacked = dataclasses.replace(
                batch, vision_x=none, vision_y=none, vision_spill=none.astype(bool)
            )
        wide = dataclasses.replace(  # float64 samples: the tests in float64
            batch, vision_x=batch.vision_x.astype(float), vision_y=batch.vision_y.astype(float)
        )
        for b in (batch, stacked, wide):
            for shape in ("circle", "hexagon"):
                for cap in (False, True):
                    p = dataclasses.replace(PARAMS, capacity_speed=cap)
                    assert_same(b, p, shape, 1.0, None, kernel)


def hand_batch(vx, vy, spill, pivot, neighbours=None, signals=None, owner=None):
    vx, vy = np.asarray(vx, np.float32), np.asarray(vy, np.float32)
    n = vx.shape[0]
    return ObservationBatch(
        robots=np.arange(n),
        pivot=np.asarray(pivot, float),
        compass=np.zeros(n),
        vision_x=vx,
        vision_y=vy,
        vision_spill=np.asarray(spill, bool),
        spill_here=np.zeros(n, bool),
        neighbours=np.zeros((0, 2)) if neighbours is None else neighbours,
        neighbour_signals=np.zeros(0, np.int64) if signals is None else np.asarray(signals),
        neighbour_owner=np.zeros(0, np.int64) if owner is None else np.asarray(owner),
        distances=None,
        vision_ok=np.ones(n, bool),
    )


def test_corner_cases(kernel):
    """Pivot straight behind (e_t = (-1, 0): along = -x exactly). Rows: spill only behind and
    only far ahead (lost: nearest sample, ties to the first), no band samples, samples on the
    float32 band limits and on the packing's radius (NEP 50 casts), speck area met exactly."""
    lim = np.float32(PARAMS.edge_band[0])  # below 0.005: in the band in float32 only
    k = 40
    ys = np.linspace(-0.3, 0.3, k)
    rows_x, rows_s = [], []
    rows_x.append(np.where(ys > 0, 0.2, 0.25))  # spill behind only
    rows_x.append(np.where(ys > 0, -0.3, -0.35))  # spill ahead, beyond the bands
    rows_x.append(np.full(k, -lim))  # every sample on the near band's lower limit
    rows_x.append(np.full(k, -np.float32(PARAMS.edge_band[1])))  # on the near/far split
    rows_x.append(np.full(k, -np.float32(PARAMS.edge_lookahead)))  # on the far band's end
    rows_x.append(np.linspace(-0.2, 0.2, k))  # a spread, half spill
    for _ in rows_x:
        rows_s.append(np.ones(k, bool))
    rows_s[-1] = np.arange(k) % 2 == 0
    vx = np.array(rows_x)
    vy = np.tile(ys, (len(rows_x), 1))
    vy[0, :2] = [0.1, -0.1]  # a tie of the nearest spill sample (same |v|, other radius)
    vx[0, :2] = 0.2
    n = vx.shape[0]
    pivot = np.tile([0.0, -0.5], (n, 1))
    for radius in (1.0, float(np.sqrt(np.float32(0.5**2 + 0.3**2)))):
        batch = hand_batch(vx, vy, rows_s, pivot)
        for cap in (False, True):
            p = dataclasses.replace(PARAMS, capacity_speed=cap)
            got = assert_same(batch, p, "circle", radius, None, kernel)
            if radius == 1.0:
                assert np.isnan(got.edge[:2]).all() and got.spill_seen[:2].all()
                assert list(got.nearest_ahead[:2]) == [False, True]
                assert not np.isnan(got.edge[2])  # the float32 limit counts
            full = k * PARAMS.vision_resolution**2  # a row's whole count: met exactly
            for speck in (0.0, full, np.nextafter(full, 1.0)):
                assert_same(batch, p, "circle", radius, speck, kernel)
            assert_same(batch, p, "square", radius, None, kernel)
    # no pivot fix (NaN pivot, as perceive gets it without step_team's placeholder)
    nan_pivot = pivot.copy()
    nan_pivot[1] = np.nan
    assert_same(hand_batch(vx, vy, rows_s, nan_pivot), PARAMS, "circle", 1.0, None, kernel)
    # a float64 threshold (a numpy scalar is not weak under NEP 50) compares in float64
    p64 = dataclasses.replace(PARAMS, edge_band=(np.float64(0.005), np.float64(0.045)))
    got = assert_same(hand_batch(vx, vy, rows_s, pivot), p64, "circle", 1.0, None, kernel)
    assert np.isnan(got.edge[2])


def test_leaders_and_repulsion_sources(kernel):
    """Leaders at equal arcs (np.minimum.at), near the quarter-turn and lane limits, a NaN
    leader, sources at d0 and on the robot; float32 neighbours take numpy's arithmetic; a
    float32 pivot is refused."""
    pivot = np.array([[0.0, -0.5], [0.3, 0.0], [0.0, -0.5]])
    rho = np.hypot(pivot[:, 0], pivot[:, 1])
    a, b, lane = 0.5, 0.6, 0.5 + PARAMS.lane_width  # row 0's leaders: counter-clockwise
    lead = [
        (0, [-0.5 * np.sin(a), -0.5 + 0.5 * np.cos(a)]),
        (0, [-0.5 * np.sin(a), -0.5 + 0.5 * np.cos(a)]),  # the same arc again
        (0, [-0.5, -0.5 + 1e-9]),  # just inside the quarter turn
        (0, [-lane * np.sin(b), -0.5 + lane * np.cos(b)]),  # on the lane's limit
        (1, [np.nan, 0.0]),
        (2, [PARAMS.d0, 0.0]),  # at d0
        (2, [0.0, 0.0]),  # on the robot
        (2, [0.05, 0.05]),
    ]
    owner = np.array([o for o, _ in lead])
    nb = np.array([q for _, q in lead])
    k = 8
    vx = np.zeros((3, k))
    vy = np.tile(np.linspace(-0.1, 0.1, k), (3, 1))
    spill = np.zeros((3, k), bool)
    for signals in ([3, 4, 3, 4, 3, -1, 4, 1], [-1, -1, 3, 1, 2, -1, -1, -1]):
        for repel in (False, True):
            p = dataclasses.replace(PARAMS, repel_equal_priority=repel)
            batch = hand_batch(vx, vy, spill, pivot, nb, signals, owner)
            got = assert_same(batch, p, "circle", 1.0, None, kernel)
            assert np.isfinite(got.repulsion_travel).all()
            if signals[0] == 3:
                arc = rho[0] * np.arctan2(np.sin(a), np.cos(a))
                assert got.spacing_speed[0] == pytest.approx(arc - PARAMS.spacing_gap, rel=1e-12)
                free = PARAMS.xi4 * (PARAMS.r_vision - PARAMS.spacing_gap)
                assert got.spacing_speed[1] == free  # a NaN leader is no leader
            narrow = dataclasses.replace(batch, neighbours=nb.astype(np.float32))
            assert narrow.neighbours.dtype == np.float32
            assert_same(narrow, p, "circle", 1.0, None, kernel)
    wide = dataclasses.replace(batch, pivot=pivot.astype(np.float32))
    with pytest.raises(TypeError, match="float64 pivot"):
        perceive(wide, PARAMS, "circle", 1.0, kernel=kernel)


def _summary(name: str, overrides: dict, kernel) -> dict:
    """run_local's mission, with ``kernel`` on every planet (None: numpy)."""
    from robotarium_shim import alias
    from robotarium_shim.settings import use_settings
    from rps_pivot.accel import sweep_kernel
    from rps_pivot.mission.loop import CoverageMission
    from rps_pivot.model.metrics import _jsonable
    from rps_pivot.studies.scenarios import scenario_config
    from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS

    config = scenario_config(name, **overrides)
    alias.install()
    with use_settings(arena=config.arena, fast=True, show_figure=False):
        mission = CoverageMission(config, show_figure=False)
        mission.world.kernel = sweep_kernel()
        for c in mission.controllers:
            c.kernel = kernel
        r = mission.make_robotarium(skip_initialization=True)
        summary = mission.run(r).summary
    return {k: v for k, v in _jsonable(summary).items() if k not in WALL_CLOCK_FIELDS}


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("sc2", {"n_robots": 6, "seed": 0, "max_iterations": 400}),
        ("sc1", {"shape": "square", "seed": 0, "max_iterations": 300}),
        ("sc4", {"seed": 0, "max_iterations": 300}),
    ],
)
def test_whole_runs_are_identical(name, overrides, kernel):
    calls = []

    def counted(*args):
        calls.append(1)
        return kernel(*args)

    assert _summary(name, overrides, counted) == _summary(name, overrides, None)
    assert len(calls) == overrides["max_iterations"]
