"""The coverage mission over the ``rps`` API: the world side of the simulation.

:class:`CoverageMission` owns everything that knows global state: the spill raster, the packing,
the observation builder, faults and obstacles, and the metrics recorder. Each step it reads the
poses from the Robotarium, sweeps the spill (eqs. 3-4), builds every planet's local observation,
asks each :class:`~rps_pivot.control.PlanetController` for a body-frame velocity, maps it to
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

from . import geometry
from .config import ScenarioConfig, to_mapping
from .control import CLEANING_MODES, Mode, PivotController, PlanetController, step_team
from .metrics import Recorder, RunResult, first_stop
from .sensing import FAILED_SIGNAL, PIVOT_SIGNAL, ObservationBuilder
from .world import SpillWorld

log = logging.getLogger(__name__)

PIVOT = 0
#: the pivot's collision centre sits this far ahead of its pose (as the certificate projects)
PIVOT_PROJECTION = 0.03


@dataclass(frozen=True)
class RpsApi:
    """The parts of the ``rps`` package a mission uses (injected so tests can swap them)."""

    robotarium: Any
    create_uni_barrier_certificate_with_boundary: Callable[..., Callable]
    create_si_to_uni_mapping: Callable[..., tuple[Callable, Callable]]


def load_rps() -> RpsApi:
    """Import the ``rps`` package (the testbed's, or the shim once its alias is installed)."""
    import rps.robotarium as robotarium
    from rps.utilities.barrier_certificates import create_uni_barrier_certificate_with_boundary
    from rps.utilities.transformations import create_si_to_uni_mapping

    return RpsApi(
        robotarium, create_uni_barrier_certificate_with_boundary, create_si_to_uni_mapping
    )


def build_spill(config: ScenarioConfig, packing: geometry.Packing, rng: np.random.Generator):
    """The spill polygon a scenario asks for."""
    if config.spill == "packing":
        return geometry.spill_from_packing(packing)
    if config.spill == "partial":
        return geometry.partial_disc_spill(packing, fraction=config.partial_fraction)
    if config.spill == "blob":
        return geometry.blob_spill(packing.center, 0.9 * packing.radius, rng)
    return geometry.polygon_spill(config.spill_coords)


def random_start_poses(
    n_planets: int,
    bounds: tuple[float, float, float, float],
    pivot_xy: tuple[float, float],
    rng: np.random.Generator,
    spacing: float = 0.3,
    margin: float = 0.2,
    within: geometry.Packing | None = None,
) -> np.ndarray:
    """Random, well-spaced planet poses (3, n) away from the pivot and the walls."""
    x_min, x_max, y_min, y_max = bounds
    poses = np.zeros((3, n_planets))
    placed: list[np.ndarray] = [np.asarray(pivot_xy, float)]
    for i in range(n_planets):
        for _ in range(20000):
            xy = rng.uniform([x_min + margin, y_min + margin], [x_max - margin, y_max - margin])
            if within is not None and not within.contains(xy[0], xy[1]):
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


class CoverageMission:
    """One packing's coverage by a pivot (robot 0) and ``n_robots - 1`` planets.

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
        self.packing = geometry.Packing(
            shape=config.shape,
            radius=config.packing_radius,
            center=(0.0, 0.0),
            heading=config.packing_heading,
        )
        geometry.check_inside(self.packing.polygon(), config.bounds, margin=0.0)
        self.spill = build_spill(config, self.packing, self.rng)
        geometry.check_inside(self.spill, config.bounds, margin=0.0)
        self.world = SpillWorld.from_geometry(
            config.bounds, self.spill, self.packing, resolution=config.resolution
        )
        self.a0 = self.world.remaining_area()
        if self.a0 <= 0:
            raise ValueError("the spill does not overlap the packing: nothing to cover")
        p = config.controller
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
        )
        self.initial_conditions = self._initial_conditions()

    # -- set-up ----------------------------------------------------------------------------

    def _initial_conditions(self) -> np.ndarray:
        cfg = self.config
        within = self.packing if cfg.start == "inside" else None
        spacing = 0.3 if cfg.n_robots <= 20 else 0.22
        planets = random_start_poses(
            cfg.n_planets, cfg.bounds, self.packing.center, self.rng, spacing=spacing, within=within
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
        certify = None
        if cfg.safety == "cbf":
            certify = self.api.create_uni_barrier_certificate_with_boundary(
                boundary_points=np.array(cfg.bounds)
            )
        max_wheel = float(r.MAX_WHEEL_VELOCITY)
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
        k_stop = None
        k_converge = None
        qp_time = 0.0
        mode_time = np.zeros((n, 5), dtype=np.int64)
        started = time.perf_counter()
        obstacles_on = np.zeros(len(cfg.obstacles), dtype=bool)
        k = 0
        for k in range(cfg.max_iterations):
            x = r.get_poses()
            cleaned = 0.0
            if prev is not None:
                cleaned = float(self.world.sweep(prev, x, active, p.d).sum())
            prev = x.copy()
            area = self.world.remaining_area()
            errors = getattr(r, "last_step_errors", None)
            modes = np.array([PIVOT_SIGNAL] + [c.mode for c in self.controllers])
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
            if self.snapshot_every and k % self.snapshot_every == 0:
                rec.snapshot(k, self.world.spill & self.world.in_packing)
            if k_stop is None and area <= 0.01 * self.a0:
                k_stop = k
                rec.event(k, "k_stop", area=area)
                rec.snapshot(k, self.world.spill & self.world.in_packing)
            gathered = self._all_gathered(x)
            if k_stop is not None and gathered:
                k_converge = k
                rec.event(k, "converged")
                break

            for j, event in enumerate(cfg.obstacles):
                if not obstacles_on[j] and k >= event.start:
                    obstacles_on[j] = True
                    rec.event(k, "obstacle", segments=[list(map(list, s)) for s in event.segments])
            distances = self._distances(r, obstacles_on)

            vision_ok = np.ones(n, dtype=bool)
            frozen = np.zeros(n, dtype=bool)
            no_clean = np.zeros(n, dtype=bool)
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
            mode_time[np.arange(n), np.clip(modes, 0, 4)] += 1
            signals = np.where(modes == Mode.STOPPED, FAILED_SIGNAL, modes)
            signals[PIVOT] = PIVOT_SIGNAL
            active = np.isin(modes, CLEANING_MODES) & ~no_clean
            active[PIVOT] = False

            c, s = np.cos(x[2]), np.sin(x[2])
            dxi = np.vstack([c * body[0] - s * body[1], s * body[0] + c * body[1]])
            dxi[:, PIVOT] = self.pivot.step(x[:2, PIVOT], station)
            dxu = si_to_uni(dxi, x)
            dxu[:, frozen | (modes == Mode.STOPPED)] = 0.0
            if certify is not None:
                # The pivot holds its station: the planets treat it as a static obstacle, so the
                # certificate never pushes it off the packing's centre.
                t0 = time.perf_counter()
                pivot_point = x[:2, PIVOT] + PIVOT_PROJECTION * np.array(
                    [np.cos(x[2, PIVOT]), np.sin(x[2, PIVOT])]
                )
                dxu[:, 1:] = certify(dxu[:, 1:], x[:, 1:], obstacles=pivot_point[:, None])
                qp_time = time.perf_counter() - t0
            dxu = limit_wheels(dxu, max_wheel, wheel_r, base)
            dxu[:, frozen] = 0.0
            r.set_velocities(ids, dxu)
            if display is not None and k % 10 == 0:
                display.update(x, rec)
            r.step()
            if progress is not None:
                progress(k)

        wall = time.perf_counter() - started
        return self._result(rec, r, k, k_stop, k_converge, wall, mode_time)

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
        pending = [
            s
            for j, e in enumerate(self.config.obstacles)
            if not obstacles_on[j]
            for s in e.segments
        ]
        segs = np.asarray(pending, float).reshape(-1, 2, 2)
        a, b = segs[:, 0], segs[:, 1]
        pts = ends.reshape(2, -1).T
        ab = b - a
        t = np.clip(
            np.einsum("pmk,mk->pm", pts[:, None, :] - a[None], ab) / (ab**2).sum(1), 0.0, 1.0
        )
        closest = a[None] + t[..., None] * ab[None]
        on_pending = (np.linalg.norm(pts[:, None, :] - closest, axis=2) < 1e-6).any(axis=1)
        d = d.copy()
        d.reshape(-1)[on_pending.reshape(-1)] = -1.0
        return d

    def _result(self, rec, r, k, k_stop, k_converge, wall, mode_time) -> RunResult:
        cfg = self.config
        errors = getattr(r, "errors", None)
        series = rec.series()
        series_area = series["area"]
        ks = first_stop(series_area, self.a0)
        dist = series["distance"]
        travel_to_stop = float(dist[ks][1:].sum()) if ks is not None else float(dist[-1][1:].sum())
        iterations = k + 1
        summary = {
            "scenario": "single-packing",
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
            "overlap_ratio": self.world.overlap_ratio(),
            "min_distance": float(np.min(series["min_distance"])),
            "too_close_steps": int(np.count_nonzero(series["too_close"])),
            "out_of_bounds_steps": int(np.count_nonzero(series["out_of_bounds"])),
            "actuator_steps": None if errors is None else int(errors.actuator),
            "qp_failures": None if errors is None else int(errors.qp_failures),
            "qp_seconds_per_step": float(np.mean(series["qp_seconds"])),
            "time_in_state": {
                str(Mode(m).name): int(mode_time[1:, m].sum()) for m in range(mode_time.shape[1])
            },
            "wall_seconds": wall,
            "steps_per_second": iterations / wall if wall > 0 else None,
        }
        return RunResult(to_mapping(cfg), summary, series, list(rec.events), dict(rec.snapshots))


def limit_wheels(dxu: np.ndarray, max_wheel: float, wheel_radius: float, base: float) -> np.ndarray:
    """Scale each (v, omega) so that neither wheel exceeds ``max_wheel``; keeps the curvature."""
    v, w = dxu
    left = (v - 0.5 * base * w) / wheel_radius
    right = (v + 0.5 * base * w) / wheel_radius
    peak = np.maximum(np.abs(left), np.abs(right))
    scale = np.where(peak > max_wheel, max_wheel / np.maximum(peak, 1e-12), 1.0)
    return dxu * scale[None, :]
