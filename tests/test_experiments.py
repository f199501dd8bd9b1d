"""The testbed-style experiment scripts run unmodified through `python -m robotarium_shim`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_script(tmp_path: Path, script: str, arena: str, *script_args: str):
    env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, "-m", "robotarium_shim", str(ROOT / "experiments" / script),
         "--arena", arena, "--fast", "--no-figure", "--", *script_args],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def test_sc1_shapes_script(tmp_path: Path):
    out = tmp_path / "sc1"
    proc = run_script(
        tmp_path, "sc1_shapes.py", "paper", "--shape", "square", "--n", "4",
        "--max-iterations", "120", "--snapshot-every", "40", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Your simulation took approximately" in proc.stdout  # the v2 debug() verdict
    names = sorted(p.name for p in out.iterdir())
    assert names == ["area.png", "series.npz", "snapshots.png", "summary.json", "trajectories.png"]
    doc = json.loads((out / "summary.json").read_text())
    cfg = doc["config"]
    assert (cfg["shape"], cfg["n_robots"], cfg["arena"], cfg["packing_radius"]) == (
        "square",
        4,
        "paper",
        1.0,
    )
    assert doc["summary"]["iterations"] == 120


def test_sc2_scalability_script_on_the_testbed_arena(tmp_path: Path):
    """On the 2 m-high testbed arena the packing defaults to 0.9 m (1 m does not fit)."""
    arena, radius = "testbed", 0.9
    out = tmp_path / "sc2"
    proc = run_script(
        tmp_path, "sc2_scalability.py", arena, "--n", "2", "--safety", "apf",
        "--max-iterations", "100", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Table I: k_stop=7662" in proc.stdout
    names = sorted(p.name for p in out.iterdir())
    assert names == ["area.png", "fig9abc.png", "series.npz", "summary.json", "trajectories.png"]
    cfg = json.loads((out / "summary.json").read_text())["config"]
    assert (cfg["arena"], cfg["packing_radius"], cfg["safety"]) == (arena, radius, "apf")


def test_sc345_script_runs_the_fault_scenario_with_its_reference(tmp_path: Path):
    out = tmp_path / "sc3"
    proc = run_script(
        tmp_path, "sc345_robustness.py", "paper", "--scenario", "sc3",
        "--max-iterations", "600", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    # faulty run and reference: two v2 debug() verdicts
    assert proc.stdout.count("Your simulation took approximately") == 2
    assert (out / "fig9de.png").stat().st_size > 10_000
    faulty = json.loads((out / "summary.json").read_text())["config"]["faults"]
    nominal = json.loads((out / "without-failure" / "summary.json").read_text())["config"]
    assert [f["kind"] for f in faulty] == ["coverage"] and nominal["faults"] == []


def test_sc345_script_refuses_the_testbed_arena(tmp_path: Path):
    proc = run_script(tmp_path, "sc345_robustness.py", "testbed", "--scenario", "sc5")
    assert proc.returncode != 0
    assert "paper arena" in proc.stderr
