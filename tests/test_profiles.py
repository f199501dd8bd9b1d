"""The two parameter profiles, operator actions (decisions from global truth) and fidelity fixes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rps_pivot.mission.rounds import OPERATOR_ACTIONS
from rps_pivot.model.config import (
    OPERATOR_DEFAULTS,
    ControllerParams,
    ScenarioConfig,
    load_scenario,
    scenario_from_mapping,
)
from rps_pivot.model.control import Mode
from rps_pivot.model.geometry import Packing
from rps_pivot.model.params import PAPER_READING
from rps_pivot.model.perception import perceive
from rps_pivot.model.sensing import ObservationBuilder
from rps_pivot.model.world import SpillWorld
from rps_pivot.studies.scenarios import run_local, scenario_config


def test_profiles_differ_exactly_by_the_paper_reading():
    paper, improved = ControllerParams.profile("paper"), ControllerParams.profile("improved")
    assert improved == ControllerParams()
    diff = {
        f.name
        for f in dataclasses.fields(ControllerParams)
        if getattr(paper, f.name) != getattr(improved, f.name)
    }
    assert diff == set(PAPER_READING)
    assert not paper.capacity_speed and paper.spacing_gap == 0.0
    assert not paper.state_2_3_transitions and not paper.clean_while_deploying
    assert ControllerParams.profile("paper", xi4=2.0).xi4 == 2.0
    with pytest.raises(ValueError, match="profile must be one of"):
        ControllerParams.profile("fast")


def test_scenario_profile_sets_controller_and_operator_defaults(tmp_path):
    paper = ScenarioConfig(profile="paper")
    assert paper.controller == ControllerParams.profile("paper")
    for name, value in OPERATOR_DEFAULTS["paper"].items():
        assert getattr(paper, name) == value
    improved = ScenarioConfig()
    assert improved.profile == "improved" and improved.controller == ControllerParams()
    # no operator in either profile by default: the team ends a packing from its messages
    for name, value in OPERATOR_DEFAULTS["paper"].items():
        assert getattr(improved, name) == value
    assert ScenarioConfig(operator_rounds=2).operator_rounds == 2
    # explicit fields win over the profile
    assert ScenarioConfig(profile="paper", operator_rounds=1).operator_rounds == 1
    # scenario_config and TOML: a [controller] table is applied over the profile's controller
    assert scenario_config("sc2", profile="paper").controller == ControllerParams.profile("paper")
    path = tmp_path / "paper.toml"
    path.write_text('profile = "paper"\nn_robots = 4\n[controller]\nxi4 = 2.0\n')
    cfg = load_scenario(path)
    assert cfg.controller == ControllerParams.profile("paper", xi4=2.0)
    assert cfg.operator_end is False
    # a round trip through the mapping keeps everything
    from rps_pivot.model.config import to_mapping

    assert scenario_from_mapping(to_mapping(cfg)) == cfg
    with pytest.raises(ValueError, match="profile must be one of"):
        scenario_from_mapping({"profile": "strict"})
    with pytest.raises(ValueError, match="operator_rounds"):
        ScenarioConfig(operator_rounds=-1)
    with pytest.raises(ValueError, match="operator_end"):
        ScenarioConfig(operator_end="yes")
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['speed'\]"):
        scenario_from_mapping({"profile": "paper", "controller": {"speed": 1.0}})


def test_min_spill_area_zero_sees_every_spill_cell_and_nothing_else():
    packing = Packing("circle", 1.0)
    raster = np.zeros((300, 300), bool)
    world = SpillWorld((-1.5, 1.5, -1.5, 1.5), raster, packing, 0.01)
    params = ControllerParams(min_spill_area=0.0)
    poses = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 1.0]])
    builder = ObservationBuilder(params.r_vision, params.vision_resolution)

    def seen(spill):
        batch = builder.build(poses, 0, 0.0, spill, world.bounds, 0.01, np.array([0, 1]))
        return bool(perceive(batch, params, "circle", 1.0, 0.0).spill_seen[0])

    assert not seen(raster)  # no spill in sight: nothing is seen
    one = raster.copy()
    one[150, 170] = True  # a single cell under a vision sample (0.2 m ahead, on the grid)
    assert seen(one)


def _transitions(res):
    return {(e["previous"], e["mode"]) for e in res.events if e["kind"] == "mode"}


@pytest.fixture(scope="module")
def small_runs():
    """One small Sc. 2 team (N = 4, r_P = 0.6 m) in each profile."""
    out = {}
    for profile in ("paper", "improved"):
        cfg = scenario_config(
            "sc2", n_robots=4, packing_radius=0.6, seed=1, profile=profile, max_iterations=4000
        )
        out[profile] = run_local(cfg)
    return out


def test_both_profiles_complete_under_the_capacity(small_runs):
    for profile, res in small_runs.items():
        s = res.summary
        assert s["completed"], profile
        assert s["too_close_steps"] == 0
        cap = s["capacity_per_step"]
        assert cap == pytest.approx(0.075 * 0.33 * 0.033, rel=1e-12)
        assert res.series["cleaned_by"].max() <= cap * (1 + 1e-9)
        assert 0.0 < s["capacity_mean"] <= s["capacity_peak"] <= 1.0 + 1e-9
        assert s["capacity_exceeded_steps"] == 0
        assert len(s["distance_by_robot"]) == 4 and s["distance_by_robot"][0] < 0.05
        assert sum(s["distance_to_k_stop_by_robot"][1:]) == pytest.approx(
            s["distance_to_k_stop"], rel=1e-9
        )
        assert set(s["operator_actions"]) == set(OPERATOR_ACTIONS)
    paper = small_runs["paper"].summary
    # the paper profile ends on the robots' own states, with no operator action
    assert paper["end_reason"] == "team" and paper["operator_action_count"] == 0
    assert paper["rounds"] == 1 and paper["profile"] == "paper"


def test_paper_profile_has_only_fig3_transitions(small_runs):
    s2, s3 = Mode.TO_PIVOT.name, Mode.TRACK_PACKING.name  # events name the modes
    paper = _transitions(small_runs["paper"])
    assert (s2, s3) not in paper and (s3, s2) not in paper
    assert (Mode.TRACK_SPILL.name, s2) in paper  # coverage ends through State 4


def test_only_the_improved_profile_cleans_while_deploying(small_runs):
    for profile, res in small_runs.items():
        modes = res.series["modes"][1:, 1:]  # the mode that drove the step into row k
        removed = res.series["cleaned_by"][1:, 1:]
        deploying = removed[modes == int(Mode.DEPLOY)].sum()
        if profile == "paper":
            assert deploying == 0.0
        else:
            assert deploying > 0.01


def test_operator_rounds_are_counted_and_off_by_default():
    """Robots that ignore sightings below 0.2 m^2 end Algorithm 1 with spill left above 1%;
    the operator option (named, off by default) starts new rounds, each counted."""
    out = {}
    for profile, rounds in (("paper", None), ("improved", 2)):
        options = {} if rounds is None else {"operator_rounds": rounds}
        cfg = scenario_config(
            "sc2",
            n_robots=3,
            packing_radius=0.5,
            seed=0,
            profile=profile,
            max_iterations=6000,
            **options,
        )
        ctrl = dataclasses.replace(cfg.controller, min_spill_area=0.2)
        out[profile] = run_local(dataclasses.replace(cfg, controller=ctrl))
    events = [e for e in out["improved"].events if e["kind"] == "round"]
    paper, improved = out["paper"].summary, out["improved"].summary
    for s in (paper, improved):
        assert not s["completed"] and s["final_area"] > 0.01 * s["a0"]
        assert s["end_reason"] == "team"
    assert paper["operator_action_count"] == 0 and paper["rounds"] == 1
    rounds = improved["operator_actions"]["new_round"] + improved["operator_actions"]["stall_round"]
    assert rounds == 2 and improved["rounds"] == 3
    ops = improved["operator_actions"]
    expected = ["new_round"] * ops["new_round"] + ["stall_round"] * ops["stall_round"]
    assert sorted(e["operator"] for e in events) == sorted(expected)
    assert all(e["area"] > 0.01 * improved["a0"] for e in events)
