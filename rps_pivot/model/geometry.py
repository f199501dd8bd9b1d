"""Packing shapes, the radial function r_P(theta) and spills.

A packing area P_i (eq. 1 of the paper) is a circle or a regular polygon (square, triangle,
hexagon) given by its circumradius, centre and compass heading (direction from the centre to the
first vertex). A spill is a shapely ``Polygon``. Partitions of a large spill into packings are
:mod:`rps_pivot.model.tiling`'s.

Imports only numpy, scipy, shapely and the standard library (inlined into testbed scripts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.optimize import brentq
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

__all__ = [
    "CIRCLE_SEGMENTS",
    "SHAPES",
    "Packing",
    "blob_spill",
    "check_inside",
    "half_plane_spill",
    "partial_disc_spill",
    "polygon_spill",
    "radial_function",
    "spill_from_packing",
]

SHAPES: tuple[str, ...] = ("circle", "square", "triangle", "hexagon")

_N_SIDES = {"square": 4, "triangle": 3, "hexagon": 6}

# Vertices of the circle's polygon: multiple of 12 so that the triple points of the hexagonal
# circle lattice (directions 30 deg + k 60 deg) are exact vertices; relative area error 2.9e-5.
CIRCLE_SEGMENTS = 480


def check_finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def check_positive(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def _check_shape(shape: str) -> str:
    if shape not in SHAPES:
        raise ValueError(f"unknown packing shape {shape!r}; expected one of {SHAPES}")
    return shape


def check_xy(name: str, value: Sequence[float]) -> tuple[float, float]:
    try:
        x, y = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (x, y), got {value!r}") from None
    return (check_finite(f"{name}[0]", x), check_finite(f"{name}[1]", y))


def radial_function(
    shape: str, radius: float, heading: float, theta: np.ndarray | float
) -> np.ndarray | float:
    """Distance from the centre to the boundary of a packing in direction ``theta``.

    Parameters
    ----------
    shape : one of ``SHAPES``.
    radius : circumradius (m).
    heading : direction from the centre to the first vertex (rad); ignored for a circle.
        Pass ``heading=0`` with packing-relative angles.
    theta : direction(s) in the same frame as ``heading`` (rad), scalar or array.

    Returns
    -------
    r_P(theta), same shape as ``theta`` (a float for a scalar input).
    """
    _check_shape(shape)
    radius = check_positive("radius", radius)
    th = np.asarray(theta, dtype=float)
    if shape == "circle":
        out = np.full(th.shape, radius)
    else:
        n = _N_SIDES[shape]
        sector = 2.0 * math.pi / n
        inr = radius * math.cos(math.pi / n)
        # angle to the nearest edge normal (normals lie midway between vertices)
        delta = np.mod(th - heading, sector) - math.pi / n
        out = inr / np.cos(delta)
    if out.ndim == 0:
        return float(out)
    return out


@dataclass(frozen=True)
class Packing:
    """A packing area P_i: circle or regular polygon.

    Parameters
    ----------
    shape : one of ``SHAPES``.
    radius : circumradius (m), > 0.
    center : centre (x, y) (m).
    heading : compass orientation (rad): direction from the centre to the first vertex.
        Ignored for the circle. ``pi/4`` gives an axis-aligned square.
    """

    shape: str = "circle"
    radius: float = 1.0
    center: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.shape, str):
            raise TypeError(f"shape must be a string, got {self.shape!r}")
        _check_shape(self.shape)
        object.__setattr__(self, "radius", check_positive("radius", self.radius))
        object.__setattr__(self, "center", check_xy("center", self.center))
        object.__setattr__(self, "heading", check_finite("heading", self.heading))

    @property
    def n_sides(self) -> int:
        """Number of polygon sides (0 for the circle)."""
        return _N_SIDES.get(self.shape, 0)

    @property
    def area(self) -> float:
        """Analytic area (m^2)."""
        if self.shape == "circle":
            return math.pi * self.radius**2
        n = self.n_sides
        return 0.5 * n * self.radius**2 * math.sin(2.0 * math.pi / n)

    @property
    def inradius(self) -> float:
        """Radius of the inscribed circle (m)."""
        if self.shape == "circle":
            return self.radius
        return self.radius * math.cos(math.pi / self.n_sides)

    def vertices(self) -> np.ndarray:
        """(n, 2) vertices counter-clockwise (the circle's polygon vertices for a circle)."""
        if self.shape == "circle":
            ang = np.arange(CIRCLE_SEGMENTS) * (2.0 * math.pi / CIRCLE_SEGMENTS)
        else:
            ang = self.heading + np.arange(self.n_sides) * (2.0 * math.pi / self.n_sides)
        cx, cy = self.center
        return np.column_stack((cx + self.radius * np.cos(ang), cy + self.radius * np.sin(ang)))

    def polygon(self) -> Polygon:
        """The packing as a shapely Polygon (circle: 480-gon, area within 3e-5 relative)."""
        return Polygon(self.vertices())

    def radial(self, theta: np.ndarray | float) -> np.ndarray | float:
        """r_P(theta): distance from the centre to the boundary in global direction ``theta``."""
        return radial_function(self.shape, self.radius, self.heading, theta)

    def edge_normals(self) -> np.ndarray:
        """(n, 2) outward unit normals of the polygon's edges (empty for a circle)."""
        n = self.n_sides
        if n == 0:
            return np.zeros((0, 2))
        ang = self.heading + math.pi / n + np.arange(n) * (2.0 * math.pi / n)
        return np.column_stack((np.cos(ang), np.sin(ang)))

    def contains(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | bool:
        """Exact, vectorised membership test (boundary included).

        Analytic for the circle; intersection of the edges' half-planes for polygons.
        """
        dx = np.asarray(x, dtype=float) - self.center[0]
        dy = np.asarray(y, dtype=float) - self.center[1]
        if self.shape == "circle":
            out = dx * dx + dy * dy <= self.radius**2
        else:
            out = np.ones(np.broadcast(dx, dy).shape, dtype=bool)
            inr = self.inradius
            for nx, ny in self.edge_normals():
                out &= dx * nx + dy * ny <= inr
        if out.ndim == 0:
            return bool(out)
        return out

    def boundary_tangent(self, theta: np.ndarray | float) -> np.ndarray:
        """Unit CCW tangent of the boundary at the point in global direction ``theta``.

        Returns an array of shape ``theta.shape + (2,)``. At a polygon vertex the tangent of the
        edge that starts there is returned.
        """
        th = np.asarray(theta, dtype=float)
        if self.shape == "circle":
            return np.stack((-np.sin(th), np.cos(th)), axis=-1)
        n = self.n_sides
        sector = 2.0 * math.pi / n
        k = np.floor((th - self.heading) / sector)
        normal = self.heading + (k + 0.5) * sector
        return np.stack((-np.sin(normal), np.cos(normal)), axis=-1)

    def translated(self, center: Sequence[float]) -> Packing:
        """A copy with a new centre."""
        return Packing(self.shape, self.radius, tuple(center), self.heading)


# ----------------------------------------------------------------------------------- spills


def _validated_polygon(poly: BaseGeometry, what: str) -> Polygon:
    if not isinstance(poly, Polygon):
        raise ValueError(f"{what} must be a Polygon, got {poly.geom_type}")
    if not poly.is_valid:
        reason = shapely.is_valid_reason(poly)
        raise ValueError(f"{what} is not a valid polygon: {reason}")
    if poly.is_empty or poly.area <= 0.0:
        raise ValueError(f"{what} has zero area (bounds {poly.bounds})")
    return poly


def polygon_spill(coords: Sequence[Sequence[float]]) -> Polygon:
    """A spill polygon from a list of (x, y) vertices.

    Raises ``ValueError`` for fewer than 3 points, non-finite coordinates, self-intersection
    or zero area.
    """
    try:
        arr = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"spill coords must be a list of (x, y) pairs, got {coords!r}") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"spill coords must have shape (n, 2), got shape {arr.shape}")
    if len(arr) >= 2 and np.array_equal(arr[0], arr[-1]):
        arr = arr[:-1]
    if len(arr) < 3:
        raise ValueError(f"a spill polygon needs at least 3 distinct points, got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"spill coords must be finite, got {arr.tolist()!r}")
    what = f"spill polygon {arr.tolist()!r}"
    if np.linalg.matrix_rank(arr - arr[0], tol=1e-12 * max(1.0, np.abs(arr).max())) < 2:
        raise ValueError(f"{what} has zero area (all points on one line)")
    return _validated_polygon(Polygon(arr), what)


def blob_spill(
    center: Sequence[float],
    mean_radius: float,
    rng: np.random.Generator,
    n_harmonics: int = 4,
    roughness: float = 0.25,
    n_points: int = 256,
) -> Polygon:
    """A smooth, irregular, star-shaped spill.

    The radius is ``mean_radius * (1 + sum_k a_k cos(k phi + phi_k))`` for harmonics
    k = 2 .. n_harmonics + 1 with amplitudes decaying as 1/k^2 and scaled so that
    ``sum |a_k| <= roughness``. Hence the radius stays in
    ``[mean_radius (1 - roughness), mean_radius (1 + roughness)]`` and the polygon is simple.

    Parameters
    ----------
    center : blob centre (x, y).
    mean_radius : mean radius (m), > 0.
    rng : seeded generator (same seed, same blob).
    n_harmonics : number of Fourier harmonics, >= 0.
    roughness : relative size of the perturbation, in [0, 1).
    n_points : number of polygon vertices, >= 8.
    """
    cx, cy = check_xy("center", center)
    mean_radius = check_positive("mean_radius", mean_radius)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if int(n_harmonics) != n_harmonics or n_harmonics < 0:
        raise ValueError(f"n_harmonics must be an integer >= 0, got {n_harmonics!r}")
    roughness = check_finite("roughness", roughness)
    if not 0.0 <= roughness < 1.0:
        raise ValueError(f"roughness must be in [0, 1), got {roughness!r}")
    if int(n_points) != n_points or n_points < 8:
        raise ValueError(f"n_points must be an integer >= 8, got {n_points!r}")
    k = np.arange(2, int(n_harmonics) + 2, dtype=float)
    weights = 1.0 / k**2
    amp = rng.uniform(0.5, 1.0, size=k.size) * weights
    if amp.size:
        amp *= roughness / weights.sum()
    phase = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
    phi = np.arange(int(n_points)) * (2.0 * math.pi / int(n_points))
    rel = 1.0 + (amp[:, None] * np.cos(k[:, None] * phi[None, :] + phase[:, None])).sum(axis=0)
    r = mean_radius * rel
    return Polygon(np.column_stack((cx + r * np.cos(phi), cy + r * np.sin(phi))))


def spill_from_packing(packing: Packing) -> Polygon:
    """Situation I: the spill fills the whole packing area."""
    return packing.polygon()


def _half_plane(
    poly: Polygon, point: tuple[float, float], normal: tuple[float, float], big: float
) -> BaseGeometry:
    """``poly`` clipped to {q : (q - point) . normal >= 0}; ``normal`` is a unit vector."""
    px, py = point
    nx, ny = normal
    tx, ty = -ny, nx
    half = Polygon(
        [
            (px + big * tx, py + big * ty),
            (px - big * tx, py - big * ty),
            (px - big * tx + big * nx, py - big * ty + big * ny),
            (px + big * tx + big * nx, py + big * ty + big * ny),
        ]
    )
    return poly.intersection(half)


def half_plane_spill(packing: Packing, point: Sequence[float], normal: Sequence[float]) -> Polygon:
    """Situation II: the part of the packing on the ``normal`` side of the line through ``point``.

    The kept region is ``{q in P : (q - point) . normal >= 0}``.
    """
    px, py = check_xy("point", point)
    nx, ny = check_xy("normal", normal)
    norm = math.hypot(nx, ny)
    if norm == 0.0:
        raise ValueError(f"normal must be a non-zero vector, got {normal!r}")
    nx, ny = nx / norm, ny / norm
    big = 4.0 * packing.radius + math.hypot(px - packing.center[0], py - packing.center[1])
    part = _half_plane(packing.polygon(), (px, py), (nx, ny), big)
    if part.is_empty or part.area <= 0.0 or not isinstance(part, Polygon):
        raise ValueError(
            f"the half-plane through {point!r} with normal {normal!r} leaves no spill "
            "in the packing"
        )
    return part


def partial_disc_spill(packing: Packing, fraction: float = 0.5, direction: float = 0.0) -> Polygon:
    """Situation II: a straight cut that keeps ``fraction`` of the packing's area.

    The kept part is the one lying in compass ``direction`` (rad) from the cut line, so
    ``direction=0`` keeps the east part. The cut's offset is found by root finding, so the area is
    ``fraction * packing.polygon().area`` to 1e-9 relative. Works for every packing shape.
    """
    fraction = check_finite("fraction", fraction)
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    direction = check_finite("direction", direction)
    nvec = (math.cos(direction), math.sin(direction))
    poly = packing.polygon()
    total = poly.area
    proj = packing.vertices() @ np.array(nvec)
    s_min, s_max = float(proj.min()), float(proj.max())

    def excess(s: float) -> float:
        pt = (s * nvec[0], s * nvec[1])
        return _half_plane(poly, pt, nvec, 4.0 * packing.radius + abs(s)).area / total - fraction

    span = s_max - s_min
    s = brentq(excess, s_min + 1e-12 * span, s_max - 1e-12 * span, xtol=1e-13 * span)
    return half_plane_spill(packing, (s * nvec[0], s * nvec[1]), nvec)


def check_inside(
    geometry: Packing | BaseGeometry,
    bounds: Sequence[float],
    margin: float = 0.0,
) -> None:
    """Raise ``ValueError`` unless ``geometry`` lies inside the arena shrunk by ``margin``.

    Parameters
    ----------
    geometry : a Packing or a shapely geometry.
    bounds : arena (x_min, x_max, y_min, y_max).
    margin : required clearance to the arena walls (m), >= 0.
    """
    try:
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be (x_min, x_max, y_min, y_max), got {bounds!r}") from None
    if not (x_min < x_max and y_min < y_max):
        raise ValueError(f"bounds must satisfy x_min < x_max and y_min < y_max, got {bounds!r}")
    margin = check_finite("margin", margin)
    if margin < 0.0:
        raise ValueError(f"margin must be >= 0, got {margin!r}")
    if isinstance(geometry, Packing):
        gx0, gy0, gx1, gy1 = geometry.polygon().bounds
        if geometry.shape == "circle":
            cx, cy = geometry.center
            r = geometry.radius
            gx0, gy0, gx1, gy1 = cx - r, cy - r, cx + r, cy + r
        name = f"packing {geometry}"
    elif isinstance(geometry, BaseGeometry):
        gx0, gy0, gx1, gy1 = geometry.bounds
        name = f"{geometry.geom_type}"
    else:
        raise TypeError(f"geometry must be a Packing or shapely geometry, got {geometry!r}")
    if gx0 < x_min + margin or gx1 > x_max - margin or gy0 < y_min + margin or gy1 > y_max - margin:
        raise ValueError(
            f"{name} with bounds x [{gx0:.4f}, {gx1:.4f}], y [{gy0:.4f}, {gy1:.4f}] does not fit "
            f"in the arena x [{x_min}, {x_max}], y [{y_min}, {y_max}] with margin {margin}"
        )
