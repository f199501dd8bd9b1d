"""What the robots tell each other: radio reports within r_comm, drops, the pivot's decisions
from them alone, and no mission code reading another robot's controller state."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Point
from test_control import disc_world, observe, poses_of

from rps_pivot.model.control import PlanetController, PlanetMemory
from rps_pivot.model.messages import (
    COVER,
    HERD,
    MOP_UP,
    Command,
    PivotLedger,
    Radio,
    Report,
    Transmitter,
)
from rps_pivot.model.modes import Mode
from rps_pivot.model.params import ControllerParams

MISSION = Path(__file__).resolve().parents[1] / "rps_pivot" / "mission"
GATHERED = int(Mode.TO_PIVOT)


class Draws:
    """Stands in for the generator: the uniform draws of the radio's drops, in turn."""

    def __init__(self, *values):
        self.values = list(values)

    def random(self, n):
        out, self.values = self.values[:n], self.values[n:]
        return np.array(out)


def gathered(sender, round_=0):
    return Report(sender, GATHERED, at_pivot=True, spill_in_sight=False, round=round_)


def poses(*rho):
    """The pivot at the origin and planets on the x axis at the given distances."""
    return np.array([[0.0, *rho], [0.0] * (len(rho) + 1), [0.0] * (len(rho) + 1)])


def decision(radio, x, reports, k=10):
    ledger = PivotLedger((1, 2), timeout=90)
    ledger.hear(k, radio.deliver(reports, x, 0))
    return ledger.packing_done(k)


def test_the_pivot_ends_the_packing_when_every_planet_reports_gathered():
    radio = Radio(r_comm=1.25)
    assert decision(radio, poses(0.3, 0.25), [gathered(1), gathered(2)])
    assert radio.counts.reports_sent == 2 and radio.counts.reports_delivered == 2


def test_the_decision_changes_when_a_planet_is_beyond_r_comm():
    radio = Radio(r_comm=1.25)
    # planet 2 says the same, but 1.3 m from the pivot its report does not arrive
    assert not decision(radio, poses(0.3, 1.3), [gathered(1), gathered(2)])
    assert radio.counts.reports_out_of_range == 1 and radio.counts.reports_delivered == 1


def test_the_decision_changes_when_a_planet_report_is_dropped():
    # drop rate 0.5: the first draw (0.9) keeps planet 1's report, the second (0.1) drops 2's
    radio = Radio(r_comm=1.25, drop_rate=0.5, rng=Draws(0.9, 0.1))
    assert not decision(radio, poses(0.3, 0.25), [gathered(1), gathered(2)])
    assert radio.counts.reports_dropped == 1 and radio.counts.reports_delivered == 1
    kept = Radio(r_comm=1.25, drop_rate=0.5, rng=Draws(0.9, 0.6))
    assert decision(kept, poses(0.3, 0.25), [gathered(1), gathered(2)])


def test_drops_follow_the_rate_and_the_seed():
    reports = [gathered(1), gathered(2)] * 2000
    x = poses(0.3, 0.25)
    a = Radio(1.25, 0.3, np.random.default_rng(5))
    b = Radio(1.25, 0.3, np.random.default_rng(5))
    got_a, got_b = a.deliver(reports, x, 0), b.deliver(reports, x, 0)
    assert got_a == got_b
    # binomial(4000, 0.3): sd 29, the bound is 5 sd
    assert abs(a.counts.reports_dropped - 1200) < 145
    with pytest.raises(ValueError, match="drop_rate"):
        Radio(1.25, 1.0)


def test_a_planet_seeing_spill_or_unheard_for_too_long_keeps_the_packing_open():
    ledger = PivotLedger((1, 2), timeout=90)
    seeing = Report(2, GATHERED, at_pivot=True, spill_in_sight=True, round=0)
    ledger.hear(0, [gathered(1), seeing])
    assert not ledger.packing_done(0)
    ledger.hear(5, [gathered(2)])
    assert ledger.packing_done(5)
    assert not ledger.packing_done(5 + 91)  # planet 1 last heard at step 0


def test_a_failed_planet_does_not_keep_the_team_waiting_and_old_rounds_do_not_count():
    ledger = PivotLedger((1, 2), timeout=90)
    failed = Report(2, int(Mode.STOPPED), at_pivot=False, spill_in_sight=False, round=0)
    ledger.hear(0, [gathered(1), failed])
    assert ledger.packing_done(0) and ledger.team_gathered(0)
    ledger.new_round()
    assert not ledger.packing_done(0)  # planet 1 spoke of round 0
    ledger.hear(1, [gathered(1, round_=1)])
    assert ledger.packing_done(1)


def test_a_planet_sends_when_its_report_changes_and_as_a_heartbeat():
    tx = Transmitter(period=30)
    rep = gathered(1)
    assert tx.due(0, rep) and not tx.due(1, rep) and not tx.due(29, rep)
    assert tx.due(30, rep)
    assert tx.due(31, dataclasses.replace(rep, at_pivot=False))


def test_a_planet_acts_on_each_command_once():
    ctrl = PlanetController(ControllerParams(), "circle", 1.0, 3)
    ctrl.memory.mode = Mode.TO_PIVOT
    assert not ctrl.hear(Command(0, COVER))  # the round it is in
    assert ctrl.hear(Command(1, HERD)) and ctrl.mode == Mode.HERD
    assert not ctrl.hear(Command(1, HERD))
    assert ctrl.hear(Command(2, COVER)) and ctrl.mode == Mode.DEPLOY
    assert ctrl.report(3).round == 2 and ctrl.report(3).sender == 3
    ctrl.stop()
    assert ctrl.hear(Command(3, COVER)) and ctrl.mode == Mode.STOPPED
    with pytest.raises(ValueError, match="phase"):
        Command(1, "dance")


def test_state_2_resumes_only_for_spill_worth_it_and_a_gathered_planet_holds():
    # spill of about twice the speck area (3.14e-3 m^2) just ahead of a planet in State 2 on
    # its way to the pivot: not worth resuming for (resume_factor 3)
    few = disc_world(spill=Point(0.15, -0.65).buffer(0.045, 64))
    obs = observe(few, poses_of([0.0, -0.6, 0.0]))[1]
    ctrl = PlanetController(ControllerParams(), "circle", 1.0, 3)
    ctrl.memory.mode = Mode.TO_PIVOT
    for _ in range(3):
        ctrl.step(obs)
        assert ctrl.mode == Mode.TO_PIVOT
    # with resume_factor 1 the same spill sends it back to cover after resume_steps = 2 steps
    eager = PlanetController(ControllerParams(resume_factor=1.0), "circle", 1.0, 3)
    eager.memory.mode = Mode.TO_PIVOT
    eager.step(obs)
    assert eager.mode == Mode.TO_PIVOT
    eager.step(obs)
    assert eager.mode == Mode.TRACK_SPILL
    # a gathered planet holds over ten speck areas in sight, and says it sees spill, until the
    # pivot releases it
    more = disc_world(spill=Point(0.2, -0.3).buffer(0.1, 64))
    near = observe(more, poses_of([0.0, -0.25, 0.0]))[1]
    # (without gathering slots a gathered planet holds its place)
    held = PlanetController(ControllerParams(gather_slots=False), "circle", 1.0, 3)
    held.memory.mode = Mode.TO_PIVOT
    for _ in range(3):
        u = held.step(near)
        assert held.mode == Mode.TO_PIVOT and held.gathered and np.hypot(*u) < 0.01
    rep = held.report(1)
    assert rep.at_pivot and rep.spill_in_sight
    assert held.hear(Command(1, MOP_UP))
    held.step(near)
    held.step(near)
    assert held.mode == Mode.TRACK_SPILL and not held.report(1).at_pivot


def _attributes(path: Path) -> set[str]:
    return {
        node.attr
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Attribute)
    }


def test_no_mission_code_reads_a_controller_state():
    # what a controller keeps to itself: its memory and everything in it, and the properties
    # that expose it; the mission only sees what the robots send (Report) and signal
    private = {f.name for f in dataclasses.fields(PlanetMemory)} | {"memory", "mode", "gathered"}
    assert not private & {f.name for f in dataclasses.fields(Report)}
    modules = sorted(MISSION.glob("*.py"))
    assert len(modules) >= 8
    for path in modules:
        used = _attributes(path) & private
        assert not used, f"{path.name} reads controller state {sorted(used)}"


def test_the_ast_check_would_catch_a_read_of_the_memory(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f(m):\n    return all(c.gathered for c in m.controllers)\n")
    assert "gathered" in _attributes(bad)
