"""The coverage mission over the ``rps`` API: the world side of the simulation.

:class:`CoverageMission` owns everything that knows global state: the spill raster, the packing,
the observation builder, faults and obstacles, and the metrics recorder. Each step it reads the
poses from the Robotarium, sweeps the spill (eqs. 3-4), builds every planet's local observation,
asks each :class:`~rps_pivot.model.control.PlanetController` for a body-frame velocity, maps it to
unicycle commands with the rps mapping, optionally certifies it with the rps barrier
certificate, and sends it. Only the ``rps`` API is used, so the same loop runs on the shim or on
the testbed.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely import affinity

from rps_pivot.model import geometry, tiling
from rps_pivot.model.config import ScenarioConfig, to_mapping
from rps_pivot.model.control import PivotController, PlanetController, step_team
from rps_pivot.model.local_certifier import LocalCertifier, arena_walls, certify_team
from rps_pivot.model.metrics import STOP_FRACTION, Recorder, RunResult
from rps_pivot.model.modes import CLEANING_MODES, Mode
from rps_pivot.model.perception import ROBOT_HIT_RADIUS
from rps_pivot.model.safety import StaticPointCertificate
from rps_pivot.model.sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBuilder
from rps_pivot.model.world import SpillWorld

log = logging.getLogger(__name__)

PIVOT = 0
#: the Robotarium's time step (s), used when the Robotarium object does not state it
DT = 0.033
#: the pivot's collision centre sits this far ahead of its pose (as the certificate projects)
PIVOT_PROJECTION = 0.03


@dataclass(frozen=True)
class RpsApi:
    """The parts of the ``rps`` package a mission uses (injected so tests can swap them)."""

    robotarium: Any
    create_uni_barrier_certificate_with_boundary: Callable[..., Callable]
    create_si_to_uni_mapping: Callable[..., tuple[Callable, Callable]]
    create_si_to_uni_dynamics: Callable[..., Callable]
    #: ``barrier_certificates._solve_qp(N, vhat, A, b)``, the solver of the mission's certificate
    solve_qp: Callable[..., Any] | None = None


def load_rps() -> RpsApi:
    """Import the ``rps`` package (the testbed's, or the shim once its alias is installed)."""
    import rps.robotarium as robotarium
    from rps.utilities.barrier_certificates import (
        _solve_qp,
        create_uni_barrier_certificate_with_boundary,
    )
    from rps.utilities.transformations import create_si_to_uni_dynamics, create_si_to_uni_mapping

    return RpsApi(
        robotarium,
        create_uni_barrier_certificate_with_boundary,
        create_si_to_uni_mapping,
        create_si_to_uni_dynamics,
        _solve_qp,
    )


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
            if max_range is not None and _dist(xy, pivot_xy) > max_range:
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


def lattice_start_poses(
    n_planets: int,
    bounds: tuple[float, float, float, float],
    pivot_xy: tuple[float, float],
    r_comm: float,
    within: geometry.Packing | None = None,
) -> np.ndarray:
    """Planet poses (3, n) on a wide lattice through the pivot, all facing +x.

    The planets take lattice points (the pivot itself on one) within ``START_COMM_SHARE *
    r_comm`` of the pivot and ``START_WALL_MARGIN`` inside the walls (and inside ``within`` if
    given; without it if nothing fits), on the widest of :data:`START_LATTICES` that fits them:
    first the pivot's own row (robots reach it from either charger row without passing another
    pose), then the nearest rows; they are returned outermost first. Same headings keep the
    points 5 cm ahead as far apart as the robots (>= 0.42 m, well over the 0.25 m the
    testbed's start-up drive keeps them), and the lanes between rows and columns let robots
    pass to inner poses.
    """
    x_min, x_max, y_min, y_max = bounds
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
        ok = (
            (d > 1e-9)
            & (d <= START_COMM_SHARE * r_comm)
            & (cand[0] >= x_min + START_WALL_MARGIN)
            & (cand[0] <= x_max - START_WALL_MARGIN)
            & (cand[1] >= y_min + START_WALL_MARGIN)
            & (cand[1] <= y_max - START_WALL_MARGIN)
        )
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
    raise ValueError(
        f"cannot lay out {n_planets} planets on any of the lattices {START_LATTICES} "
        f"within r_comm={r_comm:g} m of the pivot at {pivot_xy} in the arena {bounds}"
    )


class CoverageMission:
    """Coverage of one packing, or of several in turn, by a pivot (robot 0) and its planets.

    With ``config.tiling == "single"`` the team covers one packing centred in the arena
    (Sc. 1-4). Otherwise the spill is partitioned into packings (Sc. 5): after each one is
    covered and the planets have gathered, the pivot leads them to the next centroid (herding,
    every planet kept within r_comm of the pivot) and a new round starts, until
    ``config.coverage_target`` of the whole spill is cleaned.

    Parameters
    ----------
    config : the scenario.
    api : the rps API (default: :func:`load_rps`).
    show_figure : draw the spill and trajectories on the Robotarium figure.
    snapshot_every : store the remaining-spill raster every this many iterations (0: never).
    """

    def __init__(
        self,
        config: ScenarioConfig,
        api: RpsApi | None = None,
        show_figure: bool = False,
        snapshot_every: int = 0,
    ) -> None:
        self.config = config
        self.api = api if api is not None else load_rps()
        self.show_figure = show_figure
        self.snapshot_every = snapshot_every
        self.rng = np.random.default_rng(config.seed)
        base = geometry.Packing(
            shape=config.shape,
            radius=config.packing_radius,
            center=(0.0, 0.0),
            heading=config.packing_heading,
        )
        self.spill = build_spill(config, base, self.rng)
        geometry.check_inside(self.spill, config.bounds, margin=0.0)
        self.packings = self._packings(base)
        self.packing = self.packings[0]
        if config.tiling == "single":
            geometry.check_inside(self.packing.polygon(), config.bounds, margin=0.0)
        self.world = SpillWorld.from_geometry(
            config.bounds,
            self.spill,
            self.packing,
            resolution=config.resolution,
            clean_below=config.spill_threshold,
            lines_per_cell=config.sweep_lines,
        )
        self.a0 = self.world.remaining_area()
        if self.a0 <= 0:
            raise ValueError("the spill does not overlap the packing: nothing to cover")
        self.spill_area0 = self.world.total_remaining_area()
        p = config.controller
        self.r_comm = p.comm_range(config.packing_radius)
        self.controllers = [
            PlanetController(p, config.shape, config.packing_radius, config.n_planets)
            for _ in range(config.n_planets)
        ]
        self.epsilon = self.controllers[0].epsilon
        self.pivot = PivotController()
        self.observer = ObservationBuilder(
            p.r_vision,
            p.vision_resolution,
            p.pivot_range_noise,
            p.pivot_bearing_noise,
            rng=np.random.default_rng([config.seed, 1]),
            r_comm=self.r_comm,
            neighbour_range_noise=p.neighbour_range_noise,
            neighbour_bearing_noise=p.neighbour_bearing_noise,
            neighbour_dropout=p.neighbour_dropout,
        )
        self.initial_conditions = self._initial_conditions()

    # -- set-up ----------------------------------------------------------------------------

    def _packings(self, base: geometry.Packing) -> list[geometry.Packing]:
        """The packings to cover, in the order of visit."""
        cfg = self.config
        if cfg.tiling == "single":
            return [base]
        tile = {
            "hex": tiling.hex_lattice_packings,
            "square": tiling.square_tiling_packings,
            "hexagon": tiling.hexagon_tiling_packings,
        }[cfg.tiling]
        tiles = [t for t in tile(self.spill, cfg.packing_radius) if self._worth_covering(t)]
        if not tiles:
            raise ValueError(f"no packing of radius {cfg.packing_radius} covers the spill")
        for t in tiles:
            geometry.check_inside(t, cfg.bounds, margin=0.0)
        centroid = self.spill.centroid
        first = min(range(len(tiles)), key=lambda i: _dist(tiles[i].center, centroid.coords[0]))
        order = tiling.visit_order(tiles, tiles[first].center)
        return [tiles[i] for i in order]

    def _worth_covering(self, tile: geometry.Packing) -> bool:
        # a tile holding less spill than 1% of its own area is left: it is within the 1% slack
        return self.spill.intersection(tile.polygon()).area > 0.01 * tile.area

    def _initial_conditions(self) -> np.ndarray:
        """Start poses: pivot on the first packing's centre, planets around it.

        In the testbed arena the planets take a wide lattice within r_comm of the pivot
        (:func:`lattice_start_poses`), laid out for the testbed's start-up drive from the
        chargers; elsewhere random well-spaced poses (:func:`random_start_poses`).
        """
        cfg = self.config
        inside = cfg.start == "inside" or cfg.tiling != "single"
        if cfg.arena == "testbed":
            planets = lattice_start_poses(
                cfg.n_planets,
                cfg.bounds,
                self.packing.center,
                self.r_comm,
                within=self.packing if inside else None,
            )
        else:
            spacing = 0.3 if cfg.n_robots <= 20 else 0.22
            if inside:  # a small packing holds its team only closer together (still > 0.135 m)
                spacing = min(spacing, max(0.18, 0.6 * cfg.packing_radius))
            planets = random_start_poses(
                cfg.n_planets,
                cfg.bounds,
                self.packing.center,
                self.rng,
                spacing=spacing,
                within=self.packing if inside else None,
                max_range=self.r_comm - 0.05,
            )
        pivot = np.array([[self.packing.center[0]], [self.packing.center[1]], [0.0]])
        return np.hstack([pivot, planets])

    def make_robotarium(self, **kwargs: Any):
        """A Robotarium for this mission (poses from :attr:`initial_conditions`)."""
        obstacles = self._all_segments()
        r = self.api.robotarium.Robotarium(
            number_of_robots=self.config.n_robots,
            show_figure=self.show_figure,
            initial_conditions=self.initial_conditions.copy(),
            sim_in_real_time=kwargs.pop("sim_in_real_time", False),
            use_distance_sensors=bool(self.config.obstacles),
            obstacles=obstacles if obstacles is not None else None,
            **kwargs,
        )
        bounds = tuple(float(b) for b in r.BOUNDARIES)
        if not np.allclose(bounds, self.config.bounds):
            raise ValueError(
                f"the Robotarium's BOUNDARIES {bounds} do not match the scenario's "
                f"{self.config.arena!r} arena {self.config.bounds}; run it with that arena "
                f"(runner flag --arena {self.config.arena} or RPS_SHIM_ARENA={self.config.arena})"
            )
        return r

    def _all_segments(self) -> np.ndarray | None:
        segs = [s for event in self.config.obstacles for s in event.segments]
        return np.asarray(segs, float).reshape(-1, 2, 2) if segs else None

    # -- the loop --------------------------------------------------------------------------

    def run(self, r=None, progress: Callable[[int], None] | None = None) -> RunResult:
        """Run to convergence (or ``max_iterations``) and return the :class:`RunResult`."""
        cfg = self.config
        p = cfg.controller
        r = r if r is not None else self.make_robotarium(skip_initialization=True)
        n = cfg.n_robots
        ids = np.arange(n)
        si_to_uni, _ = self.api.create_si_to_uni_mapping(projection_distance=p.projection_distance)
        pivot_uni = self.api.create_si_to_uni_dynamics()
        certify = None
        if cfg.safety == "cbf":
            if self.api.solve_qp is None:
                raise ValueError("safety='cbf' needs the rps API's solve_qp (RpsApi.solve_qp)")
            certify = StaticPointCertificate(self.api.solve_qp, cfg.bounds)
        self.certificate = certify
        local = None
        if cfg.safety == "cbf-local":
            local = LocalCertifier.for_params(p, float(r.TIME_STEP), cfg.n_planets)
        local_failures = 0
        max_wheel = float(r.MAX_WHEEL_VELOCITY)
        # processing capacity per robot and step (eq. 3): a law of the world, not a choice
        self.capacity = capacity = cfg.processing_capacity * float(getattr(r, "TIME_STEP", DT))
        wheel_r, base = float(r.WHEEL_RADIUS), float(r.BASE_LENGTH)

        rec = Recorder(n, PIVOT)
        display = None
        if self.show_figure and getattr(r, "_axes_handle", None) is not None:
            from .display import MissionDisplay

            display = MissionDisplay(r._axes_handle, self.world, self.packing)

        station = np.array(self.packing.center, float)
        active = np.zeros(n, dtype=bool)
        prev = None
        signals = np.full(n, Mode.DEPLOY, dtype=np.int64)
        signals[PIVOT] = PIVOT_SIGNAL
        tile, a0_tile, herding = 0, self.a0, False
        plan = list(range(len(self.packings)))  # packings in the order of the rounds
        best_area, progress_k = self.a0, 0
        single = cfg.tiling == "single"
        cleaning_modes = CLEANING_MODES + ((Mode.DEPLOY,) if p.clean_while_deploying else ())
        # per-step work without per-step lookups: mode -> cleans, rows of the team
        cleans = np.zeros(len(Mode), dtype=bool)
        cleans[list(cleaning_modes)] = True
        rows = np.arange(n)
        no_faults = (np.ones(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool))
        stopped = int(Mode.STOPPED)
        modes = np.array([PIVOT_SIGNAL] + [c.mode for c in self.controllers])
        new_rounds = 0  # operator's new rounds in the current packing
        rounds = 1  # rounds of Algorithm 1 run, every packing entered and every new round
        ops = dict.fromkeys(OPERATOR_ACTIONS, 0)
        end_reason = "max_iterations"
        k_stop_tiles: list[int | None] = [None]
        k_stop = k_converge = None
        qp_time = 0.0
        mode_time = np.zeros((n, len(Mode)), dtype=np.int64)
        comm = np.zeros(cfg.max_iterations)
        clearance = np.full(cfg.max_iterations, np.inf)
        started = time.perf_counter()
        obstacles_on = np.zeros(len(cfg.obstacles), dtype=bool)
        k = 0
        for k in range(cfg.max_iterations):
            x = r.get_poses()
            cleaned = np.zeros(n)
            if prev is not None:
                cleaned = self.world.sweep(prev, x, active, p.d, capacity)
            prev = x.copy()
            area = self.world.remaining_area()
            errors = getattr(r, "last_step_errors", None)
            rec.record(
                x,
                modes,
                area,
                self.world.total_remaining_area(),
                cleaned,
                0 if errors is None else errors.too_close,
                0 if errors is None else int(errors.out_of_bounds > 0),
                qp_time,
            )
            comm[k] = float(np.hypot(*(x[:2, 1:] - x[:2, PIVOT : PIVOT + 1])).max())
            if obstacles_on.any():
                clearance[k] = _segment_clearance(x[:2], self._segments(obstacles_on))
            if self.snapshot_every and k % self.snapshot_every == 0:
                rec.snapshot(k, self.world.spill)

            # -- phase logic: cover a packing, then (sequential coverage) herd to the next.
            # k_stop is a measurement (from the true A(t)); decisions from the true A(t) or the
            # global poses are operator actions, each a named option, counted in ``ops``.
            if not herding:
                below = area <= STOP_FRACTION * a0_tile
                if k_stop_tiles[tile] is None and below:
                    k_stop_tiles[tile] = k
                    rec.event(k, "k_stop", tile=tile, area=area)
                    rec.snapshot(k, self.world.spill)
                    if single:
                        k_stop = k
                if area < best_area - STALL_PROGRESS * a0_tile:
                    best_area, progress_k = area, k
                # the team ends Algorithm 1 on its own: every live planet gathered in State 2,
                # none seeing spill (their own states)
                team_done = self._team_finished()
                stalled = cfg.operator_stall and k - progress_k > STALL_ITERATIONS
                op_end = cfg.operator_end and not team_done and below and self._all_gathered(x)
                move_on = stalled and not single and not below and self._all_gathered(x)
                if (team_done or stalled) and not below and new_rounds < cfg.operator_rounds:
                    # The team has finished (or the spill stopped shrinking) above 1%, e.g. a
                    # cut corner out of everyone's sight: the operator starts a new round.
                    new_rounds += 1
                    kind = "stall_round" if stalled and not team_done else "new_round"
                    ops[kind] += 1
                    best_area, progress_k = area, k
                    for ctrl in self.controllers:
                        if ctrl.mode != Mode.STOPPED:
                            ctrl.reset()
                    rounds += 1
                    rec.event(k, "round", tile=tile, area=area, repeat=new_rounds, operator=kind)
                elif team_done or op_end or move_on:
                    if op_end:
                        ops["end_test"] += 1
                    if move_on and not team_done:
                        ops["stall_move_on"] += 1
                    rec.event(k, "tile_done", tile=tile, by="team" if team_done else "operator")
                    covered = 1.0 - self.world.total_remaining_area() / self.spill_area0
                    if tile + 1 >= len(plan) and not single and cfg.operator_revisit:
                        # every packing visited but the target not met: a new round in the
                        # packing with the most spill left (each revisited at most once)
                        again = self._revisit(plan)
                        if again is not None and covered < cfg.coverage_target:
                            plan.append(again)
                            ops["revisit"] += 1
                    target_met = not single and cfg.operator_end and covered >= cfg.coverage_target
                    if target_met and tile + 1 < len(plan):
                        ops["end_test"] += 1
                    if tile + 1 >= len(plan) or target_met:
                        done = below if single else covered >= cfg.coverage_target
                        end_reason = "team" if team_done else "operator"
                        if done:
                            k_converge = k
                            if k_stop is None:
                                k_stop = k
                        rec.event(k, "converged" if done else "ended", covered=covered)
                        break
                    tile += 1
                    herding = True
                    station = np.array(self.packings[plan[tile]].center, float)
                    for ctrl in self.controllers:
                        ctrl.herd()
                    rec.event(k, "herd", tile=tile, to=list(station))
            elif self._team_gathered() and _dist(x[:2, PIVOT], station) <= self.pivot.tolerance:
                herding = False
                self.packing = self.packings[plan[tile]]
                self.world.set_packing(self.packing)
                a0_tile = max(self.world.remaining_area(), 1e-12)
                best_area, progress_k = a0_tile, k
                k_stop_tiles.append(None)
                new_rounds = 0
                for ctrl in self.controllers:
                    if ctrl.mode != Mode.STOPPED:
                        ctrl.reset()
                if display is not None:
                    display.set_packing(self.packing)
                rounds += 1
                rec.event(k, "round", tile=tile, area=a0_tile)

            for j, event in enumerate(cfg.obstacles):
                if not obstacles_on[j] and k >= event.start:
                    obstacles_on[j] = True
                    self._exclude_around(event.segments)
                    a0_tile = self.a0 = self._reachable_a0()
                    rec.event(k, "obstacle", segments=[list(map(list, s)) for s in event.segments])
            distances = self._distances(r, obstacles_on)

            vision_ok, frozen, no_clean = no_faults  # read only unless a fault is active
            if cfg.faults:
                vision_ok, frozen, no_clean = (a.copy() for a in no_faults)
            for fault in cfg.faults:
                if fault.active(k):
                    if fault.kind == "coverage":
                        no_clean[fault.robot] = True
                    elif fault.kind == "sensing":
                        vision_ok[fault.robot] = False
                    else:
                        frozen[fault.robot] = True
            for i, ctrl in enumerate(self.controllers, start=1):
                if frozen[i] and ctrl.mode != Mode.STOPPED:
                    ctrl.stop()
                    rec.event(k, "mobility_failure", robot=i)
            obs = self.observer.build(
                x,
                PIVOT,
                self.packing.heading,
                self.world.spill,
                cfg.bounds,
                self.world.resolution,
                signals,
                distances,
                vision_ok,
            )
            before = [c.mode for c in self.controllers]
            body = np.zeros((2, n))
            body[:, obs.robots] = np.array(step_team(self.controllers, obs)).T
            for i, (ctrl, mode) in enumerate(zip(self.controllers, before, strict=True), start=1):
                if ctrl.mode != mode:
                    rec.event(k, "mode", robot=i, mode=int(ctrl.mode), previous=int(mode))
            modes = np.array([PIVOT_SIGNAL] + [c.mode for c in self.controllers])
            mode_time[rows, modes] += 1
            signals = np.where(modes == stopped, FAILED_SIGNAL, modes)
            signals[PIVOT] = PIVOT_SIGNAL
            active = cleans[modes] & ~no_clean
            active[PIVOT] = False

            c, s = np.cos(x[2]), np.sin(x[2])
            dxi = np.vstack([c * body[0] - s * body[1], s * body[0] + c * body[1]])
            dxu = si_to_uni(dxi, x)
            # The pivot steers its own centre onto the station (turn, then drive), so that it
            # stops exactly on the packing's centroid.
            pivot_speed = cfg.herd_speed if herding else self.pivot.speed_limit
            pivot_si = self.pivot.step(x[:2, PIVOT], station, pivot_speed)
            dxu[:, PIVOT] = pivot_uni(pivot_si[:, None], x[:, PIVOT : PIVOT + 1])[:, 0]
            still = frozen | (modes == stopped)
            still[PIVOT] = False  # its signal code equals STOPPED's, but the pivot drives
            dxu[:, still] = 0.0
            if certify is not None:
                t0 = time.perf_counter()
                dxu = self._certify(certify, dxu, x, still, herding, r, distances)
                qp_time = time.perf_counter() - t0
            elif local is not None:  # each planet certifies itself from its own observation
                t0 = time.perf_counter()
                walls = arena_walls(cfg.bounds)
                dxu, failed = certify_team(local, dxu, x, obs, ~still, walls, signals)
                local_failures += failed
                qp_time = time.perf_counter() - t0
            dxu = limit_wheels(dxu, max_wheel, wheel_r, base)
            if local is not None:
                local.sent(dxu[:, obs.robots])
            r.set_velocities(ids, dxu)
            if display is not None and k % 10 == 0:
                display.update(x, rec)
            r.step()
            if progress is not None:
                progress(k)

        wall = time.perf_counter() - started
        extra = {
            "k_stop_tiles": k_stop_tiles,
            "tiles": len(self.packings),
            "tile_centers": [list(t.center) for t in self.packings],
            "tiles_covered": len(set(plan[: tile + 1] if k_converge is not None else plan[:tile])),
            "rounds": rounds,
            "operator_actions": ops,
            "operator_action_count": int(sum(ops.values())),
            "end_reason": end_reason,
            "profile": cfg.profile,
            "covered_fraction": 1.0 - self.world.total_remaining_area() / self.spill_area0,
            "r_comm": self.r_comm,
            "max_pivot_distance": float(comm[: k + 1].max()),
            "obstacle_clearance": float(clearance[: k + 1].min()) if cfg.obstacles else None,
            "local_qp_failures": local_failures if local is not None else None,
            "local_sidesteps": local.sidesteps if local is not None else None,
            "local_sidestep_steps": local.sidestep_steps if local is not None else None,
        }
        return self._result(rec, r, k, k_stop, k_converge, wall, mode_time, extra, comm, clearance)

    def _certify(self, certify, dxu, x, still, herding, r, distances) -> np.ndarray:
        """Barrier-certify the moving robots
        (:class:`~rps_pivot.model.safety.StaticPointCertificate`).

        The pivot (holding its station, or led by its operator when herding) and stopped robots
        are static points for the certificate, held still (the testbed's own certificate would
        let them "move away"), so it never pushes them; so are the points where the distance
        sensors see unknown obstacles, as wall points (a wall is not a robot: the certificate's
        smaller wall radius). A failed QP stops the moving robots (counted).
        """
        moving = ~still
        moving[PIVOT] = herding  # a pivot on the move is certified with the planets
        if not moving.any():
            return dxu
        heading = np.vstack([np.cos(x[2]), np.sin(x[2])])
        static = x[:2, ~moving] + PIVOT_PROJECTION * heading[:, ~moving]
        walls = None
        if distances is not None:
            ends = np.asarray(r.get_distance_endpoints(), float)  # (2, 7, N)
            pts = ends[:, np.isfinite(ends).all(axis=0) & (distances >= 0)]
            # hits on robots are the robots themselves, already in the certificate
            gap = pts[:, :, None] - x[:2, None, :]
            on_robot = ((gap**2).sum(axis=0) <= ROBOT_HIT_RADIUS**2).any(axis=1)
            walls = pts[:, ~on_robot]
        dxu = dxu.copy()
        dxu[:, moving] = certify(dxu[:, moving], x[:, moving], static, walls)
        return dxu

    def _segments(self, on: np.ndarray) -> np.ndarray:
        segs = [s for j, e in enumerate(self.config.obstacles) if on[j] for s in e.segments]
        return np.asarray(segs, float).reshape(-1, 2, 2)

    def _exclude_around(self, segments) -> None:
        """Cells too close to an obstacle for a robot to reach leave the evaluated area."""
        w = self.world
        gx, gy = np.meshgrid(w.xs, w.ys)
        pts = np.stack([gx.ravel(), gy.ravel()])
        segs = np.asarray(segments, float).reshape(-1, 2, 2)
        near = _segment_clearance(pts, segs, per_point=True) <= OBSTACLE_CLEARANCE
        w.exclude(near.reshape(w.in_packing.shape))

    def _reachable_a0(self) -> float:
        w = self.world
        return float(np.count_nonzero(w.initial_spill & w.in_packing)) * w.cell_area

    def _revisit(self, plan: list[int]) -> int | None:
        """The packing with the most spill left, among those not yet visited twice."""
        w = self.world
        gx, gy = np.meshgrid(w.xs, w.ys)
        best, best_area = None, 0.0
        for i, tile in enumerate(self.packings):
            if plan.count(i) > 1:
                continue
            left = np.count_nonzero(w.spill & tile.contains(gx, gy)) * w.cell_area
            if left > max(best_area, REVISIT_FRACTION * tile.area):
                best, best_area = i, left
        return best

    def _team_finished(self) -> bool:
        """Every live planet gathered in State 2 and seeing no spill (the robots' own states)."""
        live = [c for c in self.controllers if c.mode != Mode.STOPPED]
        return all(c.mode == Mode.TO_PIVOT and c.gathered and not c.memory.sees_spill for c in live)

    def _team_gathered(self) -> bool:
        """Every live planet reports itself gathered (its own state)."""
        return all(c.gathered for c in self.controllers if c.mode != Mode.STOPPED)

    def _all_gathered(self, x: np.ndarray) -> bool:
        rho = np.hypot(x[0, 1:] - x[0, PIVOT], x[1, 1:] - x[1, PIVOT])
        alive = np.array([c.mode != Mode.STOPPED for c in self.controllers])
        return bool(np.all(rho[alive] <= self.epsilon))

    def _distances(self, r, obstacles_on: np.ndarray) -> np.ndarray | None:
        if not self.config.obstacles:
            return None
        d = np.asarray(r.get_distances(), float)
        if obstacles_on.all():
            return d
        # Obstacles not yet "appeared" are not seen: keep only readings explained by robots.
        return self._mask_future_obstacles(r, d, obstacles_on)

    def _mask_future_obstacles(self, r, d: np.ndarray, obstacles_on: np.ndarray) -> np.ndarray:
        ends = np.asarray(r.get_distance_endpoints(), float)  # (2, 7, N)
        pts = ends.reshape(2, -1)
        pending = self._segments(~obstacles_on)
        on_pending = _segment_clearance(np.nan_to_num(pts, nan=1e9), pending, per_point=True)
        d = d.copy()
        d.reshape(-1)[on_pending < 1e-6] = -1.0
        return d

    def _capacity_summary(self, series: dict[str, np.ndarray]) -> dict[str, Any]:
        """Use of the processing capacity V dt: peak over robots and steps, mean while cleaning."""
        use = series["cleaned_by"][:, 1:] / self.capacity
        cleaning = np.isin(series["modes"][:, 1:], CLEANING_MODES)
        return {
            "capacity_per_step": self.capacity,
            "capacity_peak": float(use.max()) if use.size else 0.0,
            "capacity_mean": float(use[cleaning].mean()) if cleaning.any() else 0.0,
            "capacity_exceeded_steps": int(np.count_nonzero(use > 1.0 + 1e-9)),
            "residue_area": self.world.residue_area(),
        }

    def _result(
        self, rec, r, k, k_stop, k_converge, wall, mode_time, extra, comm, clearance
    ) -> RunResult:
        cfg = self.config
        errors = getattr(r, "errors", None)
        series = rec.series()
        series["max_pivot_distance"] = comm[: k + 1]
        if cfg.obstacles:
            series["obstacle_clearance"] = clearance[: k + 1]
        series_area = series["area"]
        dist = series["distance"]
        travel_to_stop = float(dist[k_stop][1:].sum()) if k_stop is not None else None
        iterations = k + 1
        summary = {
            "scenario": "single-packing" if cfg.tiling == "single" else "sequential",
            "n_robots": cfg.n_robots,
            "shape": cfg.shape,
            "safety": cfg.safety,
            "seed": cfg.seed,
            "a0": self.a0,
            "final_area": float(series_area[-1]),
            "k_stop": k_stop,
            "k_converge": k_converge,
            "completed": k_converge is not None,
            "iterations": iterations,
            "epsilon": self.epsilon,
            "distance_to_k_stop": travel_to_stop,
            "distance_total": float(dist[-1][1:].sum()),
            "distance_by_robot": [float(v) for v in dist[-1]],
            "distance_to_k_stop_by_robot": None
            if k_stop is None
            else [float(v) for v in dist[k_stop]],
            **self._capacity_summary(series),
            "overlap_ratio": self.world.overlap_ratio(),
            "min_distance": float(np.min(series["min_distance"])),
            "too_close_steps": int(np.count_nonzero(series["too_close"])),
            "out_of_bounds_steps": int(np.count_nonzero(series["out_of_bounds"])),
            "actuator_steps": None if errors is None else int(errors.actuator),
            "qp_failures": self.certificate.failures if self.certificate is not None else 0,
            "qp_fallbacks": self.certificate.fallbacks if self.certificate is not None else 0,
            "qp_seconds_per_step": float(np.mean(series["qp_seconds"])),
            "time_in_state": {m.name: int(mode_time[1:, m].sum()) for m in Mode},
            "wall_seconds": wall,
            "steps_per_second": iterations / wall if wall > 0 else None,
            **extra,
        }
        return RunResult(to_mapping(cfg), summary, series, list(rec.events), dict(rec.snapshots))


#: kinds of operator action counted in a run's summary (``operator_actions``)
OPERATOR_ACTIONS = ("new_round", "stall_round", "end_test", "stall_move_on", "revisit")
#: after the last packing, one with more spill left than this share of its area gets a new round
REVISIT_FRACTION = 0.002
#: a packing whose spill has not shrunk by STALL_PROGRESS of its initial area for
#: STALL_ITERATIONS iterations has stalled: sequential coverage moves on (with the team
#: gathered), a single packing gets a new round
STALL_ITERATIONS = 600
STALL_PROGRESS = 0.001
#: cells nearer than this to an obstacle segment count as unreachable (robot radius + margin)
OBSTACLE_CLEARANCE = 0.12


def _dist(a, b) -> float:
    return math.hypot(float(a[0]) - float(b[0]), float(a[1]) - float(b[1]))


def _segment_clearance(
    points: np.ndarray, segments: np.ndarray, per_point: bool = False
) -> np.ndarray | float:
    """Distance from points (2, P) to the nearest of the segments (M, 2, 2).

    Returns the per-point distances with ``per_point``, else their minimum.
    """
    pts = np.asarray(points, float).T  # (P, 2)
    a, b = segments[:, 0], segments[:, 1]
    ab = b - a
    t = np.einsum("pmk,mk->pm", pts[:, None, :] - a[None], ab) / np.maximum((ab**2).sum(1), 1e-12)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    dist = np.sqrt(((pts[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1)
    return dist if per_point else float(dist.min())


#: commands are scaled so that both wheels stay within this share of MAX_WHEEL_VELOCITY
WHEEL_MARGIN = 0.99


def wheel_speeds(dxu: np.ndarray, wheel_radius: float, base: float) -> np.ndarray:
    """(left, right) wheel speeds (2, N) of commands (2, N), with the testbed's exact arithmetic."""
    v, w = dxu[0], dxu[1]
    left = (1 / (2 * wheel_radius)) * (2 * v - base * w)
    right = (1 / (2 * wheel_radius)) * (2 * v + base * w)
    return np.vstack([left, right])


def limit_wheels(dxu: np.ndarray, max_wheel: float, wheel_radius: float, base: float) -> np.ndarray:
    """Scale each (v, omega) so that both wheels stay within ``WHEEL_MARGIN * max_wheel``.

    Keeps the curvature. The 1% margin keeps the commanded wheel speeds strictly inside the
    testbed's actuator limit whatever the rounding of its arithmetic (:func:`wheel_speeds`).
    """
    dxu = np.asarray(dxu, float)
    peak = np.abs(wheel_speeds(dxu, wheel_radius, base)).max(axis=0)
    cap = WHEEL_MARGIN * max_wheel
    scale = np.where(peak > cap, cap / np.maximum(peak, 1e-300), 1.0)
    return dxu * scale[None, :]
