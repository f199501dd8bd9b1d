"""Spill raster, coverage model (eqs. 3-4) and the vectorised sweep."""

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from rps_pivot.model.geometry import SHAPES, Packing, spill_from_packing
from rps_pivot.model.raster import strip_quads, sweep_coverage
from rps_pivot.model.world import SpillWorld

BOUNDS = (-1.6, 1.6, -1.0, 1.0)
D = 0.33


def full_world(res=0.01, bounds=BOUNDS, packing=None):
    """Every cell spilled; packing the whole arena unless given."""
    packing = packing or Packing("circle", 5.0)
    box = Polygon([(-10, -10), (10, -10), (10, 10), (-10, 10)])
    return SpillWorld.from_geometry(bounds, box, packing, res)


def poses(x, y, th):
    return np.array([[x], [y], [th]], dtype=float)


def drive(world, x0, y0, th, length, step, d=D, left_turn=0.0):
    """Drive (optionally along an arc with heading rate left_turn per metre); return area."""
    n = round(length / step)
    x, y, h = x0, y0, th
    total = 0.0
    for _ in range(n):
        nh = h + left_turn * step
        mid = 0.5 * (h + nh)
        nx, ny = x + step * math.cos(mid), y + step * math.sin(mid)
        total += world.sweep(poses(x, y, h), poses(nx, ny, nh), np.array([True]), d)[0]
        x, y, h = nx, ny, nh
    return total


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("res", [0.01, 0.005])
def test_initial_area_within_half_percent(shape, res):
    packing = Packing(shape, 1.0, (0.05, -0.03), 0.3)
    w = SpillWorld.from_geometry((-1.5, 1.5, -1.5, 1.5), spill_from_packing(packing), packing, res)
    assert w.initial_area == pytest.approx(packing.area, rel=5e-3)
    assert w.remaining_area() == pytest.approx(w.initial_area, rel=1e-12)
    assert w.total_remaining_area() == pytest.approx(w.initial_area, rel=2e-3)


def test_raster_layout_and_indices():
    w = full_world(res=0.02)
    assert (w.ny, w.nx) == (100, 160)
    assert w.spill.shape == w.in_packing.shape == w.swept.shape == w.remaining.shape == (100, 160)
    assert w.spill.dtype == bool and w.remaining.dtype == np.float64
    assert w.xs[0] == pytest.approx(-1.59) and w.ys[-1] == pytest.approx(0.99)
    row, col = w.world_to_index(np.array([-1.6 + 1e-9, 0.011]), np.array([-1.0 + 1e-9, 0.5]))
    np.testing.assert_array_equal(row, [0, 75])
    np.testing.assert_array_equal(col, [0, 80])
    x, y = w.index_to_world(row, col)
    np.testing.assert_allclose(x, [-1.59, 0.01])
    np.testing.assert_allclose(y, [-0.99, 0.51])


def test_patch_is_a_view_of_the_window():
    w = full_world()
    xs, ys, sp, inp = w.patch(0.2, -0.1, 0.4)
    assert np.shares_memory(sp, w.spill) and np.shares_memory(inp, w.in_packing)
    assert np.shares_memory(xs, w.xs)
    assert sp.shape == (ys.size, xs.size) == inp.shape
    assert xs.min() >= 0.2 - 0.4 - 1e-12 and xs.max() <= 0.2 + 0.4 + 1e-12
    assert xs.size == 80 and ys.size == 80
    # clipped at the wall
    xs, ys, sp, _ = w.patch(1.55, 0.0, 0.4)
    assert xs.max() == pytest.approx(1.595) and sp.shape == (ys.size, xs.size)


def test_straight_move_cleans_length_times_d():
    w = full_world()
    before = w.total_remaining_area()
    area = w.sweep(poses(-0.5, 0.1, 0.0), poses(0.3, 0.1, 0.0), np.array([True]), D)
    assert area[0] == pytest.approx(0.8 * D, abs=(0.8 + D) * 0.01)
    assert before - w.total_remaining_area() == pytest.approx(area[0], rel=1e-12)
    # along a diagonal heading
    w = full_world()
    area = w.sweep(
        poses(-0.5, -0.5, 0.7),
        poses(-0.5 + 0.6 * math.cos(0.7), -0.5 + 0.6 * math.sin(0.7), 0.7),
        np.array([True]),
        D,
    )
    assert area[0] == pytest.approx(0.6 * D, abs=(0.6 + D) * 0.01)


def test_strip_lies_to_the_left():
    w = full_world()
    w.sweep(poses(0.0, 0.0, math.pi / 2), poses(0.0, 0.5, math.pi / 2), np.array([True]), D)
    cleaned = w.initial_spill & ~w.spill
    gx, gy = np.meshgrid(w.xs, w.ys)
    # heading north: left is west, so cleaned cells have x in [-d, 0], y in [0, 0.5]
    assert cleaned.sum() > 0
    assert gx[cleaned].max() <= 0.0 and gx[cleaned].min() >= -D
    assert gy[cleaned].min() >= 0.0 and gy[cleaned].max() <= 0.5
    assert not cleaned[gx > 0.0].any()
    q = strip_quads(poses(0, 0, 0.0), poses(1, 0, 0.0), 0.5)
    np.testing.assert_allclose(q[0], [[0, 0], [1, 0], [1, 0.5], [0, 0.5]], atol=1e-15)


def test_rotation_in_place_cleans_fan():
    w = full_world(res=0.005)
    angle = math.pi / 2
    steps = 200
    total = 0.0
    for k in range(steps):
        a, b = k * angle / steps, (k + 1) * angle / steps
        total += w.sweep(poses(0.0, 0.0, a), poses(0.0, 0.0, b), np.array([True]), D)[0]
    assert total == pytest.approx(angle * D * D / 2, rel=0.03)
    # one big step: the triangle A, A + d left(a), A + d left(b)
    w = full_world(res=0.005)
    tri = w.sweep(poses(0.0, 0.0, 0.0), poses(0.0, 0.0, 1.0), np.array([True]), D)[0]
    assert tri == pytest.approx(D * D * math.sin(1.0) / 2, rel=0.03)


def test_inactive_robot_cleans_nothing():
    w = full_world()
    p0 = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    p1 = np.array([[0.3, 0.8], [0.0, 0.0], [0.0, 0.0]])
    area = w.sweep(p0, p1, np.array([False, True]), D)
    assert area[0] == 0.0 and area[1] > 0.09
    gx, _ = np.meshgrid(w.xs, w.ys)
    assert not (~w.spill & (gx < 0.45)).any()
    area = w.sweep(p0, p1, np.array([False, False]), D)
    np.testing.assert_array_equal(area, [0.0, 0.0])


def test_overlapping_robots_share_a_cell_in_proportion_to_demand():
    w = full_world()
    before = w.total_remaining_area()
    p0 = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    p1 = np.array([[0.3, 0.3, 0.4], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    area = w.sweep(p0, p1, np.ones(3, bool), D)
    removed = before - w.total_remaining_area()
    assert area.sum() == pytest.approx(removed, rel=1e-12)
    # x in [0, 0.1] asked for by robots 0 and 1 (half each), [0.1, 0.3] by all three (a third
    # each), [0.3, 0.4] by robot 2 alone
    tol = 0.01 * (0.4 + D)
    assert area[0] == pytest.approx((0.1 / 2 + 0.2 / 3) * D, abs=tol)
    assert area[1] == pytest.approx(area[0], rel=1e-12)
    assert area[2] == pytest.approx((0.2 / 3 + 0.1) * D, abs=tol)
    assert removed == pytest.approx(0.4 * D, abs=tol)
    # x in [0.1, 0.3] swept by all three, [0, 0.1] by two: 0.3 of 0.4 swept more than once
    assert w.swept.max() == pytest.approx(3.0, abs=1e-9)
    assert w.overlap_ratio() == pytest.approx(0.75, abs=0.04)


@pytest.mark.parametrize(("heading", "turn"), [(0.0, 0.0), (0.37, 0.0), (2.0, -1.5), (1.0, 0.8)])
def test_gapless_strip_no_double_count(heading, turn):
    """0.0025 m per step at 1 cm: every cell inside the strip cleaned, none twice."""
    w = full_world()
    x0, y0, length = -0.4, -0.3, 0.6
    drive(w, x0, y0, heading, length, 0.0025, left_turn=turn)
    assert w.swept.max() == pytest.approx(1.0, abs=1e-9)
    assert w.overlap_ratio() == pytest.approx(0.0, abs=1e-12)
    if turn == 0.0:
        gx, gy = np.meshgrid(w.xs, w.ys)
        u = (gx - x0) * math.cos(heading) + (gy - y0) * math.sin(heading)
        v = -(gx - x0) * math.sin(heading) + (gy - y0) * math.cos(heading)
        eps = 0.75 * w.resolution  # cells whose whole area lies inside (outside) the strip
        inside = (u > eps) & (u < length - eps) & (v > eps) & (v < D - eps)
        outside = (u < -eps) | (u > length + eps) | (v < -eps) | (v > D + eps)
        assert inside.sum() > 1500
        np.testing.assert_allclose(w.remaining[inside], 0.0, atol=1e-12)
        assert np.all(w.remaining[outside] == 1.0)
        area = (1.0 - w.remaining).sum() * w.cell_area
        assert area == pytest.approx(length * D, rel=2e-3)


def test_remaining_area_tracks_packing_and_set_packing():
    packing = Packing("circle", 0.5, (-0.6, 0.0))
    spill = Polygon([(-1.5, -0.8), (1.5, -0.8), (1.5, 0.8), (-1.5, 0.8)])
    w = SpillWorld.from_geometry(BOUNDS, spill, packing)
    a0 = w.remaining_area()
    assert a0 == pytest.approx(math.pi * 0.25, rel=5e-3)
    assert w.initial_area == a0
    # sweep outside the packing: A(t) unchanged, total falls
    t0 = w.total_remaining_area()
    w.sweep(poses(0.5, 0.0, 0.0), poses(0.8, 0.0, 0.0), np.array([True]), D)
    assert w.remaining_area() == a0
    assert w.total_remaining_area() < t0 - 0.09
    # sweep across the packing edge: A(t) falls by the part inside
    w.sweep(poses(-0.9, -0.1, 0.0), poses(0.0, -0.1, 0.0), np.array([True]), D)
    exact_in = np.count_nonzero(w.spill & w.in_packing) * w.cell_area
    assert w.remaining_area() == pytest.approx(exact_in, rel=1e-12)
    exact_total = np.count_nonzero(w.spill) * w.cell_area
    assert w.total_remaining_area() == pytest.approx(exact_total, rel=1e-12)
    # next tile: A(0) of the new packing counts what is left there
    nxt = packing.translated((0.6, 0.0))
    w.set_packing(nxt)
    assert w.in_packing.sum() * w.cell_area == pytest.approx(math.pi * 0.25, rel=5e-3)
    left = np.count_nonzero(w.spill & w.in_packing) * w.cell_area
    assert w.initial_area == pytest.approx(left, rel=1e-12)
    assert w.remaining_area() == pytest.approx(left, rel=1e-12)
    assert left < math.pi * 0.25 - 0.05


def test_sweep_coverage_pure_and_bounded():
    # robot 0 drives 0.1 m inside the raster; robot 1 runs off its east edge at x = 1.6
    p0 = np.array([[0.0, 1.55], [0.0, 0.0], [0.0, 0.0]])
    p1 = np.array([[0.1, 1.7], [0.0, 0.0], [0.0, 0.0]])
    before = (p0.copy(), p1.copy())
    shape, res = (200, 320), 0.01
    robot, cell, share = sweep_coverage(p0, p1, np.array([True, True]), D, (-1.6, -1.0), res, shape)
    assert np.array_equal(p0, before[0]) and np.array_equal(p1, before[1])  # inputs untouched
    assert set(robot.tolist()) == {0, 1} and np.all(np.diff(robot) >= 0)
    assert cell.min() >= 0 and cell.max() < shape[0] * shape[1]
    assert np.all((share > 0.0) & (share <= 1.0 + 1e-12))
    # covered area = length x d (to the scanline resolution), only what lies inside the raster
    area = np.bincount(robot, weights=share, minlength=2) * res * res
    assert area[0] == pytest.approx(0.1 * D, rel=1e-6)
    assert area[1] == pytest.approx(0.05 * D, rel=1e-6)
    assert np.all(cell[robot == 1] % shape[1] <= shape[1] - 1)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda w: w.sweep(np.zeros((2, 1)), np.zeros((2, 1)), np.ones(1, bool), D), r"\(3, N\)"),
        (lambda w: w.sweep(np.zeros((3, 2)), np.zeros((3, 1)), np.ones(1, bool), D), "match"),
        (lambda w: w.sweep(np.zeros((3, 1)), np.zeros((3, 1)), np.ones(2, bool), D), "active"),
        (lambda w: w.sweep(np.zeros((3, 1)), np.zeros((3, 1)), np.ones(1, bool), -0.1), "-0.1"),
        (
            lambda w: w.sweep(np.full((3, 1), np.nan), np.zeros((3, 1)), np.ones(1, bool), D),
            "finite",
        ),
    ],
)
def test_sweep_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call(full_world(res=0.05))


def test_world_bad_input():
    box = Polygon([(0, 0), (1, 0), (1, 1)])
    with pytest.raises(ValueError, match=r"resolution.*-0.01"):
        SpillWorld.from_geometry(BOUNDS, box, Packing(), -0.01)
    with pytest.raises(ValueError, match=r"x_min < x_max.*\(1.0, -1.0"):
        SpillWorld.from_geometry((1.0, -1.0, 0.0, 1.0), box, Packing())
    with pytest.raises(TypeError, match=r"Packing"):
        SpillWorld.from_geometry(BOUNDS, box, "circle")
    with pytest.raises(ValueError, match=r"shape"):
        SpillWorld(BOUNDS, np.zeros((3, 3), bool), Packing(), 0.01)


def _reference_cells(quad, x0, y0, res, shape):
    """Brute force over the whole raster: even-odd crossing rule, ray to +x, half-open in y."""
    ny, nx = shape
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * res, y0 + (np.arange(ny) + 0.5) * res)
    inside = np.zeros(shape, dtype=bool)
    for k in range(4):
        (xa, ya), (xb, yb) = quad[k], quad[(k + 1) % 4]
        if (ya, xa) > (yb, xb):
            xa, ya, xb, yb = xb, yb, xa, ya
        if yb == ya:
            continue
        x_cut = xa + (gy - ya) * ((xb - xa) / (yb - ya))
        inside ^= (ya <= gy) & (gy < yb) & (gx < x_cut)
    return inside


ARENA_BOX = Polygon([(-0.6, -0.5), (0.6, -0.5), (0.6, 0.5), (-0.6, 0.5)])


def test_sweep_coverage_matches_shapely():
    # each robot's covered area is its strip's (valid quads), cut to the raster, to within the
    # scanline resolution; no cell is covered more than once by one robot's strip
    rng = np.random.default_rng(11)
    n = 12
    shape, origin, res = (100, 120), (-0.6, -0.5), 0.01
    for trial in range(6):
        xy = rng.uniform(-0.3, 0.3, (2, n))
        p0 = np.vstack([xy, rng.uniform(-4, 4, n)])
        step = rng.uniform(0.0, 0.08, n) * (1 if trial % 2 else -1)  # even trials: backwards
        dth = rng.uniform(-1.2, 1.2, n)
        p1 = p0 + np.vstack([step * np.cos(p0[2]), step * np.sin(p0[2]), dth])
        robot, cell, share = sweep_coverage(p0, p1, np.ones(n, bool), D, origin, res, shape)
        quads = strip_quads(p0, p1, D)
        for i in range(n):
            per_cell = np.bincount(cell[robot == i], weights=share[robot == i])
            assert per_cell.max(initial=0.0) <= 1.0 + 1e-12
            poly = Polygon(quads[i])
            if poly.is_valid and poly.area > 0:
                poly = poly.intersection(ARENA_BOX)
                assert per_cell.sum() * res * res == pytest.approx(
                    poly.area, abs=poly.length * res / 8 + 4 * res * res
                )
                rows = np.flatnonzero(per_cell) // shape[1]
                ys = origin[1] + rows * res
                assert np.all(ys <= quads[i, :, 1].max() + 1e-12)


# ---------------------------------------------------------------------------------------------
# Processing capacity (eq. 3: a robot removes at most V dt per step) and the spill threshold

DT = 0.033
CAP = 0.075 * D * DT  # V dt


def mass(w):
    """Spill left in the raster, residue below the threshold included (m^2)."""
    return w.remaining.sum() * w.cell_area


def test_capacity_holds_driving_fast_and_turning_on_the_spot():
    w = full_world()
    before = mass(w)
    x, y, th = -0.5, 0.0, 0.3
    removed = []
    for _ in range(60):  # 0.2 m/s: 2.7 x the spill the capacity allows under a full strip
        nx_, ny_ = x + 0.2 * DT * math.cos(th), y + 0.2 * DT * math.sin(th)
        removed.append(w.sweep(poses(x, y, th), poses(nx_, ny_, th), np.array([True]), D, CAP)[0])
        x, y = nx_, ny_
    # over full spill the capacity is the binding limit: every step removes exactly V dt
    np.testing.assert_allclose(removed[1:], CAP, rtol=1e-9)
    assert before - mass(w) == pytest.approx(sum(removed), rel=1e-9)
    # what exceeds the capacity stays behind: the cells nearest the robot are cleaned first, so
    # the drive cleans a band V / v = 0.124 m wide along its track, the rest of the strip stays
    gx, gy = np.meshgrid(w.xs, w.ys)
    u = (gx + 0.5) * math.cos(0.3) + gy * math.sin(0.3)
    v = -(gx + 0.5) * math.sin(0.3) + gy * math.cos(0.3)
    track = (u > 0.02) & (u < 0.2 * DT * 58)
    assert not w.spill[track & (v > 0.01) & (v < 0.11)].any()
    assert np.all(w.remaining[track & (v > 0.14) & (v < D - 0.01)] == 1.0)
    for _ in range(60):  # on the spot at 4 rad/s: each step's fan holds ~ 6 x V dt
        out = w.sweep(poses(x, y, th), poses(x, y, th + 4 * DT), np.array([True]), D, CAP)
        removed.append(out[0])
        th += 4 * DT
    removed = np.array(removed)
    assert removed.max() <= CAP * (1 + 1e-9)
    assert removed[60:].max() == pytest.approx(CAP, rel=1e-9)
    assert before - mass(w) == pytest.approx(removed.sum(), rel=1e-9)


@pytest.mark.parametrize("heading", [0.0, 0.37, math.pi / 4, 1.2, math.pi / 2, 2.9])
def test_at_capacity_speed_the_strip_is_cleaned(heading):
    """At V/d a full strip holds V dt per step: it is cleaned (remainders below CLEAN_BELOW)."""
    w = full_world()
    step = 0.075 * DT
    x, y = -0.4, -0.3
    removed = []
    for _ in range(round(0.6 / step)):
        nx_, ny_ = x + step * math.cos(heading), y + step * math.sin(heading)
        removed.append(
            w.sweep(poses(x, y, heading), poses(nx_, ny_, heading), np.array([True]), D, CAP)[0]
        )
        x, y = nx_, ny_
    assert max(removed) <= CAP * (1 + 1e-9)
    gx, gy = np.meshgrid(w.xs, w.ys)
    u = (gx + 0.4) * math.cos(heading) + (gy + 0.3) * math.sin(heading)
    v = -(gx + 0.4) * math.sin(heading) + (gy + 0.3) * math.cos(heading)
    eps = 0.75 * w.resolution
    inside = (u > eps) & (u < 0.6 - 2 * step - eps) & (v > eps) & (v < D - eps)
    assert not w.spill[inside].any()
    assert w.remaining[inside].max() < 0.03


def test_two_robots_sweeping_one_cell_share_it_in_proportion():
    # one strip for both robots, 2 V dt of spill under it: both take the cells nearest to them
    # first, the same cells: each of those is split evenly, each robot gets the same
    w = full_world()
    step = 2 * 0.075 * DT
    p0 = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    p1 = np.array([[step, step], [0.0, 0.0], [0.0, 0.0]])
    before = mass(w)
    out = w.sweep(p0, p1, np.ones(2, bool), D, CAP)
    assert out[0] == pytest.approx(out[1], rel=1e-12)
    assert out.max() <= CAP * (1 + 1e-9)
    assert out.sum() == pytest.approx(before - mass(w), rel=1e-9)
    assert CAP * (1 - 1e-9) <= out.sum() <= 2 * CAP
    # a strip whose part near the robots is clean: they then share the far part, each within
    # its capacity, and what they swept in common counts once
    w = full_world()
    w.remaining[w.ys[:, None] < 0.1 + 0 * w.xs[None, :]] = 0.0
    w = SpillWorld(w.bounds, w.remaining, w.packing, w.resolution)
    step = 1.5 * 0.075 * DT
    p1 = np.array([[step, step], [0.0, 0.0], [0.0, 0.0]])
    before = mass(w)
    out = w.sweep(p0, p1, np.ones(2, bool), D, CAP)
    assert out[0] == pytest.approx(out[1], rel=1e-12)
    assert out.sum() == pytest.approx(before - mass(w), rel=1e-9)
    assert out.sum() == pytest.approx(step * (D - 0.1), rel=0.05)  # all the wet part, once
    assert out.max() <= CAP * (1 + 1e-9)
    assert w.remaining.min() >= 0.0


def test_spill_threshold_for_vision_and_area():
    raster = np.zeros((100, 160))
    raster[50, 80], raster[50, 81], raster[50, 82] = 1.0, 0.05, 0.051
    w = SpillWorld((-1.6, 1.6, -1.0, 1.0), raster, Packing("circle", 5.0), 0.02)
    assert w.clean_below == 0.05
    np.testing.assert_array_equal(np.flatnonzero(w.spill), [50 * 160 + 80, 50 * 160 + 82])
    assert w.remaining_area() == pytest.approx(1.051 * w.cell_area, rel=1e-12)
    assert w.residue_area() == pytest.approx(0.05 * w.cell_area, rel=1e-12)
    # clean_below = 0: every trace of spill counts
    w0 = SpillWorld((-1.6, 1.6, -1.0, 1.0), raster, Packing("circle", 5.0), 0.02, clean_below=0.0)
    assert w0.spill.sum() == 3 and w0.residue_area() == 0.0
    # a pass that leaves less than clean_below drops the cell from A(t) and from sight
    w = full_world()
    w.remaining[:, 250:] = 0.04
    w = SpillWorld(w.bounds, w.remaining, w.packing, w.resolution)
    assert not w.spill[:, 250:].any() and w.spill[:, :250].all()
    assert w.remaining_area() == pytest.approx(250 * 200 * w.cell_area, rel=1e-9)
    assert w.residue_area() == pytest.approx(70 * 200 * 0.04 * w.cell_area, rel=1e-9)
    a0, r0 = w.remaining_area(), w.residue_area()
    w.sweep(poses(0.0, 0.0, 0.0), poses(0.1, 0.0, 0.0), np.array([True]), D, 0.5 * 0.1 * D)
    # half the strip's spill taken, nearest first: the near half is clean, the far half intact
    assert a0 - w.remaining_area() == pytest.approx(0.5 * 0.1 * D, rel=1e-6)
    gx, gy = np.meshgrid(w.xs, w.ys)
    along = (gx > 0.01) & (gx < 0.09)
    assert not w.spill[along & (gy > 0.005) & (gy < D / 2 - 0.02)].any()
    assert np.all(w.remaining[along & (gy > D / 2 + 0.02) & (gy < D - 0.005)] == 1.0)
    # cells left with at most clean_below drop out of A(t) and out of sight, into the residue
    w.remaining[along & (gy > D / 2 + 0.02) & (gy < D - 0.005)] = 0.03
    w = SpillWorld(w.bounds, w.remaining, w.packing, w.resolution)
    assert not w.spill[along & (gy > D / 2 + 0.02) & (gy < D - 0.005)].any()
    assert w.residue_area() > r0
    # the incremental bookkeeping matches a recount from the remaining fractions
    w.sweep(poses(0.0, 0.2, 0.0), poses(0.3, 0.25, 0.4), np.array([True]), D, 2e-3)
    counted = w.remaining > w.clean_below
    assert w.remaining_area() == pytest.approx(w.remaining[counted].sum() * w.cell_area, rel=1e-12)
    assert w.residue_area() == pytest.approx(w.remaining[~counted].sum() * w.cell_area, rel=1e-12)
    with pytest.raises(ValueError, match="clean_below"):
        SpillWorld((-1.6, 1.6, -1.0, 1.0), raster, Packing("circle", 5.0), 0.02, clean_below=1.0)
    with pytest.raises(ValueError, match="fractions"):
        SpillWorld((-1.6, 1.6, -1.0, 1.0), raster + 1.0, Packing("circle", 5.0), 0.02)
    with pytest.raises(ValueError, match="capacity"):
        w.sweep(poses(0, 0, 0), poses(0.1, 0, 0), np.array([True]), D, -1.0)


def test_sort4_sorts_rows_exactly():
    from rps_pivot.model.raster import _sort4

    rng = np.random.default_rng(5)
    a = rng.normal(size=(500, 4))
    a[rng.random(a.shape) < 0.3] = np.inf
    a[::7, 1] = a[::7, 0]  # ties
    assert np.array_equal(np.stack(_sort4(a), axis=1), np.sort(a, axis=1))


def test_strip_pieces_lie_in_their_boxes():
    """The sweep's dense (robot, cell) count relies on every piece lying in its strip's box."""
    from rps_pivot.model.raster import strip_pieces

    rng = np.random.default_rng(11)
    origin, res, shape = (-1.5, -1.5), 0.01, (300, 300)
    for _ in range(30):
        n = 6
        p0 = np.vstack([rng.uniform(-1.7, 1.7, (2, n)), rng.uniform(-np.pi, np.pi, n)])
        p1 = p0 + np.vstack([rng.normal(0, 0.05, (2, n)), rng.normal(0, 0.5, n)])
        active = rng.random(n) < 0.8
        slot, cell, share, robots, box = strip_pieces(p0, p1, active, D, origin, res, shape, 8)
        assert np.array_equal(robots, np.flatnonzero(active))
        if cell.size == 0:
            continue
        r0, c0, height, width = box
        row, col = np.divmod(cell, shape[1])
        assert np.all((row >= r0[slot]) & (row < r0[slot] + height[slot]))
        assert np.all((col >= c0[slot]) & (col < c0[slot] + width[slot]))
        assert np.all(share >= 0.0) and np.all(share <= 1.0 / 8 + 1e-12)


def test_atomic_path_leaves_nothing_half_written(tmp_path):
    from rps_pivot.model.metrics import atomic_path

    target = tmp_path / "out.txt"
    with pytest.raises(RuntimeError, match="boom"), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []  # no target, no temporary file
    with atomic_path(target) as tmp:
        tmp.write_text("whole")
        assert not target.exists()
    assert target.read_text() == "whole" and list(tmp_path.iterdir()) == [target]
    assert target.stat().st_mode & 0o777 == 0o644
