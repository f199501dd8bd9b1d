"""What a mission starts from: the spill, the packings to cover in turn, the start poses.

Everything here is drawn once, before the first step, from the scenario and the mission's
seeded generator (in this order: the spill, then the start poses).
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity

from rps_pivot.model import geometry, tiling
from rps_pivot.model.config import ScenarioConfig


def build_spill(config: ScenarioConfig, packing: geometry.Packing, rng: np.random.Generator):
    """The spill polygon a scenario asks for."""
    if config.spill == "packing":
        return geometry.spill_from_packing(packing)
    if config.spill == "partial":
        return geometry.partial_disc_spill(packing, fraction=config.partial_fraction)
    if config.spill == "blob":
        radius = config.spill_radius if config.spill_radius is not None else 0.9 * packing.radius
        blob = geometry.blob_spill(config.spill_center, radius, rng)
        if config.spill_aspect != 1.0:
            blob = affinity.scale(blob, xfact=config.spill_aspect, origin=config.spill_center)
        return blob
    return geometry.polygon_spill(config.spill_coords)


def packings_to_cover(
    config: ScenarioConfig, spill, base: geometry.Packing
) -> list[geometry.Packing]:
    """The packings to cover, in the order of visit (one, ``base``, for a single packing)."""
    cfg = config
    if cfg.tiling == "single":
        return [base]
    tile = {
        "hex": tiling.hex_lattice_packings,
        "square": tiling.square_tiling_packings,
        "hexagon": tiling.hexagon_tiling_packings,
    }[cfg.tiling]
    tiles = [t for t in tile(spill, cfg.packing_radius) if _worth_covering(spill, t)]
    if not tiles:
        raise ValueError(f"no packing of radius {cfg.packing_radius} covers the spill")
    for t in tiles:
        geometry.check_inside(t, cfg.bounds, margin=0.0)
    centroid = spill.centroid
    first = min(range(len(tiles)), key=lambda i: math.dist(tiles[i].center, centroid.coords[0]))
    order = tiling.visit_order(tiles, tiles[first].center)
    return [tiles[i] for i in order]


def _worth_covering(spill, tile: geometry.Packing) -> bool:
    # a tile holding less spill than 1% of its own area is left: it is within the 1% slack
    return spill.intersection(tile.polygon()).area > 0.01 * tile.area


def random_start_poses(
    n_planets: int,
    bounds: tuple[float, float, float, float],
    pivot_xy: tuple[float, float],
    rng: np.random.Generator,
    spacing: float = 0.3,
    margin: float = 0.2,
    within: geometry.Packing | None = None,
    max_range: float | None = None,
) -> np.ndarray:
    """Random, well-spaced planet poses (3, n) away from the pivot and the walls.

    ``within`` keeps them inside a packing; ``max_range`` within that distance of the pivot
    (a scenario puts every planet within r_comm, where it hears the pivot).
    """
    x_min, x_max, y_min, y_max = bounds
    poses = np.zeros((3, n_planets))
    placed: list[np.ndarray] = [np.asarray(pivot_xy, float)]
    for i in range(n_planets):
        for _ in range(20000):
            xy = rng.uniform([x_min + margin, y_min + margin], [x_max - margin, y_max - margin])
            if within is not None and not within.contains(xy[0], xy[1]):
                continue
            if max_range is not None and math.dist(xy, pivot_xy) > max_range:
                continue
            if min(float(np.hypot(*(xy - q))) for q in placed) >= spacing:
                break
        else:
            raise ValueError(
                f"cannot place {n_planets} robots {spacing} m apart in the arena {bounds}"
            )
        placed.append(xy)
        poses[:2, i] = xy
        poses[2, i] = rng.uniform(-math.pi, math.pi)
    return poses


#: lattices of testbed start layouts, widest first: (x spacing, row spacing in m, whether
#: every other row is shifted by half the x spacing)
START_LATTICES = (
    (0.9, 0.7, False),
    (0.6, 0.5, False),
    (0.5, 0.5, False),
    (0.45, 0.38, True),
    (0.42, 0.42, False),
)
#: start layouts keep planets within this share of r_comm of the pivot, this far from the walls
START_COMM_SHARE = 0.97
START_WALL_MARGIN = 0.2
#: ... and at least this much inside r_comm: the testbed's start-up drive leaves a robot up to
#: 0.05 m from its pose (its done test), and a planet that starts out of radio range never
#: hears the pivot (it holds still)
START_COMM_SLACK = 0.07
#: the ring a few planets take when no lattice fits them (small packings, short r_comm): the
#: first planet's bearing from the pivot (degrees), the others evenly spaced after it
START_RING_BEARING = 30.0
#: ... and the fewest metres between ring neighbours
START_RING_MIN_GAP = 0.3


def lattice_start_poses(
    n_planets: int,
    bounds: tuple[float, float, float, float],
    pivot_xy: tuple[float, float],
    r_comm: float,
    within: geometry.Packing | None = None,
) -> np.ndarray:
    """Planet poses (3, n) on a wide lattice through the pivot, all facing +x (or on a ring).

    The planets take lattice points (the pivot itself on one) within ``START_COMM_SHARE *
    r_comm`` (and ``r_comm - START_COMM_SLACK``) of the pivot and ``START_WALL_MARGIN`` inside
    the walls (and inside ``within`` if given; without it if nothing fits), on the widest of
    :data:`START_LATTICES` that fits them:
    first the pivot's own row (robots reach it from either charger row without passing another
    pose), then the nearest rows; they are returned outermost first. Same headings keep the
    points 5 cm ahead as far apart as the robots (>= 0.42 m, well over the 0.25 m the
    testbed's start-up drive keeps them), and the lanes between rows and columns let robots
    pass to inner poses. When no lattice fits, a few planets take a ring round the pivot
    (:func:`_ring_start_poses`).
    """
    px, py = (float(v) for v in pivot_xy)
    options = [(lattice, within) for lattice in START_LATTICES]
    if within is not None:
        options += [(lattice, None) for lattice in START_LATTICES]
    k = np.arange(-8, 9)
    for (sx, sy, stagger), inside in options:
        ki, kj = np.meshgrid(k, k)
        shift = 0.5 * (kj % 2) if stagger else 0.0
        cand = np.stack([(px + sx * (ki + shift)).ravel(), (py + sy * kj).ravel()])
        d = np.hypot(cand[0] - px, cand[1] - py)
        ok = (d > 1e-9) & (d <= _start_reach(r_comm)) & _clear_of_walls(cand[0], cand[1], bounds)
        if inside is not None:
            ok &= np.asarray(inside.contains(cand[0], cand[1]), dtype=bool)
        if np.count_nonzero(ok) < n_planets:
            continue
        angle = np.arctan2(cand[1] - py, cand[0] - px)
        row = np.round(np.abs(cand[1] - py), 9)
        order = np.lexsort((angle[ok], np.round(d[ok], 9), row[ok]))[:n_planets]
        # robot 1 (the first planet) gets an outermost pose: the testbed's drive never gives
        # it a deadlock waypoint once some robot holds its pose, and no pose lies beyond it
        order = order[np.argsort(-np.round(d[ok][order], 9), kind="stable")]
        xy = cand[:, ok][:, order]
        return np.vstack([xy, np.zeros(n_planets)])
    ring = _ring_start_poses(n_planets, bounds, pivot_xy, r_comm)
    if ring is not None:
        return ring
    raise ValueError(
        f"cannot lay out {n_planets} planets on any of the lattices {START_LATTICES} "
        f"or on a ring within r_comm={r_comm:g} m of the pivot at {pivot_xy} in the arena {bounds}"
    )


def _ring_start_poses(
    n_planets: int,
    bounds: tuple[float, float, float, float],
    pivot_xy: tuple[float, float],
    r_comm: float,
) -> np.ndarray | None:
    """Planets (3, n) evenly on the widest ring round the pivot, each facing away from it.

    The ring's radius is the start layouts' reach (``START_COMM_SHARE * r_comm`` and
    ``r_comm - START_COMM_SLACK``); the first planet sits at bearing
    :data:`START_RING_BEARING`. None when neighbours would be nearer than
    :data:`START_RING_MIN_GAP` or a pose lies within ``START_WALL_MARGIN`` of a wall. Facing
    outward, a planet that turns in place on its pose swings the point ahead of it away from the
    pivot, so the drive's certificate does not hold it there (it would get a deadlock waypoint,
    fatal for robot 1).
    """
    radius = _start_reach(r_comm)
    gap = radius if n_planets == 1 else min(radius, 2.0 * radius * math.sin(math.pi / n_planets))
    if n_planets < 1 or gap < START_RING_MIN_GAP:
        return None
    bearing = np.radians(START_RING_BEARING) + 2.0 * np.pi * np.arange(n_planets) / n_planets
    x = pivot_xy[0] + radius * np.cos(bearing)
    y = pivot_xy[1] + radius * np.sin(bearing)
    if not _clear_of_walls(x, y, bounds).all():
        return None
    return np.vstack([x, y, np.angle(np.exp(1j * bearing))])


def _start_reach(r_comm: float) -> float:
    """Farthest a start pose lies from the pivot: ``START_COMM_SHARE * r_comm`` and at least
    ``START_COMM_SLACK`` inside r_comm."""
    return min(START_COMM_SHARE * r_comm, r_comm - START_COMM_SLACK)


def _clear_of_walls(
    x: np.ndarray, y: np.ndarray, bounds: tuple[float, float, float, float]
) -> np.ndarray:
    """Which points (x, y) lie at least ``START_WALL_MARGIN`` inside the walls."""
    x_min, x_max, y_min, y_max = bounds
    m = START_WALL_MARGIN
    return (x >= x_min + m) & (x <= x_max - m) & (y >= y_min + m) & (y <= y_max - m)


def initial_conditions(
    config: ScenarioConfig, packing: geometry.Packing, r_comm: float, rng: np.random.Generator
) -> np.ndarray:
    """Start poses: pivot on the first packing's centre, planets around it.

    In the testbed arena the planets take a wide lattice within r_comm of the pivot
    (:func:`lattice_start_poses`), laid out for the testbed's start-up drive from the
    chargers; elsewhere random well-spaced poses (:func:`random_start_poses`).
    """
    cfg = config
    inside = cfg.start == "inside" or cfg.tiling != "single"
    if cfg.arena == "testbed":
        planets = lattice_start_poses(
            cfg.n_planets,
            cfg.bounds,
            packing.center,
            r_comm,
            within=packing if inside else None,
        )
    else:
        spacing = 0.3 if cfg.n_robots <= 20 else 0.22
        if inside:  # a small packing holds its team only closer together (still > 0.135 m)
            spacing = min(spacing, max(0.18, 0.6 * cfg.packing_radius))
        planets = random_start_poses(
            cfg.n_planets,
            cfg.bounds,
            packing.center,
            rng,
            spacing=spacing,
            within=packing if inside else None,
            max_range=r_comm - 0.05,
        )
    pivot = np.array([[packing.center[0]], [packing.center[1]], [0.0]])
    return np.hstack([pivot, planets])
