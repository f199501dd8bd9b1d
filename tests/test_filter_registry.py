"""Safety filters are registered by name: a fourth one runs a mission without any change to
``rps_pivot/mission``, and the built-in ones keep their counts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rps_pivot.model import filter_registry
from rps_pivot.model.config import ScenarioConfig
from rps_pivot.model.filter_registry import filter_names, make_filter, register_filter
from rps_pivot.model.filters import FilterSetup, FilterStep
from rps_pivot.studies.scenarios import run_local, scenario_config


class Brake:
    """A trivial filter: every planet moves at half its nominal command; counts its calls."""

    def __init__(self, setup: FilterSetup) -> None:
        self.calls = 0
        self.sent_to: list[int] = []

    def certify(self, step: FilterStep) -> np.ndarray:
        self.calls += 1
        out = step.dxu.copy()
        out[:, 1:] *= 0.5
        return out

    def sent(self, dxu: np.ndarray, robots: np.ndarray) -> None:
        self.sent_to = robots.tolist()

    def counts(self) -> dict[str, int | None]:
        return {"qp_failures": 0}


def test_a_fourth_filter_registers_and_runs_a_mission(monkeypatch):
    monkeypatch.setattr(filter_registry, "REGISTERED", {})
    register_filter("brake", Brake)
    assert filter_names() == ("apf", "cbf", "cbf-local", "brake")
    cfg = dataclasses.replace(scenario_config("sc2", n_robots=3, seed=1), max_iterations=60)
    braked = run_local(dataclasses.replace(cfg, safety="brake"))
    plain = run_local(dataclasses.replace(cfg, safety="apf"))
    # half the commanded speed of every planet
    ratio = braked.summary["distance_total"] / plain.summary["distance_total"]
    assert 0.3 < ratio < 0.8  # slower: a shorter way (the start-up drive is not filtered)
    assert braked.summary["qp_failures"] == 0 and braked.summary["local_qp_failures"] is None


def test_registering_checks_the_name_and_the_factory(monkeypatch):
    monkeypatch.setattr(filter_registry, "REGISTERED", {})
    with pytest.raises(ValueError, match="built-in"):
        register_filter("cbf", Brake)
    with pytest.raises(ValueError, match="callable"):
        register_filter("odd", 3)
    with pytest.raises(ValueError, match="unknown safety mode 'nope'"):
        make_filter("nope", FilterSetup(None, (0, 1, 0, 1), 0.033, 1))
    with pytest.raises(ValueError, match="safety must be one of"):
        ScenarioConfig(safety="nope")


def test_the_cbf_filter_needs_the_solver():
    with pytest.raises(ValueError, match="solve_qp"):
        make_filter("cbf", FilterSetup(None, (-1.5, 1.5, -1.5, 1.5), 0.033, 2))
