"""A new user's path: every preset through every entry point, and every bad input one line."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rps_pivot import cli
from rps_pivot.model.config import load_scenario, scenario_from_mapping, to_mapping
from rps_pivot.studies import compare, sweep, sweep_spec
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


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        items = ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{" + items + "}"
    raise TypeError(f"no TOML for {value!r}")


def to_toml(mapping: dict) -> str:
    """A TOML document of a config mapping (None values are left to their defaults)."""
    lines, tables = [], []
    for key, value in mapping.items():
        if value is None:
            continue
        if isinstance(value, dict):
            tables.append(f"[{key}]")
            tables += [f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None]
        else:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines + tables) + "\n"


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


@pytest.mark.parametrize("name", NAMES)
def test_every_preset_loads_from_its_own_toml(tmp_path, capsys, name):
    expected = scenario_config(name, max_iterations=CAP, seed=3)
    path = tmp_path / "c.toml"
    path.write_text(to_toml(to_mapping(expected)))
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
    # sweep
    (["sweep", "missing.toml"], "does not exist"),
    (["sweep", "BADTOML"], "is not valid TOML"),
    (["sweep", "SPEC_BADSCEN"], "scenario must be one of"),
    (["sweep", "SPEC_BADGRID"], "empty list"),
    (["sweep", "SPEC", "--out", "FILE"], "exists and is not a folder"),
    (["sweep", "SPEC", "--out", "/proc/sweep"], "cannot write sweep output '/proc/sweep'"),
    (["sweep", "SPEC", "--jobs", "0"], "--jobs: expected an integer >= 1, got 0"),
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
    (["verify", "missing.py"], "does not exist"),
    # reproduce and compare-safety
    (["reproduce"], "required: --out"),
    (["reproduce", "--out", "/proc/rep"], "cannot write output folder '/proc/rep'"),
    (["reproduce", "--out", "FULL"], "is not empty; pass --force"),
    (["reproduce", "--out", "x", "--seeds", "0"], "expected an integer >= 1, got 0"),
    (["compare-safety", "--out", "/proc/cmp"], "cannot write output folder '/proc/cmp'"),
    (["compare-safety", "--out", "FILE"], "exists and is not a folder"),
    (["compare-safety", "--jobs", "0"], "expected an integer >= 1, got 0"),
    # the command itself
    (["nope"], "invalid choice: 'nope'"),
    ([], "required: COMMAND"),
]


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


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
    names = {"DIR", "FILE", "FULL", "EMPTY_DIR"}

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
    ],
)
def test_python_api_errors_name_the_value(call, error, message):
    with pytest.raises(error, match=message):
        call()
