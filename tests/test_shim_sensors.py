"""Simulated sensors: ray geometry, noise model, seeding, IMU/encoder shapes."""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_shim._sim.sensor_model import (
    apply_distance_noise,
    ray_disc_distances,
    ray_segment_distances,
    sensor_rays,
    true_distances,
)
from robotarium_shim._sim.settings import use_settings
from robotarium_shim.robotarium import ARobotarium, Robotarium

FRONT = 3  # mount (0.05, 0, 0)
WALL_X = 0.5 + 0.01 + 0.05  # wall 0.5 m in front of the front sensor of a robot at the origin


def wall(x: float) -> np.ndarray:
    return np.array([[[x, -1.5], [x, 1.5]]])


def make(poses, seed=0, **kw) -> Robotarium:
    poses = np.asarray(poses, dtype=float)
    with use_settings(fast=True, seed=seed):
        return Robotarium(
            number_of_robots=poses.shape[1],
            initial_conditions=poses,
            skip_initialization=True,
            sim_in_real_time=False,
            use_distance_sensors=True,
            **kw,
        )


def test_rays_from_mounts_after_center_offset():
    o, d = sensor_rays(np.array([[1.0], [2.0], [np.pi / 2]]), 0.01)
    assert o.shape == (2, 7, 1) and d.shape == (2, 7, 1)
    # Front mount (0.05, 0) + offset 0.01, rotated by 90 degrees: (0, 0.06) from the pose.
    assert o[:, FRONT, 0] == pytest.approx([1.0, 2.06], abs=1e-12)
    assert d[:, FRONT, 0] == pytest.approx([0.0, 1.0], abs=1e-12)
    # Left mount (0, 0.06) heading pi/2 -> world (-0.06, 0.01), pointing -x.
    assert o[:, 1, 0] == pytest.approx([0.94, 2.01], abs=1e-12)
    assert d[:, 1, 0] == pytest.approx([-1.0, 0.0], abs=1e-12)


def test_ray_segment_and_disc_closed_forms():
    o = np.array([[[0.0]], [[0.0]]])
    d = np.array([[[1.0]], [[0.0]]])
    assert ray_segment_distances(o, d, wall(0.7))[0, 0] == pytest.approx(0.7)
    assert ray_segment_distances(o, d, wall(-0.7))[0, 0] == np.inf  # behind
    assert ray_segment_distances(o, d, np.array([[[0.7, 0.1], [0.7, 0.5]]]))[0, 0] == np.inf
    # Two robots' rays vs discs; robot 0's ray along +x hits robot 1's disc (radius 0.1) at 0.9.
    o2 = np.zeros((2, 1, 2))
    d2 = np.zeros((2, 1, 2))
    d2[0] = 1.0
    centres = np.array([[0.0, 1.0], [0.0, 0.0]])
    o2[0, 0, 1] = 1.0
    t = ray_disc_distances(o2, d2, centres, 0.1)
    assert t[0, 0] == pytest.approx(0.9)
    assert t[0, 1] == np.inf  # robot 1 looks away from robot 0, own disc ignored


def test_front_sensor_reads_wall_at_half_metre():
    r = make([[0.0], [0.0], [0.0]], obstacles=wall(WALL_X))
    vals = []
    for _ in range(200):
        vals.append(r.get_distances()[FRONT, 0])
        r.get_poses()
        r.step()
    vals = np.array(vals)
    ok = vals[vals >= 0]
    assert np.median(ok) == pytest.approx(0.5, abs=0.01)
    truth = true_distances(
        r.poses,
        r.obstacles,
        center_offset=0.01,
        robot_diameter=0.11,
        sensor_range=1.2,
    )
    assert truth[FRONT, 0] == pytest.approx(0.5, abs=1e-12)
    assert truth[0, 0] == -1.0  # rear sensor sees nothing


def test_wall_beyond_range_reads_minus_one():
    truth = true_distances(
        np.zeros((3, 1)),
        wall(WALL_X + 0.75),
        center_offset=0.01,
        robot_diameter=0.11,
        sensor_range=1.2,
    )
    assert truth[FRONT, 0] == -1.0
    r = make([[0.0], [0.0], [0.0]], obstacles=wall(WALL_X + 0.75))
    readings = []
    for _ in range(300):
        readings.append(r.get_distances()[FRONT, 0])
        r.get_poses()
        r.step()
    readings = np.array(readings)
    # Only outliers (1.4%) may read a distance; the rest are -1.
    assert np.mean(readings == -1.0) == pytest.approx(1 - 0.014, abs=0.03)


def test_other_robot_is_seen_as_disc():
    # Robot 1 straight ahead: its disc edge is 0.6 + 0.01 - 0.055 from robot 0's pose.
    truth = true_distances(
        np.array([[0.0, 0.6], [0.0, 0.0], [0.0, 0.0]]),
        None,
        center_offset=0.01,
        robot_diameter=0.11,
        sensor_range=1.2,
    )
    assert truth[FRONT, 0] == pytest.approx(0.6 + 0.01 - 0.055 - 0.06, abs=1e-12)


def test_noise_model_rates():
    rng = np.random.default_rng(1)
    d = np.full((7, 4000), 0.8)
    out = apply_distance_noise(
        d, rng, sensor_range=1.2, noise_ratio=0.03, dropout=0.035, outlier=0.014
    )
    n = out.size
    # dropout first; the outlier only among the readings that did not drop out
    p_drop, p_out = 0.035, (1 - 0.035) * 0.014
    assert np.mean(out == -1.0) == pytest.approx(p_drop, abs=4 * np.sqrt(p_drop / n))
    good = out[(out >= 0) & (np.abs(out - 0.8) < 0.2)]
    assert np.std(good) == pytest.approx(0.03 * 0.8, rel=0.05)
    assert np.mean(good) == pytest.approx(0.8, abs=4 * 0.024 / np.sqrt(good.size))
    far = np.mean((out >= 0) & (np.abs(out - 0.8) > 0.15))  # outliers away from the truth
    p_far = p_out * (1 - 0.3 / 1.2)
    assert far == pytest.approx(p_far, abs=4 * np.sqrt(p_far / n))
    assert np.all(out <= 1.2)


def test_noise_never_touches_a_ray_that_hits_nothing():
    rng = np.random.default_rng(2)
    d = np.full((7, 20_000), -1.0)
    out = apply_distance_noise(
        d, rng, sensor_range=1.2, noise_ratio=0.03, dropout=0.035, outlier=0.014
    )
    assert np.all(out == -1.0)  # no phantom outliers, no noise


def test_readings_are_nan_before_the_first_step():
    r = make([[0.0, 0.3], [0.0, 0.0], [0.0, 0.0]], obstacles=wall(WALL_X))
    assert np.all(np.isnan(r.get_distances()))
    assert np.all(np.isnan(r.get_distance_endpoints()))
    r.get_poses()
    r.step()
    d = r.get_distances()
    assert not np.any(np.isnan(d))
    assert np.all((d == -1.0) | ((d >= 0) & (d <= 1.2)))


def test_sensor_statistics_over_many_steps():
    # Ten robots in a column facing a long wall: rays 2, 3, 4 (pi/4, 0, -pi/4) always hit the
    # wall or a neighbour; the rear rays (0 and 6, heading pi) face an empty arena and must
    # read exactly -1 on every step, as on the testbed.
    ys = np.linspace(-0.9, 0.9, 10)
    poses = np.vstack([np.zeros(10), ys, np.zeros(10)])
    r = make(poses, obstacles=wall(WALL_X))
    truth = true_distances(
        poses, wall(WALL_X), center_offset=0.01, robot_diameter=0.11, sensor_range=1.2
    )
    assert np.all(truth[[0, 6]] == -1.0) and np.all(truth[2:5] >= 0)
    front, rear = [], []
    for _ in range(400):
        r.get_poses()
        r.step()
        d = r.get_distances()
        front.append(d[2:5])
        rear.append(d[[0, 6]])
    front, rear = np.array(front), np.array(rear)
    assert np.all(rear == -1.0)
    n = front.size
    p_drop, p_out = 0.035, 0.965 * 0.014
    assert np.mean(front == -1.0) == pytest.approx(p_drop, abs=4 * np.sqrt(p_drop / n))
    err = front - truth[2:5][None]
    valid = front >= 0
    rel = err[valid] / np.broadcast_to(truth[2:5][None], front.shape)[valid]
    core = np.abs(rel) < 0.15  # five sigma of the Gaussian part
    assert np.std(rel[core]) == pytest.approx(0.03, rel=0.05)
    far = np.mean(valid & ~np.isclose(front, truth[2:5][None], rtol=0.15))
    assert 0.3 * p_out < far < 1.1 * p_out  # outliers (some land near the truth)


def test_a_disc_is_seen_as_the_testbed_sees_it():
    # robot 0's ray from the origin along +x against robot 1's disc; robot 1 looks elsewhere
    o = np.array([[[0.0, 5.0]], [[0.0, 3.0]]])
    u = np.array([[[1.0, 1.0]], [[0.0, 0.0]]])

    def seen(x1: float, max_range: float = np.inf) -> float:
        centres = np.array([[-5.0, x1], [0.0, 0.0]])
        return float(ray_disc_distances(o, u, centres, 0.055, max_range)[0, 0])

    assert seen(0.02) == np.inf  # the origin inside the disc: the testbed needs a crossing ahead
    assert seen(1.23, 1.2) == np.inf  # the centre's foot beyond the range, the edge within it
    assert seen(1.0, 1.2) == pytest.approx(1.0 - 0.055, abs=1e-12)


def test_dropout_rate_through_robotarium():
    # Ten robots in a column facing a long wall: rays 2, 3, 4 (pi/4, 0, -pi/4) always hit
    # the wall or a neighbour, so a -1 on them is a dropout.
    ys = np.linspace(-0.9, 0.9, 10)
    r = make(np.vstack([np.zeros(10), ys, np.zeros(10)]), obstacles=wall(WALL_X))
    n_minus = 0
    total = 0
    while total < 10_000:
        d = r.get_distances()[2:5]
        n_minus += int(np.count_nonzero(d == -1.0))
        total += d.size
        r.get_poses()
        r.step()
    assert n_minus / total == pytest.approx(0.035, abs=0.005)


def test_same_seed_same_readings_different_seed_differs():
    obs = wall(WALL_X)
    runs = []
    for seed in (5, 5, 6):
        r = make([[0.0, -0.4], [0.0, 0.3], [0.0, 1.0]], seed=seed, obstacles=obs)
        seq = []
        for _ in range(20):
            r.get_poses()
            r.set_velocities([0, 1], np.array([[0.05, 0.1], [0.3, -0.2]]))
            r.step()
            seq.append(np.concatenate([r.get_distances().ravel(), r.get_gyros().ravel()]))
        runs.append(np.array(seq))
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_endpoints_shape_and_values():
    r = make([[0.0], [0.0], [0.0]], obstacles=wall(WALL_X))
    r.get_poses()
    r.step()
    ep = r.get_distance_endpoints()
    d = r.get_distances()
    assert ep.shape == (2, 7, 1) and d.shape == (7, 1)
    if d[FRONT, 0] >= 0:
        assert ep[0, FRONT, 0] == pytest.approx(0.06 + d[FRONT, 0], abs=1e-12)
    assert np.all(np.isnan(ep[:, d[:, 0] < 0, 0]))


def test_imu_encoder_shapes_and_values():
    r = make([[0.0, 0.5], [0.0, 0.0], [0.0, np.pi / 2]])
    for _ in range(30):
        r.get_poses()
        r.set_velocities([0, 1], np.array([[0.1, 0.0], [0.0, 1.0]]))
        r.step()
    enc = r.get_encoders()
    assert enc.shape == (2, 2) and enc.dtype == np.int64
    # Robot 0: 30 steps at 0.1 m/s -> wheel angle 30 * 0.033 * 0.1 / 0.016 rad on each wheel.
    ang = 30 * 0.033 * 0.1 / ARobotarium.WHEEL_RADIUS
    expected = ang / (2 * np.pi) * 28 * 100.37
    assert enc[:, 0] == pytest.approx([expected, expected], abs=1)
    assert enc[0, 1] == -enc[1, 1]  # turning in place: wheels opposite
    gyro = r.get_gyros()
    assert gyro.shape == (3, 2)
    assert gyro[2] == pytest.approx([0.0, 1.0], abs=0.05)
    acc = r.get_accelerations()
    assert acc.shape == (3, 2) and acc[2] == pytest.approx([9.81, 9.81], abs=0.3)
    mag = r.get_magnetic_fields()
    assert mag.shape == (3, 2)
    heading = np.arctan2(-mag[1], mag[0])
    assert heading == pytest.approx(r.poses[2], abs=0.1)
    ori = r.get_orientations()
    assert ori.shape == (2,)
    assert ori == pytest.approx(r.poses[2], abs=0.05)
    cols = r.robot_colormap()
    rgba = np.array([cols.to_rgba(k) for k in range(2)])
    assert rgba.shape == (2, 4) and np.all((rgba >= 0) & (rgba <= 1))


def test_distance_sensors_off_raises():
    with use_settings(fast=True):
        r = Robotarium(
            number_of_robots=1,
            initial_conditions=np.zeros((3, 1)),
            skip_initialization=True,
        )
    with pytest.raises(RuntimeError, match="use_distance_sensors=True"):
        r.get_distances()


# ------------------------------------------------------------------ goal seeking on the sensors
AVOID = 0.15  # m kept from every confirmed obstacle point
CONFIRM = 5  # readings within AVOID of a candidate point that make it an obstacle


def _seek_goal_with_sensors(seed: int, cap: int) -> int | None:
    """Robot 0 drives from (-1.2, 0) to (1.2, 0) through four parked robots, avoiding only
    what its distance sensors confirm (a candidate point becomes an obstacle after CONFIRM
    readings within AVOID of it); the others hold still. Iterations to the goal, or None.

    The behaviour of the public v2 example ``sensors/distance_sensor_avoidance.py``, written
    here: phantom readings on rays that hit nothing become phantom obstacles and stall it.
    """
    from robotarium_shim.utilities.barrier_certificates import _solve_qp
    from robotarium_shim.utilities.controllers import create_si_position_controller
    from robotarium_shim.utilities.transformations import create_si_to_uni_dynamics

    x0, x1, y0, y1 = -1.6, 1.6, -1.0, 1.0
    walls = np.array(
        [
            [[x0, y0], [x1, y0]],
            [[x0, y1], [x1, y1]],
            [[x0, y0], [x0, y1]],
            [[x1, y0], [x1, y1]],
        ]
    )
    start = np.array([[-1.2, -0.6, 0.0, 0.0, 0.6], [0.0, 0.0, 0.6, -0.6, 0.0], np.zeros(5)])
    goal = np.array([1.2, 0.0])
    r = make(start, seed=seed, obstacles=walls)
    go = create_si_position_controller()
    to_uni = create_si_to_uni_dynamics()
    normals = np.array([[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4])
    candidates = np.zeros((0, 2))
    votes = np.zeros(0, int)
    x = r.get_poses()
    r.step()
    for k in range(cap):
        x = r.get_poses()
        me = x[:2, 0]
        if np.hypot(*(me - goal)) < AVOID:
            return k
        d, ends = r.get_distances()[:, 0], r.get_distance_endpoints()[:, :, 0]
        for p in ends[:, (d > 0) & (d < 1.0)].T:
            near = np.hypot(*(candidates - p).T) <= AVOID if votes.size else np.zeros(0, bool)
            if near.any():
                votes[np.flatnonzero(near)[0]] += 1
            else:
                candidates = np.vstack([candidates, p])
                votes = np.append(votes, 1)
        obstacles = candidates[votes >= CONFIRM]
        targets = x[:2].copy()
        targets[:, 0] = goal
        dxi = go(x[:2], targets)
        dxi[:, 1:] = 0.0
        gap = me - obstacles
        if obstacles.size and np.min(np.hypot(*gap.T)) < 0.25:
            # a small turn to the left breaks the dead lock of a point straight ahead
            u = dxi[:, 0] / max(np.hypot(*dxi[:, 0]), 1e-9)
            dxi[:, 0] += 0.05 * np.array([-u[1], u[0]])
        A = np.vstack([-2 * gap, normals])
        b = np.concatenate([0.1 * (np.sum(gap**2, axis=1) - AVOID**2), np.full(8, 0.14)])
        v = _solve_qp(1, dxi[:, :1], A, b)
        dxi[:, 0] = 0.0 if v is None else v.ravel()
        r.set_velocities(np.arange(5), to_uni(dxi, x))
        r.step()
    return None


@pytest.mark.parametrize("seed", [0, 1])
def test_goal_seeking_on_distance_sensors_reaches_the_goal(seed):
    # On the public v2 simulator its example of this behaviour takes 2,273 iterations.
    k = _seek_goal_with_sensors(seed, cap=3500)
    assert k is not None and 1000 < k < 3500
