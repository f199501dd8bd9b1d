"""``rps-pivot verify``: run a testbed script as the testbed would, over several starts.

    rps-pivot verify experiment.py [--starts K] [--seed S] [--solver osqp|testbed] [--jobs J]
                     [--declared-duration S] [--robots N] [--timeout S]
                     [--hardware gternal --draws M]

The testbed draws new charger poses for every submission, so a script must be safe from every
draw. ``verify`` runs the script K times (K charger draws: shim seeds derived from S with
``numpy.random.SeedSequence``), each in a fresh process on the shim's strict testbed mode
(``python -m robotarium_shim --strict``: testbed arena, rps API v1 and shim-only names absent,
importing what the testbed lacks fails, not in real time), with the testbed's start-up drive
from the chargers (no skipping) given up at 27,000 iterations (900 s), in a temporary folder
that receives the files it saves.

A start is rejected (exit status 1) when the shim's ``debug()`` says "will NOT run" (any
too-close pair-count or out-of-bounds step, the start-up drive never reaching its initial
conditions, more than 20 robots), when the script fails or never calls ``debug()``, imports at
module level a package the testbed lacks, imports an rps API v1 name, runs over 900 s or
over 1.5 x the declared duration, or uses a robot count other than declared. Actuator-limit
steps are only a warning, as on the testbed. The declared values default to the script's
``ROBOTS`` / ``DECLARED_DURATION_S`` constants (what ``rps-pivot bundle`` writes); the coverage
comes from the metrics the script saved. ``--solver testbed`` solves the shim's barrier QPs
with cvxopt at the testbed's loose settings (needs cvxopt), so tolerance effects show too.

``--hardware gternal --draws M`` runs every start once on the exact simulator (the ideal run) and
M times on the shim's GTernal hardware model (:mod:`robotarium_shim._sim.hardware`, draws 0..M-1 of
its per-robot errors; the charger draw stays the start's). Per start and draw it reports the
hard errors, the smallest distance between collision centres (and its margin to
``COLLISION_DIAMETER`` = 0.135 m), the smallest wall margin, the coverage, k_stop and k_converge
and their change from the ideal run, and the script's own computation per iteration (median
and 99th percentile; a warning above 20 ms, as the testbed stretches iterations over 33 ms).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.studies.cmdline import integer

from .verify_report import (
    COMPUTE_WARNING,
    DURATION_RATIO,
    LOOP_SECONDS,
    MAX_DURATION,
    MAX_ITERATIONS,
)
from .verify_report import NEVER_REACHES as NEVER_REACHES  # experiments/verify_study.py

HELP = "run a testbed script in the shim's strict testbed mode over K starts; report the verdict"

SOLVERS = ("osqp", "testbed")
#: hardware models of ``--hardware`` (``off``: the exact simulator)
HARDWARE = ("off", "gternal")
#: upper bounds of ``--starts`` and ``--draws`` (each start is a process of minutes)
MAX_STARTS = 1000
MAX_DRAWS = 100


@dataclass
class StartResult:
    """One start (one charger draw) of a script; ``reasons`` empty means it would run."""

    start: int
    seed: int
    draw: int | None = None  # hardware draw (None: the exact simulator)
    report: dict[str, Any] | None = None
    coverage: float | None = None
    metrics_file: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return not self.reasons

    @property
    def verdict(self) -> str:
        """``rejected``, ``warnings`` (actuator steps only) or ``ok``."""
        if self.reasons:
            return "rejected"
        if self.report is not None and self.report.get("actuator"):
            return "warnings"
        return "ok"

    def count(self, key: str) -> int | None:
        return None if self.report is None else self.report.get(key)

    def value(self, key: str) -> Any:
        """A value of the shim's report (``min_pair_distance``, ...), None if absent."""
        return None if self.report is None else self.report.get(key)

    def compute_ms(self, stat: str) -> float | None:
        """The script's computation per iteration: ``median``, ``p99`` or ``max``, ms."""
        c = self.value("compute_ms") or {}
        return c.get(stat)


_VERDICT_ORDER = {"ok": 0, "warnings": 1, "rejected": 2}


@dataclass
class Verification:
    """What ``verify`` found over every start; accepted only if every start is."""

    script: str
    solver: str
    seed: int
    declared_duration: float | None
    declared_robots: int | None
    starts: list[StartResult] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)  # static, for every start
    warnings: list[str] = field(default_factory=list)
    hardware: str = "off"
    draws: int = 0
    ideal: list[StartResult] = field(default_factory=list)  # hardware: the exact runs

    @property
    def accepted(self) -> bool:
        return not self.reasons and all(s.accepted for s in self.starts)

    @property
    def worst(self) -> str:
        """The worst verdict over the starts (``rejected`` with a static reason)."""
        if self.reasons:
            return "rejected"
        return max((s.verdict for s in self.starts), key=_VERDICT_ORDER.get, default="ok")

    def lines(self) -> list[str]:
        """The report ``rps-pivot verify`` prints."""
        from .verify_report import report_lines

        return report_lines(self)


def start_seeds(seed: int, starts: int) -> list[int]:
    """Shim seeds of ``starts`` charger draws, derived from ``seed``."""
    children = np.random.SeedSequence(seed).spawn(starts)
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]


def _declared_constants(tree: ast.Module) -> dict[str, Any]:
    found: dict[str, Any] = {}
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
            target = stmt.targets[0]
            if isinstance(target, ast.Name) and target.id in ("ROBOTS", "DECLARED_DURATION_S"):
                try:
                    found[target.id] = ast.literal_eval(stmt.value)
                except ValueError:
                    pass
    return found


def static_imports(tree: ast.Module) -> tuple[list[str], list[str]]:
    """Testbed-missing packages imported at module level, and in functions / ImportError guards."""
    from robotarium_shim._sim.runner import TESTBED_MISSING

    top: list[str] = []
    nested: list[str] = []
    stack: list[tuple[ast.AST, bool]] = [(tree, False)]
    while stack:
        node, in_func = stack.pop()
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        for n in names:
            root = n.partition(".")[0]
            if root in TESTBED_MISSING:
                (nested if in_func else top).append(root)
        guarded = isinstance(node, ast.Try) and any(
            isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
            for h in node.handlers
        )
        for child in ast.iter_child_nodes(node):
            func = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            stack.append((child, in_func or func or guarded))
    return sorted(set(top)), sorted(set(nested) - set(top))


def uploaded_with(script: Path, tree: ast.Module) -> list[tuple[str, ast.Module]]:
    """(``"NAME.py "``, its tree) for each flat file beside ``script`` that it imports at
    module level (the testbed takes several files: ``bundle --runtime-file``)."""
    found = []
    for node in tree.body:
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names = [node.module]
        for name in names:
            path = script.parent / f"{name}.py"
            if "." not in name and path.is_file():
                try:
                    found.append((f"{path.name} ", ast.parse(path.read_text())))
                except SyntaxError as exc:
                    raise ValueError(f"{str(path)!r} is not valid Python: {exc.msg}") from None
    return found


def v1_names(tree: ast.Module) -> list[str]:
    """rps API v1 names the script imports from ``rps.utilities``, and ``call_at_scripts_end``.

    The testbed runs API v2 only: these fail there, reached or not at verify time.
    """
    from robotarium_shim._sim.deprecation import V1_NAMES

    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("rps.utilities"):
            sub = (node.module or "").rpartition(".")[2]
            found |= {a.name for a in node.names if a.name in V1_NAMES.get(sub, ())}
        elif isinstance(node, ast.Attribute) and node.attr == "call_at_scripts_end":
            found.add(node.attr)
    return sorted(found)


def _load_metrics(folder: Path) -> tuple[str | None, dict[str, Any] | None]:
    for path in sorted(folder.glob("*.npy")):
        try:
            value = np.load(path, allow_pickle=True)
        except (OSError, ValueError):
            continue
        if value.dtype == object and value.shape == ():
            value = value.item()
        if isinstance(value, dict):
            summary = value.get("summary", value)
            if isinstance(summary, dict) and "coverage" in summary:
                return path.name, summary
    return None, None


def run_start(
    script: Path,
    start: int,
    seed: int,
    *,
    solver: str,
    declared_duration: float | None,
    declared_robots: int | None,
    timeout: float,
    draw: int | None = None,
) -> StartResult:
    """Run ``script`` once in strict testbed mode with shim seed ``seed`` and judge it.

    ``draw``: run on the GTernal hardware model with that draw of its errors (None: exact).
    """
    result = StartResult(start, seed, draw)
    with tempfile.TemporaryDirectory(prefix="rps-verify-") as tmp:
        folder = Path(tmp)
        report_path = folder / ".debug-report.json"
        env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
        env["MPLBACKEND"] = "Agg"
        env["RPS_SHIM_SOLVER"] = solver
        env["RPS_SHIM_STARTUP_LIMIT"] = str(MAX_ITERATIONS)
        if draw is not None:
            env["RPS_SHIM_HARDWARE"] = "gternal"
            env["RPS_SHIM_HARDWARE_DRAW"] = str(draw)
        cmd = [
            sys.executable,
            "-m",
            "robotarium_shim",
            "--strict",
            "--fast",
            "--arena",
            "testbed",
            "--seed",
            str(seed),
            "--report",
            str(report_path),
            str(script.resolve()),
        ]
        try:
            done = subprocess.run(
                cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=timeout
            )
        except subprocess.TimeoutExpired:
            result.reasons.append(f"the script did not finish within {timeout:g} s of wall time")
            return result
        if report_path.exists():
            result.report = json.loads(report_path.read_text())
        if "Traceback (most recent call last)" in done.stderr or done.returncode not in (0, 1):
            last = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
            result.reasons.append(
                f"the script failed: {last[-1].strip() if last else done.returncode}"
            )
        elif result.report is None:
            result.reasons.append("the script never called r.debug()")
        result.metrics_file, summary = _load_metrics(folder)
        if summary is not None:
            result.summary = summary
            cov = summary.get("coverage")
            result.coverage = float(cov) if cov is not None else None

    rep = result.report
    if rep is None:
        return result
    if rep.get("verdict") == "will_not_run":
        result.reasons.extend(str(r) for r in rep.get("reasons", ()) if "QP failure" not in r)
    if declared_robots is not None and rep["n_robots"] != declared_robots:
        result.reasons.append(f"{rep['n_robots']} robots used but {declared_robots} declared")
    seconds = float(rep["estimated_seconds"])
    if seconds > MAX_DURATION:
        result.reasons.append(f"run time {seconds:.1f} s exceeds {MAX_DURATION:g} s")
    if declared_duration is not None and seconds > DURATION_RATIO * declared_duration:
        result.reasons.append(
            f"run time {seconds:.1f} s exceeds {DURATION_RATIO} x the declared "
            f"{declared_duration:g} s"
        )
    if rep.get("skip_initialization"):
        result.warnings.append("skip_initialization=True: the testbed drives from the chargers")
    if rep.get("actuator"):
        result.warnings.append(
            f"{rep['actuator']} steps with commands over the actuator limit (a testbed warning)"
        )
    p99 = result.compute_ms("p99")
    if draw is not None and p99 is not None and p99 > 1e3 * COMPUTE_WARNING:
        result.warnings.append(
            f"the script's computation per iteration reaches {p99:.1f} ms (p99), over "
            f"{1e3 * COMPUTE_WARNING:.0f} ms; beyond {1e3 * LOOP_SECONDS:.0f} ms the testbed "
            "stretches the iteration while the robots keep the last command"
        )
    return result


def verify_script(
    script: str | Path,
    *,
    starts: int = 1,
    seed: int = 0,
    solver: str = "osqp",
    jobs: int = 1,
    declared_duration: float | None = None,
    declared_robots: int | None = None,
    timeout: float = 3600.0,
    hardware: str = "off",
    draws: int = 1,
) -> Verification:
    """Run ``script`` over ``starts`` charger draws in strict testbed mode and judge it.

    With ``hardware="gternal"`` every start runs once exactly and ``draws`` times on the
    hardware model (see the module docstring).
    """
    script = Path(script)
    if not script.is_file():
        raise ValueError(f"script {str(script)!r} does not exist or is not a file")
    if script.suffix != ".py":
        raise ValueError(f"script {str(script)!r} is not a .py file")
    try:
        source = script.read_text()
        tree = ast.parse(source, filename=str(script))
    except (SyntaxError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"script {str(script)!r} is not valid Python: {exc}") from None
    if not source.strip():
        raise ValueError(f"script {str(script)!r} is empty; expected a testbed script")
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise ValueError(f"--starts must be a positive integer, got {starts!r}")
    if starts > MAX_STARTS:
        raise ValueError(
            f"--starts {starts} is more than the limit of {MAX_STARTS} starts (each start runs "
            "the whole script in its own process)"
        )
    if hardware not in HARDWARE:
        raise ValueError(f"--hardware must be one of {list(HARDWARE)}, got {hardware!r}")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"--draws must be a positive integer, got {draws!r}")
    if draws > MAX_DRAWS:
        raise ValueError(f"--draws {draws} is more than the limit of {MAX_DRAWS} draws")
    if draws > 1 and hardware == "off":
        raise ValueError(f"--draws {draws} needs --hardware gternal (the exact run has no draws)")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {seed!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs must be a positive integer, got {jobs!r}")
    if solver not in SOLVERS:
        raise ValueError(f"--solver must be one of {list(SOLVERS)}, got {solver!r}")
    if solver == "testbed" and importlib.util.find_spec("cvxopt") is None:
        raise ValueError(
            "--solver testbed needs cvxopt, which is not installed (pip install cvxopt)"
        )
    if not timeout > 0:
        raise ValueError(f"--timeout must be > 0 seconds, got {timeout!r}")
    if declared_duration is not None and not declared_duration > 0:
        raise ValueError(f"--declared-duration must be > 0 seconds, got {declared_duration!r}")
    if declared_robots is not None and not 0 < declared_robots:
        raise ValueError(f"--robots must be a positive integer, got {declared_robots!r}")
    constants = _declared_constants(tree)
    if declared_duration is None and isinstance(constants.get("DECLARED_DURATION_S"), (int, float)):
        declared_duration = float(constants["DECLARED_DURATION_S"])
    if declared_robots is None and isinstance(constants.get("ROBOTS"), int):
        declared_robots = int(constants["ROBOTS"])

    result = Verification(str(script), solver, seed, declared_duration, declared_robots)
    if hardware != "off":
        result.hardware, result.draws = hardware, draws
    for where, source in [("", tree), *uploaded_with(Path(script), tree)]:
        top, nested = static_imports(source)
        for name in top:
            result.reasons.append(f"{where}imports {name}, which the testbed does not have")
        for name in nested:
            result.warnings.append(
                f"{where}imports {name} in a function or ImportError guard (fails if reached)"
            )
        for name in v1_names(source):
            result.reasons.append(
                f"{where}uses {name}, an rps API v1 name the testbed (API v2) lacks"
            )

    seeds = start_seeds(seed, starts)
    kwargs = {
        "solver": solver,
        "declared_duration": declared_duration,
        "declared_robots": declared_robots,
        "timeout": timeout,
    }
    if hardware == "off":
        runs = [(k, s, None) for k, s in enumerate(seeds)]
    else:  # per start: the ideal run, then the draws
        runs = [(k, s, d) for k, s in enumerate(seeds) for d in (None, *range(draws))]
    if jobs == 1 or len(runs) == 1:
        done = [run_start(script, k, s, draw=d, **kwargs) for k, s, d in runs]
    else:
        from joblib import Parallel, delayed

        # each run is its own process: threads only wait for them
        done = list(
            Parallel(n_jobs=min(jobs, len(runs)), backend="threading")(
                delayed(run_start)(script, k, s, draw=d, **kwargs) for k, s, d in runs
            )
        )
    if hardware == "off":
        result.starts = done
    else:
        result.ideal = [r for r in done if r.draw is None]
        result.starts = [r for r in done if r.draw is not None]
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot verify``."""
    parser.add_argument("script", help="the testbed script (e.g. from rps-pivot bundle)")
    parser.add_argument(
        "--starts", type=integer, default=1, metavar="K", help="charger draws to run (default 1)"
    )
    parser.add_argument(
        "--seed", type=integer, default=0, metavar="S", help="seed of the draws (default 0)"
    )
    parser.add_argument(
        "--solver",
        choices=SOLVERS,
        default="osqp",
        help="barrier QP solver of the shim: osqp (default) or testbed (cvxopt at the "
        "testbed's settings; needs cvxopt)",
    )
    parser.add_argument(
        "--jobs", type=integer, default=1, metavar="J", help="starts run at once (default 1)"
    )
    parser.add_argument(
        "--declared-duration",
        type=float,
        metavar="S",
        help="declared duration, seconds (default: the script's DECLARED_DURATION_S)",
    )
    parser.add_argument(
        "--robots", type=integer, metavar="N", help="declared robot count (default: ROBOTS)"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=3600.0,
        metavar="S",
        help="wall-time limit per start, seconds",
    )
    parser.add_argument(
        "--hardware",
        choices=HARDWARE,
        default="off",
        help="gternal: also run every start on the shim's GTernal hardware model (gain errors, "
        "wheel lag, latency, tracking noise, loop stretch; docs/hardware.md); off (default)",
    )
    parser.add_argument(
        "--draws",
        type=integer,
        default=1,
        metavar="M",
        help="hardware draws per start with --hardware gternal (default 1)",
    )


def run(args: argparse.Namespace) -> int:
    """``rps-pivot verify``: print the report; exit 1 if the testbed would reject a start."""
    result = verify_script(
        args.script,
        starts=args.starts,
        seed=args.seed,
        solver=args.solver,
        jobs=args.jobs,
        declared_duration=args.declared_duration,
        declared_robots=args.robots,
        timeout=args.timeout,
        hardware=args.hardware,
        draws=args.draws,
    )
    print("\n".join(result.lines()))
    return 0 if result.accepted else 1
