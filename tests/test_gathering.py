"""The end game the team runs on its own: gathering slots the pivot gives over the radio, the
spill planets report left behind, and the pivot sending a planet to look (``SEEK``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_local_safety import _batch

from rps_pivot.model.control import PlanetController
from rps_pivot.model.messages import COVER, MOP_UP, SEEK, Command, PivotLedger, Report
from rps_pivot.model.modes import Mode
from rps_pivot.model.params import ControllerParams
from rps_pivot.model.search import gathering_slots
from rps_pivot.model.sensing import FAILED_SIGNAL

TO_PIVOT, TRACK, STOPPED = int(Mode.TO_PIVOT), int(Mode.TRACK_SPILL), int(Mode.STOPPED)


def report(sender, state=TO_PIVOT, bearing=0.0, rng=0.8, spill_at=None, at_pivot=False, rnd=0):
    return Report(sender, state, at_pivot, False, rnd, bearing, rng, spill_at)


@pytest.mark.parametrize("n", [1, 3, 7, 10, 15])
def test_the_slot_ring_lies_inside_epsilon_with_a_slot_per_planet_at_the_spacing(n):
    p = ControllerParams()
    ring, count = p.gathering_slots(n)
    assert ring == pytest.approx(p.gather_radius(n) - 0.5 * p.epsilon_margin)
    assert count >= n
    # neighbouring slots are at least the safety spacing apart (chord of 2 pi / count)
    assert 2 * ring * math.sin(math.pi / count) >= p.safety_spacing - 1e-12


def test_the_pivot_gives_each_returning_planet_the_free_slot_nearest_its_bearing():
    ledger = PivotLedger((1, 2, 3), timeout=90)
    step = 2 * math.pi / 8
    ledger.hear(5, [report(1, bearing=3 * step + 0.1), report(2, bearing=3 * step - 0.05)])
    ledger.hear(5, [report(3, state=TRACK, bearing=0.0)])
    ledger.assign_slots(8)
    # planet 1 (met first) gets slot 3; planet 2, as near to it, the nearest free one
    assert ledger.slots == {1: 3, 2: 2}  # planet 3 is covering: no slot
    # covering again, or failing, frees the slot
    ledger.hear(6, [report(1, state=TRACK), report(2, state=STOPPED)])
    ledger.assign_slots(8)
    assert ledger.slots == {}


def test_slots_are_kept_across_a_release_and_dropped_with_a_new_round():
    ledger = PivotLedger((1,), timeout=90)
    ledger.hear(1, [report(1, bearing=1.0)])
    ledger.assign_slots(6)
    ledger.new_round(keep_slots=True)
    assert ledger.slots == {1: 1}
    ledger.new_round()
    assert ledger.slots == {}


def test_spill_left_behind_is_remembered_until_a_report_near_it_sees_none():
    ledger = PivotLedger((1, 2), timeout=90)
    ledger.hear(1, [report(1, spill_at=(0.5, 0.5))])
    assert ledger.spill_reported()
    # a report far away that sees nothing does not clear it
    ledger.hear(2, [report(2, bearing=math.pi, rng=0.5)])
    assert ledger.spill_reported()
    # one from within clear_radius of it that sees nothing does
    ledger.hear(3, [report(2, bearing=math.pi / 4, rng=math.hypot(0.5, 0.45))])
    assert not ledger.spill_reported()


def test_the_pivot_sends_the_nearest_planet_to_each_sighting_once():
    ledger = PivotLedger((1, 2), timeout=90)
    ledger.hear(1, [report(1, bearing=0.0, rng=0.3, spill_at=(0.8, 0.0))])
    ledger.hear(1, [report(2, bearing=math.pi, rng=0.3)])
    assert ledger.seeker() == ((0.8, 0.0), 1)
    assert ledger.seeker() is None  # looked at once already, though still reported
    assert ledger.spill_reported()
    # leading the team to the next packing forgets what was reported and looked at here
    ledger.new_round(new_packing=True)
    assert not ledger.spill_reported() and ledger.sought == []


def test_only_the_addressed_planet_seeks_and_its_goal_is_the_target():
    p = ControllerParams()
    one, two = (PlanetController(p, "circle", 1.0, 2, address=a) for a in (1, 2))
    cmd = Command(1, SEEK, (0.5, -0.2), (2,))
    assert one.hear(cmd) and two.hear(cmd)
    assert one.memory.goal is None
    assert two.memory.goal == (0.5, -0.2) and two.mode == Mode.DEPLOY
    with pytest.raises(ValueError, match="phase"):
        Command(2, "look")
    assert Command(3, COVER).target is None and Command(3, MOP_UP).to == ()


def test_the_given_slot_is_taken_wherever_it_is_unless_a_failed_robot_sits_there():
    # the robot at (1, 0) of the pivot's frame (the pivot 1 m to its -x), compass 0
    batch = _batch((), (), pivot=(-1.0, 0.0))
    ring, count = 0.3, 4
    at = gathering_slots(batch, ring, count, 0.4, np.array([2]))  # slot 2 at angle pi
    np.testing.assert_allclose(at[0], [-1.3, 0.0], atol=1e-12)  # out of sight: still its own
    # with no slot given, the nearest free one in sight (slot 0 at (0.3, 0): 0.7 m away: none)
    assert np.isnan(gathering_slots(batch, ring, count, 0.4, np.array([-1]))[0]).all()
    near = _batch((), (), pivot=(-0.5, 0.0))
    np.testing.assert_allclose(
        gathering_slots(near, ring, count, 0.4, np.array([-1]))[0], [-0.2, 0.0], atol=1e-12
    )
    # a failed robot on slot 0 blocks it (the given slot then falls back to a free one)
    failed = _batch([(-0.2, 0.0)], [FAILED_SIGNAL], pivot=(-0.5, 0.0))
    assert np.isnan(gathering_slots(failed, ring, count, 0.4, np.array([0]))[0]).all()


def test_a_robot_that_keeps_resuming_for_a_moment_ends_its_search():
    from shapely.geometry import box
    from test_control import disc_world, observe, poses_of

    from rps_pivot.model.params import ControllerParams as Params

    world = disc_world(spill=box(-1.0, 0.6, -0.9, 0.7))  # nothing in its sight
    obs = observe(world, poses_of([0.0, -0.6, 0.0]))[1]
    ctrl = PlanetController(Params(), "circle", 1.0, 3)
    for bout in range(1, 4):
        ctrl.memory.mode, ctrl.memory.bout = Mode.TRACK_SPILL, 5  # resumed 5 steps ago
        ctrl.step(obs)
        assert ctrl.mode == Mode.TO_PIVOT
        assert ctrl.memory.search_over == (bout == 3)
    # a long bout does not count, and the pivot's next command lets it search again
    assert ctrl.hear(Command(1, MOP_UP)) and not ctrl.memory.search_over
    ctrl.memory.mode, ctrl.memory.bout = Mode.TRACK_SPILL, 40
    ctrl.step(obs)
    assert ctrl.memory.short_bouts == 0 and not ctrl.memory.search_over
