"""Parameter sweeps: spec validation, local and Dask backends, resumption after a kill, tables."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy import stats

from rps_pivot.studies import sweep, sweep_plots, sweep_records
from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS, run_sweep
from rps_pivot.studies.sweep_spec import load_spec, parse_spec

SMALL = """
[sweep]
scenario = "sc2"
seeds = 2
[sweep.base]
max_iterations = 200
[grid]
n_robots = [2, 3]
"""


def _cli_prefix() -> list[str]:
    """The `rps-pivot` entry point (or the module's own main if cli.py lacks the command)."""
    from rps_pivot import cli

    if "sweep" in getattr(cli, "COMMANDS", {}):
        code = "import sys; from rps_pivot.cli import main; sys.exit(main())"
        return [sys.executable, "-c", code, "sweep"]
    return [sys.executable, "-m", "rps_pivot.studies.sweep"]


def _cli(*args: str | Path, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*_cli_prefix(), *map(str, args)], capture_output=True, text=True, timeout=120, **kwargs
    )


def _write(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _strip(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_CLOCK_FIELDS}


def _records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))}


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory) -> tuple[sweep.SweepSpec, Path, sweep.SweepReport]:
    folder = tmp_path_factory.mktemp("small")
    spec = load_spec(_write(folder, SMALL))
    out = folder / "out"
    report = run_sweep(spec, out, jobs=2, progress=False)
    return spec, out, report


# ---------------------------------------------------------------------------------------------
# spec


def test_spec_expands_grid_times_seeds_with_base_and_controller_keys():
    spec = parse_spec(
        {
            "sweep": {
                "scenario": "sc2",
                "seeds": [3, 5],
                "base": {"max_iterations": 300, "controller": {"pivot_bearing_noise": 0.02}},
            },
            "grid": {"n_robots": [2, 4, 6], "controller.pivot_range_noise": [0.0, 0.01]},
        }
    )
    jobs = spec.jobs()
    assert len(jobs) == 3 * 2 * 2
    assert len({j.id for j in jobs}) == len(jobs)
    assert [j.id for j in spec.jobs()] == [j.id for j in jobs]  # stable
    seen = {(j.scenario.n_robots, j.scenario.controller.pivot_range_noise, j.seed) for j in jobs}
    assert seen == {(n, r, s) for n in (2, 4, 6) for r in (0.0, 0.01) for s in (3, 5)}
    for job in jobs:
        assert job.scenario.max_iterations == 300
        assert job.scenario.controller.pivot_bearing_noise == 0.02
        assert job.scenario.shape == "circle"  # the sc2 preset
        assert job.config["seed"] == job.seed
        assert job.id.startswith(f"sc2_n_robots={job.scenario.n_robots}_")
    # a count of seeds means 0..count-1
    counted = parse_spec({"sweep": {"scenario": "sc1", "seeds": 4}})
    assert [j.seed for j in counted.jobs()] == [0, 1, 2, 3]


def test_job_id_changes_with_any_config_value():
    a = parse_spec({"sweep": {"scenario": "sc2", "base": {"resolution": 0.01}}}).jobs()[0]
    b = parse_spec({"sweep": {"scenario": "sc2", "base": {"resolution": 0.02}}}).jobs()[0]
    assert a.id != b.id
    assert a.id.split("_")[:-1] == b.id.split("_")[:-1]  # same readable prefix


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"sweep": {"scenario": "sc2"}, "gird": {}}, r"unknown key\(s\) \['gird'\]"),
        ({"sweep": {"scenario": "sc2", "seed": 3}}, r"unknown key\(s\) \['seed'\] in \[sweep\]"),
        ({"sweep": {"scenario": "sc9"}}, "scenario must be one of .* got 'sc9'"),
        ({"grid": {"n_robots": [2]}}, r"needs a \[sweep\] table"),
        ({"sweep": {"scenario": "sc2", "seeds": 0}}, "seeds must be a count in 1..100000"),
        ({"sweep": {"scenario": "sc2", "seeds": [1, -1]}}, "seeds must be .* got \\[1, -1\\]"),
        ({"sweep": {"scenario": "sc2", "base": {"n_robot": 3}}}, r"\['n_robot'\]"),
        (
            {"sweep": {"scenario": "sc2", "base": {"controller": {"gain": 1.0}}}},
            r"unknown key\(s\) \['gain'\] in .*controller",
        ),
        ({"sweep": {"scenario": "sc2"}, "grid": {"n_robots": []}}, "n_robots is an empty list"),
        ({"sweep": {"scenario": "sc2"}, "grid": {"n_robots": 4}}, "n_robots must be a list"),
        ({"sweep": {"scenario": "sc2"}, "grid": {"robots": [2]}}, "'robots' is not a Scenario"),
        (
            {"sweep": {"scenario": "sc2"}, "grid": {"controller.gain": [1]}},
            "'gain' is not a ControllerParams field",
        ),
        ({"sweep": {"scenario": "sc2"}, "grid": {"seed": [1, 2]}}, "'seed' cannot be swept"),
        ({"sweep": {"scenario": "sc2"}, "grid": {"n_robots": [2, 2]}}, "repeated values"),
        (
            {"sweep": {"scenario": "sc2"}, "grid": {"n_robots": [2, 1]}},
            "grid cell n_robots=1: n_robots must be an integer in 2..50",
        ),
        (
            {"sweep": {"scenario": "sc2"}, "grid": {"shape": ["circle", "star"]}},
            "grid cell shape='star': shape must be one of",
        ),
        (
            {"sweep": {"scenario": "sc2"}, "grid": {"controller.pivot_range_noise": [-0.1]}},
            "pivot_range_noise=-0.1: pivot_range_noise must be a finite number >= 0",
        ),
        (  # a TypeError inside the config check still comes out as a ValueError naming the cell
            {"sweep": {"scenario": "sc2"}, "grid": {"packing_heading": ["north"]}},
            "grid cell packing_heading='north'",
        ),
        ({"sweep": {"scenario": "sc2", "base": {"safety": "none"}}}, r"\[sweep\] base: safety"),
        (
            {
                "sweep": {"scenario": "sc2", "base": {"controller": 3}},
                "grid": {"controller.d": [0.3]},
            },
            "controller must be a table",
        ),
    ],
)
def test_bad_specs_raise_value_errors_naming_the_problem(data, match):
    with pytest.raises(ValueError, match=match):
        parse_spec(data)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (SMALL.replace("[grid]", "[grid]\nn_robts = [2]"), "n_robts"),
        (SMALL.replace("[2, 3]", "[2, 99]"), "n_robots=99"),
        (SMALL.replace("[2, 3]", "[]"), "empty list"),
        ("[sweep\nscenario=", "not valid TOML"),
    ],
)
def test_cli_spec_errors_are_one_stderr_line_exit_2(tmp_path, text, needle):
    proc = _cli(_write(tmp_path, text), "--out", tmp_path / "out", "--quiet")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()  # validation happens before anything is written


# ---------------------------------------------------------------------------------------------
# statistics


def test_describe_matches_textbook_t_interval():
    d = sweep_records.describe([1.0, 2.0, 3.0])
    assert d["n"] == 3 and d["mean"] == 2.0 and d["std"] == pytest.approx(1.0, abs=1e-15)
    # t_{0.975, 2} = 4.3027 (printed t tables), half-width t * s / sqrt(n)
    assert d["ci95_high"] - 2.0 == pytest.approx(4.3027 / math.sqrt(3), rel=2e-5)
    assert d["ci95_low"] == pytest.approx(4.0 - d["ci95_high"], rel=1e-14)
    one = sweep_records.describe([5.0])
    assert one["mean"] == 5.0 and math.isnan(one["std"]) and math.isnan(one["ci95_low"])
    assert sweep_records.describe([])["n"] == 0


# ---------------------------------------------------------------------------------------------
# local backend, records and table


def test_local_sweep_writes_one_record_per_job(small_sweep):
    spec, out, report = small_sweep
    assert (report.total, report.skipped, report.computed, report.failed) == (4, 0, 4, {})
    records = _records(out)
    assert sorted(records) == sorted(j.id for j in spec.jobs())
    for job in spec.jobs():
        rec = records[job.id]
        assert rec["id"] == job.id and rec["seed"] == job.seed
        assert rec["cell"] == dict(job.cell)
        assert rec["config"] == job.config
        assert rec["summary"]["n_robots"] == job.scenario.n_robots
        iterations = rec["summary"]["iterations"]
        assert 0 < iterations <= 200
        k = rec["area_curve"]["k"]
        assert k[0] == 0 and k[-1] == iterations - 1
        assert np.all(np.diff(k[:-1]) == sweep.AREA_EVERY)
        area = np.asarray(rec["area_curve"]["area"])
        assert np.all(np.diff(area) <= 1e-12)  # spill is only ever removed
        assert area[0] <= rec["summary"]["a0"] + 1e-12
    assert not list((out / "runs").glob(".*.tmp"))


def test_results_csv_matches_recomputation_from_records(small_sweep):
    _, out, _ = small_sweep
    rows = sweep_plots.read_table(out / "results.csv")
    records = list(_records(out).values())
    assert [r["n_robots"] for r in rows] == [2.0, 3.0]
    metrics = ["k_stop", "distance_total", "overlap_ratio", "min_distance", "completed"]
    for row in rows:
        group = [r for r in records if r["cell"]["n_robots"] == row["n_robots"]]
        assert row["n_runs"] == len(group) == 2
        for m in metrics:
            values = [float(r["summary"][m]) for r in group if r["summary"][m] is not None]
            assert row[f"{m}_n"] == len(values)
            if not values:
                assert math.isnan(row[f"{m}_mean"])
                continue
            mean, std = np.mean(values), np.std(values, ddof=1)
            half = stats.t.ppf(0.975, len(values) - 1) * std / math.sqrt(len(values))
            assert row[f"{m}_mean"] == pytest.approx(mean, rel=1e-12, abs=1e-12)
            assert row[f"{m}_std"] == pytest.approx(std, rel=1e-12, abs=1e-12)
            assert row[f"{m}_ci95_low"] == pytest.approx(mean - half, rel=1e-12, abs=1e-12)
            assert row[f"{m}_ci95_high"] == pytest.approx(mean + half, rel=1e-12, abs=1e-12)
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["n_robots", "n_runs"]
    assert not any(h.startswith(("seed_", "n_robots_")) for h in header)  # config echoes


def test_rerun_skips_stored_runs_and_recomputes_a_corrupt_one(small_sweep, tmp_path):
    spec, src, _ = small_sweep
    out = tmp_path / "out"
    shutil.copytree(src, out)
    ids = [j.id for j in spec.jobs()]
    broken = out / "runs" / f"{ids[1]}.json"
    original = json.loads(broken.read_text())
    broken.write_text(broken.read_text()[:100])  # a partial file
    (out / "runs" / f".{ids[2]}.json.abc.tmp").write_text("{")  # a kill's leftovers
    (out / ".results.csv.abc.tmp").write_text("n_robots,")
    before = {i: os.stat(out / "runs" / f"{i}.json") for i in ids if i != ids[1]}
    report = run_sweep(spec, out, jobs=1, progress=False)
    assert (report.skipped, report.computed) == (3, 1)
    for i, st in before.items():
        now = os.stat(out / "runs" / f"{i}.json")
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns)
    redone = json.loads(broken.read_text())
    assert _strip(redone["summary"]) == _strip(original["summary"])  # deterministic
    assert not list((out / "runs").glob(".*.tmp")) and not list(out.glob(".*.tmp"))


def test_dask_local_cluster_gives_the_same_runs_as_local_processes(small_sweep, tmp_path):
    spec, local_out, _ = small_sweep
    out = tmp_path / "dask"
    report = run_sweep(spec, out, dask_local=2, progress=False)
    assert (report.computed, report.failed) == (4, {})
    local, dask = _records(local_out), _records(out)
    assert sorted(local) == sorted(dask)
    for jid in local:
        assert _strip(dask[jid]["summary"]) == _strip(local[jid]["summary"])
        assert dask[jid]["area_curve"] == local[jid]["area_curve"]
        assert dask[jid]["config"] == local[jid]["config"]


def test_backend_options_are_validated(small_sweep, tmp_path):
    spec, _, _ = small_sweep
    with pytest.raises(ValueError, match="jobs must be an integer >= 1, got 0"):
        run_sweep(spec, tmp_path, jobs=0)
    with pytest.raises(ValueError, match="either scheduler or dask_local"):
        run_sweep(spec, tmp_path, scheduler="tcp://127.0.0.1:1", dask_local=1)


# ---------------------------------------------------------------------------------------------
# CLI: kill and resume, aggregate-only, plots


def test_sigkill_mid_sweep_loses_no_finished_run(tmp_path):
    text = SMALL.replace("[2, 3]", "[2, 3, 4]").replace("200", "300")
    path = _write(tmp_path, text)
    spec = load_spec(path)
    out = tmp_path / "out"
    runs = out / "runs"
    proc = subprocess.Popen(
        [*_cli_prefix(), str(path), "--out", str(out), "--jobs", "2", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 90
        while not (runs.exists() and list(runs.glob("*.json"))):
            assert proc.poll() is None, "the sweep ended before any run was stored"
            assert time.monotonic() < deadline, "no run finished in 90 s"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    done = {p.stem: os.stat(p) for p in runs.glob("*.json")}
    assert 1 <= len(done) < len(spec.jobs())
    for p in runs.glob("*.json"):
        assert json.loads(p.read_text())["id"] == p.stem  # every stored file is whole

    resumed = _cli(path, "--out", out, "--jobs", "2", "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    n = len(spec.jobs())
    expected = f"sweep: {n} runs: {len(done)} skipped, {n - len(done)} computed, 0 failed"
    assert expected in resumed.stdout
    for jid, st in done.items():
        now = os.stat(runs / f"{jid}.json")
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns)
    assert sorted(_records(out)) == sorted(j.id for j in spec.jobs())
    assert not list(runs.glob(".*.tmp"))
    rows = sweep_plots.read_table(out / "results.csv")
    assert [r["n_runs"] for r in rows] == [2, 2, 2]


def test_aggregate_only_rebuilds_the_table_and_writes_plots(small_sweep, tmp_path):
    _, src, _ = small_sweep
    out = tmp_path / "out"
    shutil.copytree(src, out)
    (out / "results.csv").unlink()
    path = _write(tmp_path, SMALL)
    proc = _cli(path, "--out", out, "--aggregate-only", "--plots")
    assert proc.returncode == 0, proc.stderr
    assert f"aggregated 4 of 4 runs -> {out / 'results.csv'}" in proc.stdout
    assert (out / "results.csv").read_text() == (src / "results.csv").read_text()
    for name in ("coverage.png", "k_stop.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"plot: {out / name}" in proc.stdout

    empty = _cli(path, "--out", tmp_path / "nothing", "--aggregate-only")
    assert empty.returncode == 2
    assert len(empty.stderr.strip().splitlines()) == 1
    assert "no finished runs" in empty.stderr


def test_k_stop_plot_draws_the_table_means_and_table_i():
    rows = [
        {"n_robots": n, "n_runs": 3, "k_stop_n": k_n, "k_stop_mean": m, "k_stop_std": 1.0}
        | {"k_stop_ci95_low": m - 10, "k_stop_ci95_high": m + 20}
        for n, k_n, m in [(6.0, 3, 2000.0), (2.0, 3, 7000.0), (11.0, 0, math.nan)]
    ]
    fig = sweep_plots.plot_k_stop(rows, table_i={2: {"k_stop": 7662}, 6: {"k_stop": 2247}})
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    sweep_line, paper_line = ax.lines[0], ax.lines[-1]
    np.testing.assert_array_equal(sweep_line.get_xdata(), [2.0, 6.0])  # sorted; N=11 left out
    np.testing.assert_array_equal(sweep_line.get_ydata(), [7000.0, 2000.0])
    np.testing.assert_array_equal(paper_line.get_ydata(), [7662, 2247])
    with pytest.raises(ValueError, match="no column 'n_robots'"):
        sweep_plots.plot_k_stop([{"shape": "circle", "n_runs": 1, "k_stop_mean": 1.0}])


def test_grid_cells_colour_completion_and_write_k_stop():
    a, b = "controller.pivot_range_noise+controller.neighbour_range_noise", "controller.x"
    rows = [
        {"n_robots": n, a: ra, b: rb, "n_runs": 10, "completed_mean": c, "k_stop_n": kn}
        | {"k_stop_mean": k, "too_close_steps_mean": tc}
        for n, ra, rb, c, kn, k, tc in [
            (6.0, 0.0, 0.0, 1.0, 10, 1239.4, 0.0),
            (6.0, 0.0, 0.1, 0.5, 5, 1500.0, 0.0),
            (6.0, 0.05, 0.0, 0.0, 0, math.nan, 2.0),
            (16.0, 0.0, 0.0, 1.0, 10, 690.0, 0.0),
        ]
    ]
    fig = sweep_plots.plot_grid_cells(rows, keys=[a, b])
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["n_robots = 6", "n_robots = 16"]
    rate = panels[0].images[0].get_array()
    np.testing.assert_array_equal(rate.filled(np.nan)[:, 0], [1.0, 0.0])  # rows: range noise
    assert rate[0, 1] == 0.5 and np.ma.is_masked(panels[1].images[0].get_array()[1, 1])
    texts = {t.get_text() for t in panels[0].texts}
    assert texts == {"1239", "1500", "-\n2 close"}
    assert panels[0].get_ylabel() == "pivot_range_noise" and panels[0].get_xlabel() == "x"
    with pytest.raises(ValueError, match="two grid keys"):
        sweep_plots.plot_grid_cells(rows, keys=[a])


def test_coverage_curves_are_normalised_and_padded(small_sweep):
    spec, out, _ = small_sweep
    records = sweep.load_records(spec, out)
    k, curves = sweep_plots.coverage_curves(records)
    assert k[0] == 0 and np.all(np.diff(k)[:-1] == sweep.AREA_EVERY)
    assert k[-1] == max(r["area_curve"]["k"][-1] for r in records)  # every k, the last too
    assert curves.shape == (4, k.size)
    assert np.all(curves <= 1.0 + 1e-12) and np.all(curves >= 0.0)
    assert np.all(np.diff(curves, axis=1) <= 1e-12)
    fig = sweep_plots.plot_coverage(records, spec.grid_keys)
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert labels[:2] == ["n_robots=2 (n=2)", "n_robots=3 (n=2)"]
