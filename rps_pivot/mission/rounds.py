"""The rounds of Algorithm 1 over the packings, and the operator's named actions between them.

One round covers one packing: the team deploys, cleans and gathers, and ends the round on its
own (every live planet gathered in State 2, none seeing spill: their own states). Then, with
sequential coverage (Sc. 5), the pivot leads the team to the next packing (herding) and a new
round starts there. ``k_stop`` is a measurement (from the true A(t)); decisions from the true
A(t) or the global poses are operator actions, each a named option of the scenario, counted in
:attr:`Rounds.ops`.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from rps_pivot.model.messages import COVER, HERD, MOP_UP, SEEK
from rps_pivot.model.metrics import STOP_FRACTION

PIVOT = 0
#: kinds of operator action counted in a run's summary (``operator_actions``)
OPERATOR_ACTIONS = (
    "new_round",
    "stall_round",
    "end_test",
    "stall_end",
    "stall_move_on",
    "revisit",
)
#: after the last packing, one with more spill left than this share of its area gets a new round
REVISIT_FRACTION = 0.002
#: a packing whose spill has not shrunk by STALL_PROGRESS of its initial area for
#: STALL_ITERATIONS iterations has stalled: sequential coverage moves on (with the team
#: gathered), a single packing gets a new round
STALL_ITERATIONS = 600
STALL_PROGRESS = 0.001
#: a packing already below 1% whose spill has not shrunk for this long while its team has not
#: ended on its own (a robot tracking spill it cannot reach, e.g. beside a stopped robot) is
#: ended by the operator (``stall_end``); far longer than a team takes to gather after k_stop
END_STALL_ITERATIONS = 3 * STALL_ITERATIONS
#: most releases (``MOP_UP``) of the gathered planets that see spill, per packing: the pivot
#: ends the packing once its team has gathered this many times with spill in sight
MAX_MOP_UPS = 3
#: most times per packing that the pivot sends a planet to look where spill was reported left
#: behind and no later report has seen it gone (``PivotLedger.seeker``)
MAX_SEARCH_ROUNDS = 6


class RoundsHost(Protocol):
    """What :class:`Rounds` needs of the mission: the scenario, its packings and world, the
    team's messages, the pivot's station tolerance, and the operator's two measurements."""

    config: Any  # ScenarioConfig
    packing: Any  # the current Packing
    packings: list
    a0: float
    world: Any  # SpillWorld
    comms: Any  # TeamComms
    pivot: Any  # PivotController (its station tolerance)

    def all_gathered(self, x: np.ndarray) -> bool:
        """Every live planet within epsilon of the pivot (global poses: the operator's)."""
        ...

    def covered_fraction(self) -> float:
        """Share of the whole spill cleaned so far."""
        ...

    def enter_packing(self, index: int) -> Any:
        """Make packing ``index`` the current one (the world's too); returns it."""
        ...


class Rounds:
    """Where the mission is in its rounds: the packing, herding or not, and what was measured.

    Parameters
    ----------
    mission : the :class:`~rps_pivot.mission.loop.CoverageMission`, seen through
        :class:`RoundsHost` (what the rounds need of it, nothing private).
    rec : the run's :class:`~rps_pivot.model.metrics.Recorder` (events go there).
    display : the figure's spill layer, or ``None``.
    """

    def __init__(self, mission: RoundsHost, rec: Any, display: Any = None) -> None:
        self.mission = mission
        self.rec = rec
        self.display = display
        self.station = np.array(mission.packing.center, float)
        self.tile, self.a0_tile, self.herding = 0, mission.a0, False
        self.plan = list(range(len(mission.packings)))  # packings in the order of the rounds
        self.best_area, self.progress_k = mission.a0, 0
        self.single = mission.config.tiling == "single"
        self.new_rounds = 0  # operator's new rounds in the current packing
        self.mop_ups = 0  # the pivot's releases of gathered planets in the current packing
        self.search_rounds = 0  # the pivot's new rounds for spill reported left behind
        self.rounds = 1  # rounds of Algorithm 1 run, every packing entered and every new round
        self.ops = dict.fromkeys(OPERATOR_ACTIONS, 0)
        self.end_reason = "max_iterations"
        self.k_stop_tiles: list[int | None] = [None]
        self.k_stop: int | None = None
        self.k_converge: int | None = None

    def step(self, k: int, x: np.ndarray, area: float) -> bool:
        """The operator phase of step ``k``: measure, end or start rounds; ``True`` ends the run."""
        if not self.herding:
            return self._covering(k, x, area)
        m = self.mission
        if (
            m.comms.ledger.team_gathered(k)
            and math.dist(x[:2, PIVOT], self.station) <= m.pivot.tolerance
        ):
            self._arrive(k)
        return False

    def _covering(self, k: int, x: np.ndarray, area: float) -> bool:
        m, cfg, rec = self.mission, self.mission.config, self.rec
        below = area <= STOP_FRACTION * self.a0_tile
        if self.k_stop_tiles[self.tile] is None and below:
            self.k_stop_tiles[self.tile] = k
            rec.event(k, "k_stop", tile=self.tile, area=area)
            rec.snapshot(k, m.world.spill)
            if self.single:
                self.k_stop = k
        if area < self.best_area - STALL_PROGRESS * self.a0_tile:
            self.best_area, self.progress_k = area, k
        # the team ends Algorithm 1 on its own: the pivot has heard every live planet report
        # itself gathered, none seeing spill (their radio reports)
        team_done = m.comms.ledger.packing_done(k) or (
            self.mop_ups >= MAX_MOP_UPS and m.comms.ledger.team_gathered(k)
        )
        stalled = cfg.operator_stall and k - self.progress_k > STALL_ITERATIONS
        op_end = cfg.operator_end and not team_done and below and m.all_gathered(x)
        move_on = stalled and not self.single and not below and m.all_gathered(x)
        stall_end = (
            cfg.operator_stall
            and below
            and not team_done
            and k - self.progress_k > END_STALL_ITERATIONS
        )
        if not team_done and self.mop_ups < MAX_MOP_UPS and m.comms.ledger.spill_left(k):
            # every planet is gathered but some see spill: the pivot releases them to clean it
            self.mop_ups += 1
            m.comms.broadcast(MOP_UP)
            rec.event(k, "mop_up", tile=self.tile, area=area)
        elif (
            team_done
            and self.search_rounds < MAX_SEARCH_ROUNDS
            and (seek := m.comms.ledger.seeker()) is not None
        ):
            # the team has gathered, but spill a planet left behind has not been seen gone:
            # the pivot sends the planet nearest to it to look (its own decision, from reports)
            self.search_rounds += 1
            target, planet = seek
            m.comms.broadcast(SEEK, target, (planet,))
            rec.event(k, "seek", tile=self.tile, area=area, robot=planet, target=list(target))
        elif (team_done or stalled) and not below and self.new_rounds < cfg.operator_rounds:
            # The team has finished (or the spill stopped shrinking) above 1%, e.g. a cut
            # corner out of everyone's sight: the operator starts a new round.
            self.new_rounds += 1
            kind = "stall_round" if stalled and not team_done else "new_round"
            self.ops[kind] += 1
            self.best_area, self.progress_k = area, k
            m.comms.broadcast(COVER)
            self.rounds += 1
            rec.event(k, "round", tile=self.tile, area=area, repeat=self.new_rounds, operator=kind)
        elif team_done or op_end or move_on or stall_end:
            if op_end:
                self.ops["end_test"] += 1
            elif stall_end:
                self.ops["stall_end"] += 1
            if move_on and not team_done:
                self.ops["stall_move_on"] += 1
            return self._packing_done(k, below, team_done)
        return False

    def _packing_done(self, k: int, below: bool, team_done: bool) -> bool:
        """The current packing is done: end the run, or herd to the next packing."""
        m, cfg, rec = self.mission, self.mission.config, self.rec
        rec.event(k, "tile_done", tile=self.tile, by="team" if team_done else "operator")
        covered = m.covered_fraction()
        plan = self.plan
        if self.tile + 1 >= len(plan) and not self.single and cfg.operator_revisit:
            # every packing visited but the target not met: a new round in the packing with
            # the most spill left (each revisited at most once)
            again = self._revisit(plan)
            if again is not None and covered < cfg.coverage_target:
                plan.append(again)
                self.ops["revisit"] += 1
        target_met = not self.single and cfg.operator_end and covered >= cfg.coverage_target
        if target_met and self.tile + 1 < len(plan):
            self.ops["end_test"] += 1
        if self.tile + 1 >= len(plan) or target_met:
            done = below if self.single else covered >= cfg.coverage_target
            self.end_reason = "team" if team_done else "operator"
            if done:
                self.k_converge = k
                if self.k_stop is None:
                    self.k_stop = k
            rec.event(k, "converged" if done else "ended", covered=covered)
            return True
        self.tile += 1
        self.herding = True
        self.station = np.array(m.packings[plan[self.tile]].center, float)
        m.comms.broadcast(HERD)
        rec.event(k, "herd", tile=self.tile, to=list(self.station))
        return False

    def _arrive(self, k: int) -> None:
        """The team is gathered at the next packing's centre: a new round starts there."""
        m = self.mission
        self.herding = False
        packing = m.enter_packing(self.plan[self.tile])
        self.a0_tile = max(m.world.remaining_area(), 1e-12)
        self.best_area, self.progress_k = self.a0_tile, k
        self.k_stop_tiles.append(None)
        self.new_rounds = self.mop_ups = self.search_rounds = 0
        m.comms.broadcast(COVER)
        if self.display is not None:
            self.display.set_packing(packing)
        self.rounds += 1
        self.rec.event(k, "round", tile=self.tile, area=self.a0_tile)

    def _revisit(self, plan: list[int]) -> int | None:
        """The packing with the most spill left (the true raster: the operator's knowledge),
        among those not yet visited twice."""
        m = self.mission
        w = m.world
        gx, gy = np.meshgrid(w.xs, w.ys)
        best, best_area = None, 0.0
        for i, tile in enumerate(m.packings):
            if plan.count(i) > 1:
                continue
            left = np.count_nonzero(w.spill & tile.contains(gx, gy)) * w.cell_area
            if left > max(best_area, REVISIT_FRACTION * tile.area):
                best, best_area = i, left
        return best

    def tiles_covered(self) -> int:
        """Packings covered: those entered, the current one only once converged."""
        plan, tile = self.plan, self.tile
        return len(set(plan[: tile + 1] if self.k_converge is not None else plan[:tile]))
