"""`python -m robotarium_shim SCRIPT.py` runs unmodified testbed scripts; the rps alias."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from robotarium_shim._sim import alias

ROOT = Path(__file__).resolve().parents[1]
HAVE_CONTROLLERS = importlib.util.find_spec("robotarium_shim.utilities.controllers") is not None
# Until utilities/controllers.py exists the start-up drive cannot run, so the scripts below
# skip it; with it they are the unmodified testbed/v1 scripts.
SKIP_INIT = "" if HAVE_CONTROLLERS else ", skip_initialization=True"


def run_shim(tmp_path: Path, script: str, *args: str, env: dict | None = None):
    path = tmp_path / "script.py"
    path.write_text(textwrap.dedent(script))
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
    full_env["PYTHONPATH"] = str(ROOT) + os.pathsep + full_env.get("PYTHONPATH", "")
    full_env["MPLBACKEND"] = "Agg"
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "robotarium_shim", str(path), *args],
        cwd=tmp_path,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=120,
    )


V2_SCRIPT = f"""
import sys
import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import *
from rps.utilities.misc import *

N = 5
initial_conditions = np.array(
    [[-0.8, -0.4, 0.0, 0.4, 0.8], [0.0, 0.3, 0.0, -0.3, 0.0], [0.0, 1.0, 2.0, -1.0, 3.0]]
)
r = robotarium.Robotarium(number_of_robots=N, show_figure=True,
                          initial_conditions=initial_conditions, sim_in_real_time=True{SKIP_INIT})
uni_barrier_cert = create_uni_barrier_certificate_with_boundary()
for t in range(int(sys.argv[1])):
    x = r.get_poses()
    dxu = np.vstack([0.15 * np.ones(N), 0.8 * np.ones(N)])
    dxu = uni_barrier_cert(dxu, x)
    r.set_velocities(np.arange(N), dxu)
    r.step()
np.save("poses.npy", r.get_poses())
print("FIG", r._fig is None, list(map(float, r.BOUNDARIES)))
r.debug()
"""


def test_v2_script_runs_unchanged(tmp_path):
    res = run_shim(tmp_path, V2_SCRIPT, "--fast", "--no-figure", "80")
    assert res.returncode == 0, res.stderr
    assert "Your simulation took approximately" in res.stdout
    assert "FIG True [-1.6, 1.6, -1.0, 1.0]" in res.stdout
    poses = np.load(tmp_path / "poses.npy")
    assert poses.shape == (3, 5)
    assert np.all(np.abs(poses[0]) < 1.6) and np.all(np.abs(poses[1]) < 1.0)
    assert "will NOT run" not in res.stdout


def test_runner_settings_arena_and_seed(tmp_path):
    res = run_shim(
        tmp_path, V2_SCRIPT, "--arena", "paper", "--fast", "--no-figure", "--seed", "3", "5"
    )
    assert res.returncode == 0, res.stderr
    assert "FIG True [-1.5, 1.5, -1.5, 1.5]" in res.stdout


def test_runner_exit_code_1_when_will_not_run(tmp_path):
    script = """
    import numpy as np
    import rps.robotarium as robotarium
    ic = np.array([[1.55], [0.0], [0.0]])
    r = robotarium.Robotarium(number_of_robots=1, initial_conditions=ic,
                              sim_in_real_time=True, skip_initialization=True)
    for _ in range(150):
        r.get_poses()
        r.set_velocities(np.arange(1), np.array([[0.2], [0.0]]))
        r.step()
    r.debug()
    """
    res = run_shim(tmp_path, script, "--fast", "--no-figure")
    assert res.returncode == 1, res.stderr
    assert "will NOT run on the Robotarium" in res.stdout


V1_SCRIPT = f"""
import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import *

N = 3
initial_conditions = np.array([[-0.5, 0.0, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
r = robotarium.Robotarium(number_of_robots=N, show_figure=False, sim_in_real_time=True,
                          initial_conditions=initial_conditions{SKIP_INIT})
unicycle_barrier_certificate = create_unicycle_barrier_certificate()
print("BOUNDS", r.boundaries, r.figure, r.axes)
for _ in range(30):
    x = r.get_poses()
    dxu = np.array([[0.1, -0.1, 0.1], [0.0, 0.0, 0.0]])
    dxu = unicycle_barrier_certificate(dxu, x)
    r.set_velocities(np.arange(N), dxu)
    r.step()
r.call_at_scripts_end()
"""


def test_v1_script_runs_unchanged(tmp_path):
    res = run_shim(tmp_path, V1_SCRIPT, "--fast", "--no-figure")
    assert res.returncode == 0, res.stderr
    assert "BOUNDS [-1.6, -1.0, 3.2, 2.0] None None" in res.stdout
    assert "Your simulation took approximately" in res.stdout
    seconds = float(re.search(r"approximately ([0-9.]+) real seconds", res.stdout).group(1))
    # 30 loop steps of 0.033 s, plus the start-up drive's iterations when it runs.
    if HAVE_CONTROLLERS:
        assert seconds > 0.99 + 1.0
    else:
        assert seconds == pytest.approx(0.99, abs=0.006)


def test_env_var_bad_value_is_one_line_exit_2(tmp_path):
    res = run_shim(tmp_path, "print('hi')\n", env={"RPS_SHIM_SEED": "abc"})
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "RPS_SHIM_SEED='abc'" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--arena", "moon"], "moon"),
        (["--seed", "x"], "'x'"),
        (["--seed"], "--seed needs a value"),
    ],
)
def test_bad_runner_arguments(tmp_path, args, needle):
    (tmp_path / "s.py").write_text("print('ran')\n")
    res = run_shim(tmp_path, "print('ran')\n", *args)
    assert res.returncode == 2
    assert needle in res.stderr
    assert res.stderr.strip().count("\n") == 0 and "Traceback" not in res.stderr
    assert "ran" not in res.stdout


def test_missing_script_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
    env["PYTHONPATH"] = str(ROOT)
    res = subprocess.run(
        [sys.executable, "-m", "robotarium_shim", str(tmp_path / "nope.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert res.returncode == 2 and "nope.py" in res.stderr and "Traceback" not in res.stderr


def test_parse_args_split():
    from robotarium_shim._sim.runner import parse_args

    p = parse_args(["--fast", __file__, "--arena=paper", "--no-figure", "--n", "3", "--seed", "1"])
    assert p.script == __file__
    assert p.overrides == {"fast": True, "arena": "paper", "show_figure": False}
    assert p.script_args == ["--n", "3", "--seed", "1"]
    p = parse_args([__file__, "--", "--fast"])
    assert p.overrides == {} and p.script_args == ["--fast"]


def test_alias_same_module_objects_and_idempotent():
    alias.uninstall()
    try:
        alias.install()
        alias.install()
        assert sum(type(f).__name__ == "_AliasFinder" for f in sys.meta_path) == 1
        import rps
        import rps.robotarium

        import robotarium_shim
        import robotarium_shim.robotarium as real

        assert rps is robotarium_shim
        assert rps.robotarium is real
        assert real.__spec__.name == "robotarium_shim.robotarium"
        if importlib.util.find_spec("robotarium_shim.utilities.barrier_certificates"):
            from rps.utilities import barrier_certificates as bc

            import robotarium_shim.utilities.barrier_certificates as real_bc

            assert bc is real_bc
        with pytest.raises(ModuleNotFoundError):
            import rps.does_not_exist
    finally:
        alias.uninstall()
    assert not alias.installed()
    assert "rps" not in sys.modules
    with pytest.raises(ModuleNotFoundError):
        import rps


def test_script_figure_kept_without_no_figure(tmp_path):
    res = run_shim(tmp_path, V2_SCRIPT, "--fast", "3")
    assert res.returncode == 0, res.stderr
    assert "FIG False" in res.stdout  # the script's show_figure=True is honoured (Agg)


@pytest.mark.parametrize(
    ("content", "args", "needle"),
    [
        (b"", [], "is empty"),
        (b"\n   \n", [], "is empty"),
        (b"hello world, not python\n", [], "is not Python source (line 1)"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", [], "is not Python source"),
        (b"open('ran', 'w')\n", ["--report", "/proc/r.json"], "cannot create files in '/proc'"),
        (b"open('ran', 'w')\n", ["--report", "nope/r.json"], "does not exist"),
        (b"open('ran', 'w')\n", ["--report", "."], "is a folder"),
    ],
)
def test_bad_scripts_and_reports_are_one_line_before_running(tmp_path, content, args, needle):
    script = tmp_path / "s.py"
    script.write_bytes(content)
    env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
    env["PYTHONPATH"] = str(ROOT)
    res = subprocess.run(
        [sys.executable, "-m", "robotarium_shim", str(script), *args],
        cwd=tmp_path, capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert res.stderr.startswith("robotarium_shim: error: ") and needle in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.py"]  # the script never ran


def test_folder_is_not_a_script(tmp_path):
    from robotarium_shim._sim.runner import UsageError, parse_args

    with pytest.raises(UsageError, match="is not a file"):
        parse_args([str(tmp_path)])


def test_help_explains_every_flag():
    from robotarium_shim._sim.runner import HELP, USAGE, main

    flags = set(re.findall(r"--[a-z-]+", USAGE))
    assert flags == {
        "--arena",
        "--fast",
        "--no-figure",
        "--seed",
        "--strict",
        "--report",
        "--hardware",
        "--hardware-draw",
    }
    for flag in flags:
        (line,) = [ln for ln in HELP.splitlines() if ln.strip().split()[:1] == [flag]]
        assert len(line.split(maxsplit=2)) == 3  # the flag, its argument or text, an explanation
    assert main(["--help"]) == 0


SLOW_SCRIPT = """
import time
import numpy as np
import rps.robotarium as robotarium
DECLARED_DURATION_S = 70
r = robotarium.Robotarium(number_of_robots=1, show_figure=False, sim_in_real_time=True,
                          initial_conditions=np.zeros((3, 1)), skip_initialization=True)
t0 = time.perf_counter()
for _ in range(6):
    r.get_poses()
    r.set_velocities(np.arange(1), np.zeros((2, 1)))
    r.step()
print("LOOP", time.perf_counter() - t0)
"""


def test_real_time_is_announced_and_fast_skips_the_wait(tmp_path):
    res = run_shim(tmp_path, SLOW_SCRIPT)
    assert res.returncode == 0, res.stderr
    (line,) = res.stderr.splitlines()  # not a TTY: the notice, no progress line
    assert "running in real time" in line and "about 70 s" in line and "--fast" in line
    assert float(res.stdout.split()[-1]) >= 6 * 0.033 * 0.95  # each step waited for
    res = run_shim(tmp_path, SLOW_SCRIPT, "--fast")
    assert res.returncode == 0 and res.stderr == ""
    assert float(res.stdout.split()[-1]) < 6 * 0.033 * 0.95


def test_progress_line_on_a_terminal(tmp_path, monkeypatch, capsys):
    import io

    from robotarium_shim import robotarium as shim
    from robotarium_shim._sim.runner import step_progress

    stream = io.StringIO()
    with step_progress(stream, 70.0, every=0.0):
        r = shim.Robotarium(
            number_of_robots=1, show_figure=False, sim_in_real_time=False,
            initial_conditions=np.zeros((3, 1)), skip_initialization=True,
        )  # fmt: skip
        for _ in range(3):
            r.get_poses()
            r.step()
        assert stream.getvalue().count("\r") == 3
        r.debug()
    text = stream.getvalue()
    assert "step 3, 0 s of ~70 s" in text and text.endswith("\n")
    assert shim.Robotarium.step.__name__ == "step"  # restored


def test_a_script_that_raises_shows_its_own_traceback_and_exits_3(tmp_path):
    res = run_shim(
        tmp_path,
        """
        def inner():
            raise ValueError("bad thing 42")

        inner()
        """,
        "--fast",
    )
    assert res.returncode == 3  # distinct from 1 ("will NOT run") and 2 (bad arguments)
    lines = res.stderr.strip().splitlines()
    assert lines[0] == "Traceback (most recent call last):"
    assert lines[-1] == "ValueError: bad thing 42"
    frames = [ln for ln in lines if ln.lstrip().startswith("File ")]
    assert len(frames) == 2 and all("script.py" in f for f in frames)  # no runner frames
    assert "runpy" not in res.stderr and "__main__.py" not in res.stderr


def test_keyboard_interrupt_is_one_line_and_exit_130(tmp_path):
    res = run_shim(tmp_path, "raise KeyboardInterrupt\n", "--fast")
    assert res.returncode == 130
    assert res.stderr == "robotarium_shim: interrupted\n"


def test_sigint_during_a_real_time_run_is_one_line_and_exit_130(tmp_path):
    import signal
    import time

    path = tmp_path / "script.py"
    path.write_text("import time\nprint('started', flush=True)\ntime.sleep(60)\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.Popen(
        [sys.executable, "-m", "robotarium_shim", "--fast", str(path)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "started"
        time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert err == "robotarium_shim: interrupted\n"


def test_hardware_options_of_the_runner(tmp_path):
    script = """
    import json
    import numpy as np
    import rps.robotarium as robotarium
    from robotarium_shim.robotarium import harness

    r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)),
                              skip_initialization=True, sim_in_real_time=False)
    hw = harness(r).hardware
    print(json.dumps(None if hw is None else [hw.model.axle_length, float(hw.gain_v[0])]))
    """
    off = run_shim(tmp_path, script, "--fast")
    on = run_shim(tmp_path, script, "--fast", "--hardware", "gternal")
    draw = run_shim(tmp_path, script, "--fast", "--hardware=gternal", "--hardware-draw", "4")
    env = run_shim(tmp_path, script, "--fast", env={"RPS_SHIM_HARDWARE": "gternal"})
    assert off.stdout.strip() == "null", off.stderr
    assert on.returncode == 0 and on.stdout == env.stdout, on.stderr
    assert json.loads(on.stdout)[0] == 0.105
    assert json.loads(draw.stdout)[1] != json.loads(on.stdout)[1]
    bad = run_shim(tmp_path, script, "--hardware", "rover")
    assert bad.returncode == 2 and "'rover'" in bad.stderr and "Traceback" not in bad.stderr
    bad = run_shim(tmp_path, script, "--hardware-draw", "-1")
    assert bad.returncode == 2 and "'-1'" in bad.stderr
