"""The coverage mission over the ``rps`` API: one step of the system in named phases.

:class:`CoverageMission` owns everything that knows global state: the spill raster, the packing,
the observation builder, faults and obstacles, and the metrics recorder. Each step
(:meth:`CoverageMission.run`) reads the poses from the Robotarium and runs the phases in turn:

1. :meth:`~CoverageMission.record`: sweep the spill with the last step's motion (eqs. 3-4) and
   record the step's metrics;
2. :meth:`~CoverageMission.operator`: the rounds of Algorithm 1 (:mod:`rps_pivot.mission.rounds`);
   the run may end here;
3. :meth:`~CoverageMission.sense`: obstacles appear, faults strike, and every planet gets its
   local observation;
4. :meth:`~CoverageMission.decide`: each :class:`~rps_pivot.model.control.PlanetController`
   maps its observation to a body-frame velocity, the pivot steers to its station, and the rps
   mapping makes unicycle commands of them;
5. :meth:`~CoverageMission.certify`: the safety filter of the scenario;
6. :meth:`~CoverageMission.actuate`: wheel limits, send, step.

Only the ``rps`` API is used, so the same loop runs on the shim or on the testbed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rps_pivot.model import geometry
from rps_pivot.model.config import ScenarioConfig
from rps_pivot.model.control import PivotController, PlanetController, step_team
from rps_pivot.model.filter_registry import make_filter
from rps_pivot.model.filters import FilterSetup, FilterStep, SafetyFilter
from rps_pivot.model.metrics import Recorder, RunResult
from rps_pivot.model.modes import CLEANING_MODES, Mode
from rps_pivot.model.sensing import (
    FAILED_SIGNAL,
    PIVOT_SIGNAL,
    ObservationBatch,
    ObservationBuilder,
)
from rps_pivot.model.world import SpillWorld

from .api import DT, RpsApi, distance_sensors, load_rps
from .commands import limit_wheels, to_world
from .comms import TeamComms
from .obstacles import mask_pending, segment_clearance, segments_of, unreachable_cells
from .rounds import Rounds
from .start import build_spill, initial_conditions, packings_to_cover
from .summary import summarise

log = logging.getLogger(__name__)

PIVOT = 0


@dataclass
class StepState:
    """What the loop carries from one step to the next (and the run's fixed tools)."""

    rec: Recorder
    rounds: Rounds
    si_to_uni: Callable
    pivot_uni: Callable
    safety: SafetyFilter  # the scenario's safety filter (``model.filter_registry``)
    capacity: float
    wheels: tuple[float, float, float]  # MAX_WHEEL_VELOCITY, WHEEL_RADIUS, BASE_LENGTH
    cleans: np.ndarray  # mode -> whether it cleans
    modes: np.ndarray  # (N,) last modes (the pivot's as PIVOT_SIGNAL), as the robots signal
    signals: np.ndarray  # (N,) light signals
    active: np.ndarray  # (N,) robots cleaning during the last step
    mode_time: np.ndarray  # (N, modes) steps spent in each mode
    comm: np.ndarray  # (K,) farthest planet from the pivot, per step
    clearance: np.ndarray  # (K,) nearest robot to an obstacle, per step
    obstacles_on: np.ndarray  # (events,) obstacles that have appeared
    started: float
    display: Any = None
    prev: np.ndarray | None = None
    qp_time: float = 0.0
    cleaned: np.ndarray | None = None  # (N,) what each robot processed in the last step
    k: int = 0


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
    api : the rps API (default: :func:`~rps_pivot.mission.api.load_rps`).
    show_figure : draw the spill and trajectories on the Robotarium figure.
    snapshot_every, snapshot_at : store the spill raster every K steps (0: never) and at these.
    """

    def __init__(
        self,
        config: ScenarioConfig,
        api: RpsApi | None = None,
        show_figure: bool = False,
        snapshot_every: int = 0,
        snapshot_at: tuple[int, ...] = (),
    ) -> None:
        self.config = config
        self.api = api if api is not None else load_rps()
        self.show_figure = show_figure
        self.snapshot_every, self.snapshot_at = snapshot_every, frozenset(snapshot_at)
        self.rng = np.random.default_rng(config.seed)
        base = geometry.Packing(
            shape=config.shape,
            radius=config.packing_radius,
            center=(0.0, 0.0),
            heading=config.packing_heading,
        )
        self.spill = build_spill(config, base, self.rng)
        geometry.check_inside(self.spill, config.bounds, margin=0.0)
        self.packings = packings_to_cover(config, self.spill, base)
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
            PlanetController(
                p, config.shape, config.packing_radius, config.n_planets, address=i + 1
            )
            for i in range(config.n_planets)
        ]
        self.epsilon = p.gather_radius(config.n_planets)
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
        self.initial_conditions = initial_conditions(config, self.packing, self.r_comm, self.rng)
        self._certificate_kernel: Callable | None = None
        # what the robots tell each other: the radio (planet -> pivot within r_comm, the
        # pivot's beacon with its command) and the pivot's ledger of what it heard
        self.comms = TeamComms(config, self.r_comm, PIVOT)
        #: robots a fault has stopped (the world's record of the faults it imposed)
        self.failed = np.zeros(config.n_robots, dtype=bool)
        #: at the end of the run, every robot not stopped by a fault was within epsilon
        self.gathered_at_end = False

    def use_kernels(
        self,
        sweep: Callable | None = None,
        observation: Callable | None = None,
        perception: Callable | None = None,
        certificate: Callable | None = None,
    ) -> None:
        """Compiled bodies (``rps_pivot.accel.kernels()``) of the sweep, the observations, the
        perception and the certificate's QP (``None``: numpy's); the same results either way."""
        self.world.kernel = sweep
        self.observer.kernel = observation
        for ctrl in self.controllers:
            ctrl.kernel = perception
        self._certificate_kernel = certificate

    def make_robotarium(self, **kwargs: Any):
        """A Robotarium for this mission (poses from :attr:`initial_conditions`)."""
        events = self.config.obstacles
        obstacles = segments_of(events, np.ones(len(events), bool)) if events else None
        r = self.api.robotarium.Robotarium(
            number_of_robots=self.config.n_robots,
            show_figure=self.show_figure,
            initial_conditions=self.initial_conditions.copy(),
            sim_in_real_time=kwargs.pop("sim_in_real_time", False),
            use_distance_sensors=bool(self.config.obstacles),
            obstacles=obstacles,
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

    # -- the loop --------------------------------------------------------------------------

    def run(self, r=None, progress: Callable[[int], None] | None = None) -> RunResult:
        """Run to convergence (or ``max_iterations``) and return the :class:`RunResult`."""
        r = r if r is not None else self.make_robotarium(skip_initialization=True)
        st = self.start(r)
        for k in range(self.config.max_iterations):
            st.k = k
            x = r.get_poses()
            area = self.record(st, x, r)
            if self.operator(st, x, area):
                break
            obs, distances, frozen, no_clean = self.sense(st, x, r)
            dxu, still = self.decide(st, x, obs, frozen, no_clean)
            dxu = self.certify(st, dxu, x, obs, still, distances, r)
            self.actuate(st, dxu, x, obs, r)
            if progress is not None:
                progress(k)
        return self.finish(st, r)

    def start(self, r) -> StepState:
        """The loop's tools and its state before the first step, for the Robotarium ``r``."""
        cfg, p, n = self.config, self.config.controller, self.config.n_robots
        self.observer.sensors = distance_sensors(r)
        setup = FilterSetup(
            p,
            cfg.bounds,
            float(r.TIME_STEP),
            cfg.n_planets,
            self.api.solve_qp,
            self._certificate_kernel,
        )
        safety = make_filter(cfg.safety, setup)
        # processing capacity per robot and step (eq. 3): a law of the world, not a choice
        self.capacity = cfg.processing_capacity * float(getattr(r, "TIME_STEP", DT))
        rec = Recorder(n, PIVOT)
        display = None
        if self.show_figure and getattr(r, "_axes_handle", None) is not None:
            from .display import MissionDisplay

            display = MissionDisplay(r._axes_handle, self.world, self.packing)
        cleaning_modes = CLEANING_MODES + ((Mode.DEPLOY,) if p.clean_while_deploying else ())
        cleans = np.zeros(len(Mode), dtype=bool)
        cleans[list(cleaning_modes)] = True
        signals = np.full(n, Mode.DEPLOY, dtype=np.int64)
        signals[PIVOT] = PIVOT_SIGNAL
        si_to_uni, _ = self.api.create_si_to_uni_mapping(projection_distance=p.projection_distance)
        return StepState(
            rec=rec,
            rounds=Rounds(self, rec, display),
            si_to_uni=si_to_uni,
            pivot_uni=self.api.create_si_to_uni_dynamics(),
            safety=safety,
            capacity=self.capacity,
            wheels=(float(r.MAX_WHEEL_VELOCITY), float(r.WHEEL_RADIUS), float(r.BASE_LENGTH)),
            cleans=cleans,
            modes=np.array([PIVOT_SIGNAL] + [int(Mode.DEPLOY)] * cfg.n_planets),
            signals=signals,
            active=np.zeros(n, dtype=bool),
            mode_time=np.zeros((n, len(Mode)), dtype=np.int64),
            comm=np.zeros(cfg.max_iterations),
            clearance=np.full(cfg.max_iterations, np.inf),
            obstacles_on=np.zeros(len(cfg.obstacles), dtype=bool),
            started=time.perf_counter(),
            display=display,
        )

    def record(self, st: StepState, x: np.ndarray, r) -> float:
        """Sweep the spill with the motion from the last poses to ``x``; record the step.

        Returns the spill area A(t) left in the current packing.
        """
        k, n = st.k, self.config.n_robots
        cleaned = np.zeros(n)
        if st.prev is not None:
            d = self.config.controller.d
            cleaned = self.world.sweep(st.prev, x, st.active, d, st.capacity)
        st.prev = x.copy()
        st.cleaned = cleaned
        area = self.world.remaining_area()
        errors = getattr(r, "last_step_errors", None)
        st.rec.record(
            x,
            st.modes,
            area,
            self.world.total_remaining_area(),
            cleaned,
            0 if errors is None else errors.too_close,
            0 if errors is None else int(errors.out_of_bounds > 0),
            st.qp_time,
        )
        st.comm[k] = float(np.hypot(*(x[:2, 1:] - x[:2, PIVOT : PIVOT + 1])).max())
        if st.obstacles_on.any():
            segments = segments_of(self.config.obstacles, st.obstacles_on)
            st.clearance[k] = segment_clearance(x[:2], segments)
        if (self.snapshot_every and k % self.snapshot_every == 0) or k in self.snapshot_at:
            st.rec.snapshot(k, self.world.spill)
        return area

    def operator(self, st: StepState, x: np.ndarray, area: float) -> bool:
        """The rounds of Algorithm 1 and the operator's actions; ``True`` ends the run."""
        return st.rounds.step(st.k, x, area)

    def sense(self, st: StepState, x: np.ndarray, r):
        """Obstacles appear, faults strike, and every planet observes its surroundings.

        Returns the :class:`~rps_pivot.model.sensing.ObservationBatch`, the distance readings
        (7, N) or ``None``, and the robots frozen and not cleaning (N,) by a fault.
        """
        cfg, k = self.config, st.k
        for j, event in enumerate(cfg.obstacles):
            if not st.obstacles_on[j] and k >= event.start:
                st.obstacles_on[j] = True
                self.world.exclude(unreachable_cells(self.world, event.segments))
                st.rounds.a0_tile = self.a0 = self._reachable_a0()
                segments = [list(map(list, s)) for s in event.segments]
                st.rec.event(k, "obstacle", segments=segments)
        distances = self._distances(r, st.obstacles_on)
        vision_ok, frozen, no_clean = self._faults(k)
        for i, ctrl in enumerate(self.controllers, start=1):
            if frozen[i] and not self.failed[i]:
                ctrl.stop()
                st.rec.event(k, "mobility_failure", robot=i)
        self.failed |= frozen | ~vision_ok  # a failed vision stops its robot (Algorithm 1)
        obs = self.observer.build(
            x,
            PIVOT,
            self.packing.heading,
            self.world.spill,
            cfg.bounds,
            self.world.resolution,
            st.signals,
            distances,
            vision_ok,
        )
        return obs, distances, frozen, no_clean

    def decide(self, st: StepState, x, obs: ObservationBatch, frozen, no_clean):
        """Every planet's controller and the pivot's: nominal unicycle commands (2, N).

        Also updates the modes, light signals and cleaning flags the next step records.
        Returns the commands and the robots held still (stopped or frozen; not the pivot).
        """
        n, k, rounds = self.config.n_robots, st.k, st.rounds
        before = st.modes[1:].tolist()  # what the robots signalled last step
        self.comms.beacon(self.controllers, x)
        body = np.zeros((2, n))
        # each robot's own cleaning system measures what it processed (unknown while failed)
        took = np.zeros(n) if st.cleaned is None else st.cleaned / st.capacity
        intake = np.where(no_clean, np.nan, took)[obs.robots]
        body[:, obs.robots] = step_team(self.controllers, obs, intake).T
        after = self.comms.exchange(k, x, obs, self.controllers)
        if after != before:
            for i, (mode, previous) in enumerate(zip(after, before, strict=True), start=1):
                if mode != previous:
                    st.rec.event(k, "mode", robot=i, mode=int(mode), previous=int(previous))
        modes = st.modes = np.array([PIVOT_SIGNAL, *after], dtype=np.int64)
        st.mode_time[np.arange(n), modes] += 1
        stopped = int(Mode.STOPPED)
        st.signals = np.where(modes == stopped, FAILED_SIGNAL, modes)
        st.signals[PIVOT] = PIVOT_SIGNAL
        st.active = st.cleans[modes] & ~no_clean
        st.active[PIVOT] = False

        dxu = st.si_to_uni(to_world(body, x), x)
        # The pivot steers its own centre onto the station (turn, then drive), so that it
        # stops exactly on the packing's centroid.
        pivot_speed = self.config.herd_speed if rounds.herding else self.pivot.speed_limit
        pivot_si = self.pivot.step(x[:2, PIVOT], rounds.station, pivot_speed)
        dxu[:, PIVOT] = st.pivot_uni(pivot_si[:, None], x[:, PIVOT : PIVOT + 1])[:, 0]
        still = frozen | (modes == stopped)
        still[PIVOT] = False  # its signal code equals STOPPED's, but the pivot drives
        dxu[:, still] = 0.0
        return dxu, still

    def certify(self, st: StepState, dxu, x, obs: ObservationBatch, still, distances, r):
        """The scenario's safety filter over the nominal commands (timed)."""
        t0 = time.perf_counter()
        ends = None if distances is None else np.asarray(r.get_distance_endpoints(), float)
        step = FilterStep(dxu, x, obs, still.copy(), st.rounds.herding, distances, ends, st.signals)
        dxu = st.safety.certify(step)
        st.qp_time = time.perf_counter() - t0
        return dxu

    def actuate(self, st: StepState, dxu, x, obs: ObservationBatch, r) -> None:
        """Keep the wheels within their limit, send the commands and step the Robotarium."""
        dxu = limit_wheels(dxu, *st.wheels)
        st.safety.sent(dxu, obs.robots)
        r.set_velocities(np.arange(self.config.n_robots), dxu)
        if st.display is not None and st.k % 10 == 0:
            st.display.update(x, st.rec)
        r.step()

    def finish(self, st: StepState, r) -> RunResult:
        """The :class:`RunResult` of the run that ended at step ``st.k``."""
        self.gathered_at_end = st.prev is not None and self.all_gathered(st.prev)
        return summarise(self, st, r, time.perf_counter() - st.started)

    # -- helpers of the phases -------------------------------------------------------------

    def _faults(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vision_ok, frozen, no_clean) flags (N,) of the faults active at step ``k``."""
        n = self.config.n_robots
        vision_ok, frozen, no_clean = np.ones(n, bool), np.zeros(n, bool), np.zeros(n, bool)
        for fault in self.config.faults:
            if fault.active(k):
                if fault.kind == "coverage":
                    no_clean[fault.robot] = True
                elif fault.kind == "sensing":
                    vision_ok[fault.robot] = False
                else:
                    frozen[fault.robot] = True
        return vision_ok, frozen, no_clean

    def _distances(self, r, obstacles_on: np.ndarray) -> np.ndarray | None:
        if not self.config.obstacles:
            return None
        d = np.asarray(r.get_distances(), float)
        if obstacles_on.all():
            return d
        # Obstacles not yet "appeared" are not seen: keep only readings explained by robots.
        pending = segments_of(self.config.obstacles, ~obstacles_on)
        return mask_pending(d, r.get_distance_endpoints(), pending)

    def _reachable_a0(self) -> float:
        """Spill area the team can reach in the packing (the obstacles' cells excluded)."""
        w = self.world
        return float(np.count_nonzero(w.initial_spill & w.in_packing)) * w.cell_area

    def covered_fraction(self) -> float:
        """Share of the whole spill cleaned so far."""
        return 1.0 - self.world.total_remaining_area() / self.spill_area0

    def enter_packing(self, index: int) -> geometry.Packing:
        """Make packing ``index`` (of :attr:`packings`) the current one, the world's too."""
        self.packing = self.packings[index]
        self.world.set_packing(self.packing)
        return self.packing

    def all_gathered(self, x: np.ndarray) -> bool:
        """Every robot not stopped by a fault is within epsilon of the pivot (global poses: a
        measurement, or the operator's test)."""
        rho = np.hypot(x[0, 1:] - x[0, PIVOT], x[1, 1:] - x[1, PIVOT])
        return bool(np.all(rho[~self.failed[1:]] <= self.epsilon))
