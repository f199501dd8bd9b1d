"""Transformations, controllers, misc, graph and sensors helpers of robotarium_shim.utilities."""

from __future__ import annotations

import functools
import os
import warnings

import matplotlib.pyplot as plt
import numpy as np
import pytest

from robotarium_shim._sim.deprecation import reset_warned
from robotarium_shim.utilities import controllers as ctl
from robotarium_shim.utilities import graph as gr
from robotarium_shim.utilities import misc
from robotarium_shim.utilities import sensors as us
from robotarium_shim.utilities import transformations as tr


def _step(x: np.ndarray, dxu: np.ndarray, dt: float = 0.033) -> np.ndarray:
    th = x[2]
    out = x + dt * np.vstack([dxu[0] * np.cos(th), dxu[0] * np.sin(th), dxu[1]])
    out[2] = misc.wrap_angle(out[2])
    return out


# ---------------------------------------------------------------- transformations


def test_si_uni_mapping_round_trips() -> None:
    gen = np.random.default_rng(0)
    poses = np.vstack([gen.uniform(-1, 1, (2, 7)), gen.uniform(-np.pi, np.pi, 7)])
    dxi = gen.uniform(-0.2, 0.2, (2, 7))
    si_to_uni, uni_to_si_states = tr.create_si_to_uni_mapping(projection_distance=0.05)
    uni_to_si, si_to_uni_states = tr.create_uni_to_si_mapping(projection_distance=0.05)
    np.testing.assert_allclose(uni_to_si(si_to_uni(dxi, poses), poses), dxi, atol=1e-12)
    points = uni_to_si_states(poses)
    np.testing.assert_allclose(np.linalg.norm(points - poses[:2], axis=0), 0.05, atol=1e-12)
    np.testing.assert_allclose(si_to_uni_states(poses, points), poses, atol=1e-12)
    # [v; omega] = diag(1, 1/l) R(-theta) dxi for one robot, written out.
    th = poses[2, 0]
    rot = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    np.testing.assert_allclose(
        si_to_uni(dxi, poses)[:, 0], np.diag([1, 1 / 0.05]) @ rot @ dxi[:, 0], atol=1e-12
    )


def test_si_to_uni_dynamics_formulas() -> None:
    f = tr.create_si_to_uni_dynamics(linear_velocity_gain=2, angular_velocity_limit=np.pi)
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, np.pi / 2, 0.0]])
    dxi = np.array([[0.1, 0.1, -0.1], [0.0, 0.0, 0.0]])
    out = f(dxi, poses)
    np.testing.assert_allclose(out[:, 0], [0.2, 0.0], atol=1e-12)  # aligned
    np.testing.assert_allclose(out[:, 1], [0.0, -np.pi], atol=1e-12)  # 90 deg to the right
    np.testing.assert_allclose(out[0, 2], -0.2, atol=1e-12)  # behind: v = k heading.u
    b = tr.create_si_to_uni_dynamics_with_backwards_motion()(dxi, poses)
    np.testing.assert_allclose(b[:, 2], [-0.1, 0.0], atol=1e-12)  # straight back, no turn
    back_left = tr.create_si_to_uni_dynamics_with_backwards_motion()(
        np.array([[-0.1], [-0.1]]), np.zeros((3, 1))
    )
    # 45 deg left of the reversed heading: reverse while turning the tail toward it.
    np.testing.assert_allclose(back_left[:, 0], [-0.1, np.pi / 2], atol=1e-12)


def test_transformations_reject_bad_input() -> None:
    si_to_uni, _ = tr.create_si_to_uni_mapping()
    with pytest.raises(ValueError, match="dxi"):
        si_to_uni(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="poses must be finite"):
        si_to_uni(np.zeros((2, 1)), np.array([[np.nan], [0.0], [0.0]]))
    with pytest.raises(ValueError, match="projection_distance"):
        tr.create_uni_to_si_mapping(projection_distance=0)


# ---------------------------------------------------------------- controllers


def test_si_position_controller_converges_and_limits_speed() -> None:
    f = ctl.create_si_position_controller()
    x = np.array([[0.0, 1.0], [0.0, -0.5]])
    goal = np.array([[0.5, -1.0], [0.3, 0.5]])
    for _ in range(900):
        dxi = f(x, goal)
        assert np.all(np.linalg.norm(dxi, axis=0) <= 0.15 + 1e-12)
        x = x + 0.033 * dxi
    np.testing.assert_allclose(x, goal, atol=1e-3)


def test_uni_position_controller_converges() -> None:
    f = ctl.create_uni_position_controller()
    x = np.array([[0.0, 0.5], [0.0, 0.5], [0.0, np.pi]])
    goal = np.array([[0.6, -0.4], [-0.3, 0.2]])
    for _ in range(1500):
        x = _step(x, f(x, goal))
    point = x[:2] + 0.03 * np.vstack([np.cos(x[2]), np.sin(x[2])])
    np.testing.assert_allclose(point, goal, atol=5e-3)


@pytest.mark.parametrize(
    "make",
    [
        ctl.create_pose_controller_clf,
        # v2 parking defaults stop within 0.05 m / 0.2 rad: ask for tighter ones.
        functools.partial(
            ctl.create_pose_parking_controller_clf, position_error=0.03, rotation_error=0.05
        ),
    ],
)
def test_clf_pose_controllers_converge_within_wheel_limits(make) -> None:
    f = make()
    x = np.array([[0.0, 0.5], [0.0, -0.2], [0.0, 2.0]])
    goal = np.array([[0.5, -0.3], [0.3, 0.4], [np.pi / 2, -np.pi / 2]])
    for _ in range(3000):
        dxu = f(x, goal)
        wheels = np.abs(np.vstack([dxu[0] + dxu[1] * 0.0525, dxu[0] - dxu[1] * 0.0525])) / 0.016
        assert np.all(wheels <= 10.0 + 1e-9)
        x = _step(x, dxu)
    assert np.all(np.linalg.norm(x[:2] - goal[:2], axis=0) < 0.03)
    assert np.all(np.abs(misc.wrap_angle(x[2] - goal[2])) < 0.1)


@pytest.mark.parametrize(
    "make",
    [
        ctl.create_pose_controller_hybrid,
        # v2 parking defaults stop within 0.05 m / 0.2 rad: ask for the hybrid's tolerances.
        functools.partial(
            ctl.create_pose_parking_controller_hybrid, position_error=0.03, rotation_error=0.05
        ),
    ],
)
def test_hybrid_pose_controllers_approach_then_rotate(make) -> None:
    f = make()
    x = np.array([[0.0, 0.5], [0.0, -0.2], [0.0, 2.0]])
    goal = np.array([[0.5, -0.3], [0.3, 0.4], [np.pi / 2, -np.pi / 2]])
    for _ in range(2000):
        x = _step(x, f(x, goal))
    assert np.all(np.linalg.norm(x[:2] - goal[:2], axis=0) <= 0.03 + 0.01)
    assert np.all(np.abs(misc.wrap_angle(x[2] - goal[2])) <= 0.05 + 0.02)
    # At the pose the command is zero.
    np.testing.assert_allclose(f(goal, goal), 0.0, atol=1e-12)


def test_controllers_reject_bad_input() -> None:
    f = ctl.create_uni_position_controller()
    with pytest.raises(ValueError, match="points"):
        f(np.zeros((3, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="states must be finite"):
        ctl.create_pose_controller_clf()(np.full((3, 1), np.nan), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="velocity_magnitude_limit"):
        ctl.create_si_position_controller(velocity_magnitude_limit=-1)


# ---------------------------------------------------------------- misc


def _min_spacing(p: np.ndarray) -> float:
    i, j = np.triu_indices(p.shape[1], 1)
    return float(np.min(np.linalg.norm(p[:2, i] - p[:2, j], axis=0)))


def test_random_poses_respect_spacing_box_and_seed() -> None:
    a = misc.generate_random_poses(20, spacing=0.5, width=3.0, height=1.8, rng=7)
    b = misc.generate_random_poses(20, spacing=0.5, width=3.0, height=1.8, rng=7)
    c = misc.generate_random_poses(20, spacing=0.5, width=3.0, height=1.8, rng=8)
    assert a.shape == (3, 20)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert _min_spacing(a) >= 0.5 - 1e-9
    assert np.all(np.abs(a[0]) <= 1.5 + 1e-9) and np.all(np.abs(a[1]) <= 0.9 + 1e-9)
    assert np.all(np.abs(a[2]) <= np.pi)
    p = misc.generate_random_positions(10, spacing=0.3, rng=np.random.default_rng(1))
    assert p.shape == (2, 10) and _min_spacing(p) >= 0.3 - 1e-9
    with pytest.raises(ValueError, match="do not fit"):
        misc.generate_random_positions(100, spacing=0.5)


def test_generators_default_to_the_shim_seed() -> None:
    from robotarium_shim._sim.settings import use_settings

    with use_settings(seed=11):
        first = misc.generate_random_poses(8)
        second = misc.generate_random_poses(8)
        charger = misc.generate_initial_poses(8)
    with use_settings(seed=12):
        other = misc.generate_random_poses(8)
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first, other)
    np.testing.assert_array_equal(charger, misc.generate_initial_poses(8, rng=11))


def test_initial_poses_are_distinct_charger_slots() -> None:
    p = misc.generate_initial_poses(22, rng=3)
    slots = {(round(x, 9), round(y, 9)) for x, y in p[:2].T}
    assert len(slots) == 22
    np.testing.assert_allclose(np.sort(np.unique(np.round(p[0], 9))), np.linspace(-1.5, 1.5, 11))
    np.testing.assert_allclose(np.abs(p[1]), 1.0 / 2)  # rows at +-height/2 (v2)
    np.testing.assert_allclose(p[2], -np.sign(p[1]) * np.pi / 2)  # facing into the arena
    with pytest.raises(ValueError, match="at most 22"):
        misc.generate_initial_poses(23)


def test_at_pose_and_at_position() -> None:
    states = np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    goals = np.array([[0.04, 1.0], [0.0, 0.0], [0.1, 0.5]])
    done, mask = misc.create_at_pose()(states, goals)
    assert done is False
    np.testing.assert_array_equal(mask, [True, False])
    done, mask = misc.create_at_position()(states, goals[:2])
    assert done is True
    np.testing.assert_array_equal(mask, [True, True])
    with pytest.raises(ValueError, match="poses"):
        misc.create_at_pose()(states, goals[:2])


def test_rotation_matrix_unique_filename_font_size(tmp_path, monkeypatch) -> None:
    r = misc.rotation_matrix([0.0, np.pi / 2, 1.0])
    assert r.shape == (3, 3, 3)
    np.testing.assert_allclose(r[:, :, 1] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    for k in range(3):
        np.testing.assert_allclose(r[:, :, k] @ r[:, :, k].T, np.eye(3), atol=1e-12)
    monkeypatch.chdir(tmp_path)
    name = misc.unique_filename("run")
    assert name.startswith("run_") and name.endswith(".npy")
    np.save(name, np.zeros(1))
    second = misc.unique_filename("run")
    assert second != name and not os.path.exists(second)
    monkeypatch.setattr(os.path, "exists", lambda p: p == name)  # same timestamp, taken
    assert misc.unique_filename("run") != name

    class _R:
        pass

    robot = _R()
    robot._fig, robot._axes_handle = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    robot._axes_handle.set_ylim(-1.0, 1.0)
    size = misc.determine_font_size(robot, 0.1)
    px = robot._axes_handle.get_window_extent().height
    assert size == pytest.approx(0.1 * px / 2.0 * 72.0 / 100.0)
    with pytest.raises(ValueError, match="figure"):
        misc.determine_font_size(_R(), 0.1)


# ---------------------------------------------------------------- graph


def test_laplacians_have_zero_row_sums_and_right_degrees() -> None:
    for n in (1, 2, 5, 9):
        for lap in (gr.completeGL(n), gr.cycleGL(n), gr.lineGL(n)):
            np.testing.assert_allclose(lap.sum(axis=1), 0.0)
            np.testing.assert_array_equal(lap, lap.T)
    np.testing.assert_array_equal(np.diag(gr.completeGL(6)), 5)
    np.testing.assert_array_equal(np.diag(gr.cycleGL(6)), 2)
    np.testing.assert_array_equal(np.diag(gr.lineGL(6)), [1, 2, 2, 2, 2, 1])
    lap = gr.random_connectedGL(10, 15, rng=4)
    np.testing.assert_allclose(lap.sum(axis=1), 0.0)
    assert np.trace(lap) / 2 == 15
    assert np.sort(np.linalg.eigvalsh(lap))[1] > 1e-9  # connected
    np.testing.assert_array_equal(lap, gr.random_connectedGL(10, 15, rng=4))
    assert np.trace(gr.random_connectedGL(10, 3, rng=4)) / 2 == 9  # at least a spanning tree
    rand = gr.randomGL(8, 12, rng=2)
    assert np.trace(rand) / 2 == 12 and np.allclose(rand.sum(axis=1), 0)
    assert np.trace(gr.randomGL(4, 100, rng=2)) / 2 == 6  # capped at all pairs


def test_neighbours() -> None:
    poses = np.array([[0.0, 0.3, 1.0, 0.0], [0.0, 0.0, 0.0, -0.2], [0.0, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(gr.delta_disk_neighbors(poses, 0, 0.35), [1, 3])
    np.testing.assert_array_equal(gr.topological_neighbors(gr.lineGL(5), 2), [1, 3])
    np.testing.assert_array_equal(gr.topological_neighbors(gr.cycleGL(5), 0), [1, 4])
    with pytest.raises(ValueError, match="agent"):
        gr.delta_disk_neighbors(poses, 9, 0.3)
    with pytest.raises(ValueError, match="L must be a square"):
        gr.topological_neighbors(np.zeros((2, 3)), 0)
    with pytest.raises(ValueError, match="n must be >= 1"):
        gr.cycleGL(0)


# ---------------------------------------------------------------- sensors helpers


def test_distance_endpoints() -> None:
    poses = np.array([[0.0], [0.0], [0.0]])
    d = np.full((7, 1), -1.0)
    d[3, 0] = 0.5  # the forward sensor at (0.05, 0) after the 0.01 m centre offset
    pts = us.distance_endpoints(poses, d)
    assert pts.shape == (2, 7, 1)
    np.testing.assert_allclose(pts[:, 3, 0], [0.56, 0.0], atol=1e-12)
    assert np.all(np.isnan(np.delete(pts, 3, axis=1)))
    np.testing.assert_array_equal(us.valid_distances(d)[:, 0], np.arange(7) == 3)
    with pytest.raises(ValueError, match="distances"):
        us.distance_endpoints(poses, np.zeros((6, 1)))


# ---------------------------------------------------------------- v1 aliases


def test_v1_aliases_warn_once_and_keep_v1_defaults() -> None:
    reset_warned()
    states = np.array([[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    goals = np.array([[0.015, 1.03], [0.0, 0.0], [0.1, 0.3]])
    calls = {
        "at_pose": lambda: misc.at_pose(states, goals),
        "at_position": lambda: misc.at_position(states, goals[:2]),
        "generate_initial_conditions": lambda: misc.generate_initial_conditions(12, rng=1),
        "cycle_GL": lambda: gr.cycle_GL(4),
        "create_clf_unicycle_position_controller": ctl.create_clf_unicycle_position_controller,
        "create_clf_unicycle_pose_controller": ctl.create_clf_unicycle_pose_controller,
        "create_hybrid_unicycle_pose_controller": ctl.create_hybrid_unicycle_pose_controller,
    }
    results = {}
    for name, call in calls.items():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results[name] = call()
            call()
        dep = [w for w in caught if issubclass(w.category, DeprecationWarning)]
        assert len(dep) == 1 and name in str(dep[0].message), name
    np.testing.assert_array_equal(results["at_pose"], [0])  # 0.05 m / 0.2 rad defaults
    np.testing.assert_array_equal(results["at_position"], [0])  # 0.02 m default
    ic = results["generate_initial_conditions"]
    assert ic.shape == (3, 12) and _min_spacing(ic) >= 0.3 - 1e-9
    assert np.all(np.abs(ic[0]) <= 1.5 + 1e-9) and np.all(np.abs(ic[1]) <= 0.9 + 1e-9)
    np.testing.assert_array_equal(results["cycle_GL"], gr.cycleGL(4))
    # v1 CLF position controller (0.8, 3): v = 0.8 d cos(a), omega = 3 d sin(a).
    f = results["create_clf_unicycle_position_controller"]
    out = f(np.zeros((3, 1)), np.array([[0.0], [0.5]]))
    np.testing.assert_allclose(out[:, 0], [0.0, 1.5], atol=1e-12)
