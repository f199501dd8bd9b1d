"""The GTernal hardware model of the shim: each effect against its formula, seeding, settings."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from robotarium_shim._sim.hardware import GTernalModel, resolve_hardware
from robotarium_shim._sim.settings import current_settings, use_settings
from robotarium_shim.robotarium import Robotarium, harness

DT = 0.033
#: every effect off: the chain then reproduces the exact simulator's motion
IDEAL = GTernalModel(
    gain_sigma_v=0.0,
    gain_sigma_w=0.0,
    coupling_sigma_wv=0.0,
    coupling_sigma_vw=0.0,
    wheel_time_constant=0.0,
    command_latency=0,
    pose_latency=0,
    pose_noise_xy=0.0,
    pose_noise_theta=0.0,
    compute_time=0.0,
)


def make(model, poses=((0.0,), (0.0,), (0.0,)), seed=0, draw=0, **kw) -> Robotarium:
    poses = np.asarray(poses, dtype=float)
    with use_settings(fast=True, seed=seed, hardware_draw=draw):
        return Robotarium(
            number_of_robots=poses.shape[1],
            initial_conditions=poses,
            skip_initialization=True,
            sim_in_real_time=False,
            hardware=model,
            **kw,
        )


def drive(r: Robotarium, command, steps: int) -> list[np.ndarray]:
    """Step ``r`` with a constant ``command`` (2 x N); the true poses after each step."""
    out = []
    n = r.number_of_robots
    for _ in range(steps):
        r.get_poses()
        r.set_velocities(np.arange(n), np.asarray(command, dtype=float).reshape(2, n))
        r.step()
        out.append(r.poses.copy())
    return out


def test_off_by_default_and_off_is_the_exact_simulator():
    assert current_settings({}).hardware is None
    start = [[0.0, 0.5], [0.0, 0.0], [0.0, 1.0]]
    cmd = [[0.1, 0.15], [0.5, -1.0]]
    with use_settings(fast=True):
        plain = Robotarium(
            number_of_robots=2,
            initial_conditions=np.array(start),
            skip_initialization=True,
            sim_in_real_time=False,
        )
    assert harness(plain).hardware is None
    ref = drive(plain, cmd, 50)
    off = drive(make("off", start), cmd, 50)
    assert all(np.array_equal(a, b) for a, b in zip(ref, off, strict=True))
    # every effect at zero: the same motion to rounding (sub-steps instead of one Euler step
    # differ in the heading's update only: the arc, not the chord, of a turning robot)
    ideal = drive(make(IDEAL, start), [[0.1, 0.15], [0.0, 0.0]], 50)
    straight = drive(make("off", start), [[0.1, 0.15], [0.0, 0.0]], 50)
    assert np.allclose(ideal[-1], straight[-1], atol=1e-12)


def test_constant_command_with_a_gain_mismatch_curves_as_stated():
    model = IDEAL.replace(gain_sigma_v=0.1, gain_sigma_w=0.1, coupling_sigma_wv=0.2)
    r = make(model)
    hw = harness(r).hardware
    v = 0.15
    steps = 150
    poses = drive(r, [[v], [0.0]], steps)
    # v' = (1 + e_v) v, w' = c_wv v: an arc of radius v' / w'
    vp, wp = hw.gain_v[0] * v, hw.coupling_wv[0] * v
    t = steps * DT
    expected = np.array([vp / wp * math.sin(wp * t), vp / wp * (1 - math.cos(wp * t)), wp * t])
    assert abs(wp) > 1e-3  # the draw curves
    assert np.allclose(poses[-1][:, 0], expected, atol=2e-4)
    # a pure turn picks up the other coupling and gain: v' = c_vw w, w' = (1 + e_w) w
    model = IDEAL.replace(gain_sigma_w=0.1, coupling_sigma_vw=0.01)
    r = make(model, seed=1)
    hw = harness(r).hardware
    poses = drive(r, [[0.0], [1.0]], 30)
    assert poses[-1][2, 0] == pytest.approx(hw.gain_w[0] * 1.0 * 30 * DT, abs=1e-12)


def test_a_step_command_follows_the_first_order_wheel_lag():
    tau = 0.05
    r = make(IDEAL.replace(wheel_time_constant=tau))
    hw = harness(r).hardware
    v = 0.1
    for k in range(1, 11):
        drive(r, [[v], [0.0]], 1)
        t = k * DT
        assert np.allclose(hw.wheels[:, 0], v / 0.016 * (1 - math.exp(-t / tau)), atol=1e-9)
        # travelled: the integral of v (1 - exp(-t / tau))
        assert r.poses[0, 0] == pytest.approx(v * (t - tau * (1 - math.exp(-t / tau))), abs=1e-12)


def test_command_latency_delays_by_exactly_k_iterations():
    for k in (0, 1, 3):
        r = make(IDEAL.replace(command_latency=k))
        xs = []
        for i in range(8):
            r.get_poses()
            r.set_velocities([0], np.array([[0.02 * (i + 1)], [0.0]]))  # new each step
            r.step()
            xs.append(r.poses[0, 0])
        moved = np.diff(np.concatenate([[0.0], xs])) / DT
        expected = [0.0] * k + [0.02 * (i + 1) for i in range(8 - k)]
        assert np.allclose(moved, expected, atol=1e-12), k


def test_pose_latency_and_noise_as_stated():
    r = make(IDEAL.replace(pose_latency=2))
    truth = [r.poses.copy()]
    seen = []
    for _ in range(6):
        seen.append(r.get_poses())
        r.set_velocities([0], np.array([[0.1], [0.3]]))
        r.step()
        truth.append(r.poses.copy())
    for i in range(2, 6):
        assert np.allclose(seen[i], truth[i - 2], atol=1e-15)
    r = make(IDEAL.replace(pose_noise_xy=0.002, pose_noise_theta=0.01))
    err = []
    for _ in range(3000):
        err.append(r.get_poses()[:, 0] - r.poses[:, 0])
        r.step()
    err = np.array(err)
    assert np.std(err[:, :2]) == pytest.approx(0.002, rel=0.05)
    assert np.std(err[:, 2]) == pytest.approx(0.01, rel=0.05)
    assert np.abs(err[:, :2].mean(axis=0)).max() < 4 * 0.002 / np.sqrt(3000)


def test_a_slow_script_s_command_is_held_and_the_timeout_brakes():
    v = 0.1
    # a stated 0.1 s of computation: each iteration lasts 0.1 s on the last command
    r = make(IDEAL.replace(compute_time=0.1))
    drive(r, [[v], [0.0]], 3)
    assert r.poses[0, 0] == pytest.approx(3 * v * 0.1, abs=1e-12)
    assert harness(r).hardware.elapsed == pytest.approx(0.3, abs=1e-12)
    # 0.8 s without a command: the robot drives 0.5 s, then brakes
    r = make(IDEAL.replace(compute_time=0.8))
    drive(r, [[v], [0.0]], 1)
    assert r.poses[0, 0] == pytest.approx(v * 0.5, abs=1e-12)
    # with the wheel lag the brake decays the wheels after 0.5 s
    tau = 0.05
    r = make(IDEAL.replace(compute_time=0.8, wheel_time_constant=tau))
    drive(r, [[v], [0.0]], 1)
    peak = v / 0.016 * (1 - math.exp(-0.5 / tau))
    assert harness(r).hardware.wheels[0, 0] == pytest.approx(peak * math.exp(-0.3 / tau), rel=1e-9)


def test_measured_computation_stretches_the_iteration():
    r = make(IDEAL.replace(compute_time=None))
    r.get_poses()
    r.set_velocities([0], np.array([[0.1], [0.0]]))
    r.step()  # the first iteration carries the set-up time: measure from the second
    x0 = r.poses[0, 0]
    r.get_poses()
    time.sleep(0.08)
    r.step()
    took = harness(r).compute_times[-1]
    assert took >= 0.08
    assert r.poses[0, 0] - x0 == pytest.approx(0.1 * min(took, 0.5), abs=1e-9)


def test_the_firmware_axle_and_wheel_limit():
    r = make(IDEAL)
    hw = harness(r).hardware
    targets = hw.wheel_targets(np.array([[0.1], [1.0]]))
    assert np.allclose(targets[:, 0], [(0.1 - 0.0525) / 0.016, (0.1 + 0.0525) / 0.016])
    # 0.2 m/s and 3 rad/s: the right wheel (0.3575 / 0.016 = 22 rad/s) is clipped to 12.5
    clipped = hw.wheel_targets(np.array([[0.2], [3.0]]))
    assert clipped[1, 0] == 12.5 and clipped[0, 0] == pytest.approx((0.2 - 0.1575) / 0.016)
    drive(r, [[0.1], [1.0]], 10)
    assert r.poses[2, 0] == pytest.approx(10 * DT * 1.0, abs=1e-12)  # 0.105 both ways


def test_same_seed_same_run_and_draws_keep_the_start():
    model = GTernalModel(compute_time=0.0)  # measured computation would make runs differ

    def run(seed, draw):
        with use_settings(fast=True, seed=seed, hardware_draw=draw, startup_limit=50):
            r = Robotarium(number_of_robots=3, sim_in_real_time=False, hardware=model)
        start = harness(r).hardware.history[0].copy()  # where the (exact) start-up drive ended
        out = drive(r, [[0.1, 0.1, 0.1], [0.2, 0.0, -0.2]], 30)
        return start, np.array(out), r.get_poses()

    a, b, c = run(5, 0), run(5, 0), run(5, 1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert np.array_equal(a[0], c[0])  # another hardware draw: the same charger draw and drive
    assert not np.array_equal(a[1], c[1])
    assert not np.array_equal(run(6, 0)[0], a[0])


def test_errors_are_counted_on_the_true_poses():
    # two robots 0.2 m apart driving at each other; the tracker lags by 4 iterations
    r = make(IDEAL.replace(pose_latency=4), poses=[[-0.1, 0.1], [0.0, 0.0], [0.0, math.pi]])
    for _ in range(20):
        r.get_poses()
        r.set_velocities([0, 1], np.array([[0.1, 0.1], [0.0, 0.0]]))
        r.step()
    gap = r.poses[0, 1] - r.poses[0, 0] - 2 * 0.025
    assert harness(r).min_pair_distance == pytest.approx(gap + 0.1 * DT * 2, abs=1e-9)
    assert r.errors.too_close > 0


def test_model_validation_and_settings():
    with pytest.raises(ValueError, match="command_latency=-1"):
        GTernalModel(command_latency=-1)
    with pytest.raises(ValueError, match=r"pose_latency=1\.5"):
        GTernalModel(pose_latency=1.5)
    with pytest.raises(ValueError, match="wheel_time_constant=nan"):
        GTernalModel(wheel_time_constant=float("nan"))
    with pytest.raises(TypeError, match="gain_sigma_v='big'"):
        GTernalModel(gain_sigma_v="big")
    with pytest.raises(ValueError, match="axle_length=0"):
        GTernalModel(axle_length=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        GTernalModel().timeout = 1.0
    assert resolve_hardware("GTernal") == GTernalModel()
    assert resolve_hardware("off") is None
    with pytest.raises(ValueError, match="'rover'"):
        resolve_hardware("rover")
    assert current_settings({"RPS_SHIM_HARDWARE": "gternal"}).hardware == GTernalModel()
    assert current_settings({"RPS_SHIM_HARDWARE_DRAW": "7"}).hardware_draw == 7
    with pytest.raises(ValueError, match="RPS_SHIM_HARDWARE='x'"):
        current_settings({"RPS_SHIM_HARDWARE": "x"})
    with pytest.raises(ValueError, match="RPS_SHIM_HARDWARE_DRAW='-2'"):
        current_settings({"RPS_SHIM_HARDWARE_DRAW": "-2"})
    with use_settings(hardware=GTernalModel(command_latency=2)) as s:
        assert s.hardware.command_latency == 2
    with use_settings(fast=True, strict=True):
        with pytest.raises(TypeError, match="hardware"):
            Robotarium(number_of_robots=1, hardware="gternal")
