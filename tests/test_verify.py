"""rps-pivot verify: strict testbed mode over several charger draws, and its verdict."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import rps_pivot.testbed.verify as verify
from rps_pivot.cli import main
from rps_pivot.testbed.verify import StartResult, Verification, start_seeds


def _script(tmp_path: Path, body: str, name: str = "crafted.py") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return path


_STEPS = """
import numpy as np
import rps.robotarium as robotarium

N = {n}
x0 = np.vstack([np.linspace(-1.4, 1.4, N), np.zeros(N), np.zeros(N)]) if N <= 20 else None
if x0 is None:
    x0 = np.vstack([np.tile(np.linspace(-1.4, 1.4, 11), 3)[:N],
                    np.repeat([-0.6, 0.0, 0.6], 11)[:N], np.zeros(N)])
r = robotarium.Robotarium(number_of_robots=N, initial_conditions=x0, skip_initialization=True)
for _ in range({steps}):
    r.get_poses()
    r.set_velocities(np.arange(N), np.zeros((2, N)))
    r.step()
r.debug()
"""


def test_verify_rejects_osqp_import(tmp_path, capsys):
    path = _script(tmp_path, "import osqp\n" + _STEPS.format(n=2, steps=5))
    assert main(["verify", str(path)]) == 1
    out = capsys.readouterr().out
    assert "REJECTED" in out and "imports osqp" in out and "the script failed" in out


def test_verify_rejects_more_than_20_robots(tmp_path, capsys):
    path = _script(tmp_path, _STEPS.format(n=22, steps=5))
    assert main(["verify", str(path), "--robots", "22"]) == 1
    out = capsys.readouterr().out
    assert "22 robots (the testbed runs at most 20)" in out


def test_verify_rejects_run_over_declared_duration(tmp_path, capsys):
    path = _script(tmp_path, _STEPS.format(n=2, steps=100))  # 100 x 0.033 = 3.3 s
    assert main(["verify", str(path), "--declared-duration", "2", "--robots", "2"]) == 1
    out = capsys.readouterr().out
    assert "run time 3.3 s exceeds 1.5 x the declared 2 s" in out
    assert main(["verify", str(path), "--declared-duration", "3", "--robots", "2"]) == 0
    assert main(["verify", str(path), "--declared-duration", "3", "--robots", "3"]) == 1
    assert "2 robots used but 3 declared" in capsys.readouterr().out


def test_verify_rejects_v1_names(tmp_path, capsys):
    body = _STEPS.format(n=2, steps=3).replace("r.debug()", "r.call_at_scripts_end()")
    assert main(["verify", str(_script(tmp_path, body))]) == 1
    assert "call_at_scripts_end" in capsys.readouterr().out


_DRIVE = """
import numpy as np
import rps.robotarium as robotarium

x0 = np.array({goals})
r = robotarium.Robotarium(number_of_robots=x0.shape[1], initial_conditions=x0)
for _ in range(3):
    r.get_poses()
    r.set_velocities(np.arange(x0.shape[1]), np.zeros((2, x0.shape[1])))
    r.step()
r.debug()
"""


def test_start_seeds_are_distinct_and_reproducible():
    seeds = start_seeds(7, 10)
    assert seeds == start_seeds(7, 10) and len(set(seeds)) == 10
    assert start_seeds(7, 3) == seeds[:3] and start_seeds(8, 3) != seeds[:3]


def test_starts_use_different_charger_draws_and_run_the_start_up_drive(tmp_path, capsys):
    goals = [[-0.5, 0.5], [0.0, 0.0], [0.0, 0.0]]
    path = _script(tmp_path, _DRIVE.format(goals=goals))
    assert main(["verify", str(path), "--starts", "3", "--seed", "1", "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    rows = [ln.split() for ln in out.splitlines()[3:6]]
    assert [r[0] for r in rows] == ["0", "1", "2"]
    assert [int(r[1]) for r in rows] == start_seeds(1, 3)
    startup = [int(r[2]) for r in rows]
    assert all(s > 10 for s in startup) and len(set(startup)) > 1, out  # different draws
    assert "verdict: accepted (worst over 3 start(s): ok; 0 rejected)" in out


def test_start_up_that_never_ends_is_a_hard_error(tmp_path, capsys, monkeypatch):
    # two goals 2 cm apart: the drive's certificate keeps the points ahead >= 0.25 m apart
    monkeypatch.setattr(verify, "MAX_ITERATIONS", 400)
    path = _script(tmp_path, _DRIVE.format(goals=[[0.0, 0.02], [0.0, 0.0], [0.0, 0.0]]))
    assert main(["verify", str(path)]) == 1
    out = capsys.readouterr().out
    assert "never reaches its initial conditions" in out
    assert out.splitlines()[3].split()[2] == "never"
    assert "worst over 1 start(s): rejected" in out


def test_v1_name_in_an_unreached_function_is_a_hard_error(tmp_path, capsys):
    body = _STEPS.format(n=2, steps=3) + (
        "\ndef unused():\n    from rps.utilities.misc import at_pose\n    return at_pose\n"
    )
    assert main(["verify", str(_script(tmp_path, body))]) == 1
    assert "uses at_pose, an rps API v1 name" in capsys.readouterr().out


def test_worst_verdict_over_starts():
    ok = StartResult(0, 1, report={"actuator": 0})
    warn = StartResult(1, 2, report={"actuator": 3})
    bad = StartResult(2, 3, report={"actuator": 0}, reasons=["x"])
    v = Verification("s.py", "osqp", 0, None, None, starts=[ok, warn])
    assert v.accepted and v.worst == "warnings"
    v.starts.append(bad)
    assert not v.accepted and v.worst == "rejected"
    assert Verification("s.py", "osqp", 0, None, None, starts=[ok], reasons=["y"]).worst == (
        "rejected"
    )


def test_solver_testbed_without_cvxopt_is_one_clear_error(tmp_path, monkeypatch):
    path = _script(tmp_path, _STEPS.format(n=2, steps=3))
    real = verify.importlib.util.find_spec
    monkeypatch.setattr(
        verify.importlib.util, "find_spec", lambda n, *a: None if n == "cvxopt" else real(n, *a)
    )
    with pytest.raises(ValueError, match="--solver testbed needs cvxopt"):
        verify.verify_script(path, solver="testbed")


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--starts", "0"], "--starts must be a positive integer"),
        (["--starts", "x"], "expected an integer"),
        (["--seed", "-1"], "--seed must be a non-negative integer"),
        (["--jobs", "0"], "--jobs must be a positive integer"),
        (["--solver", "gurobi"], "invalid choice"),
        (["--timeout", "0"], "--timeout must be > 0"),
        (["--starts", "100000000"], "--starts 100000000 is more than the limit of 1000"),
        (["--draws", "3"], "--draws 3 needs --hardware gternal"),
        (["--hardware", "gternal", "--draws", "0"], "--draws must be a positive integer"),
        (["--hardware", "gternal", "--draws", "1000"], "--draws 1000 is more than the limit"),
        (["--hardware", "rover"], "invalid choice"),
    ],
)
def test_bad_verify_options_exit_2_with_one_line(tmp_path, extra, match):
    path = _script(tmp_path, "x = 1\n", name="ok.py")
    done = subprocess.run(
        [sys.executable, "-m", "rps_pivot.cli", "verify", str(path), *extra],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and match in done.stderr, done.stderr


@pytest.mark.parametrize("n_planets", [3, 7, 15])
def test_lattice_start_poses_reachable_layout(n_planets):
    from rps_pivot.mission.start import START_COMM_SHARE, START_WALL_MARGIN, lattice_start_poses

    bounds, pivot, r_comm = (-1.6, 1.6, -1.0, 1.0), (0.0, 0.0), 1.0
    poses = lattice_start_poses(n_planets, bounds, pivot, r_comm)
    assert poses.shape == (3, n_planets)
    d = np.hypot(poses[0] - pivot[0], poses[1] - pivot[1])
    assert d.max() <= START_COMM_SHARE * r_comm + 1e-12
    assert d.min() > 0.4  # no planet on or next to the pivot's pose
    assert np.all(np.abs(poses[0]) <= 1.6 - START_WALL_MARGIN + 1e-12)
    assert np.all(np.abs(poses[1]) <= 1.0 - START_WALL_MARGIN + 1e-12)
    gap = np.hypot(*(poses[:2, :, None] - poses[:2, None, :]))
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= 0.42 - 1e-9
    assert np.all(poses[2] == 0.0)
    # outermost first: robot 1 (the first planet) takes a pose nothing lies beyond
    assert np.all(np.diff(np.round(d, 9)) <= 0.0)


def test_a_few_planets_a_short_r_comm_does_not_fit_take_the_ring():
    # Sc. 5's 0.35 m tiles: r_comm 0.4375 m, no lattice of >= 0.42 m fits three planets
    from rps_pivot.mission.start import START_COMM_SLACK, START_RING_BEARING, lattice_start_poses

    pivot, r_comm = (0.2, 0.175), 0.4375
    poses = lattice_start_poses(3, (-1.6, 1.6, -1.0, 1.0), pivot, r_comm)
    d = np.hypot(poses[0] - pivot[0], poses[1] - pivot[1])
    np.testing.assert_allclose(d, r_comm - START_COMM_SLACK, atol=1e-12)
    bearing = np.degrees(np.arctan2(poses[1] - pivot[1], poses[0] - pivot[0]))
    np.testing.assert_allclose(
        bearing, START_RING_BEARING + np.array([0.0, 120.0, -120.0]), atol=1e-9
    )
    # each faces away from the pivot
    np.testing.assert_allclose(poses[2], np.radians(bearing), atol=1e-12)
    gap = np.hypot(*(poses[:2, :, None] - poses[:2, None, :]))
    np.fill_diagonal(gap, np.inf)
    np.testing.assert_allclose(gap.min(), np.sqrt(3.0) * (r_comm - START_COMM_SLACK), rtol=1e-12)


def test_no_ring_when_its_neighbours_would_be_too_close():
    from rps_pivot.mission.start import lattice_start_poses

    # ten planets on a 0.3675 m ring would be 0.23 m apart
    with pytest.raises(ValueError, match=r"cannot lay out 10 planets .* or on a ring"):
        lattice_start_poses(10, (-1.6, 1.6, -1.0, 1.0), (0.0, 0.0), 0.4375)
    # three planets on a ring that crosses the wall margin
    with pytest.raises(ValueError, match="cannot lay out 3 planets"):
        lattice_start_poses(3, (-1.6, 1.6, -1.0, 1.0), (1.5, 0.0), 0.4375)


def test_lattice_start_poses_that_cannot_fit_raise():
    from rps_pivot.mission.start import lattice_start_poses

    with pytest.raises(ValueError, match="cannot lay out 40 planets"):
        lattice_start_poses(40, (-1.6, 1.6, -1.0, 1.0), (0.0, 0.0), 1.0)


def test_an_empty_script_is_bad_input_exit_2(tmp_path):
    for body in ("", "\n  \n"):
        path = _script(tmp_path, body, name="empty.py")
        done = subprocess.run(
            [sys.executable, "-m", "rps_pivot.cli", "verify", str(path)],
            capture_output=True,
            text=True,
        )
        assert done.returncode == 2 and "Traceback" not in done.stderr
        assert done.stderr.count("\n") == 1 and "is empty" in done.stderr, done.stderr


_APPROACH = """
import numpy as np
import rps.robotarium as robotarium

ROBOTS = 2
N = 2
x0 = np.array([[-0.3, 0.3], [0.0, 0.0], [0.0, np.pi]])
r = robotarium.Robotarium(number_of_robots=N, initial_conditions=x0, skip_initialization=True)
k_stop = None
for k in range(60):
    x = r.get_poses()
    gap = x[0, 1] - x[0, 0]
    v = 0.1 if gap > 0.35 else 0.0
    if v == 0.0 and k_stop is None:
        k_stop = k
    r.set_velocities(np.arange(N), np.array([[v, v], [0.0, 0.0]]))
    r.step()
np.save("metrics.npy", {"coverage": 1.0, "k_stop": k_stop, "k_converge": k_stop})
r.debug()
"""


def test_verify_on_the_hardware_model_reports_margins_per_start_and_draw(tmp_path):
    path = _script(tmp_path, _APPROACH)
    result = verify.verify_script(path, starts=2, hardware="gternal", draws=2)
    assert len(result.ideal) == 2 and len(result.starts) == 4
    assert {(s.start, s.draw) for s in result.starts} == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert result.accepted
    for s in result.ideal:
        # exact: the robots stop once their poses are 0.35 m apart, 0.3 m between the centres
        assert s.value("min_pair_distance") == pytest.approx(0.35 - 2 * 0.025, abs=0.0067)
        assert s.value("min_wall_margin") == pytest.approx(1.0, abs=1e-9)
    hw = [s.value("min_pair_distance") for s in result.starts]
    assert len(set(hw)) == 4  # every draw its own errors
    assert all(abs(d - 0.3) < 0.05 for d in hw)
    text = "\n".join(result.lines())
    assert "2 start(s) x 2 draw(s)" in text and "ideal" in text
    assert "smallest collision-centre distance" in text and "margin" in text
    assert all(s.compute_ms("median") is not None for s in result.starts)
    assert all(s.summary.get("k_stop") is not None for s in result.starts)
