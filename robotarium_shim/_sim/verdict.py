"""The verdict of ``Robotarium.debug()``: counted and worded as the public v2 simulator does.

:func:`assess` turns a run's counts into a :class:`DebugReport` (the printed text included);
:func:`write_report` saves one as JSON; :func:`last_debug_report` gives the report of the last
``debug()`` call in this context. The shim's own checks (more than 20 robots, a declared robot
count or duration broken, a start-up drive stopped at its cap) are hard errors here too.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from robotarium_shim._sim.errors import ErrorCounts

__all__ = [
    "MAX_DURATION_RATIO",
    "MAX_TESTBED_ROBOTS",
    "NEVER_REACHES",
    "TESTBED_MAX_ITERATIONS",
    "DebugReport",
    "assess",
    "last_debug_report",
    "run_extras",
    "write_report",
]

#: Shim checks beyond the public simulator's ``debug()`` (public rules of the testbed).
MAX_TESTBED_ROBOTS = 20
MAX_DURATION_RATIO = 1.5
#: The testbed stops an experiment after 900 s: about 27,000 iterations, start-up included.
TESTBED_MAX_ITERATIONS = 27_000
#: The hard error recorded when the start-up drive hits ``startup_limit``.
NEVER_REACHES = "never reaches its initial conditions"


@dataclass(frozen=True)
class DebugReport:
    """Verdict of :meth:`Robotarium.debug`, counted and worded as the public v2 simulator does.

    ``verdict`` is ``"ok"`` (no counts), ``"warnings"`` (actuator counts only) or
    ``"will_not_run"`` (any too-close or out-of-bounds count, or a shim check: more than 20
    robots, a declared count or duration broken, a start-up drive stopped at its cap).
    ``lines`` are the non-empty lines ``debug()`` prints and ``stdout`` all of it.
    ``too_close`` is in pair counts; ``too_close_iterations`` (steps with any pair) is kept for
    information and plays no part in the verdict.
    """

    iterations: int
    estimated_seconds: float
    too_close: int
    out_of_bounds: int
    actuator: int
    qp_failures: int
    n_robots: int
    verdict: str
    reasons: tuple[str, ...]
    too_close_iterations: int = 0
    lines: tuple[str, ...] = ()
    stdout: str = ""
    startup_iterations: int | None = None

    def __post_init__(self) -> None:
        if self.verdict not in ("ok", "warnings", "will_not_run"):
            raise ValueError(
                f"verdict={self.verdict!r}; expected 'ok', 'warnings' or 'will_not_run'"
            )


_last_report: contextvars.ContextVar[DebugReport | None] = contextvars.ContextVar(
    "robotarium_shim_last_debug_report", default=None
)


def last_debug_report() -> DebugReport | None:
    """The report of the last ``debug()`` call in this context (None if none)."""
    return _last_report.get()


def remember_report(report: DebugReport) -> None:
    """Make ``report`` the last ``debug()`` report of this context."""
    _last_report.set(report)


@contextlib.contextmanager
def fresh_report() -> Iterator[None]:
    """Within the block, :func:`last_debug_report` starts at None; restored after it."""
    token = _last_report.set(None)
    try:
        yield
    finally:
        _last_report.reset(token)


def assess(
    errors: ErrorCounts,
    iterations: int,
    time_step: float,
    n_robots: int,
    *,
    startup_error: str | None = None,
    startup_iterations: int | None = None,
    declared_duration: float | None = None,
    declared_robots: int | None = None,
) -> DebugReport:
    """The :class:`DebugReport` of a run with these counts (nothing printed).

    Parameters
    ----------
    errors : ErrorCounts
        The run totals.
    iterations : int
        Iterations so far, start-up drive included.
    time_step : float
        Seconds per iteration (``TIME_STEP``).
    n_robots : int
        Robots in the run.
    startup_error : str or None
        The "never reaches its initial conditions" hard error, if recorded.
    startup_iterations : int or None
        Iterations the start-up drive took (kept in the report).
    declared_duration, declared_robots : float or int or None
        What the script declared (checked when given).
    """
    e = errors
    iters = iterations
    seconds = iters * time_step
    fatal: list[str] = []
    if e.too_close:
        fatal.append(
            f"\t Simulation had {e.too_close} time steps where robots were too close "
            "(potential collision)."
        )
    if e.out_of_bounds:
        fatal.append(
            f"\t Simulation had {e.out_of_bounds} time steps where robots were outside boundaries."
        )
    # The shim's own checks (the public simulator's debug() does not make these).
    if startup_error is not None:
        fatal.append(f"\t Simulation {NEVER_REACHES} ({startup_error}).")
    if n_robots > MAX_TESTBED_ROBOTS:
        fatal.append(
            f"\t Simulation used {n_robots} robots (the testbed runs at most {MAX_TESTBED_ROBOTS})."
        )
    if declared_robots is not None and declared_robots != n_robots:
        fatal.append(f"\t Simulation used {n_robots} robots but {declared_robots} were declared.")
    if declared_duration is not None and seconds > MAX_DURATION_RATIO * declared_duration:
        fatal.append(
            f"\t Simulation ran {seconds:.1f} s, over {MAX_DURATION_RATIO} x the declared "
            f"{declared_duration:.1f} s."
        )
    blocks: list[list[str]] = [
        [f"Your simulation took approximately {seconds:.2f} real seconds to execute."]
    ]
    warn: list[str] = []
    if fatal:
        verdict = "will_not_run"
        blocks += [
            ["Errors detected, your script will NOT run on the Robotarium!"],
            ["Errors:", *fatal],
            [
                "Please fix the noted errors in your simulation; otherwise, your experiment "
                "will be rejected."
            ],
        ]
    elif e.actuator:
        verdict = "warnings"
        pct = 100.0 * e.actuator / max(iters, 1)
        warn.append(
            f"WARNING: {e.actuator} out of {iters} (~{pct:.0f}%) timesteps had velocity "
            "command(s) exceed actuator limits."
        )
        blocks += [
            ["No hard errors detected, your script will run on the Robotarium!"],
            [
                *warn,
                "         A large percentage of exceeded actuator commands will cause noticeable",
                "         differences between this simulation and the physical Robotarium.",
            ],
        ]
    else:
        verdict = "ok"
        blocks += [
            ["No errors or warnings in your simulation!  Your script will run on the Robotarium!"]
        ]
    # The public simulator ends its no-error verdict with one blank line more.
    tail = "\n\n" if verdict == "ok" else "\n"
    stdout = "\n\n".join("\n".join(b) for b in blocks) + tail
    notes = []
    if e.qp_failures:
        notes.append(
            f"{e.qp_failures} barrier QP failure(s) (the certificate commanded zeros; "
            "counted by the shim only)"
        )
    return DebugReport(
        iterations=iters,
        estimated_seconds=seconds,
        too_close=e.too_close,
        out_of_bounds=e.out_of_bounds,
        actuator=e.actuator,
        qp_failures=e.qp_failures,
        n_robots=n_robots,
        verdict=verdict,
        reasons=tuple(line.strip() for line in fatal + warn) + tuple(notes),
        too_close_iterations=e.too_close_iterations,
        lines=tuple(line for line in stdout.splitlines() if line),
        stdout=stdout,
        startup_iterations=startup_iterations,
    )


def run_extras(
    min_pair_distance: float,
    min_wall_margin: float,
    compute_times: list[float],
    hardware,
    hardware_draw: int,
) -> dict[str, object]:
    """What the report adds beyond the verdict: the smallest collision-centre distance and wall
    margin, the script's computation per iteration (ms) and the hardware model (or None)."""
    import math

    import numpy as np

    t = 1e3 * np.asarray(compute_times, dtype=float)
    stats = {"median": 50, "p99": 99, "max": 100}
    return {
        "min_pair_distance": float(min_pair_distance) if math.isfinite(min_pair_distance) else None,
        "min_wall_margin": float(min_wall_margin) if math.isfinite(min_wall_margin) else None,
        "compute_ms": {
            "steps": int(t.size),
            **{k: float(np.percentile(t, q)) if t.size else None for k, q in stats.items()},
        },
        "hardware": None
        if hardware is None
        else {
            "model": dataclasses.asdict(hardware.model),
            "draw": hardware_draw,
            "robot_seconds": hardware.elapsed,
        },
    }


def write_report(report: DebugReport, path: str, extra: Mapping[str, object]) -> None:
    """Write ``report`` plus ``extra`` (how the Robotarium was built) as JSON, atomically."""
    doc = dataclasses.asdict(report)
    doc["reasons"] = list(report.reasons)
    doc["lines"] = list(report.lines)
    doc["too_close_pairs"] = report.too_close
    doc.update(extra)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".report.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=2, sort_keys=True)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
