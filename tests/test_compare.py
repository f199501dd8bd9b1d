"""compare-safety: tables recomputed from the run records, computed findings, atomic output."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rps_pivot import cli
from rps_pivot.studies import compare, compare_cases, compare_report
from rps_pivot.studies.compare import compare_safety
from rps_pivot.studies.compare_cases import Case, sc1_case, sc2_case
from rps_pivot.studies.compare_report import aggregate, findings
from rps_pivot.studies.report import fmt_mean_std, markdown_table

PNG = b"\x89PNG\r\n\x1a\n"
CASES = [sc2_case(2), sc1_case("square", n_robots=3)]


def _records(folder: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((folder / "runs").glob("*.json"))]


def _stats(values):
    x = np.asarray(values, dtype=float)
    return x.size, x.mean(), (x.std(ddof=1) if x.size > 1 else math.nan)


def _float(text: str) -> float:
    return math.nan if text == "" else float(text)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("cmp") / "safety"
    # two worker processes: the parallel path
    paths = compare_safety(out, cases=CASES, seeds=[0, 1], jobs=2, max_iterations=60)
    return out, paths


def test_outputs_exist_and_match_records(small_run):
    out, paths = small_run
    assert {p.name for p in paths.values()} == {"safety.csv", "safety.md", "min_distance.png"}
    assert paths["png"].read_bytes()[:8] == PNG
    records = _records(out)
    assert len(records) == len(CASES) * 3 * 2
    assert {(r["case"], r["safety"], r["seed"]) for r in records} == {
        (c.label, m, s) for c in CASES for m in ("apf", "cbf", "cbf-local") for s in (0, 1)
    }
    # the pair count is the testbed's: at least one per too-close step
    assert all(r["summary"]["too_close_pairs"] >= r["summary"]["too_close_steps"] for r in records)
    assert all(r["summary"]["iterations"] == 60 for r in records)
    with paths["csv"].open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["case"], r["safety"]) for r in rows] == [
        (c.label, m) for c in CASES for m in ("apf", "cbf", "cbf-local")
    ]
    md = paths["md"].read_text()
    for row in rows:
        group = [r for r in records if r["case"] == row["case"] and r["safety"] == row["safety"]]
        assert int(row["n_runs"]) == len(group) == 2
        assert int(row["runs_with_too_close"]) == sum(
            r["summary"]["too_close_steps"] > 0 for r in group
        )
        assert int(row["verdict_ok"]) == sum(r["summary"]["verdict"] == "ok" for r in group)
        assert float(row["min_distance_min"]) == pytest.approx(
            min(r["summary"]["min_distance"] for r in group), rel=1e-12
        )
        for metric in compare_cases.METRICS:
            need = "k_stop" if metric == "distance_to_k_stop" else metric
            vals = [r["summary"][metric] for r in group if r["summary"][need] is not None]
            n, mean, std = _stats(vals) if vals else (0, math.nan, math.nan)
            assert int(row[f"{metric}_n"]) == n
            if n:
                assert _float(row[f"{metric}_mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-15)
            if n > 1:
                assert _float(row[f"{metric}_std"]) == pytest.approx(std, rel=1e-9, abs=1e-15)
        # the Markdown shows the same numbers
        n, mean, std = _stats([r["summary"]["min_distance"] for r in group])
        assert f"{mean:.3f} ± {std:.3f}" in md
    assert "## Findings" in md and "(min_distance.png)" in md and "(safety.csv)" in md
    section = compare_report.report_section(paths["md"])
    assert section.startswith("| case | mode |") and "**Findings.**" in section
    assert "Local certificate:" in section and "Data:" not in section


def _record(case: str, safety: str, seed: int, **summary) -> dict:
    base = {
        "too_close_pairs": 0,
        "too_close_steps": 0,
        "min_distance": 0.3,
        "out_of_bounds_steps": 0,
        "k_stop": None,
        "k_converge": None,
        "distance_to_k_stop": 1.0,
        "qp_seconds_per_step": 0.0,
        "verdict": "ok",
        "completed": False,
    }
    return {
        "case": case,
        "safety": safety,
        "seed": seed,
        "config": {"shape": "circle", "n_robots": 3},
        "summary": {**base, **summary},
    }


def test_findings_are_computed_from_numbers():
    case = Case("c1", "sc2", (("n_robots", 3),))
    records = [
        _record(
            "c1", "apf", 0, too_close_steps=4, too_close_pairs=5, min_distance=0.10, k_stop=100,
            verdict="bad",
        ),
        _record("c1", "apf", 1, too_close_steps=6, too_close_pairs=9, min_distance=0.12,
                k_stop=200),
        _record("c1", "cbf", 0, min_distance=0.20, k_stop=150, qp_seconds_per_step=0.002),
        _record("c1", "cbf", 1, min_distance=0.25, k_stop=180, qp_seconds_per_step=0.004),
        _record("c1", "cbf-local", 0, min_distance=0.19, k_stop=198, completed=True,
                qp_seconds_per_step=0.001),
        _record("c1", "cbf-local", 1, min_distance=0.21, k_stop=132, completed=True,
                qp_seconds_per_step=0.001),
    ]  # fmt: skip
    rows = aggregate([case], records)
    apf, cbf, local = rows
    assert apf["too_close_steps_mean"] == 5.0 and apf["runs_with_too_close"] == 2
    assert apf["too_close_pairs_mean"] == 7.0
    assert apf["verdict_ok"] == 1 and apf["verdicts"] == "bad:1;ok:1"
    assert cbf["k_stop_mean"] == 165.0 and local["k_stop_mean"] == 165.0
    assert local["completed"] == 2 and cbf["completed"] == 0
    text = findings(rows, 0.135)
    assert "APF only: 2 of 2 runs had too-close pair counts (14 in all" in text
    assert "7.0 per run" in text
    assert "0.100 m (c1; the 0.135 m too-close distance is between collision centres" in text
    assert "Barrier-certified: 0 of 2 runs had too-close pair counts" in text
    assert "0.200 m (c1;" in text
    assert "Local certificate: 0 of 2 runs had too-close pair counts" in text
    assert "2 of 2 completed" in text
    # (165 - 150) / 150, then (165 - 165) / 165
    assert "barrier-certified against APF only: +10.0%" in text
    assert "local certificate against barrier-certified: +0.0%" in text
    assert "3.000 ms (barrier-certified)" in text and "1.000 ms (local certificate)" in text
    md_rows = compare_report._table_rows(rows)
    assert md_rows[0][3] == "7.0 ± 2.8 [2/2 runs]" and md_rows[2][8] == "2/2"


def test_aggregate_counts_undefined_k_stop():
    case = Case("c1", "sc2", (("n_robots", 3),))
    records = [
        _record("c1", "apf", 0, k_stop=120),
        _record("c1", "apf", 1),
        _record("c1", "cbf", 0),
        _record("c1", "cbf", 1),
    ]
    apf, cbf = aggregate([case], records)
    assert (apf["k_stop_n"], apf["k_stop_mean"]) == (1, 120.0) and math.isnan(apf["k_stop_std"])
    assert cbf["k_stop_n"] == 0 and math.isnan(cbf["k_stop_mean"])
    # distance to k_stop only counts the run that reached k_stop
    assert apf["distance_to_k_stop_n"] == 1 and cbf["distance_to_k_stop_n"] == 0
    text = findings([apf, cbf], 0.135)
    assert "c1 (reached 1% only with APF only)" in text
    assert "no case reached 1% in both modes." in text


def test_modes_subset_and_bad_modes(tmp_path):
    specs = compare.comparison_specs([sc2_case(2)], [0, 1], 10, modes=("cbf-local",))
    assert [s.id for s in specs] == ["sc2-n2-cbf-local-s0", "sc2-n2-cbf-local-s1"]
    for bad in ((), ("cbf", "cbf"), ("nope",)):
        with pytest.raises(ValueError, match="modes must be distinct values"):
            compare.comparison_specs([sc2_case(2)], [0], 10, modes=bad)


def test_failed_run_leaves_no_output(tmp_path, monkeypatch):
    def boom(spec):
        raise RuntimeError(f"simulated failure of {spec.id}")

    monkeypatch.setattr(compare, "execute", boom)
    out = tmp_path / "nested" / "cmp"
    with pytest.raises(compare.RunFailure, match="simulated failure"):
        compare_safety(out, cases=[sc2_case(2)], seeds=[0], jobs=1, max_iterations=10)
    assert not (tmp_path / "nested").exists()


def test_bad_inputs_raise(tmp_path):
    with pytest.raises(ValueError, match="at least one seed"):
        compare_safety(tmp_path / "a", cases=CASES, seeds=[])
    with pytest.raises(ValueError, match="unique"):
        compare_safety(tmp_path / "a", cases=[sc2_case(2), sc2_case(2)], seeds=[0])
    with pytest.raises(ValueError, match="bogus"):
        compare_safety(tmp_path / "a", cases=[Case("x", "sc2", (("bogus", 1),))], seeds=[0])
    with pytest.raises(ValueError, match="jobs"):
        list(compare.iter_runs([], 0))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(ValueError, match="not empty"):
        compare_safety(tmp_path / "full", cases=CASES, seeds=[0], max_iterations=10)
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["compare-safety", "--seeds", "0"],
        ["compare-safety", "--bogus"],
        ["compare-safety", "--jobs", "two"],
        ["compare-safety", "--modes", "cbf,bogus"],
        ["compare-safety", "--modes", "cbf,cbf"],
    ],
)
def test_cli_bad_input_is_one_line_exit_2(capsys, tmp_path, argv):
    rc = cli.main([*argv, "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("rps-pivot: error:")
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_report_helpers():
    assert fmt_mean_std(1.23456, 0.5, 2) == "1.23 ± 0.50"
    assert fmt_mean_std(1.0, math.nan, 1) == "1.0"
    assert fmt_mean_std(math.nan, math.nan, 1) == "—"
    assert markdown_table(["a", "b"], [[1, "x|y"]]) == "| a | b |\n|---|---|\n| 1 | x\\|y |\n"
    with pytest.raises(ValueError, match="2 cells, header has 1"):
        markdown_table(["a"], [[1, 2]])


def test_a_run_on_the_hardware_model_reports_true_pose_margins():
    from robotarium_shim._sim.hardware import GTernalModel
    from rps_pivot.studies.compare import comparison_specs, execute, study_hardware

    model = study_hardware("gternal")
    assert model == GTernalModel(compute_time=0.0) and study_hardware("off") is None
    specs = comparison_specs([sc2_case(2)], [0], 40, modes=("cbf",), hardware=model, variant="hw")
    assert specs[0].id == "sc2-n2-cbf-s0-hw" and specs[0].hardware is model
    on = execute(specs[0]).record
    off = execute(comparison_specs([sc2_case(2)], [0], 40, modes=("cbf",))[0]).record
    assert on["hardware"]["gain_sigma_v"] == 0.1 and "hardware" not in off
    for rec in (on, off):
        s = rec["summary"]
        assert 0.135 < s["min_collision_distance"] < 3 and 0 < s["min_wall_margin"] < 1.6
        assert 0.0 <= s["coverage"] <= 1.0
    # the same seed on the model: other motion than the exact simulator
    assert on["summary"]["distance_total"] != off["summary"]["distance_total"]


def test_collision_distance_is_between_the_points_ahead_of_the_poses():
    # two robots 0.185 m apart: facing each other their collision centres (0.025 m ahead) are
    # 0.135 m apart, facing away 0.235 m, side by side 0.185 m
    facing = [[[-0.0925, 0.0925], [0.0, 0.0], [0.0, np.pi]]]
    away = [[[-0.0925, 0.0925], [0.0, 0.0], [np.pi, 0.0]]]
    side = [[[-0.0925, 0.0925], [0.0, 0.0], [np.pi / 2, np.pi / 2]]]
    poses = np.array(facing + away + side)
    got = compare_report.collision_distance(poses, 0.025)
    np.testing.assert_allclose(got, [0.135, 0.235, 0.185], rtol=0, atol=1e-12)
