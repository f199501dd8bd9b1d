"""Planet controller: potentials, state transitions, State 4 spacing and locality."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from shapely.geometry import Point, box

from robotarium_shim.robotarium_abc import ARobotarium
from rps_pivot.model.config import ControllerParams
from rps_pivot.model.control import (
    Mode,
    PlanetController,
    attractive_potential,
    attractive_velocity,
    repulsive_potential,
    repulsive_velocity,
)
from rps_pivot.model.geometry import Packing
from rps_pivot.model.messages import MOP_UP, Command
from rps_pivot.model.perception import edge_radii
from rps_pivot.model.sensing import (
    DistanceSensors,
    Observation,
    ObservationBatch,
    ObservationBuilder,
)
from rps_pivot.model.world import SpillWorld

#: the distance sensors' layout as the rps API states it (the mission reads it from there)
SENSORS = DistanceSensors.from_orientation(
    ARobotarium.DISTANCE_SENSORS_ORIENTATION, ARobotarium.CENTER_OFFSET
)

BOUNDS = (-1.5, 1.5, -1.5, 1.5)
RES = 0.01
PARAMS = ControllerParams()
#: without gathering slots: State 2 is eq. 12 straight at the pivot all the way in
NO_SLOTS = ControllerParams(gather_slots=False)
#: speed V/d throughout States 3 and 4 (as in the paper profile)
V_OVER_D = dataclasses.replace(PARAMS, capacity_speed=False)


def observe(world: SpillWorld, poses: np.ndarray, signals=None, heading: float = 0.0):
    """Observations of every robot (robot 0 is the pivot)."""
    n = poses.shape[1]
    if signals is None:
        signals = np.array([0] + [int(Mode.DEPLOY)] * (n - 1))
    builder = ObservationBuilder(PARAMS.r_vision, PARAMS.vision_resolution)
    batch = builder.build(poses, 0, heading, world.spill, BOUNDS, RES, np.asarray(signals))
    return [None] + [batch.row(r) for r in range(len(batch))]


def disc_world(spill=None, radius: float = 1.0) -> SpillWorld:
    packing = Packing("circle", radius)
    spill = spill if spill is not None else Point(0, 0).buffer(radius, 256)
    return SpillWorld.from_geometry(BOUNDS, spill, packing, resolution=RES)


def controller(n_planets: int = 3) -> PlanetController:
    return PlanetController(PARAMS, "circle", 1.0, n_planets)


def poses_of(*robots) -> np.ndarray:
    return np.array([[0.0, 0.0, 0.0], *robots], dtype=float).T


# -- potentials --------------------------------------------------------------------------------


def _numeric_gradient(f, q, h=1e-6):
    g = np.zeros(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        g[k] = (f(q + e) - f(q - e)) / (2 * h)
    return g


@pytest.mark.parametrize("q", [np.array([0.3, -0.2]), np.array([-1.1, 0.7])])
def test_attractive_velocity_is_negative_gradient(q):
    goal = np.array([0.5, 0.25])
    num = _numeric_gradient(lambda z: attractive_potential(z, goal, 1.7), q)
    np.testing.assert_allclose(attractive_velocity(q, goal, 1.7), -num, atol=1e-6)


def test_repulsive_velocity_is_negative_gradient_inside_range():
    q = np.array([0.1, 0.05])
    sources = np.array([[0.2, 0.1], [0.0, -0.05], [1.0, 1.0]])  # the last one is out of range
    num = _numeric_gradient(lambda z: repulsive_potential(z, sources, 0.01, 0.2), q)
    np.testing.assert_allclose(repulsive_velocity(q, sources, 0.01, 0.2), -num, rtol=1e-5)
    assert repulsive_potential(q, sources[2:], 0.01, 0.2) == 0.0
    np.testing.assert_array_equal(repulsive_velocity(q, sources[2:], 0.01, 0.2), [0.0, 0.0])


def test_repulsion_points_away_from_source():
    u = repulsive_velocity(np.zeros(2), np.array([[0.1, 0.0]]), 0.01, 0.2)
    assert u[0] < 0 and abs(u[1]) < 1e-12


# -- edge estimate -----------------------------------------------------------------------------


def test_edge_ahead_finds_top_of_spill_below_robot():
    radii = np.linspace(0.3, 1.3, 501)
    spill = radii <= 0.67
    owner = np.repeat(np.arange(3), radii.size)
    flags = np.concatenate([spill, radii <= 1.1, np.zeros_like(spill)])
    edge, in_spill = edge_radii(
        owner, np.tile(radii, 3), flags, np.ones(3), bin_width=0.02, reach=0.4
    )
    np.testing.assert_array_equal(in_spill, [False, True, False])
    assert edge[0] == pytest.approx(0.67, abs=0.011)
    assert edge[1] == pytest.approx(1.1, abs=0.011)
    assert np.isnan(edge[2])


# -- state transitions -------------------------------------------------------------------------


def test_deploy_moves_radially_to_the_packing_boundary():
    world = disc_world()
    obs = observe(world, poses_of([0.5, 0.0, math.pi / 2]))[1]
    ctrl = controller()
    u = ctrl.step(obs)
    assert ctrl.mode == Mode.DEPLOY
    # body frame: heading +y, so "outward" (+x world) is -y in the body frame
    assert u[1] < 0 and abs(u[0]) < 1e-9
    assert float(np.hypot(*u)) == pytest.approx(PARAMS.v_travel)


def test_deploy_to_track_packing_on_arrival_in_spill():
    world = disc_world()
    ctrl = controller()
    obs = observe(world, poses_of([0.99, 0.0, math.pi / 2]))[1]
    u = ctrl.step(obs)
    assert ctrl.mode == Mode.TRACK_PACKING
    # counter-clockwise about the pivot: body +x (heading +y world)
    assert u[0] > 0.9 * float(np.hypot(*u))


def test_deploy_to_pivot_on_arrival_without_spill():
    world = disc_world(spill=box(-1.0, 0.6, -0.9, 0.7))  # far from the robot
    ctrl = controller()
    obs = observe(world, poses_of([0.0, -0.99, 0.0]))[1]
    ctrl.step(obs)
    assert ctrl.mode == Mode.TO_PIVOT


def test_deploy_traverse_out_of_spill_starts_state_4():
    world = disc_world(spill=Point(0, 0).buffer(0.5, 128))
    ctrl = controller()
    inside = observe(world, poses_of([0.48, 0.0, 0.0]))[1]
    ctrl.step(inside)
    assert ctrl.mode == Mode.DEPLOY and ctrl.memory.was_in_spill
    outside = observe(world, poses_of([0.52, 0.0, 0.0]))[1]
    ctrl.step(outside)
    assert ctrl.mode == Mode.TRACK_SPILL


def test_to_pivot_until_spill_boundary_seen_then_state_4():
    world = disc_world(spill=Point(0, 0).buffer(0.3, 128))
    ctrl = controller()
    ctrl.memory.mode = Mode.TO_PIVOT
    far = observe(world, poses_of([0.0, -0.8, math.pi / 2]))[1]
    u = ctrl.step(far)
    assert ctrl.mode == Mode.TO_PIVOT and u[0] > 0  # heading at the pivot
    near = observe(world, poses_of([0.0, -0.5, 0.0]))[1]
    ctrl.step(near)
    assert ctrl.mode == Mode.TO_PIVOT  # seen once: resume_steps = 2 sightings in a row
    ctrl.step(near)
    assert ctrl.mode == Mode.TRACK_SPILL


def test_to_pivot_blocked_by_an_unknown_obstacle_moves_round_the_pivot():
    # robot 0.6 m below the pivot facing it (body +x at the pivot), no spill in sight
    world = disc_world(spill=box(-1.0, 0.6, -0.9, 0.7))
    plain = observe(world, poses_of([0.0, -0.6, math.pi / 2]))[1]
    ahead = np.full(7, -1.0)
    ahead[3] = 0.1  # the front sensor sees a wall 0.16 m ahead, between the robot and the pivot
    behind = np.full(7, -1.0)
    behind[0] = 0.1  # the rear sensor sees one behind: not on the way

    def step(obs, params=NO_SLOTS):
        ctrl = PlanetController(params, "circle", 1.0, 3, sensors=SENSORS)
        ctrl.memory.mode = Mode.TO_PIVOT
        u = ctrl.step(obs)
        assert ctrl.mode == Mode.TO_PIVOT
        return u

    u = step(plain)
    assert u[0] > 0.99 * float(np.hypot(*u))  # eq. 12: straight at the pivot
    # blocked: counter-clockwise about the pivot (world +x = body -y), at about the same
    # speed, no longer toward the pivot (eq. 7 pushes it back from the wall)
    blocked = step(dataclasses.replace(plain, distances=ahead))
    assert blocked[1] < -0.95 * float(np.hypot(*u)) and blocked[0] < 0
    # an obstacle behind, or the paper profile: straight at the pivot (plus eq. 7 repulsion)
    back = step(dataclasses.replace(plain, distances=behind))
    assert back[0] > 0.99 * float(np.hypot(*back))
    paper = ControllerParams.profile("paper")
    strict = step(dataclasses.replace(plain, distances=ahead), paper)
    assert abs(strict[1]) < 1e-9


def test_state_3_to_state_4_when_edge_ahead_is_inside_the_packing():
    # The outer ring [0.67, 1] is clean: the spill edge ahead is at 0.67 < r_P.
    world = disc_world(spill=Point(0, 0).buffer(0.67, 256))
    ctrl = controller()
    ctrl.memory.mode = Mode.TRACK_PACKING
    obs = observe(world, poses_of([0.9, 0.0, math.pi / 2]))[1]
    u = ctrl.step(obs)
    assert ctrl.mode == Mode.TRACK_SPILL
    assert u[1] > 0  # turning inward (left, toward the pivot)


def test_state_4_to_state_3_when_the_spill_reaches_the_packing_boundary():
    world = disc_world()
    ctrl = controller()
    ctrl.memory.mode = Mode.TRACK_SPILL
    ctrl.step(observe(world, poses_of([0.995, 0.0, math.pi / 2]))[1])
    assert ctrl.mode == Mode.TRACK_PACKING


def test_cleaning_robot_without_spill_in_sight_heads_for_the_pivot_and_gathers():
    world = disc_world(spill=box(-1.0, 0.9, -0.95, 0.95))
    ctrl = controller(n_planets=3)
    ctrl.memory.mode = Mode.TRACK_SPILL
    u = ctrl.step(observe(world, poses_of([0.0, -0.8, math.pi / 2]))[1])
    assert ctrl.mode == Mode.TO_PIVOT and u[0] > 0
    assert not ctrl.gathered
    ctrl.step(observe(world, poses_of([0.0, -0.25, math.pi / 2]))[1])
    assert ctrl.gathered and ctrl.epsilon > 0.25


def test_vision_failure_stops_the_robot_for_good():
    world = disc_world()
    ctrl = controller()
    obs = observe(world, poses_of([0.5, 0.0, 0.0]))[1]
    failed = dataclasses.replace(obs, vision_ok=False)
    np.testing.assert_array_equal(ctrl.step(failed), [0.0, 0.0])
    assert ctrl.mode == Mode.STOPPED
    np.testing.assert_array_equal(ctrl.step(obs), [0.0, 0.0])


def test_an_observation_without_vision_samples_steps():
    """A blind observation (no vision samples at all) stacks into a batch with K = 0."""
    world = disc_world()
    ctrl = controller()
    obs = observe(world, poses_of([0.5, 0.0, 0.0]))[1]
    blind = dataclasses.replace(obs, vision_xy=np.zeros((0, 2)), vision_spill=np.zeros(0, bool))
    batch = ObservationBatch.stack([blind, blind])
    assert batch.vision_x.shape == (2, 0) and batch.vision_spill.shape == (2, 0)
    u = ctrl.step(blind)
    assert u.shape == (2,) and np.all(np.isfinite(u))
    assert ctrl.mode == Mode.DEPLOY and u[0] > 0  # still deploying toward dP, ahead


# -- State 4 spacing (eqs. 14-17) -------------------------------------------------------------


def test_follower_slows_to_zero_as_it_closes_on_its_leader():
    world = disc_world()
    rho = 0.99
    speeds = []
    for gap_angle in (0.5, 0.3, 0.2, 0.15, 0.14):
        follower = [rho, 0.0, math.pi / 2]
        leader = [rho * math.cos(gap_angle), rho * math.sin(gap_angle), math.pi / 2]
        signals = [0, int(Mode.TRACK_PACKING), int(Mode.TRACK_PACKING)]
        obs = observe(world, poses_of(follower, leader), signals=signals)[1]
        ctrl = PlanetController(V_OVER_D, "circle", 1.0, 3)
        ctrl.memory.mode = Mode.TRACK_PACKING
        speeds.append(float(np.hypot(*ctrl.step(obs))))
    # far leader (or out of sight): full cleaning speed; closing in: monotone down to zero
    assert speeds[0] == pytest.approx(PARAMS.v_clean, rel=1e-6)
    assert all(a >= b - 1e-12 for a, b in itertools.pairwise(speeds))
    assert speeds[-1] == pytest.approx(0.0, abs=1e-9)


def test_a_robot_behind_is_not_a_leader():
    world = disc_world()
    follower = [0.99, 0.0, math.pi / 2]
    behind = [0.99 * math.cos(-0.15), 0.99 * math.sin(-0.15), math.pi / 2]
    signals = [0, int(Mode.TRACK_PACKING), int(Mode.TRACK_PACKING)]
    ctrl = PlanetController(V_OVER_D, "circle", 1.0, 3)
    ctrl.memory.mode = Mode.TRACK_PACKING
    u = ctrl.step(observe(world, poses_of(follower, behind), signals=signals)[1])
    assert float(np.hypot(*u)) == pytest.approx(PARAMS.v_clean, rel=1e-6)


@pytest.mark.parametrize("rho", [0.99, 0.6])
def test_capacity_speed_sweeps_v_per_second_on_a_turn(rho):
    """On a full strip circling the pivot at rho, the strip sweeps v d (1 - d / (2 rho)) per
    second: capacity_speed drives at V over that, faster than V/d; without it, V/d."""
    world = disc_world()
    pose = poses_of([rho, 0.0, math.pi / 2])
    obs = observe(world, pose, signals=[0, int(Mode.TRACK_PACKING)])[1]
    ctrl = controller(1)
    ctrl.memory.mode = Mode.TRACK_PACKING
    speed = float(np.hypot(*ctrl.step(obs)))
    expected = PARAMS.v_clean / (1.0 - PARAMS.d / (2.0 * rho))
    assert speed == pytest.approx(expected, rel=0.04)
    plain = PlanetController(V_OVER_D, "circle", 1.0, 1)
    plain.memory.mode = Mode.TRACK_PACKING
    assert float(np.hypot(*plain.step(obs))) == pytest.approx(PARAMS.v_clean, rel=1e-6)


# -- locality ----------------------------------------------------------------------------------


def test_observation_carries_no_global_pose():
    names = {f.name for f in dataclasses.fields(Observation)}
    assert names == {
        "pivot",
        "compass",
        "vision_xy",
        "vision_spill",
        "spill_here",
        "neighbours",
        "neighbour_signals",
        "distances",
        "vision_ok",
        "pivot_fix",
        "pivot_heading",  # relative: the pivot's heading minus the robot's
    }


def test_a_planet_beyond_r_comm_gets_no_pivot_vector():
    world = disc_world()
    poses = poses_of([0.8, 0.0, 0.3], [0.0, -1.2, 1.0], [1.0, 1.0, 0.0])
    builder = ObservationBuilder(PARAMS.r_vision, PARAMS.vision_resolution, r_comm=1.25)
    signals = np.array([0, 1, 1, 1])
    batch = builder.build(poses, 0, 0.0, world.spill, BOUNDS, RES, signals)
    np.testing.assert_array_equal(batch.pivot_fix, [True, True, False])  # 0.8, 1.2, 1.41 m
    assert np.isfinite(batch.pivot[:2]).all() and np.isnan(batch.pivot[2]).all()
    np.testing.assert_allclose(np.hypot(*batch.pivot[1]), 1.2, atol=1e-12)
    assert not batch.row(2).pivot_fix and batch.row(0).pivot_fix
    # unlimited radio range: everyone has a fix
    far = ObservationBuilder(PARAMS.r_vision, PARAMS.vision_resolution)
    assert far.build(poses, 0, 0.0, world.spill, BOUNDS, RES, signals).pivot_fix.all()


def test_a_planet_that_loses_the_fix_heads_back_along_its_last_bearing():
    world = disc_world()
    builder = ObservationBuilder(PARAMS.r_vision, PARAMS.vision_resolution, r_comm=1.25)
    signals = np.array([0, int(Mode.TRACK_PACKING)])
    ctrl = controller(1)
    ctrl.memory.mode = Mode.TRACK_PACKING
    # heard at (1.2, 0) heading north: the pivot lies west, at compass bearing pi
    near = poses_of([1.2, 0.0, math.pi / 2])
    ctrl.step(builder.build(near, 0, 0.0, world.spill, BOUNDS, RES, signals).row(0))
    assert ctrl.memory.pivot_bearing == pytest.approx(math.pi)
    # drifted out to (1.3, 0.05), now heading south-east: no fix
    far = poses_of([1.3, 0.05, -math.pi / 4])
    obs = builder.build(far, 0, 0.0, world.spill, BOUNDS, RES, signals).row(0)
    assert not obs.pivot_fix
    u = ctrl.step(obs)
    assert ctrl.mode == Mode.TO_PIVOT and not ctrl.gathered
    # body frame of a robot heading -pi/4: west is at +3 pi/4 - ... i.e. bearing pi + pi/4
    a = math.pi + math.pi / 4
    np.testing.assert_allclose(u, PARAMS.v_travel * np.array([math.cos(a), math.sin(a)]), atol=1e-9)
    # a planet that never heard the pivot holds still
    fresh = controller(1)
    np.testing.assert_allclose(fresh.step(obs), 0.0, atol=1e-12)
    assert fresh.mode == Mode.TO_PIVOT
    # back within range: Algorithm 1 again, from State 2
    back = builder.build(near, 0, 0.0, world.spill, BOUNDS, RES, signals).row(0)
    ctrl.step(back)
    assert ctrl.mode in (Mode.TO_PIVOT, Mode.TRACK_SPILL, Mode.TRACK_PACKING)


def test_neighbour_noise_and_dropout_are_seeded():
    world = disc_world()
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.3, 0.3, (2, 12))
    poses = np.vstack([xy, rng.uniform(-3, 3, 12)])
    signals = np.zeros(12, np.int64)

    def batch(seed, **kw):
        b = ObservationBuilder(0.4, 0.02, rng=np.random.default_rng(seed), **kw)
        return b.build(poses, 0, 0.0, world.spill, BOUNDS, RES, signals)

    clean = batch(0)
    assert clean.neighbours.shape[0] > 60
    dropped = batch(0, neighbour_dropout=0.5)
    share = dropped.neighbours.shape[0] / clean.neighbours.shape[0]
    assert 0.3 < share < 0.7
    noisy = batch(0, neighbour_range_noise=0.02, neighbour_bearing_noise=0.05)
    err = np.hypot(*(noisy.neighbours - clean.neighbours).T)
    assert 0.005 < err.mean() < 0.06
    np.testing.assert_array_equal(
        noisy.neighbours,
        batch(0, **{"neighbour_range_noise": 0.02, "neighbour_bearing_noise": 0.05}).neighbours,
    )
    with pytest.raises(ValueError, match="neighbour_dropout"):
        ControllerParams(neighbour_dropout=1.0)
    with pytest.raises(ValueError, match="neighbour_range_noise"):
        ControllerParams(neighbour_range_noise=-0.1)


def _commands(world, poses, heading):
    signals = np.array([0, int(Mode.DEPLOY), int(Mode.TRACK_SPILL), int(Mode.TRACK_PACKING)])
    obs = observe(world, poses, signals=signals, heading=heading)
    out = []
    for i, mode in ((1, Mode.DEPLOY), (2, Mode.TRACK_SPILL), (3, Mode.TRACK_PACKING)):
        ctrl = PlanetController(PARAMS, "square", 1.0, 3)
        ctrl.memory.mode = mode
        out.append((ctrl.step(obs[i]), ctrl.mode))
    return out


def test_rotating_and_translating_the_world_gives_the_same_commands():
    """Rotate everything by 90 degrees about a cell corner and shift by whole cells."""
    heading = 0.3
    spill = Point(0.1, -0.05).buffer(0.6, 128).union(box(-0.2, -0.9, 0.3, -0.1))
    packing = Packing("square", 1.0, (0.0, 0.0), heading)
    world = SpillWorld.from_geometry(BOUNDS, spill, packing, resolution=RES)
    poses = poses_of([0.2034, -0.7517, 2.0], [0.5523, 0.3041, 1.9], [0.0538, 0.6813, -2.9])
    base = _commands(world, poses, heading)

    shift = np.array([0.2, -0.1])  # whole cells
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    moved = poses.copy()
    moved[:2] = rot @ poses[:2] + shift[:, None]
    moved[2] = poses[2] + math.pi / 2
    from shapely import affinity

    spill2 = affinity.translate(affinity.rotate(spill, 90, origin=(0, 0)), *shift)
    packing2 = Packing("square", 1.0, tuple(shift), heading + math.pi / 2)
    world2 = SpillWorld.from_geometry(BOUNDS, spill2, packing2, resolution=RES)
    moved_cmds = _commands(world2, moved, heading + math.pi / 2)
    for (u1, m1), (u2, m2) in zip(base, moved_cmds, strict=True):
        assert m1 == m2
        np.testing.assert_allclose(u1, u2, atol=1e-9)


def test_a_robot_that_cleans_nothing_gives_up_until_it_is_back_at_the_pivot():
    from rps_pivot.model.control import step_team

    world = disc_world()  # spill everywhere: it always sees some
    params = dataclasses.replace(PARAMS, give_up_steps=5)
    obs = observe(world, poses_of([0.0, -0.6, 0.0]))[1]
    batch = ObservationBatch.stack([obs])

    def robot():
        ctrl = PlanetController(params, "circle", 1.0, 3)
        ctrl.memory.mode = Mode.TRACK_SPILL
        return ctrl

    idle, busy, failed = robot(), robot(), robot()
    for step in range(1, 8):
        step_team([idle], batch, np.zeros(1))  # its cleaning system took in nothing
        step_team([busy], batch, np.ones(1))  # at capacity
        step_team([failed], batch, np.full(1, np.nan))  # it knows its system has failed
        assert (idle.mode == Mode.TO_PIVOT) == (step >= 5)
        assert busy.mode in (Mode.TRACK_PACKING, Mode.TRACK_SPILL)
        assert failed.mode in (Mode.TRACK_PACKING, Mode.TRACK_SPILL)
    # blind to the spill on its way in (it still tells the pivot it sees it); it searches
    # again only when the pivot releases it, even once gathered at the pivot
    assert idle.memory.search_over and idle.report(1).spill_in_sight
    step_team([idle], ObservationBatch.stack([observe(world, poses_of([0.0, -0.2, 0.0]))[1]]))
    assert idle.gathered and idle.memory.search_over
    assert idle.hear(Command(1, MOP_UP)) and not idle.memory.search_over


def test_a_spill_edge_next_to_the_pivot_is_tracked_at_min_track_radius():
    # only a small disc of spill around the pivot is left: the edge (r = 0.08) is nearer than
    # min_track_radius, so the robot holds 0.2 m instead of steering into the pivot
    world = disc_world(spill=Point(0, 0).buffer(0.08, 64))
    ctrl = controller()
    ctrl.memory.mode = Mode.TRACK_SPILL
    u = ctrl.step(observe(world, poses_of([0.0, -0.2, 0.0]))[1])  # heading +x: tangent CCW
    assert ctrl.mode == Mode.TRACK_SPILL
    assert u[0] > 0 and abs(u[1]) < 0.2 * u[0]  # along the tangent, not turned to the pivot
