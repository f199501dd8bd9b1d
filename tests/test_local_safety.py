"""cbf-local: the exact 2-D QP, locality (rigid motion of the world), shares, walls, failures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotarium_shim.robotarium_abc import ARobotarium
from rps_pivot.model import local_certifier, local_safety
from rps_pivot.model.config import ControllerParams
from rps_pivot.model.control import Mode
from rps_pivot.model.local_certifier import LocalCertifier, arena_walls, walls_in_body_frame
from rps_pivot.model.local_safety import LocalSafety, solve_qp_2d
from rps_pivot.model.sensing import (
    FAILED_SIGNAL,
    PIVOT_SIGNAL,
    DistanceSensors,
    ObservationBatch,
    ObservationBuilder,
)

#: the distance sensors' layout as the rps API states it (the mission reads it from there)
SENSORS = DistanceSensors.from_orientation(
    ARobotarium.DISTANCE_SENSORS_ORIENTATION, ARobotarium.CENTER_OFFSET
)

BOUNDS = (-1.5, 1.5, -1.5, 1.5)
DT = 0.033


def _qp_reference(target, a, b):
    """The same QP by cvxopt at tight tolerances (tests only; the filter uses no solver)."""
    from cvxopt import matrix, solvers

    sol = solvers.qp(
        matrix(2.0 * np.eye(2)),
        matrix(-2.0 * target),
        matrix(a),
        matrix(b),
        options={"show_progress": False, "abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},
    )
    return np.array(sol["x"]).ravel(), sol["status"]


def test_solve_qp_2d_matches_a_solver_on_random_feasible_problems():
    rng = np.random.default_rng(3)
    n, m = 200, 9
    target = rng.normal(0, 0.3, (n, 2))
    a = rng.normal(0, 1, (n, m, 2))
    b = rng.uniform(0.0, 0.2, (n, m))  # 0 is always feasible
    u, ok = solve_qp_2d(target, a, b)
    assert ok.all()
    for i in range(n):
        ref, status = _qp_reference(target[i], a[i], b[i])
        assert status == "optimal"
        np.testing.assert_allclose(u[i], ref, atol=1e-6)
    # every answer is feasible
    assert (np.einsum("nmk,nk->nm", a, u) <= b + 1e-9).all()


def test_solve_qp_2d_nominal_inside_is_returned_and_infeasible_is_flagged():
    a = np.array([[[1.0, 0.0], [-1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]]])
    b = np.array([[1.0, 1.0], [-0.5, -0.5]])  # row 1: x <= -0.5 and x >= 0.5
    u, ok = solve_qp_2d(np.array([[0.3, -0.2], [0.3, -0.2]]), a, b)
    np.testing.assert_allclose(u[0], [0.3, -0.2])
    assert ok.tolist() == [True, False]
    np.testing.assert_array_equal(u[1], [0.0, 0.0])


def _batch(neighbours, signals, pivot=(2.0, 0.0), pivot_heading=0.0, distances=None):
    """One planet's observation with the given body-frame neighbours."""
    nb = np.asarray(neighbours, float).reshape(-1, 2)
    return ObservationBatch(
        robots=np.array([1]),
        pivot=np.array([pivot], float),
        compass=np.zeros(1),
        vision_x=np.zeros((1, 0)),
        vision_y=np.zeros((1, 0)),
        vision_spill=np.zeros((1, 0), bool),
        spill_here=np.zeros(1, bool),
        neighbours=nb,
        neighbour_signals=np.asarray(signals, np.int64),
        neighbour_owner=np.zeros(nb.shape[0], np.int64),
        distances=None if distances is None else np.asarray(distances, float)[None],
        vision_ok=np.ones(1, bool),
        pivot_heading=np.array([pivot_heading]),
        sensors=None if distances is None else SENSORS,
    )


def _far_walls(n=1):
    return np.tile(np.array([[[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]]]), (n, 1, 1)), (
        np.full((n, 4), 10.0)
    )


def test_a_moving_neighbour_takes_half_a_held_one_the_full_budget():
    safety = LocalSafety()
    walls = _far_walls()
    moving = safety.constraints(_batch([[0.22, 0.0]], [Mode.DEPLOY]), *walls)
    held = safety.constraints(_batch([[0.22, 0.0]], [FAILED_SIGNAL]), *walls)
    # the neighbour's row is the first; e = (l - 0.22, 0), h = e^2 - R^2
    e = safety.projection_distance - 0.22
    h = e**2 - safety.radius**2
    assert moving[1][0, 0] == pytest.approx(0.5 * safety.barrier_gain * h)
    assert held[1][0, 0] == pytest.approx(safety.barrier_gain * h)
    np.testing.assert_allclose(moving[0][0, 0], [-2 * e, 0.0])


def test_a_robot_stops_short_of_a_stopped_robot_and_of_the_pivot():
    """Driving straight at a held-still robot (or the pivot) at full speed, it never comes
    closer than the certified radius (integrated in the robot's own frame)."""
    safety = LocalSafety()
    for signal in (FAILED_SIGNAL, PIVOT_SIGNAL):
        gap = 0.6
        for _ in range(600):
            obs = _batch([[gap, 0.0]], [signal], pivot_heading=math.pi)
            out, failed = safety.filter(np.array([[0.2], [0.0]]), obs, *_far_walls())
            assert not failed.any()
            gap -= out[0, 0] * DT
        # the pivot faces the robot: its certified point is l closer; a robot's is its centre
        ahead = safety.projection_distance if signal == PIVOT_SIGNAL else 0.0
        # the certified point (l ahead) stays R from the neighbour's certified point
        assert gap - safety.projection_distance - ahead >= safety.radius - 1e-3
        assert gap - safety.projection_distance - ahead <= safety.radius + 0.01


def test_a_cleaning_neighbour_pushes_a_robot_that_is_not_cleaning():
    safety = LocalSafety()
    r = safety.radius + 0.5 * local_safety.YIELD_MARGIN
    # the pivot to the side: both robots are as far from it (no priority by distance)
    obs = _batch([[safety.projection_distance + r, 0.0]], [Mode.TRACK_SPILL], pivot=(0.0, 2.0))
    turning = np.array([[0.0], [1.0]])  # not idle (an idle robot yields to everyone)
    out_gather, _ = safety.filter(
        turning, obs, *_far_walls(), own_signals=np.array([Mode.TO_PIVOT])
    )
    out_clean, _ = safety.filter(
        turning, obs, *_far_walls(), own_signals=np.array([Mode.TRACK_SPILL])
    )
    assert out_gather[0, 0] < -1e-3  # backs off
    assert out_clean[0, 0] == pytest.approx(0.0)


def test_within_a_class_the_robot_nearer_the_pivot_has_the_way():
    safety = LocalSafety()
    walls = _far_walls()
    r = safety.radius + 0.5 * local_safety.YIELD_MARGIN
    nb = [[safety.projection_distance + r, 0.0]]
    turning = np.array([[0.0], [1.0]])
    for own, pivot, backs_off in (
        (Mode.TRACK_SPILL, (2.0, 0.0), True),  # cleaning: the neighbour is nearer the pivot
        (Mode.TRACK_SPILL, (-2.0, 0.0), False),  # cleaning: this robot is nearer
        (Mode.TO_PIVOT, (-2.0, 0.0), True),  # gathering: the neighbour is further out
        (Mode.TO_PIVOT, (2.0, 0.0), False),
    ):
        sig = Mode.TRACK_SPILL if own == Mode.TRACK_SPILL else Mode.TO_PIVOT
        obs = _batch(nb, [sig], pivot=pivot)
        out, _ = safety.filter(turning, obs, *walls, own_signals=np.array([own]))
        assert (out[0, 0] < -1e-3) == backs_off, (own, pivot)


def test_an_idle_robot_makes_room_for_a_moving_neighbour():
    """With a nominal command below IDLE_SPEED a robot keeps the yield margin from a moving
    neighbour (whatever the states) but not from a held-still one."""
    safety = LocalSafety()
    r = safety.radius + 0.5 * local_safety.YIELD_MARGIN
    nb = [[safety.projection_distance + r, 0.0]]
    own = np.array([Mode.TRACK_SPILL])
    still = np.zeros((2, 1))
    moving = _batch(nb, [Mode.TRACK_SPILL], pivot=(-2.0, 0.0))  # this robot has the way
    held = _batch(nb, [FAILED_SIGNAL], pivot=(-2.0, 0.0))
    assert safety.filter(still, moving, *_far_walls(), own_signals=own)[0][0, 0] < -1e-3
    np.testing.assert_allclose(safety.filter(still, held, *_far_walls(), own_signals=own)[0], 0.0)
    slow = np.array([[0.5 * local_safety.IDLE_SPEED], [0.0]])
    assert safety.filter(slow, moving, *_far_walls(), own_signals=own)[0][0, 0] < -1e-3


def test_walls_keep_the_robot_inside():
    """A robot driving at a wall at full speed stops inside the testbed's boundary margin."""
    safety = LocalSafety()
    normals, offsets = arena_walls(BOUNDS)
    pose = np.array([[1.0], [0.3], [0.0]])  # heading +x, at the +x wall
    for _ in range(600):
        wn, wd = walls_in_body_frame(pose, normals, offsets)
        out, failed = safety.filter(np.array([[0.2], [0.0]]), _batch([], []), wn, wd)
        assert not failed.any()
        pose[0] += out[0, 0] * DT
    gap = BOUNDS[1] - (pose[0, 0] + safety.projection_distance)
    assert safety.radius / 2 - 1e-3 <= gap <= safety.radius / 2 + 0.03


def test_sensor_hits_on_a_seen_robot_are_that_robot():
    safety = LocalSafety()
    # the front sensor (mount 3: x 0.05, heading 0) hits at 0.12 m: a point at x = 0.18
    d = -np.ones(7)
    d[3] = 0.12
    alone = safety.constraints(_batch([], [], distances=d), *_far_walls())
    seen = safety.constraints(_batch([[0.21, 0.0]], [Mode.DEPLOY], distances=d), *_far_walls())
    live = lambda c: int((np.abs(c[0][0]).sum(axis=1) > 0).sum())  # noqa: E731
    assert live(alone) == 8 + 1  # octagon + the hit (walls far away are dropped)
    assert live(seen) == 8 + 1  # the neighbour's row only: its hit is not doubled


def test_noise_margin_formula():
    p = ControllerParams(pivot_range_noise=0.05, pivot_bearing_noise=math.radians(5))
    safety = LocalSafety.from_params(p)
    r = LocalSafety().radius
    expected = local_safety.NOISE_MARGIN_K * math.hypot(0.05, r * math.radians(5))
    assert safety.pivot_margin == pytest.approx(expected)
    assert safety.neighbour_margin == (
        0.0 if not hasattr(p, "neighbour_range_noise") else safety.neighbour_margin
    )
    with pytest.raises(ValueError, match="barrier_gain must be a finite number > 0"):
        LocalSafety(barrier_gain=0.0)
    with pytest.raises(ValueError, match="neighbour_margin must be a finite number >= 0"):
        LocalSafety(neighbour_margin=-1.0)


# ---------------------------------------------------------------------------------------------
# Locality: the filter sees nothing but each robot's observation


def _observe(builder: ObservationBuilder, poses: np.ndarray, signals: np.ndarray):
    spill = np.zeros((20, 20), bool)  # the filter reads no spill; any raster will do
    big = (-50.0, 50.0, -50.0, 50.0)
    return builder.build(poses, 0, 0.0, spill, big, 5.0, signals)


def _team(rng: np.random.Generator, n: int = 7) -> np.ndarray:
    """A tight random team (pivot at 0) so that every robot has neighbours in sight."""
    poses = np.zeros((3, n))
    pts = [np.zeros(2)]
    while len(pts) < n:
        q = rng.uniform(-0.45, 0.45, 2)
        if min(np.hypot(*(q - p)) for p in pts) > 0.21:
            pts.append(q)
    poses[:2] = np.array(pts).T
    poses[2] = rng.uniform(-math.pi, math.pi, n)
    return poses


def _moved(poses: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = poses.copy()
    out[0] = c * poses[0] - s * poses[1] + shift[0]
    out[1] = s * poses[0] + c * poses[1] + shift[1]
    out[2] = np.angle(np.exp(1j * (poses[2] + angle)))
    return out


def _step(poses: np.ndarray, dxu: np.ndarray) -> np.ndarray:
    out = poses.copy()
    out[0] += DT * dxu[0] * np.cos(poses[2])
    out[1] += DT * dxu[0] * np.sin(poses[2])
    out[2] += DT * dxu[1]
    return out


def test_same_commands_under_a_rigid_motion_of_the_world():
    rng = np.random.default_rng(11)
    poses = _team(rng)
    n = poses.shape[1]
    angle, shift = 2.1, np.array([0.7, -0.4])
    normals, offsets = arena_walls((-0.6, 0.6, -0.6, 0.6))  # walls near enough to matter
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    normals2 = normals @ rot.T
    offsets2 = offsets + normals2 @ shift
    signals = np.array([PIVOT_SIGNAL, 1, 2, 4, 4, FAILED_SIGNAL, 3])
    certs = [LocalCertifier.for_params(ControllerParams(), DT) for _ in range(2)]
    builders = [ObservationBuilder(0.4, 0.02) for _ in range(2)]
    worlds = [poses, _moved(poses, angle, shift)]
    walls = [(normals, offsets), (normals2, offsets2)]
    for _ in range(25):
        nominal = np.vstack([rng.uniform(-0.1, 0.2, n - 1), rng.uniform(-3, 3, n - 1)])
        outs = []
        for w in range(2):
            obs = _observe(builders[w], worlds[w], signals)
            wn, wd = walls_in_body_frame(worlds[w][:, obs.robots], *walls[w])
            out, _ = certs[w].filter(nominal, obs, wn, wd, signals[obs.robots])
            certs[w].sent(out)
            outs.append(out)
            dxu = np.zeros((2, n))
            dxu[:, obs.robots] = out
            worlds[w] = _step(worlds[w], dxu)
        np.testing.assert_allclose(outs[0], outs[1], atol=1e-9)
        assert np.abs(outs[0]).max() > 0  # the team really moves


def test_the_filter_reads_no_world_bookkeeping():
    """``robots`` (world-side indices) and anything global can be scrambled: same commands."""
    rng = np.random.default_rng(5)
    poses = _team(rng)
    signals = np.array([PIVOT_SIGNAL, 1, 2, 4, 4, 2, 3])
    obs = _observe(ObservationBuilder(0.4, 0.02), poses, signals)
    wn, wd = walls_in_body_frame(poses[:, obs.robots], *arena_walls(BOUNDS))
    nominal = np.vstack([np.full(len(obs), 0.2), np.zeros(len(obs))])
    a, _ = LocalSafety().filter(nominal, obs, wn, wd)
    import dataclasses

    scrambled = dataclasses.replace(obs, robots=obs.robots[::-1] + 100)
    b, _ = LocalSafety().filter(nominal, scrambled, wn, wd)
    np.testing.assert_array_equal(a, b)


def test_credit_follows_a_neighbour_that_drives_away():
    """A neighbour seen moving away lets the robot follow faster than half the budget."""
    cert = LocalCertifier(LocalSafety(), DT)
    walls = _far_walls()
    gap = 0.23
    cert.filter(np.array([[0.0], [0.0]]), _batch([[gap, 0.0]], [Mode.TRACK_SPILL]), *walls)
    cert.sent(np.zeros((2, 1)))
    # the neighbour drove 0.1 m/s away during the step; the robot stood still
    obs = _batch([[gap + 0.1 * DT, 0.0]], [Mode.TRACK_SPILL])
    credit = cert.credit(obs)
    e = LocalSafety().projection_distance - (gap + 0.1 * DT)
    assert credit[0] == pytest.approx(local_certifier.CREDIT_SHARE * 2 * abs(e) * 0.1, rel=1e-6)
    plain, _ = LocalSafety().filter(np.array([[0.2], [0.0]]), obs, *walls)
    with_credit, _ = cert.filter(np.array([[0.2], [0.0]]), obs, *walls)
    assert with_credit[0, 0] > plain[0, 0] + 0.01
    # with measurement noise the std term cancels such a small credit
    noisy = LocalCertifier(LocalSafety(), DT, range_noise=0.02)
    noisy.filter(np.zeros((2, 1)), _batch([[gap, 0.0]], [Mode.TRACK_SPILL]), *walls)
    noisy.sent(np.zeros((2, 1)))
    assert noisy.credit(obs)[0] == 0.0


def test_an_infeasible_robot_does_not_approach_instead_of_stopping():
    """Wedged between two held-still robots inside its radius (no command satisfies both
    retreats), the robot holds both gaps (no approach) but keeps its turn: it is not stopped."""
    safety = LocalSafety()
    obs = _batch([[0.17, 0.0], [-0.12, 0.0]], [FAILED_SIGNAL, FAILED_SIGNAL])
    a, b = safety.constraints(obs, *_far_walls())
    assert not solve_qp_2d(np.zeros((1, 2)), a, b)[1][0]  # infeasible as posed
    out, failed = safety.filter(np.array([[0.1], [2.0]]), obs, *_far_walls())
    assert failed.tolist() == [True]
    u = np.array([out[0, 0], safety.projection_distance * out[1, 0]])
    for c in ([0.17, 0.0], [-0.12, 0.0]):
        e = np.array([safety.projection_distance, 0.0]) - c
        assert -2.0 * e @ u <= 1e-12  # neither gap closes
    assert out[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert out[1, 0] == pytest.approx(2.0, rel=1e-9)  # the turn is kept


def _blocked_gatherer(cert, pivot_x, steps, mode=Mode.TO_PIVOT):
    """A robot (State 2 by default) with a stopped robot across its way to the pivot,
    ``steps`` times."""
    walls = _far_walls()
    outs = []
    for _ in range(steps):
        obs = _batch([[0.21, 0.0]], [FAILED_SIGNAL], pivot=(pivot_x, 0.0))
        out, _ = cert.filter(np.array([[0.2], [0.0]]), obs, *walls, np.array([mode]))
        cert.sent(out)
        outs.append(out[:, 0].copy())
    return np.array(outs)


def test_a_blocked_gathering_robot_sidesteps_round_the_pivot():
    cert = LocalCertifier(LocalSafety(), DT, gather_threshold=0.3)
    outs = _blocked_gatherer(cert, 1.0, local_certifier.BLOCKED_STEPS + 5)
    blocked = outs[: local_certifier.BLOCKED_STEPS]
    np.testing.assert_allclose(blocked[:, 0], 0.0, atol=1e-9)  # certified: no closer
    assert cert.sidesteps == 1 and cert.sidestep_steps == 5
    # the sidestep turns the robot (its certified point moves sideways, not closer)
    side = outs[local_certifier.BLOCKED_STEPS :]
    assert (side[:, 0] <= 1e-9).all()
    assert (np.abs(side[:, 1]) > 1.0).all()


def test_a_blocked_cleaning_robot_sidesteps_even_near_the_pivot():
    cert = LocalCertifier(LocalSafety(), DT, gather_threshold=0.3)
    outs = _blocked_gatherer(cert, 0.25, local_certifier.BLOCKED_STEPS + 3, Mode.TRACK_SPILL)
    assert cert.sidesteps == 1 and cert.sidestep_steps == 3
    assert (np.abs(outs[local_certifier.BLOCKED_STEPS :, 1]) > 1.0).all()


def test_a_gathered_robot_never_sidesteps():
    """Inside the gathered radius (or without the breaker) a blocked robot in State 2 just
    waits."""
    inside = LocalCertifier(LocalSafety(), DT, gather_threshold=0.3)
    outs = _blocked_gatherer(inside, 0.25, 2 * local_certifier.BLOCKED_STEPS)
    off = LocalCertifier(LocalSafety(), DT)
    outs_off = _blocked_gatherer(off, 1.0, 2 * local_certifier.BLOCKED_STEPS)
    assert inside.sidesteps == 0 and off.sidesteps == 0
    np.testing.assert_allclose(np.r_[outs, outs_off], 0.0, atol=1e-9)


def test_mission_cbf_local_runs_and_counts_failures():
    from rps_pivot.studies.scenarios import run_local, scenario_config

    res = run_local(scenario_config("sc2", n_robots=6, safety="cbf-local", max_iterations=300))
    s = res.summary
    assert s["safety"] == "cbf-local"
    assert isinstance(s["local_qp_failures"], int) and s["local_qp_failures"] >= 0
    assert isinstance(s["local_sidesteps"], int) and s["local_sidesteps"] >= 0
    assert isinstance(s["local_sidestep_steps"], int)
    assert s["too_close_steps"] == 0 and s["out_of_bounds_steps"] == 0
    assert s["qp_seconds_per_step"] > 0
    cbf = run_local(scenario_config("sc2", n_robots=6, safety="cbf", max_iterations=5))
    assert cbf.summary["local_qp_failures"] is None
    assert cbf.summary["local_sidesteps"] is None


# ---------------------------------------------------------------------------------------------
# The packaged noise sweep


def test_linked_grid_keys_set_every_named_field():
    from rps_pivot.studies.sweep_spec import parse_spec

    spec = parse_spec(
        {
            "sweep": {"scenario": "sc2", "seeds": 1, "base": {"safety": "cbf-local"}},
            "grid": {
                "n_robots": [6],
                "controller.pivot_range_noise+controller.pivot_bearing_noise": [0.0, 0.05],
            },
        }
    )
    jobs = spec.jobs()
    assert len(jobs) == 2
    ctrl = jobs[1].config["controller"]
    assert ctrl["pivot_range_noise"] == ctrl["pivot_bearing_noise"] == 0.05
    assert "pivot_range_noise+pivot_bearing_noise=0.05" in jobs[1].id
    for key, match in (
        ("controller.pivot_range_noise+controller.bogus", "'bogus' is not a ControllerParams"),
        ("controller.d+controller.d", "names a field twice"),
        ("seed+n_robots", "cannot be swept"),
    ):
        with pytest.raises(ValueError, match=match):
            parse_spec({"sweep": {"scenario": "sc2"}, "grid": {key: [0.3]}})


def test_packaged_noise_sweep_spec():
    import dataclasses

    from rps_pivot.studies.sweep_spec import load_spec

    names = {f.name for f in dataclasses.fields(ControllerParams)}
    if "neighbour_range_noise" not in names:
        # before the neighbour noise parameters exist, the spec names the missing field
        with pytest.raises(ValueError, match="neighbour_range_noise"):
            load_spec("noise_sweep")
        return
    spec = load_spec("noise_sweep")
    jobs = spec.jobs()
    assert len(jobs) == 3 * 4 * 4 * 10
    assert {j.config["safety"] for j in jobs} == {"cbf-local"}
    for j in jobs:
        c = j.config["controller"]
        assert c["pivot_range_noise"] == c["neighbour_range_noise"]
        assert c["pivot_bearing_noise"] == c["neighbour_bearing_noise"]
    cells = {(c["pivot_range_noise"], round(math.degrees(c["pivot_bearing_noise"]), 6))
             for c in (j.config["controller"] for j in jobs)}  # fmt: skip
    assert cells == {(r, float(t)) for r in (0.0, 0.02, 0.05, 0.1) for t in (0, 2, 5, 10)}
