"""What the safety comparison runs: its cases (a preset plus overrides), modes and run specs.

A :class:`Case` is one scenario setting (Sc. 1 shapes with N = 8, Sc. 2 team sizes); a
:class:`RunSpec` one run of a case in one safety mode with one seed, and a :class:`RunOutcome`
what came of it. The testbed's collision distances are read from the rps API.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rps_pivot.model.metrics import RunResult

#: the safety modes compared, in table order
MODES = ("apf", "cbf", "cbf-local")


MODE_NAMES = {"apf": "APF only", "cbf": "barrier-certified", "cbf-local": "local certificate"}


MODE_COLOURS = {"apf": "tab:orange", "cbf": "tab:blue", "cbf-local": "tab:green"}


#: Sc. 1 packing shapes (panel order of Fig. 4) and Sc. 2 team sizes (Table I)
SC1_SHAPES = ("triangle", "square", "hexagon", "circle")


SC2_SIZES = (2, 6, 11, 16)


#: summary metrics aggregated per case and mode
METRICS = (
    "too_close_pairs",
    "too_close_steps",
    "min_distance",
    "out_of_bounds_steps",
    "k_stop",
    "k_converge",
    "distance_to_k_stop",
    "qp_seconds_per_step",
)


def collision_threshold() -> float:
    """The testbed's too-close distance between collision centres (m)."""
    from robotarium_shim.robotarium import ARobotarium

    return float(ARobotarium.COLLISION_DIAMETER)


@dataclass(frozen=True)
class Case:
    """One scenario setting compared across modes and seeds: a preset plus overrides."""

    label: str
    scenario: str
    overrides: tuple[tuple[str, Any], ...] = ()

    def config(self, safety: str, seed: int, max_iterations: int | None = None):
        """The :class:`~rps_pivot.model.config.ScenarioConfig` of this case (one mode, seed)."""
        from .scenarios import scenario_config

        extra: dict[str, Any] = {"safety": safety, "seed": seed}
        if max_iterations is not None:
            extra["max_iterations"] = max_iterations
        return scenario_config(self.scenario, **{**dict(self.overrides), **extra})


def sc1_case(shape: str, n_robots: int = 8) -> Case:
    """Sc. 1 on one packing shape (the square axis-aligned, as drawn in Fig. 4)."""
    overrides: dict[str, Any] = {"n_robots": n_robots, "shape": shape}
    if shape == "square":
        overrides["packing_heading"] = math.pi / 4
    return Case(f"sc1-{shape}", "sc1", tuple(overrides.items()))


def sc2_case(n_robots: int) -> Case:
    """Sc. 2 with a team of ``n_robots`` (pivot included) on the circular packing."""
    return Case(f"sc2-n{n_robots}", "sc2", (("n_robots", n_robots),))


def default_cases() -> list[Case]:
    """Sc. 1 (four shapes, N = 8) and Sc. 2 (N = 2, 6, 11, 16)."""
    return [sc1_case(s) for s in SC1_SHAPES] + [sc2_case(n) for n in SC2_SIZES]


#: cases whose seed-0 minimum-distance curves are plotted (when present)
REPRESENTATIVE = ("sc1-square", "sc1-circle", "sc2-n2", "sc2-n16")


@dataclass(frozen=True)
class RunSpec:
    """One run: a case in one safety mode with one seed.

    ``keep`` returns the whole :class:`RunResult` (poses, series, snapshots) to the driver;
    otherwise only the summary and the minimum-distance series come back.
    """

    case: Case
    safety: str
    seed: int
    max_iterations: int | None = None
    keep: bool = False
    snapshot_every: int = 0
    #: the shim's hardware model (:class:`robotarium_shim._sim.hardware.GTernalModel`; None: exact)
    #: and a label for it in the run id; the hardware draw is the seed
    hardware: Any = None
    variant: str = ""

    @property
    def id(self) -> str:
        tail = f"-{self.variant}" if self.variant else ""
        return f"{self.case.label}-{self.safety}-s{self.seed}{tail}"


@dataclass
class RunOutcome:
    """What a run sends back: its record (config and summary) and, if kept, the full result."""

    spec: RunSpec
    record: dict[str, Any]
    min_distance: np.ndarray
    result: RunResult | None = field(default=None, repr=False)


def collision_offset() -> float:
    from robotarium_shim.robotarium import ARobotarium

    return float(ARobotarium.COLLISION_OFFSET)


def representative_cases(cases: Sequence[Case]) -> list[Case]:
    """The :data:`REPRESENTATIVE` cases present in ``cases`` (else the first four)."""
    chosen = [c for c in cases if c.label in REPRESENTATIVE]
    return chosen or list(cases[:4])
