"""Each phase of one mission step (rps_pivot.mission.loop), checked on a small built state."""

import contextlib
import math

import numpy as np
import pytest

from robotarium_shim._sim import alias
from robotarium_shim._sim.settings import use_settings
from rps_pivot.mission.commands import WHEEL_MARGIN, wheel_speeds
from rps_pivot.mission.loop import PIVOT, CoverageMission
from rps_pivot.model.config import Fault, ObstacleEvent
from rps_pivot.model.messages import COVER, Command, Report
from rps_pivot.model.metrics import STOP_FRACTION
from rps_pivot.model.modes import Mode
from rps_pivot.model.safety import CentralFilter
from rps_pivot.model.sensing import FAILED_SIGNAL, PIVOT_SIGNAL, DistanceSensors
from rps_pivot.studies.scenarios import scenario_config


def gathered_report(sender: int) -> Report:
    return Report(sender, int(Mode.TO_PIVOT), at_pivot=True, spill_in_sight=False, round=0)


@contextlib.contextmanager
def built(**overrides):
    """A mission on the shim, its Robotarium and the loop's state before the first step."""
    config = scenario_config("sc2", **{"n_robots": 4, "max_iterations": 50, **overrides})
    alias.install()
    with use_settings(arena=config.arena, fast=True):
        mission = CoverageMission(config)
        r = mission.make_robotarium(skip_initialization=True)
        yield mission, r, mission.start(r)


class Wheels:
    """Stands in for the Robotarium at the actuate phase: keeps what is sent."""

    MAX_WHEEL_VELOCITY, WHEEL_RADIUS, BASE_LENGTH = 12.5, 0.016, 0.11

    def __init__(self):
        self.sent, self.steps = None, 0

    def set_velocities(self, ids, dxu):
        self.sent = (np.asarray(ids), np.array(dxu))

    def step(self):
        self.steps += 1


def test_start_reads_the_robot_facts_from_the_robotarium():
    with built() as (mission, r, st):
        sensors = mission.observer.sensors
        np.testing.assert_array_equal(sensors.mounts, np.asarray(r.DISTANCE_SENSORS_ORIENTATION).T)
        assert sensors.center_offset == r.CENTER_OFFSET
        assert st.capacity == pytest.approx(mission.config.processing_capacity * r.TIME_STEP)
        assert st.wheels == (r.MAX_WHEEL_VELOCITY, r.WHEEL_RADIUS, r.BASE_LENGTH)
        assert st.modes.tolist() == [PIVOT_SIGNAL] + [int(Mode.DEPLOY)] * 3
        assert st.signals[PIVOT] == PIVOT_SIGNAL and not st.active.any()
        assert isinstance(st.safety, CentralFilter)  # sc2 is certified ("cbf")


def test_record_sweeps_within_capacity_and_stores_the_step():
    with built() as (mission, r, st):
        x = r.get_poses()
        a0 = mission.world.remaining_area()
        assert mission.record(st, x, r) == pytest.approx(a0)  # no motion yet: nothing swept
        np.testing.assert_array_equal(st.prev, x)
        # every planet drives 2 cm ahead, cleaning
        moved = x.copy()
        moved[0, 1:] += 0.02 * np.cos(x[2, 1:])
        moved[1, 1:] += 0.02 * np.sin(x[2, 1:])
        st.active[1:] = True
        st.k = 1
        area = mission.record(st, moved, r)
        cleaned = st.rec.cleaned_by[-1]
        assert cleaned[PIVOT] == 0.0 and (cleaned[1:] <= st.capacity * (1 + 1e-12)).all()
        assert cleaned.sum() > 0
        # A(t) counts a cell below the spill threshold as clean: it drops by at least what the
        # robots removed, and by less than what they removed plus those cells' residue
        assert cleaned.sum() * (1 - 1e-9) <= a0 - area < 1.01 * cleaned.sum()
        rho = np.hypot(moved[0, 1:] - moved[0, 0], moved[1, 1:] - moved[1, 0])
        assert st.comm[1] == pytest.approx(rho.max())
        assert len(st.rec.rows["area"]) == 2


def test_operator_measures_k_stop_and_ends_when_the_team_has_finished():
    with built() as (mission, r, st):
        x = r.get_poses()
        below = 0.5 * STOP_FRACTION * mission.a0
        st.k = 7
        assert mission.operator(st, x, below) is False  # the team is still deploying
        assert st.rounds.k_stop == 7 and st.rounds.k_stop_tiles == [7]
        assert st.rounds.k_converge is None
        st.k = 9
        reports = [gathered_report(i) for i in (1, 2, 3)]
        # every planet says it is gathered in State 2, seeing no spill; the pivot has not heard
        # planet 3 (its report lost), so the packing stays open until it has
        mission.comms.ledger.hear(8, mission.comms.radio.deliver(reports[:2], x, PIVOT))
        assert mission.operator(st, x, below) is False
        mission.comms.ledger.hear(8, mission.comms.radio.deliver(reports[2:], x, PIVOT))
        assert mission.operator(st, x, below) is True
        assert st.rounds.k_converge == 9 and st.rounds.end_reason == "team"
        assert [e["kind"] for e in st.rec.events] == ["k_stop", "tile_done", "converged"]


def test_operator_starts_a_new_round_when_the_team_finishes_above_one_percent():
    with built(operator_rounds=1) as (mission, r, st):
        x = r.get_poses()
        for ctrl in mission.controllers:
            ctrl.memory.mode = Mode.TO_PIVOT
        reports = [gathered_report(i) for i in (1, 2, 3)]
        mission.comms.ledger.hear(0, mission.comms.radio.deliver(reports, x, PIVOT))
        assert mission.operator(st, x, 0.5 * mission.a0) is False
        assert st.rounds.ops["new_round"] == 1 and st.rounds.rounds == 2
        # the pivot's beacon carries the new round: the planets hear it and deploy again
        assert mission.comms.command == Command(1, COVER) and mission.comms.ledger.round == 1
        mission.comms.beacon(mission.controllers, x)
        assert all(c.mode == Mode.DEPLOY for c in mission.controllers)  # Algorithm 1 again
        assert mission.comms.radio.counts.commands_delivered == 3


def test_sense_applies_faults_and_observes_every_planet():
    faults = (Fault("sensing", robot=1, start=0), Fault("mobility", robot=2, start=0))
    with built(faults=faults) as (mission, r, st):
        obs, distances, frozen, no_clean = mission.sense(st, r.get_poses(), r)
        assert obs.robots.tolist() == [1, 2, 3] and distances is None
        assert obs.vision_ok.tolist() == [False, True, True]
        assert not obs.vision_spill[0].any()
        assert frozen.tolist() == [False, False, True, False] and not no_clean.any()
        assert mission.controllers[1].mode == Mode.STOPPED
        assert st.rec.events == [{"k": 0, "kind": "mobility_failure", "robot": 2}]


def test_sense_lets_an_obstacle_appear_and_shrinks_the_reachable_area():
    event = ObstacleEvent(0, (((0.25, -0.45), (0.5, -0.2)),))
    with built(obstacles=(event,)) as (mission, r, st):
        a0 = mission.a0
        obs, distances, _, _ = mission.sense(st, r.get_poses(), r)
        assert st.obstacles_on.all() and distances.shape == (7, 4)
        assert 0 < mission.a0 < a0 and st.rounds.a0_tile == mission.a0
        assert obs.sensors is mission.observer.sensors
        assert st.rec.events[0]["kind"] == "obstacle"


def test_decide_gives_commands_modes_and_signals_and_holds_failed_robots():
    with built(faults=(Fault("mobility", robot=2, start=0),)) as (mission, r, st):
        x = r.get_poses()
        obs, _, frozen, no_clean = mission.sense(st, x, r)
        dxu, still = mission.decide(st, x, obs, frozen, no_clean)
        assert dxu.shape == (2, 4) and np.isfinite(dxu).all()
        assert still.tolist() == [False, False, True, False]
        np.testing.assert_array_equal(dxu[:, 2], [0.0, 0.0])
        assert st.modes[2] == int(Mode.STOPPED) and st.signals[2] == FAILED_SIGNAL
        assert st.signals[PIVOT] == PIVOT_SIGNAL and not st.active[PIVOT]
        assert st.mode_time.sum() == 4  # one step counted for every robot
        assert np.hypot(*dxu[:, [1, 3]]).max() > 0  # live planets deploy


def _head_on(mission, r, st):
    """Planets 1 and 2 moved 0.2 m apart, driving at each other at full speed."""
    x = r.get_poses()
    x[:, 1] = [0.5, 0.5, 0.0]
    x[:, 2] = [0.7, 0.5, math.pi]
    obs, distances, frozen, no_clean = mission.sense(st, x, r)
    dxu, still = mission.decide(st, x, obs, frozen, no_clean)
    dxu[:, 1:3] = [[0.2, 0.2], [0.0, 0.0]]
    return x, obs, dxu, still, distances


@pytest.mark.parametrize("safety", ["cbf", "cbf-local"])
def test_certify_slows_two_robots_driving_at_each_other(safety):
    with built(safety=safety) as (mission, r, st):
        x, obs, dxu, still, distances = _head_on(mission, r, st)
        safe = mission.certify(st, dxu.copy(), x, obs, still, distances, r)
        assert safe[0, 1] < 0.2 and safe[0, 2] < 0.2
        assert st.qp_time > 0.0


def test_certify_leaves_apf_commands_as_they_are():
    with built(safety="apf") as (mission, r, st):
        x, obs, dxu, still, distances = _head_on(mission, r, st)
        np.testing.assert_array_equal(mission.certify(st, dxu, x, obs, still, distances, r), dxu)


def test_actuate_keeps_the_wheels_within_the_limit_and_steps_once():
    with built() as (mission, r, st):
        x = r.get_poses()
        fake = Wheels()
        st.wheels = (fake.MAX_WHEEL_VELOCITY, fake.WHEEL_RADIUS, fake.BASE_LENGTH)
        dxu = np.array([[0.5, 0.1, 0.0, 0.2], [0.0, 20.0, 1.0, 0.0]])
        obs, *_ = mission.sense(st, x, r)
        mission.actuate(st, dxu, x, obs, fake)
        ids, sent = fake.sent
        assert ids.tolist() == [0, 1, 2, 3] and fake.steps == 1
        peak = np.abs(wheel_speeds(sent, fake.WHEEL_RADIUS, fake.BASE_LENGTH)).max(axis=0)
        assert (peak <= WHEEL_MARGIN * fake.MAX_WHEEL_VELOCITY * (1 + 1e-12)).all()
        np.testing.assert_array_equal(sent[:, 2], dxu[:, 2])  # within the limit: unchanged
        # the curvature of a scaled command is kept
        assert sent[1, 1] / sent[0, 1] == pytest.approx(dxu[1, 1] / dxu[0, 1])


def test_run_is_the_phases_in_turn():
    with built(max_iterations=30) as (mission, r, _):
        result = mission.run(r)
    assert result.summary["iterations"] == 30
    assert result.series["area"].shape == (30,)
    assert result.series["area"][-1] < result.series["area"][0]


def test_distance_sensors_take_the_v2_layout_and_place_the_hits():
    orientation = np.array([[0.05, 0.0], [0.0, 0.06], [0.0, math.pi / 2]])  # (3, K): x, y, heading
    sensors = DistanceSensors.from_orientation(orientation, 0.01)
    np.testing.assert_array_equal(sensors.mounts, orientation.T)
    hits = sensors.hit_points(np.array([0.2, -1.0]))  # the second ray sees nothing
    np.testing.assert_allclose(hits, [[0.05 + 0.01 + 0.2, 0.0]], atol=1e-15)
    with pytest.raises(ValueError, match=r"\(3, K\)"):
        DistanceSensors.from_orientation(orientation.T, 0.01)
