"""The compiled observation kernel (rps_pivot.accel.vision) gives the numpy observations, bit
for bit: on random steps and on whole runs."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from rps_pivot.accel import ENV_VAR, observation_kernel, sweep_kernel
from rps_pivot.model.config import Fault
from rps_pivot.model.metrics import _jsonable
from rps_pivot.model.sensing import ObservationBatch, ObservationBuilder
from rps_pivot.studies.scenarios import scenario_config
from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS

#: (bounds, resolution) of the rasters the random steps look at
RASTERS = [
    ((-1.5, 1.5, -1.5, 1.5), 0.01),
    ((-1.6, 1.6, -1.0, 1.0), 0.02),
    ((-0.7, 0.9, -0.5, 0.6), 0.013),
]


def _kernel():
    pytest.importorskip("numba")
    kernel = observation_kernel()
    assert kernel is not None
    return kernel


def _builders(rng: np.random.Generator, kernel) -> tuple[ObservationBuilder, ObservationBuilder]:
    """Two builders alike (the same noise seed), the second with the kernel; random options."""
    kw = {
        "r_vision": float(rng.choice([0.4, 0.3, 0.17])),
        "sample_spacing": float(rng.choice([0.02, 0.01, 0.035])),
        "range_noise": float(rng.choice([0.0, 0.01])),
        "bearing_noise": float(rng.choice([0.0, 0.05])),
        "r_comm": [None, 1.25, 0.5][rng.integers(3)],
        "neighbour_range_noise": float(rng.choice([0.0, 0.02])),
        "neighbour_bearing_noise": float(rng.choice([0.0, 0.1])),
        "neighbour_dropout": float(rng.choice([0.0, 0.3])),
    }
    seed = int(rng.integers(1 << 30))
    plain = ObservationBuilder(**kw, rng=np.random.default_rng(seed))
    fast = ObservationBuilder(**kw, rng=np.random.default_rng(seed))
    fast.kernel = kernel

    def no_numpy(*args):
        raise AssertionError("the builder with a kernel ran the numpy geometry")

    fast._local_numpy = no_numpy
    return plain, fast


def _step(rng: np.random.Generator, n: int) -> tuple:
    """build's arguments: robots in the raster, near and over its edges, off it, in clusters."""
    bounds, res = RASTERS[rng.integers(len(RASTERS))]
    x_min, x_max, y_min, y_max = bounds
    ny = round((y_max - y_min) / res)
    nx = round((x_max - x_min) / res)
    spill = rng.random((ny, nx)) < rng.choice([0.1, 0.5, 0.9])
    where = rng.integers(4)
    if where == 0:  # well inside
        x = rng.uniform(x_min + 0.45, x_max - 0.45, n)
        y = rng.uniform(y_min + 0.45, y_max - 0.45, n)
    elif where == 1:  # anywhere on the raster, the discs over its edges
        x = rng.uniform(x_min, x_max, n)
        y = rng.uniform(y_min, y_max, n)
    elif where == 2:  # around and beyond the edges, off the raster on either side
        x = rng.uniform(x_min - 0.6, x_max + 0.6, n)
        y = rng.uniform(y_min - 0.6, y_max + 0.6, n)
    else:  # a cluster near a corner (neighbours in sight), one robot far away
        x = x_min + 0.05 + rng.normal(0.0, 0.15, n)
        y = y_max - 0.05 + rng.normal(0.0, 0.15, n)
        x[-1], y[-1] = -10.0, 7.5
    poses = np.vstack([x, y, rng.uniform(-4.0, 4.0, n)])
    pivot = int(rng.integers(n))
    signals = rng.integers(-1, 5, n)
    distances = None
    if rng.random() < 0.5:
        distances = np.where(rng.random((7, n)) < 0.3, rng.uniform(0.0, 0.2, (7, n)), -1.0)
    vision_ok = None if rng.random() < 0.5 else rng.random(n) < 0.7
    heading = float(rng.uniform(-3, 3))
    return poses, pivot, heading, spill, bounds, res, signals, distances, vision_ok


def _assert_same(got: ObservationBatch, want: ObservationBatch) -> None:
    for f in dataclasses.fields(ObservationBatch):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray), f.name
            assert a.dtype == b.dtype, (f.name, a.dtype, b.dtype)
            np.testing.assert_array_equal(a, b, err_msg=f.name, strict=True)
        else:
            assert a is b, f.name


@pytest.mark.parametrize("n", [1, 2, 6, 16, 50])
def test_kernel_observes_exactly_as_numpy(n):
    """Random steps (see _step) with random sensing options (r_vision, sample spacing, radio
    range, pivot and neighbour noise, dropouts), the resolution changing between steps (a new
    template), the noise of both builders drawn from the same seed."""
    kernel = _kernel()
    rng = np.random.default_rng(100 + n)
    slow_path = fast_path = 0
    for _ in range(6):
        plain, fast = _builders(rng, kernel)
        for _ in range(8):
            args = _step(rng, n)
            want = plain.build(*args)
            got = fast.build(*args)
            _assert_same(got, want)
            if n > 1:
                assert want.vision_x.shape[1] == plain._template.shape[0]
                x, y = args[0][0, want.robots], args[0][1, want.robots]
                (x_min, _, y_min, _), res = args[4], args[5]
                ny, nx = args[3].shape
                r, c = np.floor((y - y_min) / res), np.floor((x - x_min) / res)
                reach = plain._reach
                inner = (r >= reach) & (r < ny - reach) & (c >= reach) & (c < nx - reach)
                fast_path += inner.all()
                slow_path += not inner.all()
        # the same number of draws: the generators are still in step
        assert fast.rng.random() == plain.rng.random()
    if n > 1:
        assert fast_path > 0 and slow_path > 0  # both of numpy's paths were compared


def test_the_cases_would_see_a_fused_multiply_add():
    """The random steps tell the float32 sums of products from a fused multiply-add (one
    rounding), so the identity above would catch a compiler contracting them."""
    rng = np.random.default_rng(7)
    builder = ObservationBuilder(0.4, 0.02)
    args = _step(rng, 16)
    batch = builder.build(*args)
    poses, _, _, _, bounds, res = args[:6]
    th = poses[2, batch.robots]
    ci, si = np.cos(th), np.sin(th)
    x, y = poses[0, batch.robots], poses[1, batch.robots]
    col0 = np.floor((x - bounds[0]) / res)
    row0 = np.floor((y - bounds[2]) / res)
    cx = bounds[0] + (col0 + 0.5) * res - x
    cy = bounds[2] + (row0 + 0.5) * res - y
    base = (ci * cx + si * cy).astype(np.float32)[:, None].astype(np.float64)
    ox32, oy32 = builder._scaled_offsets(res)
    c32, s32 = ci.astype(np.float32)[:, None], si.astype(np.float32)[:, None]
    # fma(c32, ox32, base): the float32 product is exact in float64
    fused = (base + c32.astype(np.float64) * ox32.astype(np.float64)).astype(np.float32)
    fused = fused + s32 * oy32
    assert np.array_equal(base.astype(np.float32) + c32 * ox32 + s32 * oy32, batch.vision_x)
    assert (fused != batch.vision_x).mean() > 0.01


def test_the_compiled_core_has_no_fused_multiply_add():
    """The machine code itself (this CPU's): no vfmadd/vfmsub/vfnmadd instruction."""
    numba = pytest.importorskip("numba")
    from rps_pivot.accel import vision

    core = numba.njit(nogil=True)(vision._core)  # not cached: cached code cannot be inspected
    builder = ObservationBuilder(0.4, 0.02)
    builder.kernel = vision.kernel_of(core)
    args = _step(np.random.default_rng(3), 6)
    _assert_same(builder.build(*args), ObservationBuilder(0.4, 0.02).build(*args))
    (asm,) = core.inspect_asm().values()
    assert re.search(r"\bvmul[ps]s\b", asm)  # the float32 products are there
    assert re.findall(r"\bv?fn?m(?:add|sub)\w*", asm) == []


def _summary(config, observer_kernel) -> tuple[str, dict]:
    """A run as ``run_local`` makes it, the observer's kernel set: its summary (no timings),
    as exact JSON, and its series."""
    from robotarium_shim import alias
    from robotarium_shim.settings import use_settings
    from rps_pivot.mission.loop import CoverageMission

    alias.install()
    with use_settings(arena=config.arena, fast=True, show_figure=False):
        mission = CoverageMission(config, show_figure=False)
        mission.world.kernel = sweep_kernel()
        mission.observer.kernel = observer_kernel
        r = mission.make_robotarium(skip_initialization=True)
        result = mission.run(r)
    summary = {k: v for k, v in result.summary.items() if k not in WALL_CLOCK_FIELDS}
    return json.dumps(_jsonable(summary), sort_keys=True), result.series


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("sc2", {"n_robots": 6, "seed": 0}),
        ("sc3", {"seed": 0}),
        ("sc2", {"n_robots": 6, "seed": 1, "faults": (Fault("sensing", 2, 100, 400),)}),
    ],
    ids=["sc2-N6", "sc3", "sc2-vision-fault"],
)
def test_a_run_with_the_kernel_is_the_run_without(name, overrides):
    """The same summary and the same series (timings aside), to the bit."""
    kernel = _kernel()
    if name == "sc2" and "faults" in overrides:
        overrides = {**overrides, "max_iterations": 500}
    config = scenario_config(name, **overrides)
    want, want_series = _summary(config, None)
    got, got_series = _summary(config, kernel)
    assert got == want
    assert sorted(got_series) == sorted(want_series)
    for key, series in want_series.items():
        if key == "qp_seconds":  # a timing
            continue
        np.testing.assert_array_equal(got_series[key], series, err_msg=key, strict=True)


def test_kernel_wants_a_boolean_raster():
    builder = ObservationBuilder(0.4, 0.02)
    builder.kernel = _kernel()
    poses = np.array([[0.0, 0.2], [0.0, 0.1], [0.0, 1.0]])
    spill = np.ones((300, 300))
    bounds = (-1.5, 1.5, -1.5, 1.5)
    with pytest.raises(TypeError, match="spill must be a boolean raster, got dtype float64"):
        builder.build(poses, 0, 0.0, spill, bounds, 0.01, np.array([0, 1]))


def test_kernel_switch(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "off")
    assert observation_kernel() is None
