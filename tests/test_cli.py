"""The `rps-pivot` command: the `run` command, error reporting, atomic output folders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np

from rps_pivot import cli

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_run_writes_metrics_and_figures(tmp_path: Path, capsys):
    out_dir = tmp_path / "r1"
    rc, out, err = run_cli(
        capsys, "run", "sc2", "--n", "3", "--max-iterations", "60", "--seed", "2",
        "--out", str(out_dir), "--quiet",
    )  # fmt: skip
    assert rc == 0, err
    assert err == ""
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["area.png", "series.npz", "summary.json", "trajectories.png"]
    doc = json.loads((out_dir / "summary.json").read_text())
    assert doc["config"]["n_robots"] == 3 and doc["config"]["seed"] == 2
    assert doc["summary"]["iterations"] == 60
    with np.load(out_dir / "series.npz") as data:
        assert data["poses"].shape == (60, 3, 3)
    lines = out.strip().splitlines()
    assert lines[0] == f"metrics: {out_dir / 'summary.json'}, {out_dir / 'series.npz'}"
    assert lines[1].startswith("figures: ") and str(out_dir / "area.png") in lines[1]
    assert (
        "k_stop=None" in lines[2] and "verdict=ok" in lines[2] and "too_close_steps=0" in lines[2]
    )
    # no temporary folder left next to the output
    assert sorted(p.name for p in out_dir.parent.iterdir()) == ["r1"]
    assert (out_dir.stat().st_mode & 0o777) == 0o755


def test_run_toml_then_flags_and_no_plots(tmp_path: Path, capsys, monkeypatch):
    toml = tmp_path / "c.toml"
    toml.write_text('n_robots = 3\nmax_iterations = 40\nshape = "hexagon"\n[controller]\nd = 0.3\n')
    # a testbed run needs a packing that fits the 2 m-high arena
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli(
        capsys, "run", "sc1", "--config", str(toml), "--n", "4", "--no-plots", "--quiet",
        "--arena", "testbed", "--radius", "0.9",
    )  # fmt: skip
    assert rc == 0, err
    target = Path("runs") / "sc1-hexagon-n4-cbf-s0"  # the default folder name
    doc = json.loads((target / "summary.json").read_text())
    assert doc["config"]["n_robots"] == 4  # the flag wins over the file
    assert doc["config"]["controller"]["d"] == 0.3
    assert (doc["config"]["arena"], doc["config"]["packing_radius"]) == ("testbed", 0.9)
    assert doc["summary"]["iterations"] == 40
    assert not list(target.glob("*.png"))
    assert "(none, --no-plots)" in out


# Malformed input (one line, exit 2, nothing written): the table in tests/test_user_path.py.


def test_real_process_reports_without_traceback(tmp_path: Path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-m", "rps_pivot.cli", "run", "sc2", "--n", "1"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path: Path, capsys):
    target = tmp_path / "out"
    target.mkdir()
    (target / "old.txt").write_text("x")
    argv = ["run", "sc2", "--n", "2", "--max-iterations", "20", "--out", str(target), "--quiet"]
    rc, _, err = run_cli(capsys, *argv, "--no-plots")
    assert rc == 2 and "--force" in err and err.count("\n") == 1
    assert (target / "old.txt").exists()
    rc, _, err = run_cli(capsys, *argv, "--no-plots", "--force")
    assert rc == 0, err
    assert sorted(p.name for p in target.iterdir()) == ["series.npz", "summary.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_failure_while_writing_leaves_nothing(tmp_path: Path, capsys, monkeypatch):
    from rps_pivot.studies import plotting

    def broken(result, folder):
        (Path(folder) / "trajectories.png").write_bytes(b"half")
        raise ValueError("figure backend broke")

    monkeypatch.setattr(plotting, "save_run_figures", broken)
    monkeypatch.chdir(tmp_path)
    target = Path("runs") / "out"  # the default home runs/ is made when missing
    argv = ["run", "sc2", "--n", "2", "--max-iterations", "20", "--out", str(target), "--quiet"]
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 2
    assert err == "rps-pivot: error: figure backend broke\n"
    assert list(tmp_path.iterdir()) == []  # the runs/ it made is gone too
    # any other missing folder is an error, before any work
    rc, _, err = run_cli(capsys, "run", "sc2", "--out", str(tmp_path / "a" / "b" / "out"))
    assert rc == 2 and "the folder" in err and "does not exist" in err
    assert list(tmp_path.iterdir()) == []


def test_version(capsys):
    from importlib.metadata import version

    rc, out, _ = run_cli(capsys, "--version")
    assert rc == 0
    assert out.strip() == f"rps-pivot {version('rps-pivot')}"


def test_commands_are_pluggable(capsys, monkeypatch):
    module = types.ModuleType("fake_cmd")
    module.HELP = "a fake command"
    module.add_arguments = lambda p: p.add_argument("--x", type=int, required=True)
    module.run = lambda args: 7 if args.x == 3 else 0
    monkeypatch.setitem(sys.modules, "fake_cmd", module)
    monkeypatch.setitem(cli.COMMANDS, "fake", "fake_cmd")
    assert run_cli(capsys, "fake", "--x", "3")[0] == 7
    rc, _, err = run_cli(capsys, "fake")
    assert rc == 2 and err.startswith("rps-pivot: error: the following arguments are required")
