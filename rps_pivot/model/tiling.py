"""Partitions of a large spill into packings, and the order of their visit (Sc. 5).

Sequential coverage tiles the spill with packings of one shape and radius (hexagonal circle
lattice, square or hexagon tiling), keeps those that meet the spill's interior and visits them
nearest first.

Imports only numpy, shapely and the standard library (inlined into testbed scripts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from .geometry import Packing, check_finite, check_positive, check_xy


def _check_spill(spill: BaseGeometry) -> BaseGeometry:
    if not isinstance(spill, BaseGeometry):
        raise TypeError(f"spill must be a shapely geometry, got {type(spill).__name__}")
    if spill.is_empty or spill.area <= 0.0:
        raise ValueError(f"spill must have a positive area, got area {spill.area!r}")
    return spill


def _lattice_packings(
    spill: BaseGeometry,
    shape: str,
    radius: float,
    heading: float,
    v1: np.ndarray,
    v2: np.ndarray,
) -> list[Packing]:
    """Packings centred on the lattice {i v1 + j v2} whose area meets the spill's interior."""
    minx, miny, maxx, maxy = spill.bounds
    origin = np.array([minx, miny])
    basis = np.column_stack((v1, v2))
    inv = np.linalg.inv(basis)
    corners = np.array([[minx, miny], [maxx, miny], [maxx, maxy], [minx, maxy]]) - origin
    ij = corners @ inv.T
    # every point lies within `radius` of a lattice point; pad the index range by enough cells
    pad = 2 + math.ceil(radius / min(np.linalg.norm(v1), np.linalg.norm(v2)))
    i_rng = np.arange(math.floor(ij[:, 0].min()) - pad, math.ceil(ij[:, 0].max()) + pad + 1)
    j_rng = np.arange(math.floor(ij[:, 1].min()) - pad, math.ceil(ij[:, 1].max()) + pad + 1)
    ii, jj = np.meshgrid(i_rng, j_rng, indexing="ij")
    centres = origin + ii.ravel()[:, None] * v1 + jj.ravel()[:, None] * v2
    keep_box = (
        (centres[:, 0] >= minx - radius)
        & (centres[:, 0] <= maxx + radius)
        & (centres[:, 1] >= miny - radius)
        & (centres[:, 1] <= maxy + radius)
    )
    centres = centres[keep_box]
    packs = [Packing(shape, radius, (float(x), float(y)), heading) for x, y in centres]
    polys = np.array([p.polygon() for p in packs], dtype=object)
    if polys.size == 0:
        return []
    shapely.prepare(spill)
    hit = shapely.intersects(polys, spill) & ~shapely.touches(polys, spill)
    return [p for p, h in zip(packs, hit, strict=True) if h]


def hex_lattice_packings(spill: BaseGeometry, radius: float) -> list[Packing]:
    """Circles of radius ``radius`` on a hexagonal lattice (spacing sqrt(3) r) covering ``spill``.

    The lattice is anchored at the spill's lower-left bound corner; only circles whose disc meets
    the spill's interior are kept.
    """
    _check_spill(spill)
    radius = check_positive("radius", radius)
    s = math.sqrt(3.0) * radius
    v1 = np.array([s, 0.0])
    v2 = np.array([0.5 * s, 1.5 * radius])
    return _lattice_packings(spill, "circle", radius, 0.0, v1, v2)


def square_tiling_packings(
    spill: BaseGeometry, radius: float, heading: float = math.pi / 4
) -> list[Packing]:
    """Square tiles of circumradius ``radius`` (side sqrt(2) r), gapless, covering ``spill``.

    ``heading`` is the direction to a vertex; the default ``pi/4`` gives axis-aligned tiles.
    """
    _check_spill(spill)
    radius = check_positive("radius", radius)
    heading = check_finite("heading", heading)
    side = math.sqrt(2.0) * radius
    a1, a2 = heading + math.pi / 4, heading + 3 * math.pi / 4  # edge-normal directions
    v1 = side * np.array([math.cos(a1), math.sin(a1)])
    v2 = side * np.array([math.cos(a2), math.sin(a2)])
    return _lattice_packings(spill, "square", radius, heading, v1, v2)


def hexagon_tiling_packings(
    spill: BaseGeometry, radius: float, heading: float = 0.0
) -> list[Packing]:
    """Hexagon tiles of circumradius ``radius``, gapless, covering ``spill``.

    ``heading`` is the direction to a vertex (default 0: vertices east and west).
    """
    _check_spill(spill)
    radius = check_positive("radius", radius)
    heading = check_finite("heading", heading)
    step = math.sqrt(3.0) * radius  # twice the inradius
    a1, a2 = heading + math.pi / 6, heading + math.pi / 2
    v1 = step * np.array([math.cos(a1), math.sin(a1)])
    v2 = step * np.array([math.cos(a2), math.sin(a2)])
    return _lattice_packings(spill, "hexagon", radius, heading, v1, v2)


def visit_order(packings: Sequence[Packing], start_xy: Sequence[float]) -> list[int]:
    """Greedy nearest-neighbour tour over packing centres from ``start_xy``.

    Deterministic: ties go to the lowest index. Returns a permutation of ``range(len(packings))``.
    """
    sx, sy = check_xy("start_xy", start_xy)
    if len(packings) == 0:
        return []
    centres = np.array([p.center for p in packings], dtype=float)
    left = np.ones(len(packings), dtype=bool)
    pos = np.array([sx, sy])
    order: list[int] = []
    for _ in range(len(packings)):
        dist = np.hypot(centres[:, 0] - pos[0], centres[:, 1] - pos[1])
        dist[~left] = np.inf
        k = int(np.argmin(dist))
        order.append(k)
        left[k] = False
        pos = centres[k]
    return order
