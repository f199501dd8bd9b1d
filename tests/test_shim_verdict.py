"""The verdict of ``debug()``: counting rules and message lines, against the recorded runs.

``tests/data/golden/debug.json`` holds scripted runs of the public v2 simulator (see
``tests/data/golden/PROVENANCE.md``): the commands of every step, the simulator's own counts, its
iteration count and everything ``debug()`` printed.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from robotarium_shim._sim.settings import use_settings
from robotarium_shim.robotarium import NEVER_REACHES, Robotarium, harness

GOLDEN = Path(__file__).parent / "data" / "golden" / "debug.json"
RUNS = {run["name"]: run for run in json.loads(GOLDEN.read_text())}
#: The simulator's counter names -> the shim's ErrorCounts fields.
KEYS = {
    "robots_too_close": "too_close",
    "robots_outside_boundaries": "out_of_bounds",
    "exceeded_actuator_limits": "actuator",
}


def _replay(run: dict, capsys) -> tuple[Robotarium, str]:
    n = run["n_robots"]
    with use_settings(fast=True, show_figure=False, startup_limit=20_000):
        r = Robotarium(
            number_of_robots=n,
            initial_conditions=np.array(run["initial_conditions"]),
            skip_initialization=run["skip_initialization"],
            sim_in_real_time=False,
        )
        for command in run["commands"]:
            r.get_poses()
            r.set_velocities(np.arange(n), np.array(command))
            r.step()
        capsys.readouterr()
        r.debug()
    return r, capsys.readouterr().out


def _counts(r: Robotarium) -> dict[str, int]:
    e = harness(r).errors
    return {k: getattr(e, f) for k, f in KEYS.items() if getattr(e, f)}


@pytest.mark.parametrize(
    "name", ["head_on_pair", "out_and_back", "wheel_limit_edge", "wheel_limit_over", "clean_run"]
)
def test_scripted_run_matches_the_simulator(name, capsys):
    run = RUNS[name]
    r, out = _replay(run, capsys)
    assert _counts(r) == run["errors"]
    assert r.iterations == run["iterations"]
    assert out == run["debug_stdout"]
    assert [line for line in out.splitlines() if line] == run["debug_lines"]
    assert list(r.report().lines) == run["debug_lines"]
    np.testing.assert_allclose(r.get_poses(), np.array(run["final_poses"]), atol=1e-9)


def test_start_up_drive_counts_nothing_but_its_iterations(capsys):
    run = RUNS["initialize_then_still"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r, out = _replay(run, capsys)
    assert _counts(r) == run["errors"] == {}
    startup = harness(r).startup_iterations
    assert startup is not None and startup > 1
    assert r.iterations == startup + len(run["commands"])
    lines = [line for line in out.splitlines() if line]
    assert (
        lines[0]
        == f"Your simulation took approximately {r.iterations * 0.033:.2f} real seconds to execute."
    )
    assert lines[1:] == run["debug_lines"][1:]


def _pair_at(distance: float) -> Robotarium:
    # Collision centres sit COLLISION_OFFSET ahead of the poses: face both robots along +y so
    # the centres are exactly `distance` apart in x.
    ic = np.array([[0.0, distance], [0.0, 0.0], [np.pi / 2, np.pi / 2]])
    return Robotarium(
        number_of_robots=2, initial_conditions=ic, skip_initialization=True, sim_in_real_time=False
    )


@pytest.mark.parametrize(("distance", "counted"), [(0.134, 1), (0.135 - 1e-12, 1), (0.136, 0)])
def test_too_close_pair_threshold(distance, counted):
    r = _pair_at(distance)
    r.get_poses()
    r.step()
    assert r.errors.too_close == counted
    assert r.report().verdict == ("will_not_run" if counted else "ok")


def test_too_close_is_one_count_per_pair_and_step():
    xs = np.array([0.0, 0.1, 0.2])
    ic = np.vstack([xs, np.zeros(3), np.zeros(3)])
    r = Robotarium(
        number_of_robots=3, initial_conditions=ic, skip_initialization=True, sim_in_real_time=False
    )
    for _ in range(4):
        r.get_poses()
        r.step()
    # pairs (0,1) and (1,2) are 0.1 m apart, (0,2) 0.2 m: two counts per step.
    assert r.errors.too_close == 8 and r.errors.too_close_iterations == 4
    assert "\t Simulation had 8 time steps where robots were too close" in r.report().stdout


def test_out_of_bounds_is_one_count_per_step():
    ic = np.array([[1.7, -1.7], [0.0, 0.0], [0.0, 0.0]])
    r = Robotarium(
        number_of_robots=2, initial_conditions=ic, skip_initialization=True, sim_in_real_time=False
    )
    for _ in range(3):
        r.get_poses()
        r.step()
    assert r.errors.out_of_bounds == 3
    rep = r.report()
    assert rep.verdict == "will_not_run"
    assert "\t Simulation had 3 time steps where robots were outside boundaries." in rep.lines


def test_wheel_limit_uses_the_testbed_arithmetic():
    r = _pair_at(1.0)
    lim = r.MAX_WHEEL_VELOCITY
    w = 2.0
    # Scaled to the limit by another formula, (v + 0.055 w) / 0.016 = limit: over by rounding.
    v_other = lim * 0.016 - 0.055 * w
    right = (1 / (2 * r.WHEEL_RADIUS)) * (2 * v_other + r.BASE_LENGTH * w)
    r.get_poses()
    r.set_velocities(np.arange(2), np.array([[v_other, 0.0], [w, 0.0]]))
    r.step()
    assert r.errors.actuator == int(abs(right) > lim)
    # Exactly at the limit by the testbed's own arithmetic: not counted.
    r2 = _pair_at(1.0)
    r2.get_poses()
    r2.set_velocities(np.arange(2), np.array([[0.2, 0.0], [0.0, 0.0]]))
    r2.step()
    assert r2.errors.actuator == 0
    # Anything over: counted once per step however many robots exceed it.
    r2.get_poses()
    r2.set_velocities(np.arange(2), np.array([[0.3, 0.3], [0.0, 0.0]]))
    r2.step()
    assert r2.errors.actuator == 1


def test_recorded_edge_command_is_over_the_limit_by_rounding():
    cmd = np.array(RUNS["wheel_limit_edge"]["commands"][0])
    r = _pair_at(1.0)
    left, right = r._uni_to_diff(cmd)
    assert np.max(np.abs(np.concatenate([left, right]))) > r.MAX_WHEEL_VELOCITY
    assert np.max(np.abs(np.concatenate([left, right]))) - r.MAX_WHEEL_VELOCITY < 1e-12


def test_start_up_cap_is_a_hard_error():
    ic = np.array([[-0.11, 0.11], [0.0, 0.0], [0.0, 0.0]])  # points ahead 0.22 m apart
    with use_settings(fast=True, startup_limit=50), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = Robotarium(number_of_robots=2, initial_conditions=ic, sim_in_real_time=False)
    h = harness(r)
    assert h.startup_iterations is None and NEVER_REACHES in h.startup_error
    assert r.iterations == 50
    rep = h.report()
    assert rep.verdict == "will_not_run"
    assert any(NEVER_REACHES in line for line in rep.lines)
