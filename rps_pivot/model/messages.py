"""What the robots tell each other: the planets' radio reports to the pivot, and the pivot's ledger.

The paper gives each planet a wireless link to the pivot (a Wi-Fi access point on the pivot,
range r_comm) and state indicators (light signals) its neighbours in sight can read. Both are
messages that the world carries and counts; no robot reads another's memory.

* A planet's :class:`Report` (its state, whether it is gathered at the pivot, whether it sees
  spill) goes to the pivot over the radio: :class:`Radio` delivers it only within r_comm, and
  drops it with probability ``drop_rate`` (a seeded generator's draw).
* The pivot keeps the last report it heard from each planet (:class:`PivotLedger`) and decides
  from those alone when the packing is done (every planet heard recently, each gathered and
  seeing no spill, or failed), and when the team it leads to the next packing has gathered.
* The pivot's radio beacon (from which the planets estimate its range and bearing) also carries
  its command: the round it is in, and whether it covers, leads the team to the next packing or
  releases the gathered planets that see spill to clean it (:class:`Command`). A planet acts on
  a command once, the first time it hears it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .modes import Mode

_STOPPED = int(Mode.STOPPED)
_TO_PIVOT = int(Mode.TO_PIVOT)
#: phases of the pivot's command: a new round of coverage, leading the team to the next
#: packing, and releasing the gathered planets that see spill to clean it
COVER, HERD, MOP_UP = "cover", "herd", "mop_up"
#: sending planets to look where spill was reported left behind (``Command.target``)
SEEK = "seek"


@dataclass(frozen=True)
class Report:
    """One planet's radio report to the pivot.

    Attributes
    ----------
    sender : the planet's robot index (its radio address).
    state : its hybrid state (``Mode`` value; ``Mode.STOPPED`` for a failed robot).
    at_pivot : it is gathered: within epsilon of the pivot by its own fix, in State 2 (or
        following the pivot to the next packing).
    spill_in_sight : it sees spill (more than specks) in its vision disc.
    round : the pivot's round it is acting on.
    bearing, range : its own angle about the pivot in the packing's compass frame (from its
        fix of the pivot and its compass), radians, and its distance from the pivot, metres;
        NaN if it has never heard the pivot.
    spill_at : where the spill worth resuming for in its sight lies (its centroid, relative to
        the pivot in the compass frame, metres); None if it sees none.
    """

    sender: int
    state: int
    at_pivot: bool
    spill_in_sight: bool
    round: int
    bearing: float = math.nan
    range: float = math.nan
    spill_at: tuple[float, float] | None = None

    def content(self) -> tuple[int, bool, bool, int]:
        """What the report says that makes it due (all but the sender and its bearing)."""
        return self.state, self.at_pivot, self.spill_in_sight, self.round


@dataclass(frozen=True)
class Command:
    """The pivot's command carried by its radio beacon: the round and its phase."""

    round: int
    phase: str = COVER
    #: ``SEEK``: where to look (relative to the pivot, compass frame, m) and who goes
    target: tuple[float, float] | None = None
    to: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        phases = (COVER, HERD, MOP_UP, SEEK)
        if self.phase not in phases:
            raise ValueError(f"command phase must be one of {phases}, got {self.phase!r}")


@dataclass
class MessageCounts:
    """Messages the world carried in a run, by kind."""

    reports_sent: int = 0
    reports_delivered: int = 0
    reports_out_of_range: int = 0
    reports_dropped: int = 0
    commands_delivered: int = 0
    slots_delivered: int = 0
    light_signals_seen: int = 0

    def as_dict(self) -> dict[str, int]:
        return {
            "reports_sent": self.reports_sent,
            "reports_delivered": self.reports_delivered,
            "reports_out_of_range": self.reports_out_of_range,
            "reports_dropped": self.reports_dropped,
            "commands_delivered": self.commands_delivered,
            "slots_delivered": self.slots_delivered,
            "light_signals_seen": self.light_signals_seen,
        }

    @property
    def delivered(self) -> int:
        """Messages that reached their receiver (reports, commands, gathering slots and light
        signals)."""
        return (
            self.reports_delivered
            + self.commands_delivered
            + self.slots_delivered
            + self.light_signals_seen
        )


class Transmitter:
    """A planet's radio: it sends its report when what it says changes, and otherwise every
    ``period`` steps (a heartbeat, so that the pivot hears it again after a drop)."""

    def __init__(self, period: int) -> None:
        if not (isinstance(period, int) and period >= 1):
            raise ValueError(f"report period must be an integer >= 1, got {period!r}")
        self.period = period
        self._said: tuple | None = None
        self._at = 0

    def due(self, k: int, report: Report) -> bool:
        """Whether ``report`` goes on the air at step ``k`` (and remember it if so)."""
        if report.content() != self._said or k - self._at >= self.period:
            self._said, self._at = report.content(), k
            return True
        return False


class Radio:
    """The world's radio: planet reports reach the pivot only within ``r_comm``.

    Parameters
    ----------
    r_comm : radio range, metres.
    drop_rate : probability that a report within range is lost anyway (0: never).
    rng : the seeded generator of the drops (drawn from only when ``drop_rate > 0``).
    """

    def __init__(self, r_comm: float, drop_rate: float = 0.0, rng=None) -> None:
        if not (isinstance(drop_rate, (int, float)) and 0.0 <= drop_rate < 1.0):
            raise ValueError(f"drop_rate must be a probability in [0, 1), got {drop_rate!r}")
        self.r_comm = float(r_comm)
        self.drop_rate = float(drop_rate)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.counts = MessageCounts()

    def in_range(self, poses: np.ndarray, pivot: int) -> np.ndarray:
        """(N,) robots within r_comm of the pivot (the pivot included)."""
        gap = poses[:2] - poses[:2, pivot : pivot + 1]
        return np.hypot(gap[0], gap[1]) <= self.r_comm

    def deliver(self, reports: list[Report], poses: np.ndarray, pivot: int) -> list[Report]:
        """The reports that reach the pivot (counted: sent, out of range, dropped, delivered)."""
        if not reports:
            return []
        near = self.in_range(poses, pivot)
        c = self.counts
        c.reports_sent += len(reports)
        heard = [rep for rep in reports if near[rep.sender]]
        c.reports_out_of_range += len(reports) - len(heard)
        if self.drop_rate > 0 and heard:
            kept = self.rng.random(len(heard)) >= self.drop_rate
            c.reports_dropped += int(np.count_nonzero(~kept))
            heard = [rep for rep, keep in zip(heard, kept, strict=True) if keep]
        c.reports_delivered += len(heard)
        return heard


@dataclass
class PivotLedger:
    """The pivot's memory of what its planets reported, and the decisions it makes from it.

    Parameters
    ----------
    planets : the radio addresses of the pivot's team (it knows who it leads).
    timeout : a report older than this many steps no longer counts (the planet is not heard).
    """

    planets: tuple[int, ...]
    timeout: int
    last: dict[int, Report] = field(default_factory=dict)
    heard_at: dict[int, int] = field(default_factory=dict)
    round: int = 0
    #: gathering slot the pivot gave each planet on its way back (planet -> slot index)
    slots: dict[int, int] = field(default_factory=dict)
    #: where planets reported spill that no later report has seen gone (compass frame, m)
    sightings: list[tuple[float, float]] = field(default_factory=list)
    #: a report from within this distance of a sighting that sees no spill clears it (m)
    clear_radius: float = 0.25
    #: where the pivot has sent planets to look (``SEEK``), each place once
    sought: list[tuple[float, float]] = field(default_factory=list)

    def hear(self, k: int, reports: list[Report]) -> None:
        """Keep the reports delivered at step ``k`` (the newest from each planet wins)."""
        for rep in reports:
            self.last[rep.sender] = rep
            self.heard_at[rep.sender] = k
            self._note_spill(rep)

    def _note_spill(self, rep: Report) -> None:
        """Keep where a report saw spill; forget sightings near a report that sees none."""
        if rep.spill_at is not None and math.hypot(*rep.spill_at) >= self.clear_radius:
            x, y = rep.spill_at  # (spill under the pivot's own footprint is no one's to clean)
            near = [s for s in self.sightings if math.dist(s, (x, y)) < self.clear_radius]
            for s in near:
                self.sightings.remove(s)
            self.sightings.append((x, y))
        elif rep.state != _STOPPED and not math.isnan(rep.range):
            x, y = rep.range * math.cos(rep.bearing), rep.range * math.sin(rep.bearing)
            self.sightings = [
                s for s in self.sightings if math.dist(s, (x, y)) >= self.clear_radius
            ]

    def spill_reported(self) -> bool:
        """Some planet reported spill that no later report has seen gone."""
        return bool(self.sightings)

    def seeker(self) -> tuple[tuple[float, float], int] | None:
        """The sighting nearest to the pivot not yet looked at, and the live planet whose last
        reported position is nearest to it (None: none, or no live planet heard); the place
        is remembered as looked at."""
        fresh = [
            s
            for s in self.sightings
            if all(math.dist(s, t) >= self.clear_radius for t in self.sought)
        ]
        if not fresh:
            return None
        target = min(fresh, key=lambda s: math.hypot(*s))
        best, best_d = None, math.inf
        for i in self.planets:
            rep = self.last.get(i)
            if rep is None or rep.state == _STOPPED or math.isnan(rep.range):
                continue
            at = (rep.range * math.cos(rep.bearing), rep.range * math.sin(rep.bearing))
            d = math.dist(at, target)
            if d < best_d:
                best, best_d = i, d
        if best is None:
            return None
        self.sought.append(target)
        return target, best

    def new_round(self, keep_slots: bool = False, new_packing: bool = False) -> None:
        """A new round: reports about the last one no longer count (nor, unless
        ``keep_slots``, the gathering slots given in it; nor, in a ``new_packing``, the spill
        reported left in the one the team leaves, and the places looked at there)."""
        self.round += 1
        if not keep_slots:
            self.slots.clear()
        if new_packing:
            self.sightings.clear()
            self.sought.clear()

    def assign_slots(self, count: int) -> None:
        """Give each planet that reports itself on its way to the pivot (State 2) or gathered a
        gathering slot, once: the free one of ``count`` slots (evenly spaced about the pivot,
        slot ``j`` at compass angle ``2 pi j / count``) nearest in angle to the bearing it
        reported. The slot of a planet that fails or covers again is freed."""
        step = 2.0 * math.pi / count
        for i in self.planets:
            rep = self.last.get(i)
            if rep is None:
                continue
            if not (rep.state == _TO_PIVOT or (rep.at_pivot and rep.state != _STOPPED)):
                self.slots.pop(i, None)  # failed, or covering again: its slot is free
            elif i not in self.slots and not math.isnan(rep.bearing):
                taken = set(self.slots.values())
                free = [j for j in range(count) if j not in taken]
                if free:
                    bearing = rep.bearing
                    self.slots[i] = min(
                        free, key=lambda j: abs(math.remainder(bearing - j * step, 2 * math.pi))
                    )

    def _current(self, k: int) -> list[Report] | None:
        """Every planet's last report of this round heard within the timeout (None: some not)."""
        out = []
        for i in self.planets:
            rep = self.last.get(i)
            if rep is None or k - self.heard_at[i] > self.timeout:
                return None
            if rep.state != _STOPPED and rep.round != self.round:  # a failed robot's report stands
                return None
            out.append(rep)
        return out

    def packing_done(self, k: int) -> bool:
        """Every planet heard recently and either failed, or gathered and seeing no spill."""
        reps = self._current(k)
        if reps is None:
            return False
        live = [r for r in reps if r.state != _STOPPED]
        return bool(live) and all(r.at_pivot and not r.spill_in_sight for r in live)

    def spill_left(self, k: int) -> bool:
        """Every live planet heard recently is gathered, and some of them see spill."""
        reps = self._current(k)
        if reps is None:
            return False
        live = [r for r in reps if r.state != _STOPPED]
        return all(r.at_pivot for r in live) and any(r.spill_in_sight for r in live)

    def team_gathered(self, k: int) -> bool:
        """Every live planet heard recently reports itself gathered at the pivot."""
        reps = self._current(k)
        if reps is None:
            return False
        return all(r.at_pivot for r in reps if r.state != _STOPPED)
