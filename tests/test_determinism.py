"""Determinism: the same config and seed give the same run, twice in a process and in another
process; a RunResult survives save and load. (Behaviour across changes is judged by statistics:
tests/test_statistics.py.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rps_pivot.model.config import Fault, ObstacleEvent, to_mapping
from rps_pivot.model.metrics import RunResult, jsonable
from rps_pivot.studies.scenarios import run_local, scenario_config
from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS, WALL_CLOCK_SERIES

ROOT = Path(__file__).resolve().parent.parent

#: An obstacle and a fault early in a short run (sc4's obstacle, sc3's coverage fault)
EVENTS = {
    "obstacles": (ObstacleEvent(150, (((0.25, -0.45), (0.5, -0.2)),)),),
    "faults": (Fault("coverage", robot=2, start=100, end=250),),
}
#: Short runs that reach the certificate, the sweep, faults and obstacles: (preset, overrides)
CASES = [
    ("sc2", {"n_robots": 6, "profile": "paper", "seed": 3, "max_iterations": 400}),
    ("sc4", {"seed": 1, "max_iterations": 300, **EVENTS}),
]


def _summary(result: RunResult) -> dict:
    return {k: v for k, v in jsonable(result.summary).items() if k not in WALL_CLOCK_FIELDS}


def _assert_same_run(a: RunResult, b: RunResult) -> None:
    assert _summary(a) == _summary(b)
    assert sorted(a.series) == sorted(b.series)
    for name in set(a.series) - set(WALL_CLOCK_SERIES):
        np.testing.assert_array_equal(a.series[name], b.series[name], err_msg=name)
    assert jsonable(a.events) == jsonable(b.events)
    assert jsonable(a.config) == jsonable(b.config)


@pytest.mark.parametrize(("name", "overrides"), CASES, ids=[c[0] for c in CASES])
def test_the_same_seed_gives_the_same_run_twice_in_a_process(name, overrides):
    config = scenario_config(name, **overrides)
    first, second = run_local(config), run_local(config)
    _assert_same_run(first, second)
    assert first.series["poses"].shape[0] == overrides["max_iterations"]


def test_another_seed_gives_another_run():
    name, overrides = CASES[0]
    first = run_local(scenario_config(name, **{**overrides, "max_iterations": 50}))
    other = run_local(scenario_config(name, **{**overrides, "max_iterations": 50, "seed": 4}))
    assert not np.array_equal(other.series["poses"], first.series["poses"])


def test_the_same_seed_gives_the_same_run_in_another_process(tmp_path):
    """A fresh interpreter (its own imports, kernels compiled or loaded anew) saves the run;
    the saved run is this process's, series and summary."""
    name, overrides = CASES[0]
    config = scenario_config(name, **overrides)
    code = (
        "import json, sys\n"
        "from rps_pivot.model.config import scenario_from_mapping\n"
        "from rps_pivot.studies.scenarios import run_local\n"
        "config = scenario_from_mapping(json.loads(sys.argv[1]), where='test')\n"
        "run_local(config).save(sys.argv[2])\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    mapping = json.dumps(jsonable(to_mapping(config)))
    done = subprocess.run(
        [sys.executable, "-c", code, mapping, str(tmp_path / "run")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    there = RunResult.load(tmp_path / "run")
    here = run_local(config)
    assert _summary(there) == _summary(here)
    assert sorted(there.series) == sorted(here.series)
    for name in set(here.series) - set(WALL_CLOCK_SERIES):
        np.testing.assert_array_equal(there.series[name], here.series[name], err_msg=name)


def test_run_result_save_load_round_trips(tmp_path):
    config = scenario_config("sc4", seed=2, max_iterations=300, **EVENTS)
    result = run_local(config, snapshot_every=100)
    assert result.events and len(result.snapshots) >= 2  # the obstacle's event, snapshots
    back = RunResult.load(result.save(tmp_path / "run"))
    assert back.summary == jsonable(result.summary)
    assert back.config == jsonable(result.config)
    assert back.events == jsonable(result.events)
    assert sorted(back.series) == sorted(result.series)
    for name, values in result.series.items():
        np.testing.assert_array_equal(back.series[name], values, err_msg=name)
        assert back.series[name].dtype == np.asarray(values).dtype, name
    assert sorted(back.snapshots) == sorted(result.snapshots)
    for k, snap in result.snapshots.items():
        np.testing.assert_array_equal(back.snapshots[k], snap)
    # and again: what was loaded saves to the same files
    again = RunResult.load(back.save(tmp_path / "again"))
    assert (tmp_path / "again" / "summary.json").read_text() == (
        tmp_path / "run" / "summary.json"
    ).read_text()
    assert again.summary == back.summary
