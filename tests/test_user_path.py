"""A new user's path: every preset through every entry point, and every bad input one line."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rps_pivot import cli
from rps_pivot.model.config import load_scenario, scenario_from_mapping, to_mapping, to_toml
from rps_pivot.model.metrics import RunResult
from rps_pivot.model.modes import Mode
from rps_pivot.studies import compare, sweep, sweep_spec
from rps_pivot.studies.plotting import fig9abc, plot_area
from rps_pivot.studies.scenarios import PRESETS, run_local, scenario_config
from rps_pivot.testbed import presets as testbed

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(PRESETS)
CAP = 25  # iterations: enough to start the mission, short enough for a test per preset


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def saved_config(folder: Path):
    doc = json.loads((folder / "summary.json").read_text())
    return scenario_from_mapping(doc["config"]), doc["summary"]


# ---------------------------------------------------------------------------------------------
# every preset through run, --config, sweep and bundle


@pytest.mark.parametrize("name", NAMES)
def test_every_preset_runs_from_the_cli(tmp_path, capsys, name):
    out = tmp_path / "r"
    rc, stdout, err = run_cli(
        capsys, "run", name, "--max-iterations", CAP, "--out", out, "--no-plots", "--quiet"
    )
    assert rc == 0, err
    config, summary = saved_config(out)
    assert config == scenario_config(name, max_iterations=CAP)
    assert summary["iterations"] == CAP
    assert f"{name} " in stdout.splitlines()[-1]
    # what the run was, in what units, with the modes by name
    assert summary["preset"] == name and summary["version"]
    assert summary["units"]["time_in_state"].startswith("robot-steps")
    assert summary["modes"] == {str(int(m)): m.name for m in Mode}
    assert sum(summary["time_in_state"].values()) == CAP * (config.n_robots - 1)
    events = json.loads((out / "summary.json").read_text())["events"]
    assert all(e["mode"] in Mode.__members__ for e in events if e["kind"] == "mode")


@pytest.mark.parametrize("name", NAMES)
def test_every_preset_loads_from_its_own_toml(tmp_path, capsys, name):
    expected = scenario_config(name, max_iterations=CAP, seed=3)
    path = tmp_path / "c.toml"
    path.write_text(to_toml(expected))
    assert load_scenario(path) == expected  # faults and obstacles as TOML tables
    out = tmp_path / "r"
    rc, _, err = run_cli(
        capsys, "run", name, "--config", path, "--out", out, "--no-plots", "--quiet"
    )
    assert rc == 0, err
    assert saved_config(out)[0] == expected


@pytest.mark.parametrize("name", NAMES)
def test_every_preset_sweeps(tmp_path, capsys, name):
    spec = tmp_path / "one.toml"
    spec.write_text(
        f'[sweep]\nscenario = "{name}"\nseeds = [1]\n[sweep.base]\nmax_iterations = 20\n'
    )
    out = tmp_path / "sw"
    rc, stdout, err = run_cli(capsys, "sweep", spec, "--out", out, "--jobs", "1", "--quiet")
    assert rc == 0, err
    assert "1 computed, 0 failed" in stdout
    (record,) = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    assert scenario_from_mapping(record["config"]) == scenario_config(
        name, seed=1, max_iterations=20
    )
    assert record["summary"]["iterations"] == 20
    assert (out / "results.csv").read_text().splitlines()[1].startswith("1,")  # n_runs = 1


@pytest.mark.parametrize("name", NAMES)
def test_every_preset_bundles_through_its_testbed_variant(tmp_path, capsys, name):
    from rps_pivot.testbed.verify import verify_script

    script = tmp_path / "experiment.py"
    argv = ("bundle", name, "--max-iterations", CAP, "-o", script)
    try:
        expected = testbed.testbed_config(name, max_iterations=CAP)
    except ValueError as exc:  # no testbed variant: one line saying why
        rc, _, err = run_cli(capsys, *argv)
        assert rc == 2 and err == f"rps-pivot: error: {exc}\n"
        assert not script.exists()
        return
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 0, err
    tree = ast.parse(script.read_text())
    (value,) = [
        n.value
        for n in tree.body
        if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "SCENARIO" for t in n.targets)
    ]
    assert scenario_from_mapping(ast.literal_eval(value)) == expected
    if not (expected.faults or expected.obstacles):
        return  # running a bundle is test_bundle.py's; here the nested tables must survive it
    verdict = verify_script(script, timeout=120)
    assert verdict.accepted, verdict.reasons
    assert [s.summary["iterations"] for s in verdict.starts] == [CAP]


# ---------------------------------------------------------------------------------------------
# malformed input: one line on stderr, exit 2, no output written

SPEC = '[sweep]\nscenario = "sc2"\nseeds = 1\n[sweep.base]\nmax_iterations = 20\n'
FILES = {
    "SPEC": SPEC,
    "BADKEY": "n_robot = 3\n",
    "BADTOML": "n_robots = = 3\n",
    "FAULTS_NOT_LIST": 'faults = "robot 3"\n',
    "FAULT_BAD": '[[faults]]\nkind = "melting"\nrobot = 1\nstart = 0\n',
    "FAULT_UNKNOWN": '[[faults]]\nkind = "coverage"\nrobot = 1\nstart = 0\nwhen = 3\n',
    "OBSTACLE_BAD": "[[obstacles]]\nstart = 10\nsegments = [[[0, 0], [1, 'a']]]\n",
    "CONTROLLER_NOT_TABLE": "controller = 3\n",
    "CENTER_BAD": 'spill_center = [0.0, "x"]\n',
    "SPEC_BADSCEN": '[sweep]\nscenario = "sc9"\n',
    "SPEC_BADGRID": SPEC + "[grid]\nn_robots = []\n",
    "NOT_TEXT": b"\xff\xfe\x00binary",
    "MAXINF": "max_iterations = inf\n",
    "MAXZERO": "max_iterations = 0\n",
    "FAST": "[controller]\nv_travel = 1e308\n",
    "EDGE": "[controller]\nedge_band = [0.1]\n",
    "COORDS_NAN": 'spill = "polygon"\nspill_coords = [[0, 0], [0.5, nan], [0, 0.5]]\n',
    "FAULT_NOSTART": '[[faults]]\nkind = "coverage"\nrobot = 1\n',
    "FAR": 'spill = "blob"\nspill_center = [50.0, 0.0]\n',
    "SPEC_HUGE": '[sweep]\nscenario = "sc2"\nseeds = 1000000000\n',
    "SPEC_HUGE_GRID": SPEC.replace("seeds = 1", "seeds = 1000")
    + f"[grid]\nn_robots = {list(range(2, 50))}\nshape = ['circle', 'square', 'triangle']\n",
    "EMPTY": "",
}

BAD = [
    # run: arguments and configs
    (["run", "sc9"], "invalid choice: 'sc9'"),
    (["run", "sc2", "--n", "1"], "n_robots must be an integer in 2..50"),
    (["run", "sc2", "--n", "two"], "expected an integer"),
    (["run", "sc2", "--shape", "blob"], "invalid choice: 'blob'"),
    (["run", "sc2", "--seed", "-1"], "seed must be an integer >= 0"),
    (["run", "sc2", "--arena", "testbed"], "does not fit the testbed arena"),
    (["run", "sc2", "--radius", "0"], "packing_radius must be a finite number > 0"),
    (["run", "sc2", "--radius", "nan"], "packing_radius must be a finite number > 0"),
    (["run", "sc2", "--max-iterations", "0"], "max_iterations must be a positive integer"),
    (["run", "sc2", "--snapshot-every", "-5"], "--snapshot-every must be >= 0"),
    (["run", "sc2", "--config", "BADKEY"], "unknown key(s) ['n_robot']"),
    (["run", "sc2", "--config", "BADTOML"], "is not valid TOML"),
    (["run", "sc2", "--config", "missing.toml"], "does not exist"),
    (["run", "sc2", "--config", "DIR"], "is a folder; expected a TOML file"),
    (["run", "sc2", "--config", "NOT_TEXT"], "is not a text (TOML) file"),
    (
        ["run", "sc3", "--config", "FAULTS_NOT_LIST"],
        "FAULTS_NOT_LIST.toml.faults must be a list, got str",
    ),
    (["run", "sc3", "--config", "FAULT_BAD"], "fault kind must be one of"),
    (["run", "sc3", "--config", "FAULT_UNKNOWN"], "unknown key(s) ['when'] in"),
    (["run", "sc4", "--config", "OBSTACLE_BAD"], "segments[0][1] must be a list of numbers"),
    (["run", "sc2", "--config", "CONTROLLER_NOT_TABLE"], "controller must be a table, got int"),
    (["run", "sc2", "--config", "CENTER_BAD"], "spill_center must be a list of numbers"),
    (["run", "sc2", "--out", "FILE"], "exists and is not a folder"),
    (["run", "sc2", "--out", "FULL"], "is not empty; pass --force"),
    (["run", "sc2", "--out", "/proc/x"], "cannot write output folder '/proc/x'"),
    (["run", "sc2", "--out", "FILE/x"], "is not a folder"),
    (["run", "sc2", "--out", "/nonexistent/a/b"], "the folder '/nonexistent' does not exist"),
    (["run", "sc2", "--out", ""], "output folder must be a non-empty path, got ''"),
    (["run", "sc2", "--out", "LOOP"], "is a broken symbolic link or a symlink loop"),
    (["run", "sc2", "--out", ".", "--force"], "'.' is the current folder or holds it"),
    (["run", "sc2", "--config", "MAXINF", "--max-iterations", "10"], "MAXINF.toml: max_iterations"),
    (["run", "sc2", "--config", "MAXZERO", "--max-iterations", "10"], "got 0"),
    (["run", "sc2", "--config", "FAST"], "v_travel must be at most 0.2 m/s"),
    (["run", "sc2", "--config", "EDGE"], "edge_band must be a (near, far) pair"),
    (["run", "sc2", "--config", "COORDS_NAN"], "spill_coords must be (x, y) pairs of finite"),
    (["run", "sc3", "--config", "FAULT_NOSTART"], "faults[0] lacks the key(s) ['start']"),
    (["run", "sc2", "--config", "FAR"], "spill_center (50.0, 0.0) is outside the paper arena"),
    (["run", "sc2", "--set", "controller.d"], "--set expects KEY=VALUE"),
    (["run", "sc2", "--set", "controller.dd=3"], "unknown key(s) ['dd'] in --set.controller"),
    (["run", "sc2", "--set", "faults.x=1"], "faults and obstacles go in a --config file"),
    (["run", "sc2", "--set", "controller.d=x"], "d must be a finite number > 0, got 'x'"),
    (["run", "sc2", "--snapshots", "1,a"], "--snapshots: expected iterations >= 0"),
    (["run", "sc2", "--snapshots", "20000"], "capped at max_iterations = 12000"),
    (["run", "sc2", "--figure"], "--figure needs a window, but matplotlib's backend is"),
    # sweep
    (["sweep", "missing.toml"], "does not exist"),
    (["sweep", "BADTOML"], "is not valid TOML"),
    (["sweep", "SPEC_BADSCEN"], "scenario must be one of"),
    (["sweep", "SPEC_BADGRID"], "empty list"),
    (["sweep", "SPEC", "--out", "FILE"], "exists and is not a folder"),
    (["sweep", "SPEC", "--out", "/proc/sweep"], "cannot write sweep output '/proc/sweep'"),
    (["sweep", "SPEC", "--jobs", "0"], "--jobs: expected an integer >= 1, got 0"),
    (["sweep", "SPEC", "--out", "FULL"], "holds files that are not a sweep's (e.g. 'keep.txt')"),
    (["sweep", "SPEC", "--out", "/nonexistent/a"], "the folder '/nonexistent' does not exist"),
    (["sweep", "SPEC", "--out", ""], "sweep output must be a non-empty path"),
    (["sweep", "SPEC_HUGE"], "seeds must be a count in 1..100000 or a list, got 1000000000"),
    (["sweep", "SPEC_HUGE_GRID"], "the sweep has 144000 runs (1000 seeds x 144 grid cells)"),
    (["sweep", "SPEC", "--dask-local", "0"], "--dask-local: expected an integer >= 1, got 0"),
    (["sweep", "SPEC", "--jobs", "2", "--dask-local", "2"], "not allowed with argument"),
    (["sweep", "SPEC", "--aggregate-only", "--out", "EMPTY_DIR"], "no finished runs"),
    # bundle and verify
    (["bundle", "sc9", "-o", "x.py"], "invalid choice: 'sc9'"),
    (["bundle", "sc2", "-o", "x.txt"], "must be a .py file"),
    (["bundle", "sc2", "-o", "/proc/x.py"], "cannot write output '/proc/x.py'"),
    (["bundle", "sc2", "-o", "FILE"], "must be a .py file"),
    (["bundle", "sc2", "--n", "30", "-o", "x.py"], "at most 20 robots"),
    (["bundle", "sc2"], "required: -o/--output"),
    (["bundle", "sc2", "-o", "/nonexistent/x.py"], "the folder '/nonexistent' does not exist"),
    (["verify", "missing.py"], "does not exist"),
    # reproduce and compare-safety
    (["reproduce"], "required: --out"),
    (["reproduce", "--out", "/proc/rep"], "cannot write output folder '/proc/rep'"),
    (["reproduce", "--out", "FULL"], "is not empty; pass --force"),
    (["reproduce", "--out", "x", "--seeds", "0"], "expected an integer >= 1, got 0"),
    (["compare-safety", "--out", "/proc/cmp"], "cannot write output folder '/proc/cmp'"),
    (["compare-safety", "--out", "FILE"], "exists and is not a folder"),
    (["compare-safety", "--jobs", "0"], "expected an integer >= 1, got 0"),
    (["compare-safety", "--out", "/nonexistent/a/b"], "the folder '/nonexistent' does not exist"),
    # the command itself
    (["nope"], "invalid choice: 'nope'"),
    ([], "required: COMMAND"),
]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
        if not p.is_symlink()
    } | {str(p.relative_to(folder)): b"link" for p in folder.iterdir() if p.is_symlink()}


@pytest.mark.parametrize(("argv", "message"), BAD, ids=[" ".join(a) or "-" for a, _ in BAD])
def test_malformed_input_is_one_line_exit_2_nothing_written(
    tmp_path, capsys, monkeypatch, argv, message
):
    def no_simulation(*_args, **_kwargs):
        raise AssertionError("simulated although the input is bad")

    monkeypatch.setattr("rps_pivot.studies.scenarios.run_local", no_simulation)
    monkeypatch.setattr(compare, "run_all", no_simulation)
    monkeypatch.setattr(sweep, "execute", no_simulation)
    monkeypatch.chdir(tmp_path)
    for key, text in FILES.items():
        data = text if isinstance(text, bytes) else text.encode()
        (tmp_path / f"{key}.toml").write_bytes(data)
    (tmp_path / "FILE").write_text("a file")
    (tmp_path / "FULL").mkdir()
    (tmp_path / "FULL" / "keep.txt").write_text("user data")
    (tmp_path / "EMPTY_DIR").mkdir()
    (tmp_path / "DIR").mkdir()
    (tmp_path / "LOOP").symlink_to("LOOP")
    names = {"DIR", "FILE", "FULL", "EMPTY_DIR", "LOOP"}

    def resolve(a: str) -> str:
        head, sep, rest = a.partition("/")
        if head in FILES:
            return f"{head}.toml"
        return str(tmp_path / head) + sep + rest if head in names else a

    argv = [resolve(a) for a in argv]
    if argv and argv[0] == "run" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    before = _snapshot(tmp_path)
    rc, out, err = run_cli(capsys, *argv, *(["--quiet"] if argv[:1] == ["run"] else []))
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rps-pivot: error: ")
    assert message in lines[0]
    assert "Traceback" not in err
    assert _snapshot(tmp_path) == before  # nothing written, nothing removed


def test_real_process_has_no_traceback_and_no_progress_bar_in_a_log(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    (tmp_path / "spec.toml").write_text(SPEC)
    for argv, code in (
        (["run", "sc2", "--out", "/proc/x"], 2),
        (["run", "sc2", "--n", "2", "--max-iterations", "30", "--no-plots"], 0),
        (["sweep", "spec.toml", "--jobs", "1"], 0),  # stderr is a pipe: no bar
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "rps_pivot.cli", *argv],
            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert proc.returncode == code, proc.stderr
        assert "Traceback" not in proc.stderr and "\r" not in proc.stderr
        assert proc.stderr.count("\n") == (1 if code else 0), proc.stderr


def test_a_failed_dask_start_leaves_no_runs_folder(tmp_path, monkeypatch):
    spec = sweep_spec.parse_spec(
        {"sweep": {"scenario": "sc2", "seeds": 1, "base": {"max_iterations": 20}}}
    )

    def unreachable(jobs, scheduler, local_workers):
        raise ValueError(f"cannot connect to Dask scheduler {scheduler!r}: refused")
        yield  # a generator, as the real backend: it connects when first iterated

    monkeypatch.setattr(sweep, "_dask_backend", unreachable)
    out = tmp_path / "a" / "sweep"
    with pytest.raises(ValueError, match="cannot connect"):
        sweep.run_sweep(spec, out, scheduler="tcp://127.0.0.1:1", progress=False)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# the README's main command twice; explicit --out still asks for --force


def test_default_run_twice_replaces_its_own_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ("run", "sc2", "--n", "2", "--max-iterations", "20", "--no-plots", "--quiet")
    rc, out1, err = run_cli(capsys, *argv)
    assert rc == 0, err
    target = Path("runs") / "sc2-circle-n2-cbf-s0"
    first = (target / "summary.json").read_text()
    assert "replaced" not in out1
    rc, out2, err = run_cli(capsys, *argv)
    assert rc == 0, err
    assert out2.splitlines()[-1] == f"replaced the previous run in {target}"
    assert sorted(p.name for p in target.iterdir()) == ["series.npz", "summary.json"]
    assert (
        json.loads((target / "summary.json").read_text())["config"] == json.loads(first)["config"]
    )
    assert sorted(p.name for p in Path("runs").iterdir()) == [target.name]
    # a folder holding anything else is not taken for a previous run
    (target / "notes.txt").write_text("mine")
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 2 and "--force" in err and (target / "notes.txt").exists()
    # an explicit --out keeps asking
    rc, _, err = run_cli(capsys, *argv, "--out", "mine")
    assert rc == 0, err
    rc, _, err = run_cli(capsys, *argv, "--out", "mine")
    assert rc == 2 and "pass --force" in err


# ---------------------------------------------------------------------------------------------
# help texts


def test_help_shows_defaults(capsys):
    rc, out, _ = run_cli(capsys, "compare-safety", "--help")
    assert rc == 0
    assert "(default: 10)" in out and "(default: runs/compare-safety)" in out
    rc, out, _ = run_cli(capsys, "verify", "--help")
    assert rc == 0 and "(default: 3600.0)" in out
    rc, out, _ = run_cli(capsys, "run", "--help")
    assert "(default: 0)" in out  # --snapshot-every
    assert "(default: False)" not in out and "(default: None)" not in out
    flat = " ".join(out.split())
    assert "(default: paper)" in flat and "(default: 8; sc2: 6," in flat  # --arena, --n
    assert "(default: 12000; sc5: 27000)" in flat
    rc, out, _ = run_cli(capsys, "bundle", "--help")
    flat = " ".join(out.split())
    assert "arena testbed" in flat and "(default: cbf)" in flat and "(default: 0.8 sc1," in flat


# ---------------------------------------------------------------------------------------------
# printing a preset as TOML, --set, the GIF and snapshots, the progress bar


def test_print_config_is_the_toml_that_config_takes(tmp_path, capsys):
    rc, out, err = run_cli(capsys, "run", "sc4", "--print-config", "--set", "controller.d=0.3")
    assert rc == 0, err
    path = tmp_path / "sc4.toml"
    path.write_text(out)
    expected = scenario_config("sc4", controller={"d": 0.3})
    assert load_scenario(path) == expected
    assert out.startswith("# rps-pivot run sc4") and "[[obstacles]]" in out
    assert not list(Path.cwd().glob("runs/sc4*"))  # printing runs nothing
    rc, out, err = run_cli(
        capsys, "run", "sc4", "--config", path, "--set", "seed=4", "--set", "spill=partial",
        "--seed", "5", "--print-config",
    )  # fmt: skip
    assert rc == 0, err
    path.write_text(out)
    # the flags win over --set, --set over the file
    assert load_scenario(path) == scenario_config(
        "sc4", controller={"d": 0.3}, seed=5, spill="partial"
    )


def test_run_writes_a_gif_and_snapshots_from_the_same_run(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "r"
    argv = ("run", "sc2", "--n", "3", "--max-iterations", "40", "--out", out, "--quiet")
    rc, stdout, err = run_cli(capsys, *argv, "--gif", "--snapshots", "10,25")
    assert rc == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "animation.gif", "area.png", "series.npz", "snapshots.png", "summary.json",
        "trajectories.png",
    ]  # fmt: skip
    assert "animation.gif" in stdout and "snapshots.png" in stdout
    with Image.open(out / "animation.gif") as im:
        assert im.n_frames == 40
    result = RunResult.load(out)
    assert {0, 10, 25, 39} <= set(result.snapshots)  # asked for, first and last
    assert cli.is_run_folder(out)


def test_progress_bar_ends_at_100_percent(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "show_progress", lambda quiet: True)
    monkeypatch.setattr("rps_pivot.studies.cmdline.kernels_need_compiling", lambda: False)
    rc, _, err = run_cli(
        capsys, "run", "sc2", "--n", "2", "--max-iterations", "30", "--out", tmp_path / "r",
        "--no-plots",
    )  # fmt: skip
    assert rc == 0, err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert "100%" in last and "30/30" in last, last


def test_sweep_api_draws_no_bar_into_a_pipe(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    code = (
        "from rps_pivot.studies import sweep, sweep_spec\n"
        "spec = sweep_spec.parse_spec({'sweep': {'scenario': 'sc2', 'seeds': 1, "
        "'base': {'max_iterations': 10, 'n_robots': 2}}})\n"
        "sweep.run_sweep(spec, 'out', jobs=1)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


# ---------------------------------------------------------------------------------------------
# Python API


def test_scenario_config_takes_tables_as_toml_does():
    config = scenario_config("sc2", controller={"d": 0.3})
    assert config.controller.d == 0.3
    assert config.controller.v_clean == scenario_config("sc2").controller.v_clean
    faults = scenario_config("sc3", faults=[{"kind": "mobility", "robot": 2, "start": 10}])
    assert faults.faults[0].kind == "mobility" and faults.faults[0].end is None
    for name in NAMES:
        config = scenario_config(name)
        assert scenario_from_mapping(to_mapping(config)) == config


@pytest.mark.parametrize(
    ("call", "error", "message"),
    [
        (lambda: scenario_config("sc2", controller=3), ValueError, "controller must be a table"),
        (lambda: scenario_config("sc2", controller={"dd": 1}), ValueError, r"\['dd'\]"),
        (lambda: scenario_config("sc3", faults=5), ValueError, "faults must be a list, got int"),
        (lambda: scenario_config("sc9"), ValueError, "unknown scenario 'sc9'; expected one of"),
        (lambda: scenario_config("sc2", robots=3), ValueError, r"unknown scenario option"),
        (lambda: run_local("sc2"), TypeError, r"run_local expects a ScenarioConfig .*'sc2'"),
        (lambda: run_local({"n_robots": 3}), TypeError, "expects a ScenarioConfig, got dict"),
        (lambda: load_scenario(ROOT), ValueError, "is a folder; expected a TOML file"),
        (lambda: load_scenario(ROOT / "nope.toml"), ValueError, "nope.toml' does not exist"),
        (lambda: run_local(_cfg(), snapshot_every=-1), ValueError, "snapshot_every must be an"),
        (lambda: run_local(_cfg(), snapshot_every="x"), ValueError, "got 'x'"),
        (lambda: run_local(_cfg(), snapshot_at=[5, -1]), ValueError, "snapshot_at .* got -1"),
        (lambda: run_local(_cfg(), progress=5), TypeError, "progress must be a callable"),
        (
            lambda: scenario_config(
                "sc2", spill="polygon", spill_coords=[(0, 0), (0.5, float("nan")), (0, 0.5)]
            ),
            ValueError,
            "spill_coords must be",
        ),
        (
            lambda: scenario_config("sc2", spill="polygon", spill_coords=[(0,), (1, 0), (0, 1)]),
            ValueError,
            "spill_coords must be",
        ),
        (lambda: scenario_config("sc2", controller={"edge_band": [0.1]}), ValueError, "edge_band"),
        (lambda: scenario_config("sc2", spill_center=(50.0, 0.0)), ValueError, "spill_center"),
        (lambda: scenario_config("sc2", max_iterations=10**9), ValueError, "at most 1000000"),
        (lambda: scenario_config("sc2", resolution=1e-6), ValueError, "resolution must be in"),
        (
            lambda: scenario_config("sc3", faults=[{"kind": "coverage", "robot": 1}]),
            ValueError,
            r"faults\[0\] lacks the key\(s\) \['start'\]",
        ),
        (lambda: to_mapping("x"), TypeError, r"to_mapping expects a config dataclass .*got str"),
        (lambda: to_toml({"n_robots": 3}), TypeError, "to_toml expects a ScenarioConfig"),
        (lambda: fig9abc({11: "x"}), TypeError, "team size N .* -> str"),
        (lambda: fig9abc([None]), TypeError, "expected a mapping of team size N"),
        (lambda: plot_area(None), TypeError, "expected a list of RunResult"),
        (lambda: plot_area(["x"]), TypeError, "an item of type str"),
        (
            lambda: sweep_spec.parse_spec({"sweep": {"scenario": "sc2", "seeds": 10**9}}),
            ValueError,
            "seeds must be a count in 1..100000",
        ),
    ],
)
def test_python_api_errors_name_the_value(call, error, message):
    with pytest.raises(error, match=message):
        call()


def _cfg():
    return scenario_config("sc2", n_robots=2, max_iterations=5)


def test_numpy_integers_are_integers():
    config = scenario_config(
        "sc3", n_robots=np.int64(4), seed=np.int64(2), max_iterations=np.int32(10),
        faults=[{"kind": "coverage", "robot": np.int64(3), "start": np.int64(1)}],
    )  # fmt: skip
    assert config == scenario_config(
        "sc3", n_robots=4, seed=2, max_iterations=10,
        faults=[{"kind": "coverage", "robot": 3, "start": 1}],
    )  # fmt: skip
    assert type(config.seed) is int and type(config.faults[0].robot) is int
    json.dumps(to_mapping(config))  # plain ints: JSON-able
    with pytest.raises(ValueError, match="seed must be an integer >= 0, got True"):
        scenario_config("sc2", seed=True)


def test_load_of_a_corrupt_run_folder_names_the_file(tmp_path):
    RunResult({"a": 1}, {"b": 2}, {"area": np.zeros(3)}).save(tmp_path)
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"summary.json' is not a run's summary \(invalid JSON"):
        RunResult.load(tmp_path)
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"summary\.json' is not a run's summary"):
        RunResult.load(tmp_path)
    (tmp_path / "summary.json").write_text('{"config": {}, "summary": {}}')
    (tmp_path / "series.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"series\.npz' is not a run's series"):
        RunResult.load(tmp_path)
    with pytest.raises(ValueError, match=r"nowhere/summary\.json' does not exist"):
        RunResult.load(tmp_path / "nowhere")


def test_the_first_run_after_an_install_says_it_compiles(tmp_path, monkeypatch):
    from rps_pivot.studies.cmdline import kernels_need_compiling

    pytest.importorskip("numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # an empty cache: a fresh install
    monkeypatch.delenv("RPS_PIVOT_ACCEL", raising=False)
    assert kernels_need_compiling()
    for module in ("sweep", "vision", "perception", "certificate"):
        (tmp_path / f"{module}._core-1.py311.nbi").write_bytes(b"")
    assert not kernels_need_compiling()
    (tmp_path / "vision._core-1.py311.nbi").unlink()
    monkeypatch.setenv("RPS_PIVOT_ACCEL", "0")  # kernels off: nothing to compile
    assert not kernels_need_compiling()
