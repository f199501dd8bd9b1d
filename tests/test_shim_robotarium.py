"""Robotarium simulator: dynamics, thresholds, error counting, call order, settings, debug()."""

from __future__ import annotations

import importlib.util
import warnings

import numpy as np
import pytest

from robotarium_shim._sim.arena import PROFILES, ArenaProfile, get_profile
from robotarium_shim._sim.settings import ShimSettings, current_settings, use_settings
from robotarium_shim.robotarium import (
    ARobotarium,
    CallOrderError,
    DebugReport,
    Robotarium,
    harness,
    last_debug_report,
    record_qp_failure,
)

_HAVE_INIT_DRIVE = all(
    importlib.util.find_spec(f"robotarium_shim.utilities.{m}") is not None
    for m in ("barrier_certificates", "controllers")
)


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    for var in ("RPS_SHIM_ARENA", "RPS_SHIM_FAST", "RPS_SHIM_NO_FIGURE", "RPS_SHIM_SEED"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.delenv("RPS_SHIM_STRICT", raising=False)
    with use_settings(fast=True):
        yield


def make(poses, **kw) -> Robotarium:
    poses = np.asarray(poses, dtype=float)
    kw.setdefault("sim_in_real_time", False)
    return Robotarium(
        number_of_robots=poses.shape[1],
        initial_conditions=poses,
        skip_initialization=True,
        **kw,
    )


def run(r: Robotarium, commands, steps: int) -> np.ndarray:
    n = r.number_of_robots
    for _ in range(steps):
        r.get_poses()
        r.set_velocities(np.arange(n), np.asarray(commands, dtype=float))
        r.step()
    return r.poses.copy()


# ----------------------------------------------------------------- constants


def test_constants_match_api_doc():
    a = ARobotarium
    assert a.TIME_STEP == 0.033
    assert a.MAX_LINEAR_VELOCITY == 0.2
    assert a.ROBOT_DIAMETER == 0.11
    assert a.WHEEL_RADIUS == 0.016
    assert a.BASE_LENGTH == 0.11
    assert a.COLLISION_DIAMETER == 0.135
    assert a.COLLISION_OFFSET == 0.025
    assert a.CENTER_OFFSET == 0.01
    assert list(a.BOUNDARIES) == [-1.6, 1.6, -1.0, 1.0]
    assert a.MAX_WHEEL_VELOCITY == pytest.approx(12.5, abs=1e-12)
    assert a.MAX_ANGULAR_VELOCITY == pytest.approx(2 * 0.2 / 0.11, rel=1e-12)
    assert a.DISTANCE_SENSOR_RANGE == 1.2
    assert a.DISTANCE_SENSOR_DROPOUT == 0.035
    assert a.DISTANCE_SENSOR_OUTLIER == 0.014


# ----------------------------------------------------------------- dynamics


def test_straight_line_closed_form():
    r = make([[0.1], [-0.2], [0.7]])
    p = run(r, [[0.15], [0.0]], 40)
    t = 40 * ARobotarium.TIME_STEP
    assert p[0, 0] == pytest.approx(0.1 + 0.15 * t * np.cos(0.7), abs=1e-12)
    assert p[1, 0] == pytest.approx(-0.2 + 0.15 * t * np.sin(0.7), abs=1e-12)
    assert p[2, 0] == pytest.approx(0.7, abs=1e-12)
    assert r.iterations == 40


def test_turning_in_place_and_theta_wrap():
    r = make([[0.0], [0.0], [3.0]])
    p = run(r, [[0.0], [2.0]], 10)
    expected = 3.0 + 10 * ARobotarium.TIME_STEP * 2.0  # 3.66 > pi, so it wraps
    assert p[2, 0] == pytest.approx(expected - 2 * np.pi, abs=1e-12)
    assert -np.pi < p[2, 0] <= np.pi
    assert p[:2, 0] == pytest.approx([0.0, 0.0], abs=1e-15)


def test_wheel_limit_clips_each_wheel():
    r = make([[0.0, 0.0], [0.0, 0.5], [0.0, 0.0]])
    # Robot 0: 0.3 m/s straight -> both wheels 18.75 rad/s -> clipped to 12.5 -> 0.2 m/s.
    # Robot 1: pure rotation 6 rad/s -> wheels +-20.6 rad/s -> clipped -> MAX_ANGULAR_VELOCITY.
    p = run(r, [[0.3, 0.0], [0.0, 6.0]], 1)
    dt = ARobotarium.TIME_STEP
    assert p[0, 0] == pytest.approx(0.2 * dt, abs=1e-12)
    assert p[2, 1] == pytest.approx(ARobotarium.MAX_ANGULAR_VELOCITY * dt, abs=1e-12)
    assert r.errors.actuator == 1
    assert r.last_step_errors.actuator == 2


def test_command_within_limits_is_not_an_actuator_error():
    r = make([[0.0], [0.0], [0.0]])
    run(r, [[0.2], [0.0]], 3)
    assert r.errors.actuator == 0


# ----------------------------------------------------------------- error counting


@pytest.mark.parametrize(("gap", "counted"), [(0.134, 1), (0.136, 0)])
def test_collision_centres_threshold(gap, counted):
    # Both face +x, so the collision centres are exactly `gap` apart.
    r = make([[0.0, gap], [0.0, 0.0], [0.0, 0.0]])
    run(r, [[0.0, 0.0], [0.0, 0.0]], 3)
    assert r.errors.too_close == 3 * counted
    assert r.errors.too_close_iterations == 3 * counted
    assert r.last_step_errors.too_close == counted


def test_collision_uses_offset_centres():
    # Poses 0.17 m apart facing each other: collision centres 0.17 - 2 * 0.025 = 0.12 apart.
    r = make([[0.0, 0.17], [0.0, 0.0], [0.0, np.pi]])
    run(r, np.zeros((2, 2)), 1)
    assert r.errors.too_close == 1


def test_too_close_counts_each_pair():
    r = make([[0.0, 0.05, 0.1, 1.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    run(r, np.zeros((2, 4)), 2)
    assert r.errors.too_close == 2 * 3  # three close pairs among robots 0..2, two steps
    assert r.errors.too_close_iterations == 2


def test_boundary_counting_once_per_step():
    r = make([[1.7, -1.65, 0.0], [0.0, 0.0, 1.05], [0.0, 0.0, 0.0]])
    run(r, np.zeros((2, 3)), 4)
    assert r.errors.out_of_bounds == 4
    assert r.last_step_errors.out_of_bounds == 3
    inside = make([[1.59], [0.99], [0.0]])
    run(inside, np.zeros((2, 1)), 4)
    assert inside.errors.out_of_bounds == 0


def test_fail_fast_mode_raises_on_boundary_error():
    with use_settings(fail_fast=True):
        r = make([[1.7], [0.0], [0.0]])
    r.get_poses()
    with pytest.raises(RuntimeError, match="outside"):
        r.step()


def test_strict_mode_counts_to_the_end_and_hides_v1_names():
    with use_settings(strict=True):
        r = make([[1.7], [0.0], [0.0]])
        run(r, np.zeros((2, 1)), 5)  # no raise: the testbed counts errors
        assert harness(r).errors.out_of_bounds == 5
        for name in ("figure", "axes", "boundaries", "time_step", "call_at_scripts_end"):
            with pytest.raises(AttributeError, match="API v2"):
                getattr(r, name)
        for name in ("errors", "last_step_errors", "report", "iterations", "rng", "settings"):
            with pytest.raises(AttributeError, match="no attribute"):
                getattr(r, name)
        # Any out-of-bounds count is a hard error (no 100-step threshold).
        assert r.debug().verdict == "will_not_run"
        with pytest.raises(ValueError, match="v1 default"):
            Robotarium(number_of_robots=-1, initial_conditions=np.zeros((3, 1)))
    assert make([[0.0], [0.0], [0.0]]).boundaries == [-1.6, -1.0, 3.2, 2.0]


# ----------------------------------------------------------------- call order and inputs


def test_call_order_assertions():
    r = make([[0.0], [0.0], [0.0]])
    with pytest.raises(AssertionError, match="step"):
        r.step()  # before get_poses
    r.get_poses()
    with pytest.raises(CallOrderError, match="get_poses"):
        r.get_poses()
    r.step()
    with pytest.raises(AssertionError, match="step"):
        r.step()
    r.get_poses()  # alternation restored


@pytest.mark.parametrize("n", [51, -2, 100])
def test_robot_count_out_of_range(n):
    with pytest.raises(ValueError, match=str(n)):
        Robotarium(number_of_robots=n, skip_initialization=True)


def test_robot_count_type_is_asserted():
    with pytest.raises(AssertionError, match=r"2\.5"):
        Robotarium(number_of_robots=2.5, skip_initialization=True)
    with pytest.raises(TypeError, match="show_figure"):
        Robotarium(number_of_robots=1, show_figure="yes", skip_initialization=True)


def test_initial_conditions_shape_named():
    with pytest.raises(ValueError, match=r"\(2, 3\).*\(3, 3\)"):
        Robotarium(
            number_of_robots=3, initial_conditions=np.zeros((2, 3)), skip_initialization=True
        )


def test_obstacles_shape_named():
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        make([[0.0], [0.0], [0.0]], obstacles=np.zeros((2, 2)))


def test_set_velocities_validation():
    r = make([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    r.get_poses()
    with pytest.raises(ValueError, match=r"\(2, 3\).*\(2, 2\)"):
        r.set_velocities(np.arange(2), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"\[5\]"):
        r.set_velocities(np.array([0, 5]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="nan"):
        r.set_velocities(np.arange(2), np.array([[np.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="inf"):
        r.set_velocities(np.arange(2), np.array([[0.0, 0.0], [np.inf, 0.0]]))
    with pytest.raises(ValueError, match="ids"):
        r.set_velocities(np.zeros((2, 2), dtype=int), np.zeros((2, 2)))
    # A partial write touches only the given columns.
    r.set_velocities([1], np.array([[0.1], [0.2]]))
    assert r.velocities.tolist() == [[0.0, 0.1], [0.0, 0.2]]


def test_random_initial_conditions_are_well_spaced_in_box():
    r = Robotarium(number_of_robots=12, skip_initialization=True, sim_in_real_time=False)
    p = r.get_poses()
    assert p.shape == (3, 12)
    assert np.all(np.abs(p[0]) <= 2.75 / 2 + 1e-9)
    assert np.all(np.abs(p[1]) <= 1.75 / 2 + 1e-9)
    d = np.hypot(*(p[:2, :, None] - p[:2, None, :]))
    assert d[np.triu_indices(12, 1)].min() >= 0.5 - 1e-9
    assert np.all((p[2] > -np.pi) & (p[2] <= np.pi))


def test_v1_number_of_robots_minus_one_uses_initial_conditions():
    ic = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]])
    r = Robotarium(number_of_robots=-1, initial_conditions=ic, skip_initialization=True)
    assert r.number_of_robots == 2
    with pytest.raises(ValueError, match="-1"):
        Robotarium(number_of_robots=-1, skip_initialization=True)


# ----------------------------------------------------------------- settings and arenas


def test_settings_defaults_and_env(monkeypatch):
    with use_settings():
        pass
    monkeypatch.setenv("RPS_SHIM_SEED", "7")
    monkeypatch.setenv("RPS_SHIM_NO_FIGURE", "1")
    s = current_settings()
    assert s.seed == 7 and s.show_figure is False and s.fast is True  # fast from the fixture
    assert ShimSettings() == ShimSettings("testbed", False, None, 0, False)


@pytest.mark.parametrize(
    ("var", "value"),
    [("RPS_SHIM_ARENA", "moon"), ("RPS_SHIM_FAST", "maybe"), ("RPS_SHIM_SEED", "x1")],
)
def test_bad_env_values_name_variable_and_value(monkeypatch, var, value):
    monkeypatch.setenv(var, value)
    with pytest.raises(ValueError, match=rf"{var}='{value}'"):
        current_settings()


def test_bad_override_and_profile_names():
    with pytest.raises(ValueError, match="moon"), use_settings(arena="moon"):
        pass
    with pytest.raises(ValueError, match=r"'paper', 'testbed'"):
        get_profile("moon")
    with pytest.raises(TypeError, match="colour"), use_settings(colour=1):
        pass


def test_arena_profile_from_env_changes_boundaries_and_counting(monkeypatch):
    poses = [[1.55], [1.3], [0.0]]  # inside "paper" (|y| <= 1.5), outside the testbed (y > 1)
    r = make(poses)
    run(r, np.zeros((2, 1)), 2)
    assert list(r.BOUNDARIES) == [-1.6, 1.6, -1.0, 1.0]
    assert r.errors.out_of_bounds == 2
    monkeypatch.setenv("RPS_SHIM_ARENA", "paper")
    p = make([[1.45], [1.3], [0.0]])
    run(p, np.zeros((2, 1)), 2)
    assert list(p.BOUNDARIES) == [-1.5, 1.5, -1.5, 1.5]
    assert p.errors.out_of_bounds == 0
    assert p.boundaries == [-1.5, -1.5, 3.0, 3.0]


def test_arena_profile_via_use_settings_overrides_env(monkeypatch):
    monkeypatch.setenv("RPS_SHIM_ARENA", "testbed")
    with use_settings(arena="paper"):
        r = make([[0.0], [1.2], [0.0]])
    assert list(r.BOUNDARIES) == [-1.5, 1.5, -1.5, 1.5]
    run(r, np.zeros((2, 1)), 3)
    assert r.errors.out_of_bounds == 0
    assert list(make([[0.0], [0.0], [0.0]]).BOUNDARIES) == [-1.6, 1.6, -1.0, 1.0]


def test_arena_profiles_geometry():
    t, p = PROFILES["testbed"], PROFILES["paper"]
    assert (t.width, t.height) == pytest.approx((3.2, 2.0))
    assert (p.width, p.height) == pytest.approx((3.0, 3.0))
    slots = t.charger_slots(20)
    assert slots.shape == (3, 22)
    assert sorted(set(np.round(slots[1], 9))) == pytest.approx([-0.945, 0.945])
    assert np.allclose(slots[2][slots[1] > 0], -np.pi / 2)
    assert np.allclose(slots[2][slots[1] < 0], np.pi / 2)
    assert np.unique(np.round(slots[0], 9)).size == 11
    assert slots[0].min() > -1.6 and slots[0].max() < 1.6
    rng = np.random.default_rng(3)
    c = t.charger_poses(50, rng)
    assert c.shape == (3, 50)
    assert np.unique(np.round(c[:2].T, 9), axis=0).shape[0] == 50  # without replacement
    assert np.all(np.abs(c[1]) < 1.0)
    with pytest.raises(ValueError, match="boundaries"):
        ArenaProfile("bad", (1.0, 0.0, 0.0, 1.0))


def test_simulator_accepts_50_robots():
    r = Robotarium(number_of_robots=50, skip_initialization=True, sim_in_real_time=False)
    run(r, np.zeros((2, 50)), 2)
    assert r.get_poses().shape == (3, 50)
    assert r.errors.too_close == 0


# ----------------------------------------------------------------- debug()


def test_debug_ok(capsys):
    r = make([[0.0], [0.0], [0.0]])
    run(r, [[0.1], [0.0]], 5)
    rep = r.debug()
    assert isinstance(rep, DebugReport)
    assert rep.verdict == "ok" and rep.reasons == ()
    assert rep.iterations == 5
    assert rep.estimated_seconds == pytest.approx(5 * 0.033)
    assert "0.17 real seconds" in capsys.readouterr().out
    assert last_debug_report() is rep


def test_debug_actuator_warnings(capsys):
    r = make([[0.0], [0.0], [0.0]])
    run(r, [[0.3], [0.0]], 3)
    run(r, [[0.0], [0.0]], 1)
    rep = r.debug()
    assert rep.verdict == "warnings"
    assert rep.actuator == 3
    out = capsys.readouterr().out
    assert "WARNING: 3 out of 4 (~75%) timesteps" in out and "NOT run" not in out


def test_debug_will_not_run_on_collisions(capsys):
    r = make([[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    run(r, np.zeros((2, 2)), 101)
    rep = r.debug()
    assert rep.too_close == 101 and rep.too_close_iterations == 101
    assert rep.verdict == "will_not_run"
    assert any("too close" in s for s in rep.reasons)
    assert "will NOT run on the Robotarium" in capsys.readouterr().out


def test_debug_one_collision_pair_count_will_not_run():
    # The testbed has no threshold: a single too-close pair-count rejects the script.
    r = make([[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    run(r, np.zeros((2, 2)), 1)
    rep = r.debug()
    assert rep.too_close == 1 and rep.verdict == "will_not_run"


def test_debug_will_not_run_out_of_bounds_and_robot_count():
    r = make([[2.0], [0.0], [0.0]])
    run(r, np.zeros((2, 1)), 101)
    rep = r.debug()
    assert rep.out_of_bounds == 101 and rep.verdict == "will_not_run"
    xs = np.linspace(-1.5, 1.5, 21)
    big = make(np.vstack([xs, np.zeros(21), np.zeros(21)]))
    run(big, np.zeros((2, 21)), 1)
    rep = big.debug()
    assert rep.n_robots == 21 and rep.verdict == "will_not_run"
    assert any("21 robots" in s for s in rep.reasons)


def test_debug_declared_duration():
    r = make([[0.0], [0.0], [0.0]])
    run(r, np.zeros((2, 1)), 100)  # 3.3 s
    assert r.report(declared_duration=3.0).verdict == "ok"
    assert r.report(declared_duration=2.0).verdict == "will_not_run"


def test_qp_failures_are_recorded_on_latest_robotarium():
    old = make([[0.0], [0.0], [0.0]])
    r = make([[0.0], [0.0], [0.0]])
    r.get_poses()
    assert record_qp_failure() is True
    assert record_qp_failure(2) is True
    r.step()
    assert r.errors.qp_failures == 3 and old.errors.qp_failures == 0
    assert r.last_step_errors.qp_failures == 3
    r.get_poses()
    r.step()
    assert r.last_step_errors.qp_failures == 0
    rep = r.debug()
    # QP failures are the shim's count only: noted in the reasons, no verdict change.
    assert rep.qp_failures == 3 and rep.verdict == "ok"
    assert any("QP failure" in s for s in rep.reasons)
    del r, old
    import gc

    gc.collect()
    assert record_qp_failure() is False


def test_call_at_scripts_end_warns_once_and_reports():
    r = make([[0.0], [0.0], [0.0]])
    run(r, np.zeros((2, 1)), 2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rep = r.call_at_scripts_end()
        r.call_at_scripts_end()
    assert rep.iterations == 2
    assert sum(issubclass(w.category, DeprecationWarning) for w in caught) == 1


# ----------------------------------------------------------------- figure


def test_figure_handles_under_agg():
    import matplotlib

    assert matplotlib.get_backend().lower() == "agg"
    obstacles = np.array([[[0.5, -0.5], [0.5, 0.5]]])
    r = make(
        [[0.0, -0.5], [0.0, 0.2], [0.0, 1.0]],
        show_figure=True,
        use_distance_sensors=True,
        obstacles=obstacles,
        show_distance_rays=True,
    )
    assert r._fig is not None and r._axes_handle is not None
    assert r.figure is r._fig and r.axes is r._axes_handle
    run(r, [[0.1, 0.0], [0.0, 0.5]], 3)
    offsets = r._figure.robot_discs.get_offsets()
    assert np.allclose(offsets, r.poses[:2].T)
    r._axes_handle.plot([0, 1], [0, 1])  # user plotting on the handle works
    r._fig.canvas.draw()
    with use_settings(show_figure=False):
        off = make([[0.0], [0.0], [0.0]], show_figure=True)
    assert off._fig is None and off.figure is None


# ----------------------------------------------------------------- start-up drive


@pytest.mark.skipif(not _HAVE_INIT_DRIVE, reason="utilities barrier/controllers not present")
def test_initialization_drive_reaches_initial_conditions():
    ic = np.array([[-0.6, 0.0, 0.6, 0.3], [0.2, -0.2, 0.1, 0.5], [0.0, np.pi / 2, -2.0, 3.0]])
    r = Robotarium(number_of_robots=4, initial_conditions=ic, sim_in_real_time=False)
    p = r.get_poses()
    assert np.all(np.hypot(*(p[:2] - ic[:2])) <= 0.05)
    dth = np.angle(np.exp(1j * (p[2] - ic[2])))
    assert np.all(np.abs(dth) <= 0.2)  # the testbed's done test: create_at_pose(0.05, 0.2)
    assert r.iterations > 0  # the drive counts toward run time
    assert r.errors.too_close == 0 and r.errors.out_of_bounds == 0 and r.errors.actuator == 0
    r.step()
    assert r.iterations > 1


@pytest.mark.skipif(not _HAVE_INIT_DRIVE, reason="utilities barrier/controllers not present")
def test_initialization_drive_breaks_head_on_deadlock():
    # Two robots swapping places head-on along y = 0: a symmetric barrier deadlock that the
    # temporary random waypoints must break.
    goals = np.array([[0.4, -0.4], [0.0, 0.0], [0.0, np.pi]])
    r = Robotarium(
        number_of_robots=2,
        initial_conditions=goals,
        sim_in_real_time=False,
        skip_initialization=True,
    )
    r.poses = np.array([[-0.4, 0.4], [0.0, 0.0], [0.0, np.pi]])
    with use_settings(startup_limit=6000):
        r.initialize(goals)
    p = r.get_poses()
    assert np.all(np.hypot(*(p[:2] - goals[:2])) <= 0.05)
    assert r.iterations < 6000


def test_real_time_sleeps_unless_fast(monkeypatch):
    import robotarium_shim.robotarium as mod

    slept: list[float] = []
    monkeypatch.setattr(mod.time, "sleep", slept.append)
    with use_settings(fast=False):
        r = make([[0.0], [0.0], [0.0]], sim_in_real_time=True)
    run(r, np.zeros((2, 1)), 5)
    assert len(slept) >= 4
    assert all(0 < s <= ARobotarium.TIME_STEP + 1e-9 for s in slept)
    slept.clear()
    fast = make([[0.0], [0.0], [0.0]], sim_in_real_time=True)  # fast=True from the fixture
    run(fast, np.zeros((2, 1)), 5)
    assert slept == []
