"""The team's messages in the mission: the world carries them (``rps_pivot.model.messages``).

Each step the pivot's beacon carries its command to the planets within r_comm, and after the
planets have decided, each shows its state as a light signal and, when due, sends its report
to the pivot over the radio; the pivot's ledger keeps what arrives. The mission reads only what
the robots send, never their memory.
"""

from __future__ import annotations

import numpy as np

from rps_pivot.model.config import ScenarioConfig
from rps_pivot.model.messages import (
    COVER,
    HERD,
    MOP_UP,
    SEEK,
    Command,
    PivotLedger,
    Radio,
    Transmitter,
)
from rps_pivot.model.sensing import ObservationBatch


class TeamComms:
    """The radio, the planets' transmitters, the pivot's ledger and its current command.

    Parameters
    ----------
    config : the scenario (team size, drop rate, report period and timeout, seed).
    r_comm : radio range, metres.
    pivot : the pivot's robot index.
    """

    def __init__(self, config: ScenarioConfig, r_comm: float, pivot: int = 0) -> None:
        p = config.controller
        drops = np.random.default_rng([config.seed, 2])
        self.pivot = pivot
        self.radio = Radio(r_comm, config.radio_drop_rate, drops)
        planets = tuple(i for i in range(config.n_robots) if i != pivot)
        self.planets = planets
        self.ledger = PivotLedger(planets, p.report_timeout)
        #: gathering slots about the pivot, one per planet (``ControllerParams.gather_slots``)
        self.slot_count = p.gathering_slots(len(planets))[1] if p.gather_slots else 0
        self.transmitters = [Transmitter(p.report_period) for _ in planets]
        self.command = Command(0, COVER)

    def broadcast(
        self, phase: str, target: tuple[float, float] | None = None, to: tuple[int, ...] = ()
    ) -> None:
        """The pivot starts a new round (``COVER``), leads the team on (``HERD``) or releases the
        gathered planets (``MOP_UP``): its beacon carries the command from now on; reports about
        earlier rounds stop counting."""
        self.ledger.new_round(keep_slots=phase in (MOP_UP, SEEK), new_packing=phase == HERD)
        self.command = Command(self.ledger.round, phase, target, to)

    def beacon(self, controllers: list, x: np.ndarray) -> None:
        """The planets within r_comm hear the pivot's command on its beacon (new ones counted)."""
        near = self.radio.in_range(x, self.pivot).tolist()
        slots = self.ledger.slots
        for i, ctrl in zip(self.planets, controllers, strict=True):
            if near[i] and ctrl.hear(self.command):
                self.radio.counts.commands_delivered += 1
            if near[i] and self.slot_count and ctrl.hear_slot(slots.get(i)):
                self.radio.counts.slots_delivered += 1

    def exchange(
        self, k: int, x: np.ndarray, obs: ObservationBatch, controllers: list
    ) -> list[int]:
        """Every planet's report: its light signal (its state, read by the robots in sight) and,
        when due, its radio report to the pivot. Returns the planets' states."""
        reports = [ctrl.report(i) for i, ctrl in zip(self.planets, controllers, strict=True)]
        due = [rep for rep, tx in zip(reports, self.transmitters, strict=True) if tx.due(k, rep)]
        self.ledger.hear(k, self.radio.deliver(due, x, self.pivot))
        if self.slot_count:
            self.ledger.assign_slots(self.slot_count)
        self.radio.counts.light_signals_seen += int(obs.neighbour_owner.size)
        return [rep.state for rep in reports]
