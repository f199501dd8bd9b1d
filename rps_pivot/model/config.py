"""The scenario: frozen, validated configuration dataclasses and their TOML loading.

:class:`ScenarioConfig` (with its :class:`Fault` and :class:`ObstacleEvent` entries) describes
one run; the controller's own parameters are :mod:`rps_pivot.model.params`'.

Every default here is a named reading of the paper (see ``docs/paper.md``); a user
changes them through keyword arguments, :func:`dataclasses.replace` or a TOML file. Unknown keys
raise, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib
from .filter_registry import filter_names
from .params import (
    DEFAULT_PROFILE,
    MAX_SPEED,
    OPERATOR_DEFAULTS,
    PROFILES,
    ControllerParams,
    as_int,
    check,
    finite_positive,
    is_int,
)

#: most iterations of one run (about 9 hours of testbed time): its series are allocated up front
MAX_ITERATIONS = 1_000_000
#: finest and coarsest raster cell, m (a finer raster of a 3 m arena would not fit in memory)
RESOLUTION_RANGE = (0.002, 0.1)

SHAPES = ("circle", "square", "triangle", "hexagon")
SPILLS = ("packing", "partial", "blob", "polygon")
TILINGS = ("single", "hex", "square", "hexagon")
SAFETY_MODES = ("apf", "cbf", "cbf-local")
ARENAS = {"paper": (-1.5, 1.5, -1.5, 1.5), "testbed": (-1.6, 1.6, -1.0, 1.0)}


@dataclass(frozen=True)
class Fault:
    """A scheduled robot fault.

    ``kind`` is ``"coverage"`` (the robot stops cleaning but moves on), ``"mobility"`` (it stops
    and becomes an obstacle) or ``"sensing"`` (vision fails: it stops, as Algorithm 1 says).
    ``robot`` is the robot index (0 is the pivot, which cannot fail). Active for
    ``start <= k < end`` (``end=None``: for good).
    """

    kind: str
    robot: int
    start: int
    end: int | None = None

    def __post_init__(self) -> None:
        for name in ("robot", "start", "end"):
            as_int(self, name)
        check(
            self.kind in ("coverage", "mobility", "sensing"),
            f"fault kind must be one of coverage, mobility, sensing, got {self.kind!r}",
        )
        check(
            is_int(self.robot) and self.robot >= 1,
            f"fault robot must be a planet index >= 1, got {self.robot!r}",
        )
        check(
            is_int(self.start) and self.start >= 0,
            f"fault start must be an iteration >= 0, got {self.start!r}",
        )
        check(
            self.end is None or (is_int(self.end) and self.end > self.start),
            f"fault end must be None or an iteration > start={self.start}, got {self.end!r}",
        )

    def active(self, k: int) -> bool:
        return self.start <= k and (self.end is None or k < self.end)


@dataclass(frozen=True)
class ObstacleEvent:
    """Line-segment obstacles that appear at iteration ``start`` (Sc. 4).

    ``segments`` is a tuple of ((x0, y0), (x1, y1)) pairs in arena coordinates.
    """

    start: int
    segments: tuple[tuple[tuple[float, float], tuple[float, float]], ...]

    def __post_init__(self) -> None:
        as_int(self, "start")
        check(
            is_int(self.start) and self.start >= 0,
            f"obstacle start must be an iteration >= 0, got {self.start!r}",
        )
        check(len(self.segments) > 0, "obstacle event needs at least one segment")
        for seg in self.segments:
            flat = [float(v) for point in seg for v in point]
            check(
                len(flat) == 4 and all(math.isfinite(v) for v in flat),
                f"obstacle segment must be ((x0, y0), (x1, y1)) of finite numbers, got {seg!r}",
            )


@dataclass(frozen=True)
class ScenarioConfig:
    """One coverage run of a single packing.

    Attributes
    ----------
    n_robots : all robots, pivot included (N = 2 is one planet).
    shape, packing_radius, packing_heading : the packing (circumradius, compass heading).
    spill : ``"packing"`` (Situation I), ``"partial"`` (Situation II), ``"blob"`` or ``"polygon"``.
    spill_coords : polygon vertices for ``spill="polygon"``.
    partial_fraction : share of the packing the Situation II spill covers.
    arena : ``"paper"`` (3 m x 3 m) or ``"testbed"`` (3.2 m x 2 m).
    safety : ``"apf"`` (potentials only), ``"cbf"`` (filtered by the rps barrier certificate) or
        ``"cbf-local"`` (each planet filtered by its own barrier certificate, from its own
        observation: :mod:`rps_pivot.model.local_safety`).
    seed : seed of every random draw of the run.
    max_iterations : hard cap on iterations.
    resolution : raster cell size, metres.
    start : ``"random"`` random well-spaced start poses, or ``"inside"`` inside the packing.
    tiling : ``"single"`` one packing centred in the arena; ``"hex"`` (circles on a hexagonal
        lattice), ``"square"`` or ``"hexagon"`` tiles of a spill larger than one packing,
        covered one after the other (Sc. 5).
    spill_radius, spill_aspect, spill_center : size, x/y stretch and centre of a ``"blob"``
        spill (``None``: 0.9 x the packing radius, centred on the packing).
    coverage_target : sequential coverage ends when this share of the whole spill is cleaned.
    herd_speed : speed of the pivot when it leads the planets to the next packing, m/s.
    processing_capacity : V, the spill area one robot can process per second (eq. 3,
        0.075 m/s x 0.33 m); the world removes at most V x TIME_STEP per robot and step.
    spill_threshold : a cell with at most this fraction of its spill left reads as clean (for
        vision, for "none sees spill" and for A(t)).
    sweep_lines : scanlines per raster row along which the swept strips are measured.
    faults : scheduled robot faults (Sc. 3).
    obstacles : obstacles appearing during the run (Sc. 4).
    profile : ``"paper"`` or ``"improved"``: the defaults of ``controller`` (see
        :meth:`ControllerParams.profile`) and of the operator options below. Applied when the
        config is built; fields given explicitly win.
    operator_rounds : most new rounds the operator starts in a packing when its team has ended
        Algorithm 1 on its own (or stalled) while the true remaining area is above 1%.
    operator_end : the operator ends a packing once the true A(t) is <= 1% and every planet is
        within epsilon (global poses), and sequential coverage once ``coverage_target`` of the
        whole spill is cleaned. Without it a packing ends when its team has finished on its own
        (all planets gathered in State 2, none seeing spill).
    operator_stall : the operator acts on a packing whose true remaining area has stopped
        shrinking (a new round in a single packing, moving on in sequential coverage; below 1%,
        ending the packing after a long stall while some planet has not finished).
    operator_revisit : sequential coverage revisits the packing with the most true spill left.
    radio_drop_rate : probability that a planet's radio report to the pivot is lost although
        the planet is within r_comm (a draw of the run's seeded generator; 0: never).
    Every operator action is counted in the run's summary (``operator_actions``).
    """

    n_robots: int = 8
    shape: str = "circle"
    packing_radius: float = 1.0
    packing_heading: float = 0.0
    spill: str = "packing"
    spill_coords: tuple[tuple[float, float], ...] = ()
    partial_fraction: float = 0.6
    arena: str = "paper"
    safety: str = "cbf"
    seed: int = 0
    max_iterations: int = 12000
    resolution: float = 0.01
    start: str = "random"
    tiling: str = "single"
    spill_radius: float | None = None
    spill_aspect: float = 1.0
    spill_center: tuple[float, float] = (0.0, 0.0)
    coverage_target: float = 0.99
    herd_speed: float = 0.05
    processing_capacity: float = 0.075 * 0.33
    spill_threshold: float = 0.05
    sweep_lines: int = 8
    controller: ControllerParams | None = None
    faults: tuple[Fault, ...] = ()
    obstacles: tuple[ObstacleEvent, ...] = ()
    profile: str = DEFAULT_PROFILE
    operator_rounds: int | None = None
    operator_end: bool | None = None
    operator_stall: bool | None = None
    operator_revisit: bool | None = None
    radio_drop_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in ("n_robots", "seed", "max_iterations", "sweep_lines", "operator_rounds"):
            as_int(self, name)
        check(self.profile in PROFILES, f"profile must be one of {PROFILES}, got {self.profile!r}")
        if self.controller is None:
            object.__setattr__(self, "controller", ControllerParams.profile(self.profile))
        check(
            isinstance(self.controller, ControllerParams),
            f"controller must be a ControllerParams, got {type(self.controller).__name__}",
        )
        for name, value in OPERATOR_DEFAULTS[self.profile].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        check(
            isinstance(self.operator_rounds, int)
            and not isinstance(self.operator_rounds, bool)
            and self.operator_rounds >= 0,
            f"operator_rounds must be an integer >= 0, got {self.operator_rounds!r}",
        )
        for name in ("operator_end", "operator_stall", "operator_revisit"):
            check(
                isinstance(getattr(self, name), bool),
                f"{name} must be true or false, got {getattr(self, name)!r}",
            )
        drop = self.radio_drop_rate
        ok = isinstance(drop, (int, float)) and not isinstance(drop, bool) and 0.0 <= drop < 1.0
        check(ok, f"radio_drop_rate must be a probability in [0, 1), got {drop!r}")
        check(
            isinstance(self.n_robots, int) and 2 <= self.n_robots <= 50,
            f"n_robots must be an integer in 2..50 (pivot included), got {self.n_robots!r}",
        )
        check(self.shape in SHAPES, f"shape must be one of {SHAPES}, got {self.shape!r}")
        check(self.spill in SPILLS, f"spill must be one of {SPILLS}, got {self.spill!r}")
        check(self.arena in ARENAS, f"arena must be one of {tuple(ARENAS)}, got {self.arena!r}")
        check(
            self.safety in filter_names(),
            f"safety must be one of {filter_names()}, got {self.safety!r}",
        )
        check(
            self.start in ("random", "inside"),
            f"start must be 'random' or 'inside', got {self.start!r}",
        )
        check(
            is_int(self.seed) and self.seed >= 0,
            f"seed must be an integer >= 0, got {self.seed!r}",
        )
        check(
            is_int(self.max_iterations) and 0 < self.max_iterations <= MAX_ITERATIONS,
            f"max_iterations must be a positive integer (at most {MAX_ITERATIONS}), "
            f"got {self.max_iterations!r}",
        )
        check(self.tiling in TILINGS, f"tiling must be one of {TILINGS}, got {self.tiling!r}")
        if self.spill_radius is not None:
            finite_positive("spill_radius", self.spill_radius)
        finite_positive("spill_aspect", self.spill_aspect)
        finite_positive("herd_speed", self.herd_speed)
        check(
            self.herd_speed <= MAX_SPEED,
            f"herd_speed must be at most {MAX_SPEED} m/s, the robots' top speed, "
            f"got {self.herd_speed!r}",
        )
        finite_positive("processing_capacity", self.processing_capacity)
        check(
            isinstance(self.spill_threshold, (int, float)) and 0.0 <= self.spill_threshold < 1.0,
            f"spill_threshold must be a fraction in [0, 1), got {self.spill_threshold!r}",
        )
        check(
            isinstance(self.sweep_lines, int) and 1 <= self.sweep_lines <= 16,
            f"sweep_lines must be an integer in 1..16, got {self.sweep_lines!r}",
        )
        check(
            0.0 < self.coverage_target <= 1.0,
            f"coverage_target must be in (0, 1], got {self.coverage_target!r}",
        )
        check(
            isinstance(self.spill_center, (tuple, list))
            and len(self.spill_center) == 2
            and all(_finite_number(v) for v in self.spill_center),
            f"spill_center must be a finite (x, y) pair, got {self.spill_center!r}",
        )
        check(
            isinstance(self.spill_coords, (tuple, list))
            and all(
                isinstance(p, (tuple, list)) and len(p) == 2 and all(_finite_number(v) for v in p)
                for p in self.spill_coords
            ),
            f"spill_coords must be (x, y) pairs of finite numbers, got {self.spill_coords!r}",
        )
        finite_positive("packing_radius", self.packing_radius)
        finite_positive("resolution", self.resolution)
        lo, hi = RESOLUTION_RANGE
        check(
            lo <= self.resolution <= hi,
            f"resolution must be in [{lo}, {hi}] m, got {self.resolution!r}",
        )
        check(
            math.isfinite(self.packing_heading),
            f"packing_heading must be finite, got {self.packing_heading!r}",
        )
        check(
            0.0 < self.partial_fraction < 1.0,
            f"partial_fraction must be in (0, 1), got {self.partial_fraction!r}",
        )
        if self.spill == "polygon":
            check(
                len(self.spill_coords) >= 3,
                f"spill='polygon' needs at least 3 spill_coords, got {len(self.spill_coords)}",
            )
        r_comm = self.controller.comm_range(self.packing_radius)
        check(
            self.packing_radius <= r_comm,
            f"packing_radius {self.packing_radius} exceeds r_comm {r_comm}: planets would lose "
            "the pivot",
        )
        x_min, x_max, y_min, y_max = ARENAS[self.arena]
        cx, cy = self.spill_center
        check(
            x_min < cx < x_max and y_min < cy < y_max,
            f"spill_center {tuple(self.spill_center)!r} is outside the {self.arena} arena "
            f"(x in ({x_min}, {x_max}), y in ({y_min}, {y_max}))",
        )
        half = min(x_max - x_min, y_max - y_min) / 2.0
        check(
            self.packing_radius <= half - 0.05,
            f"packing_radius {self.packing_radius} does not fit the {self.arena} arena "
            f"(at most {half - 0.05:.2f} m)",
        )
        for fault in self.faults:
            check(
                fault.robot < self.n_robots,
                f"fault robot {fault.robot} is not a planet of a {self.n_robots}-robot team",
            )

    @property
    def n_planets(self) -> int:
        return self.n_robots - 1

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return ARENAS[self.arena]


# ---------------------------------------------------------------------------------------------
# TOML / mapping loading


def _finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _fields_of(cls: type, data: Any, where: str) -> dict[str, Any]:
    """The keyword arguments of ``cls`` read from table ``data``; unknown keys raise ``ValueError``.

    Nested tables (faults, obstacles) may also be given as instances of their classes, so the
    presets' :class:`Fault` / :class:`ObstacleEvent` objects and their tables from TOML or
    :func:`to_mapping` load alike.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a table, got {type(data).__name__} {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where}; expected some of {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        at = f"{where}.{key}"
        if cls is ScenarioConfig and key == "controller":
            if not isinstance(value, ControllerParams):
                # a [controller] table applies on top of the scenario's profile
                profile = ControllerParams.profile(data.get("profile", DEFAULT_PROFILE))
                value = dataclasses.replace(profile, **_fields_of(ControllerParams, value, at))
        elif cls is ScenarioConfig and key == "faults":
            value = tuple(_build(Fault, f, f"{at}[{i}]") for i, f in enumerate(_items(value, at)))
        elif cls is ScenarioConfig and key == "obstacles":
            items = _items(value, at)
            value = tuple(_build(ObstacleEvent, o, f"{at}[{i}]") for i, o in enumerate(items))
        elif cls is ObstacleEvent and key == "segments":
            value = tuple(_points(seg, f"{at}[{i}]") for i, seg in enumerate(_items(value, at)))
        elif str(fields[key].type).startswith("tuple[tuple[float"):  # e.g. spill_coords
            value = _points(value, at)
        elif str(fields[key].type).startswith("tuple[float"):  # spill_center, edge_band
            value = _numbers(value, at)
        kwargs[key] = value
    return kwargs


def _build(cls: type, data: Any, where: str) -> Any:
    """Build dataclass ``cls`` from table ``data`` (an instance of ``cls`` is kept as it is)."""
    if isinstance(data, cls):
        return data
    kwargs = _fields_of(cls, data, where)
    required = [
        f.name
        for f in dataclasses.fields(cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing = [name for name in required if name not in kwargs]
    if missing:
        raise ValueError(f"{where} lacks the key(s) {missing}; a {cls.__name__} needs {required}")
    return cls(**kwargs)


def _items(value: Any, where: str) -> tuple[Any, ...]:
    """``value`` as a tuple of items; ``ValueError`` unless it is a list or tuple."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{where} must be a list, got {type(value).__name__} {value!r}")
    return tuple(value)


def _numbers(value: Any, where: str) -> tuple[float, ...]:
    """``value`` as a tuple of floats; ``ValueError`` naming it otherwise."""
    items = _items(value, where)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        raise ValueError(f"{where} must be a list of numbers, got {value!r}")
    return tuple(float(v) for v in items)


def _points(value: Any, where: str) -> tuple[tuple[float, ...], ...]:
    """``value`` as a tuple of number tuples (points)."""
    return tuple(_numbers(p, f"{where}[{i}]") for i, p in enumerate(_items(value, where)))


def scenario_from_mapping(data: Mapping[str, Any], where: str = "scenario") -> ScenarioConfig:
    """Build a :class:`ScenarioConfig` from a (TOML-like) mapping."""
    return _build(ScenarioConfig, data, where)


def read_toml(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The parsed TOML file ``path``; ``ValueError`` naming it if it is missing or invalid."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {str(path)!r} is a folder; expected a TOML file") from None
    except UnicodeDecodeError:
        raise ValueError(f"{what} {str(path)!r} is not a text (TOML) file") from None
    except OSError as exc:
        raise ValueError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{what} {str(path)!r} is not valid TOML: {exc}") from None


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Load a :class:`ScenarioConfig` from a TOML file."""
    return scenario_from_mapping(read_toml(path), where=str(path))


def to_mapping(config: Any) -> dict[str, Any]:
    """A JSON/TOML-friendly dict of a config dataclass (nested dataclasses become dicts).

    :func:`scenario_from_mapping` of it gives back an equal config.
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise TypeError(
            "to_mapping expects a config dataclass (ScenarioConfig, ControllerParams, Fault, "
            f"ObstacleEvent), got {type(config).__name__} {config!r}"
        )
    return dataclasses.asdict(config)


def _toml_value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} has no TOML form (finite numbers only)")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, where) for v in value) + "]"
    raise ValueError(f"{where} = {value!r} has no TOML form")


def _toml_table(mapping: Mapping[str, Any], where: str) -> list[str]:
    """``key = value`` lines of the plain entries of ``mapping`` (``None`` left to defaults)."""
    return [
        f"{key} = {_toml_value(value, f'{where}.{key}')}"
        for key, value in mapping.items()
        if value is not None
        and not isinstance(value, Mapping)
        and key not in ("faults", "obstacles")
    ]


def to_toml(config: ScenarioConfig) -> str:
    """``config`` as the TOML document ``--config`` and :func:`load_scenario` take.

    Every field is written (``None`` ones, which mean "derived", are left out), so the file
    pins the whole scenario: :func:`load_scenario` of it gives back an equal config.
    """
    if not isinstance(config, ScenarioConfig):
        raise TypeError(f"to_toml expects a ScenarioConfig, got {type(config).__name__} {config!r}")
    data = to_mapping(config)
    lines = _toml_table(data, "scenario")
    lines += ["", "[controller]", *_toml_table(data["controller"], "controller")]
    for key in ("faults", "obstacles"):
        for entry in data[key]:
            lines += ["", f"[[{key}]]", *_toml_table(entry, key)]
    return "\n".join(lines) + "\n"
