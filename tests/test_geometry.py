"""Packings, radial function, spills, partitions and arena checks."""

import itertools
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from rps_pivot.model.geometry import (
    SHAPES,
    Packing,
    blob_spill,
    check_inside,
    half_plane_spill,
    partial_disc_spill,
    polygon_spill,
    radial_function,
    spill_from_packing,
)
from rps_pivot.model.tiling import (
    hex_lattice_packings,
    hexagon_tiling_packings,
    square_tiling_packings,
    visit_order,
)

POLYGONS = ("square", "triangle", "hexagon")


@pytest.mark.parametrize("shape", SHAPES)
def test_area_analytic_and_polygon(shape):
    p = Packing(shape, 1.3, (0.2, -0.4), 0.7)
    expected = {
        "circle": math.pi * 1.69,
        "square": 2.0 * 1.69,
        "triangle": 3.0 * math.sqrt(3.0) / 4.0 * 1.69,
        "hexagon": 3.0 * math.sqrt(3.0) / 2.0 * 1.69,
    }[shape]
    assert p.area == pytest.approx(expected, rel=1e-12)
    poly = p.polygon()
    assert poly.is_valid
    tol = 1e-4 if shape == "circle" else 1e-12
    assert poly.area == pytest.approx(expected, rel=tol)
    assert poly.centroid.x == pytest.approx(0.2, abs=1e-9)
    assert poly.centroid.y == pytest.approx(-0.4, abs=1e-9)


@pytest.mark.parametrize("shape", POLYGONS)
def test_heading_points_at_first_vertex(shape):
    p = Packing(shape, 2.0, (1.0, 1.0), 0.3)
    v = p.vertices()[0]
    assert math.atan2(v[1] - 1.0, v[0] - 1.0) == pytest.approx(0.3, abs=1e-12)
    assert p.radial(0.3) == pytest.approx(2.0, rel=1e-12)
    assert p.inradius == pytest.approx(2.0 * math.cos(math.pi / p.n_sides), rel=1e-12)
    # the closest boundary point lies midway between two vertices
    assert p.radial(0.3 + math.pi / p.n_sides) == pytest.approx(p.inradius, rel=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("heading", [0.0, 0.4, -1.3, 2.9])
def test_radial_matches_shapely_boundary(shape, heading):
    p = Packing(shape, 0.8, (0.3, -0.2), heading)
    poly = p.polygon()
    theta = np.linspace(-math.pi, 3 * math.pi, 173)
    r = p.radial(theta)
    assert r.shape == theta.shape
    cx, cy = p.center
    for th, ri in zip(theta, r, strict=True):
        ray = LineString([(cx, cy), (cx + 3 * math.cos(th), cy + 3 * math.sin(th))])
        hit = ray.intersection(poly.boundary)
        dist = Point(cx, cy).distance(hit)
        tol = 1e-4 if shape == "circle" else 1e-9
        assert ri == pytest.approx(dist, abs=tol)


def test_radial_function_arrays_and_relative_angles():
    th = np.linspace(0, 2 * math.pi, 50).reshape(5, 10)
    r = radial_function("hexagon", 1.0, 0.0, th)
    assert r.shape == (5, 10)
    p = Packing("hexagon", 1.0, (0.0, 0.0), 0.5)
    np.testing.assert_allclose(p.radial(th + 0.5), r, rtol=1e-12)
    assert np.all(r <= 1.0 + 1e-12)
    assert np.all(r >= math.cos(math.pi / 6) - 1e-12)
    assert isinstance(radial_function("circle", 2.0, 0.0, 1.0), float)
    np.testing.assert_array_equal(radial_function("circle", 2.0, 0.0, th), np.full((5, 10), 2.0))


@pytest.mark.parametrize("shape", SHAPES)
def test_contains_matches_shapely(shape):
    p = Packing(shape, 0.9, (0.1, 0.2), 0.25)
    poly = p.polygon()
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.0, 1.2, 20000)
    y = rng.uniform(-0.9, 1.3, 20000)
    ours = p.contains(x, y)
    theirs = shapely.contains_xy(poly, x, y)
    # the circle's polygon is inscribed: ignore points within its sagitta of the boundary
    near = shapely.distance(poly.boundary, shapely.points(x, y)) < 1e-4
    assert np.array_equal(ours[~near], theirs[~near])
    assert 2000 < ours.sum() < 20000
    assert p.contains(0.1, 0.2) is True
    assert p.contains(5.0, 5.0) is False


def test_translated_and_boundary_tangent():
    p = Packing("square", 1.0, (0.0, 0.0), math.pi / 4)
    q = p.translated((2.0, -1.0))
    assert q.center == (2.0, -1.0) and q.shape == "square" and q.heading == p.heading
    # axis-aligned square: east edge has tangent +y
    np.testing.assert_allclose(p.boundary_tangent(0.0), [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(p.boundary_tangent(math.pi / 2), [-1.0, 0.0], atol=1e-12)
    c = Packing("circle", 1.0)
    tangents = c.boundary_tangent(np.array([0.0, math.pi]))
    np.testing.assert_allclose(tangents, [[0, 1], [0, -1]], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"shape": "pentagon"}, "pentagon"),
        ({"radius": 0.0}, "radius.*0.0"),
        ({"radius": -1.0}, "radius.*-1.0"),
        ({"radius": float("nan")}, "radius.*nan"),
        ({"center": (0.0, float("inf"))}, "center.*inf"),
        ({"heading": float("inf")}, "heading.*inf"),
        ({"center": (1.0, 2.0, 3.0)}, "center"),
    ],
)
def test_packing_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Packing(**kwargs)


def test_packing_unknown_shape_lists_valid():
    with pytest.raises(ValueError, match=r"circle.*square.*triangle.*hexagon"):
        Packing("oval")


def test_blob_reproducible_valid_and_in_band():
    a = blob_spill((1.0, 0.5), 0.6, np.random.default_rng(7))
    b = blob_spill((1.0, 0.5), 0.6, np.random.default_rng(7))
    c = blob_spill((1.0, 0.5), 0.6, np.random.default_rng(8))
    assert a.equals_exact(b, 0.0)
    assert not a.equals_exact(c, 1e-6)
    for seed in range(20):
        poly = blob_spill((1.0, 0.5), 0.6, np.random.default_rng(seed), roughness=0.3)
        assert poly.is_valid and poly.is_simple
        xy = np.asarray(poly.exterior.coords)
        r = np.hypot(xy[:, 0] - 1.0, xy[:, 1] - 0.5)
        assert r.min() >= 0.6 * 0.7 - 1e-12
        assert r.max() <= 0.6 * 1.3 + 1e-12
        assert r.max() - r.min() > 0.01  # irregular, not a circle
        assert poly.area == pytest.approx(math.pi * 0.36, rel=0.2)
    smooth = blob_spill((0, 0), 1.0, np.random.default_rng(0), roughness=0.0)
    assert smooth.area == pytest.approx(math.pi, rel=1e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mean_radius": -0.5}, "mean_radius.*-0.5"),
        ({"roughness": 1.0}, "roughness.*1.0"),
        ({"n_points": 3}, "n_points.*3"),
        ({"n_harmonics": -1}, "n_harmonics.*-1"),
    ],
)
def test_blob_validation(kwargs, match):
    args = {"center": (0, 0), "mean_radius": 1.0, "rng": np.random.default_rng(0)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        blob_spill(**args)


def test_polygon_spill_validation():
    sq = polygon_spill([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert sq.area == pytest.approx(1.0)
    with pytest.raises(ValueError, match=r"at least 3"):
        polygon_spill([(0, 0), (1, 0)])
    with pytest.raises(ValueError, match=r"not a valid polygon"):
        polygon_spill([(0, 0), (1, 1), (1, 0), (0, 1)])  # bow tie
    with pytest.raises(ValueError, match=r"zero area"):
        polygon_spill([(0, 0), (1, 1), (2, 2)])
    with pytest.raises(ValueError, match=r"finite"):
        polygon_spill([(0, 0), (1, float("nan")), (2, 0)])


def test_situation_spills():
    p = Packing("circle", 1.0, (0.5, 0.5))
    full = spill_from_packing(p)
    assert full.area == pytest.approx(math.pi, rel=1e-4)
    for shape in SHAPES:
        q = Packing(shape, 1.0, (0.5, 0.5), 0.2)
        part = partial_disc_spill(q, 0.3, direction=1.0)
        assert part.area == pytest.approx(0.3 * q.polygon().area, rel=1e-8)
        assert q.polygon().buffer(1e-9).contains(part)
        # the kept part lies in the given direction
        c = part.centroid
        assert (c.x - 0.5) * math.cos(1.0) + (c.y - 0.5) * math.sin(1.0) > 0.2
    east = half_plane_spill(p, (0.5, 0.5), (1.0, 0.0))
    assert east.area == pytest.approx(math.pi / 2, rel=1e-4)
    assert east.bounds[0] == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ValueError, match=r"fraction.*1.5"):
        partial_disc_spill(p, 1.5)
    with pytest.raises(ValueError, match=r"no spill"):
        half_plane_spill(p, (3.0, 0.5), (1.0, 0.0))


def _union_covers(spill, packs):
    union = shapely.union_all([p.polygon() for p in packs])
    return spill.difference(union).area


@pytest.mark.parametrize("seed", [0, 1])
def test_hex_lattice_covers_with_sqrt3_spacing(seed):
    spill = blob_spill((0.0, 0.0), 1.5, np.random.default_rng(seed), roughness=0.35)
    r = 0.5
    packs = hex_lattice_packings(spill, r)
    assert all(p.shape == "circle" and p.radius == r for p in packs)
    assert _union_covers(spill, packs) < 1e-6
    centres = np.array([p.center for p in packs])
    dist = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(dist, np.inf)
    assert dist.min(axis=1) == pytest.approx(np.full(len(packs), math.sqrt(3) * r), rel=1e-9)
    # every kept disc meets the spill; dropping any one leaves part of the spill uncovered or the
    # disc was needed by area
    for p in packs:
        assert p.polygon().intersection(spill).area > 0.0
    # counts: not wildly more discs than needed (hexagon of area 3 sqrt3/2 r^2 per disc)
    assert len(packs) < 2.5 * spill.area / (1.5 * math.sqrt(3) * r * r) + 12


def test_tilings_cover_without_gaps_or_overlap():
    spill = blob_spill((0.3, -0.2), 1.2, np.random.default_rng(4))
    for fn, shape in ((square_tiling_packings, "square"), (hexagon_tiling_packings, "hexagon")):
        packs = fn(spill, 0.4)
        assert all(p.shape == shape for p in packs)
        assert _union_covers(spill, packs) < 1e-6
        union = shapely.union_all([p.polygon() for p in packs])
        # no overlap: union area equals the sum of tile areas
        assert union.area == pytest.approx(sum(p.area for p in packs), rel=1e-9)
    squares = square_tiling_packings(spill, 0.4)
    # default heading pi/4: axis-aligned tiles of side sqrt(2) r
    x0, y0, x1, y1 = squares[0].polygon().bounds
    assert x1 - x0 == pytest.approx(math.sqrt(2) * 0.4, rel=1e-12)
    assert y1 - y0 == pytest.approx(math.sqrt(2) * 0.4, rel=1e-12)
    rotated = hexagon_tiling_packings(spill, 0.4, heading=0.3)
    assert _union_covers(spill, rotated) < 1e-6
    with pytest.raises(ValueError, match=r"radius.*-0.4"):
        square_tiling_packings(spill, -0.4)


def test_visit_order_visits_each_once_greedily():
    spill = Polygon([(0, 0), (3, 0), (3, 2), (0, 2)])
    packs = hex_lattice_packings(spill, 0.4)
    order = visit_order(packs, (0.0, 0.0))
    assert sorted(order) == list(range(len(packs)))
    assert order == visit_order(packs, (0.0, 0.0))
    centres = np.array([p.center for p in packs])
    first = int(np.argmin(np.hypot(centres[:, 0], centres[:, 1])))
    assert order[0] == first
    # each next packing is the nearest unvisited one
    seen = {order[0]}
    for a, b in itertools.pairwise(order):
        rest = [k for k in range(len(packs)) if k not in seen]
        dist = np.hypot(*(centres[rest] - centres[a]).T)
        assert np.hypot(*(centres[b] - centres[a])) == pytest.approx(dist.min())
        seen.add(b)
    assert visit_order([], (0, 0)) == []


def test_check_inside():
    bounds = (-1.6, 1.6, -1.0, 1.0)
    check_inside(Packing("circle", 0.8), bounds, margin=0.1)
    with pytest.raises(ValueError, match=r"\[-0.9000, 0.9000\].*\[-1.0, 1.0\]"):
        check_inside(Packing("circle", 0.9), bounds, margin=0.2)
    check_inside(Polygon([(0, 0), (1, 0), (1, 0.5)]), bounds)
    with pytest.raises(ValueError, match=r"Polygon with bounds"):
        check_inside(Polygon([(0, 0), (2, 0), (2, 0.5)]), bounds)
    with pytest.raises(ValueError, match=r"margin.*-1"):
        check_inside(Packing("circle", 0.1), bounds, margin=-1)
