"""The controller's parameters: the paper's values, its readings and the parameter profiles.

:class:`ControllerParams` holds every gain, range and noise level of the controller (Sec. III of
the paper, named readings in ``docs/paper.md``); :data:`PROFILES` names the two parameter sets
(the paper's values as read, and the improved one). Frozen and validated; unknown keys raise.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

#: the robots' top linear speed (the Robotarium's MAX_LINEAR_VELOCITY), m/s: a law of the world
MAX_SPEED = 0.2


def check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def is_int(value: Any) -> bool:
    """An integer (numpy's too), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def as_int(obj: Any, name: str) -> None:
    """Store field ``name`` of frozen ``obj`` as a plain int when it is a numpy integer."""
    value = getattr(obj, name)
    if is_int(value) and type(value) is not int:
        object.__setattr__(obj, name, int(value))


def finite_positive(name: str, value: float) -> None:
    check(
        isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
        f"{name} must be a finite number > 0, got {value!r}",
    )


def _finite_nonneg(name: str, value: float) -> None:
    check(
        isinstance(value, (int, float)) and math.isfinite(value) and value >= 0,
        f"{name} must be a finite number >= 0, got {value!r}",
    )


#: the two parameter profiles; ``improved`` is the default of every command
PROFILES = ("paper", "improved")


DEFAULT_PROFILE = "improved"


#: what ``paper`` sets on top of the class defaults (which are ``improved``): each entry undoes
#: one of the project's extensions. Speed V/d throughout States 3 and 4, eq. 17 as written
#: (xi_4 l*, no gap), eq. 12 without the gathering slide, only Fig. 3's transitions, cleaning only
#: in States 3 and 4.
PAPER_READING: dict[str, Any] = {
    "capacity_speed": False,
    "spacing_gap": 0.0,
    "gather_slide": 0.0,
    "obstacle_slide": False,
    "clean_while_deploying": False,
    "state_2_3_transitions": False,
    "gather_slots": False,
}


#: operator actions (decisions from global truth) a ScenarioConfig allows, per profile
OPERATOR_DEFAULTS: dict[str, dict[str, Any]] = {
    "paper": {
        "operator_rounds": 0,
        "operator_end": False,
        "operator_stall": False,
        "operator_revisit": False,
    },
    "improved": {
        "operator_rounds": 0,
        "operator_end": False,
        "operator_stall": False,
        "operator_revisit": False,
    },
}


@dataclass(frozen=True)
class ControllerParams:
    """Parameters of the planet controller (Algorithm 1, eqs. 6-17).

    Attributes
    ----------
    d : cleaning width to the robot's left (eq. 3), metres.
    v_clean : speed bound V/d while cleaning (States 3 and 4), m/s.
    v_travel : speed bound in States 1 and 2 (not cleaning), m/s.
    r_vision : radius of the vision disc, metres; must exceed ``d``.
    r_comm : radio range; ``None`` means 1.25 x the packing's circumradius.
    d0 : range of the repulsive potential (eq. 7), metres.
    xi1, xi2, xi3, xi4 : gains of eqs. 6, 7, 10/13 and 16/17.
    k_radial : gain holding the robot on the boundary it tracks (State 3 radial term), 1/s.
    lane_width : radial band within which a robot ahead counts as the leader (eq. 14).
    spacing_gap : arc length kept free in front of a follower; eq. 17 acts on l - gap.
    safety_spacing : centre spacing used to size the gathering ring.
    epsilon : gathering threshold; ``None`` derives it from the ring that fits all planets.
    epsilon_margin : margin added to that ring radius.
    boundary_offset : how far outside the spill edge a tracking robot rides, metres.
    vision_resolution : spacing of the vision samples, metres.
    pivot_range_noise, pivot_bearing_noise : std of the radio estimate of the pivot.
    neighbour_range_noise, neighbour_bearing_noise : std of the range (m) and bearing (rad) a
        planet measures to each robot in sight.
    neighbour_dropout : probability that a robot in sight is missed in a step.
    projection_distance : SI-to-unicycle projection distance, metres.
    max_turn : largest angle between velocity and boundary tangent while cleaning and moving
        inward to the next lane, radians.
    max_turn_out : the same when moving outward (the spill edge ahead lies further out).
    edge_band : (near, far) distance ahead of the robot of the band that measures the edge.
    edge_lookahead : far end of a second band beyond it, where an outward step of the edge is
        seen early; 0 or anything up to ``edge_band[1]`` disables it.
    edge_bin : radial bin width of the edge estimate, metres.
    goal_tolerance : a deploying robot has arrived within this distance of its goal.
    packing_tolerance : an edge within this of r_P is the packing boundary (enter State 3).
    packing_hysteresis : a robot leaves State 3 when the edge is this far inside r_P.
    min_spill_area : spill seen in a smaller amount than this (m^2) is ignored as specks;
        ``None`` means 0.1% of the packing's area.
    repel_equal_priority : robots in States 1/2 are also repelled by each other (eq. 7 text).
    gather_slide : counter-clockwise slide, relative to the approach speed, of a robot nearing
        the gathering ring.
    obstacle_slide : a robot in State 2 whose distance sensors see an unknown obstacle on its
        way to the pivot moves counter-clockwise about the pivot, round the obstacle, instead
        of straight at the pivot (eq. 12 stalls behind a wall). (Extension of ``improved``.)
    capacity_speed : bound the cleaning speed by the processing capacity V over the width of
        spill under the strip (V/d on a full strip, up to v_travel on clean ground); ``False``
        applies V/d throughout States 3 and 4. (Extension of ``improved``.)
    capacity_target : with ``capacity_speed``, the share of the processing capacity the speed
        bound aims at.
    clean_while_deploying : a robot cleans what its strip sweeps in State 1 too (within the
        capacity the world enforces). (Extension of ``improved``.)
    state_2_3_transitions : allow direct transitions between States 2 and 3; Fig. 3 has none,
        so without them a robot passes through State 4. (Extension of ``improved``.)
    resume_factor : a robot in State 2 goes back to covering only when the spill of the
        packing in sight is at least this many times the speck area (the hysteresis of
        "detects dS"; 1: as much as ends a search); it also reports spill in sight to the
        pivot only then.
    resume_steps : a robot in State 2 goes back to covering once it has seen such spill (that
        it can follow counter-clockwise) in this many consecutive steps.
    give_up_steps : a cleaning robot whose own cleaning system has processed less than
        ``idle_intake`` of its capacity for this many consecutive steps ends its search: it
        goes to the pivot (State 2), blind to spill until it has gathered (0: never).
    idle_intake : that share of the processing capacity.
    short_bouts, short_bout_steps : a robot that has gone back to State 2 within
        ``short_bout_steps`` steps of resuming coverage ``short_bouts`` times since the pivot's
        last command ends its search until the next one (0: never).
    gather_depth : a robot in State 2 is gathered once within ``epsilon - gather_depth x
        epsilon_margin`` of the pivot, where it holds its place, and stays gathered while within
        epsilon.
    gather_hold : a gathered robot stays gathered, whatever it sees, until the pivot's command
        releases it (``MOP_UP``: when every planet is gathered and some see spill).
    min_track_radius : a robot tracking a spill edge nearer the pivot than this holds this
        radius (its strip reaches d further in), metres.
    report_period : a planet's radio report goes out when what it says changes and otherwise
        every this many steps (a heartbeat).
    report_timeout : the pivot counts a planet's last report for this many steps.

    :meth:`profile` gives the two parameter sets: ``"paper"`` (the strict reading) and
    ``"improved"`` (the class defaults: the project's extensions, see :data:`PAPER_READING`).
    """

    d: float = 0.33
    v_clean: float = 0.075
    v_travel: float = 0.2
    r_vision: float = 0.4
    r_comm: float | None = None
    d0: float = 0.2
    xi1: float = 1.0
    xi2: float = 0.002
    xi3: float = 1.0
    xi4: float = 1.0
    k_radial: float = 1.5
    lane_width: float = 0.2
    spacing_gap: float = 0.14
    safety_spacing: float = 0.2
    epsilon: float | None = None
    epsilon_margin: float = 0.12
    boundary_offset: float = 0.004
    vision_resolution: float = 0.02
    pivot_range_noise: float = 0.0
    pivot_bearing_noise: float = 0.0
    neighbour_range_noise: float = 0.0
    neighbour_bearing_noise: float = 0.0
    neighbour_dropout: float = 0.0
    projection_distance: float = 0.05
    max_turn: float = 0.7854
    max_turn_out: float = 1.3963
    edge_band: tuple[float, float] = (0.005, 0.045)
    edge_lookahead: float = 0.12
    edge_bin: float = 0.02
    goal_tolerance: float = 0.03
    packing_tolerance: float = 0.02
    packing_hysteresis: float = 0.05
    min_spill_area: float | None = None
    capacity_speed: bool = True
    gather_slide: float = 0.5
    obstacle_slide: bool = True
    capacity_target: float = 1.0
    repel_equal_priority: bool = True
    clean_while_deploying: bool = True
    state_2_3_transitions: bool = True
    resume_factor: float = 3.0
    give_up_steps: int = 150
    short_bouts: int = 3
    short_bout_steps: int = 30
    idle_intake: float = 0.02
    min_track_radius: float = 0.2
    gather_depth: float = 0.25
    gather_hold: bool = True
    gather_slots: bool = True
    resume_steps: int = 2
    report_period: int = 30
    report_timeout: int = 90

    @classmethod
    def profile(cls, name: str, **overrides: Any) -> ControllerParams:
        """The parameters of profile ``name`` (``"paper"`` or ``"improved"``) with overrides."""
        check(name in PROFILES, f"profile must be one of {PROFILES}, got {name!r}")
        base = PAPER_READING if name == "paper" else {}
        return cls(**{**base, **overrides})

    def __post_init__(self) -> None:
        for name in (
            "d",
            "v_clean",
            "v_travel",
            "r_vision",
            "d0",
            "xi1",
            "xi3",
            "xi4",
            "k_radial",
            "lane_width",
            "safety_spacing",
            "vision_resolution",
            "projection_distance",
            "max_turn",
            "max_turn_out",
            "edge_bin",
            "goal_tolerance",
            "packing_tolerance",
            "packing_hysteresis",
            "capacity_target",
        ):
            finite_positive(name, getattr(self, name))
        check(
            isinstance(self.resume_factor, (int, float))
            and math.isfinite(self.resume_factor)
            and self.resume_factor >= 1.0,
            f"resume_factor must be a finite number >= 1, got {self.resume_factor!r}",
        )
        _finite_nonneg("idle_intake", self.idle_intake)
        _finite_nonneg("min_track_radius", self.min_track_radius)
        check(
            isinstance(self.gather_depth, (int, float)) and 0.0 <= self.gather_depth <= 1.0,
            f"gather_depth must be a share in [0, 1] of epsilon_margin, got {self.gather_depth!r}",
        )
        check(
            isinstance(self.short_bouts, int)
            and not isinstance(self.short_bouts, bool)
            and self.short_bouts >= 0,
            f"short_bouts must be an integer >= 0 (0: never), got {self.short_bouts!r}",
        )
        check(
            isinstance(self.give_up_steps, int)
            and not isinstance(self.give_up_steps, bool)
            and self.give_up_steps >= 0,
            f"give_up_steps must be an integer >= 0 (0: never), got {self.give_up_steps!r}",
        )
        for name in ("report_period", "report_timeout", "resume_steps", "short_bout_steps"):
            value = getattr(self, name)
            check(
                isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                f"{name} must be an integer >= 1 (steps), got {value!r}",
            )
        check(
            self.report_timeout >= self.report_period,
            f"report_timeout ({self.report_timeout}) must be >= report_period "
            f"({self.report_period}): the pivot would forget planets between their heartbeats",
        )
        for name in (
            "xi2",
            "spacing_gap",
            "gather_slide",
            "epsilon_margin",
            "boundary_offset",
            "pivot_range_noise",
            "pivot_bearing_noise",
            "neighbour_range_noise",
            "neighbour_bearing_noise",
        ):
            _finite_nonneg(name, getattr(self, name))
        for name in ("v_clean", "v_travel"):
            check(
                getattr(self, name) <= MAX_SPEED,
                f"{name} must be at most {MAX_SPEED} m/s, the robots' top speed, "
                f"got {getattr(self, name)!r}",
            )
        check(
            isinstance(self.neighbour_dropout, (int, float)) and 0.0 <= self.neighbour_dropout < 1,
            f"neighbour_dropout must be a probability in [0, 1), got {self.neighbour_dropout!r}",
        )
        check(
            self.r_vision > self.d,
            f"r_vision must exceed the cleaning width d={self.d}, got r_vision={self.r_vision}",
        )
        for name in ("max_turn", "max_turn_out"):
            check(
                getattr(self, name) <= math.pi / 2,
                f"{name} must be at most pi/2 (a right angle), got {getattr(self, name)!r}",
            )
        check(
            isinstance(self.edge_band, (tuple, list))
            and len(self.edge_band) == 2
            and all(isinstance(v, (int, float)) and math.isfinite(v) for v in self.edge_band),
            f"edge_band must be a (near, far) pair of finite numbers, got {self.edge_band!r}",
        )
        near, far = self.edge_band
        check(
            0 <= near < far <= self.r_vision,
            f"edge_band must satisfy 0 <= near < far <= r_vision, got {self.edge_band!r}",
        )
        check(
            0 <= self.edge_lookahead <= self.r_vision,
            f"edge_lookahead must be in [0, r_vision], got {self.edge_lookahead!r}",
        )
        check(
            self.packing_hysteresis >= self.packing_tolerance,
            f"packing_hysteresis ({self.packing_hysteresis}) must be >= packing_tolerance "
            f"({self.packing_tolerance})",
        )
        if self.r_comm is not None:
            finite_positive("r_comm", self.r_comm)
        if self.epsilon is not None:
            finite_positive("epsilon", self.epsilon)
        if self.min_spill_area is not None:
            _finite_nonneg("min_spill_area", self.min_spill_area)

    def comm_range(self, packing_radius: float) -> float:
        """Radio range for a packing of the given circumradius."""
        return 1.25 * packing_radius if self.r_comm is None else self.r_comm

    def speck_area(self, packing_area: float) -> float:
        """Spill area below which what a robot sees is ignored as specks."""
        return 0.001 * packing_area if self.min_spill_area is None else self.min_spill_area

    def gathering_slots(self, n_planets: int) -> tuple[float, int]:
        """Radius and number of the gathering slots about the pivot: evenly spaced on the ring
        ``epsilon - epsilon_margin / 2``, as many as fit there at the safety spacing, and at
        least one per planet."""
        ring = self.gather_radius(n_planets) - 0.5 * self.epsilon_margin
        half = 0.5 * self.safety_spacing / ring
        fit = int(math.pi / math.asin(half)) if half < 1.0 else 1
        return ring, max(n_planets, fit)

    def gather_radius(self, n_planets: int) -> float:
        """Gathering threshold epsilon: a ring fitting ``n_planets`` at the safety spacing."""
        if self.epsilon is not None:
            return self.epsilon
        s = self.safety_spacing
        ring = s if n_planets <= 1 else max(s, s / (2.0 * math.sin(math.pi / n_planets)))
        return ring + self.epsilon_margin
