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
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=400,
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


def test_hardware_robustness_study_smoke(tmp_path: Path, monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "hardware_robustness", ROOT / "experiments" / "hardware_robustness.py"
    )
    study = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "hardware_robustness", study)  # for its dataclass
    spec.loader.exec_module(study)
    # one factor at a time around the default: exact, default, 3 gains, 3 latencies, 3 noises
    labels = [s.label for s in study.settings()]
    assert labels == [
        "exact", "default", "gain0%", "gain5%", "gain20%", "latency0it", "latency2it",
        "latency4it", "noise0mm", "noise2mm", "noise5mm",
    ]  # fmt: skip
    assert study.gain_model(study.GTernalModel(), 0.2).coupling_sigma_wv == 0.4
    out = tmp_path / "study"
    code = study.main(
        ["--out", str(out), "--cases", "sc2-n6", "--seeds", "1", "--modes", "cbf",
         "--max-iterations", "12"]
    )  # fmt: skip
    assert code == 0
    assert {"table.md", "table.csv", "robustness.png", "runs"} <= {p.name for p in out.iterdir()}
    assert len(list((out / "runs").glob("*.json"))) == len(labels)
    text = (out / "table.md").read_text()
    assert text.count("| sc2-n6 | cbf |") == len(labels) and "Break points (safety" in text
    # a too-close step breaks safety at the smallest such value; none: holds
    rows = [
        {"mode": "apf", "factor": "latency", "value": v, "runs_too_close": int(v >= 2),
         "coverage_min": 1.0}
        for v in (0, 2, 4)
    ]  # fmt: skip
    assert study.break_points(rows)[("apf", "latency")] == 2
    assert study.break_points(rows)[("apf", "gain")] is None
    assert study.main(["--out", str(out), "--cases", "sc9"]) == 2
