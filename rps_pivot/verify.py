"""``rps-pivot verify``: run a testbed script as the testbed would and give the verdict.

    rps-pivot verify experiment.py [--declared-duration S] [--robots N] [--timeout S]

The script runs in a fresh process on the shim's strict testbed mode (``python -m
robotarium_shim --strict``: testbed arena, rps API v1 names absent, importing what the testbed
lacks fails, not in real time), in a temporary folder that receives the files it saves. The
verdict follows the public verifier rules: more than 100 iterations with robots too close or
with a robot outside the arena, more than 20 robots, a run over 900 s or over 1.5 x the declared
duration, or a robot count other than declared reject the experiment (exit code 1). The
declared values default to the script's ``ROBOTS`` / ``DECLARED_DURATION_S`` constants (what
``rps-pivot bundle`` writes). The coverage comes from the metrics the script saved.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HELP = "run a testbed script in the shim's strict testbed mode and report the verdict"

MAX_TOO_CLOSE = 100
MAX_OUT_OF_BOUNDS = 100
MAX_ROBOTS = 20
MAX_DURATION = 900.0
DURATION_RATIO = 1.5


@dataclass
class Verification:
    """What ``verify`` found; ``reasons`` empty means the experiment would be accepted."""

    script: str
    report: dict[str, Any] | None
    declared_duration: float | None
    declared_robots: int | None
    coverage: float | None = None
    metrics_file: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def accepted(self) -> bool:
        return not self.reasons

    def lines(self) -> list[str]:
        out = [
            f"rps-pivot verify {Path(self.script).name} (strict testbed mode: testbed arena, "
            "testbed imports only, rps API v1 names absent, not in real time)"
        ]
        rep = self.report
        if rep is not None:
            declared = "not declared" if self.declared_robots is None else self.declared_robots
            out.append(f"robots: {rep['n_robots']} (declared {declared}; limit {MAX_ROBOTS})")
            dur = (
                "not declared"
                if self.declared_duration is None
                else f"{self.declared_duration:g} s, x {DURATION_RATIO} = "
                f"{DURATION_RATIO * self.declared_duration:g} s"
            )
            out.append(
                f"run time: {rep['estimated_seconds']:.1f} s ({rep['iterations']} iterations; "
                f"limit {MAX_DURATION:g} s; declared {dur})"
            )
            out.append(
                f"too-close iterations: {rep['too_close_iterations']} "
                f"({rep['too_close']} pair counts; limit {MAX_TOO_CLOSE})"
            )
            out.append(
                f"out-of-bounds iterations: {rep['out_of_bounds']} (limit {MAX_OUT_OF_BOUNDS})"
            )
            out.append(f"actuator-limit iterations: {rep['actuator']} (warning only)")
        if self.coverage is not None:
            s = self.summary
            out.append(
                f"coverage: {100 * self.coverage:.2f}% (from {self.metrics_file}; "
                f"k_stop={s.get('k_stop')}, k_converge={s.get('k_converge')})"
            )
        else:
            out.append("coverage: n/a (the script saved no metrics with a 'coverage' entry)")
        out.extend(f"warning: {w}" for w in self.warnings)
        if self.accepted:
            out.append("verdict: accepted")
        else:
            out.append("verdict: REJECTED: " + "; ".join(self.reasons))
        return out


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
    from robotarium_shim.__main__ import TESTBED_MISSING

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


def verify_script(
    script: str | Path,
    *,
    declared_duration: float | None = None,
    declared_robots: int | None = None,
    timeout: float = 3600.0,
) -> Verification:
    """Run ``script`` in strict testbed mode and judge it (see the module doc)."""
    script = Path(script)
    if not script.is_file():
        raise ValueError(f"script {str(script)!r} does not exist or is not a file")
    if script.suffix != ".py":
        raise ValueError(f"script {str(script)!r} is not a .py file")
    try:
        tree = ast.parse(script.read_text(), filename=str(script))
    except (SyntaxError, UnicodeDecodeError) as exc:
        raise ValueError(f"script {str(script)!r} is not valid Python: {exc}") from None
    if declared_duration is not None and not declared_duration > 0:
        raise ValueError(f"--declared-duration must be > 0 seconds, got {declared_duration!r}")
    if declared_robots is not None and not 0 < declared_robots:
        raise ValueError(f"--robots must be a positive integer, got {declared_robots!r}")
    constants = _declared_constants(tree)
    if declared_duration is None and isinstance(constants.get("DECLARED_DURATION_S"), (int, float)):
        declared_duration = float(constants["DECLARED_DURATION_S"])
    if declared_robots is None and isinstance(constants.get("ROBOTS"), int):
        declared_robots = int(constants["ROBOTS"])

    result = Verification(str(script), None, declared_duration, declared_robots)
    top, nested = static_imports(tree)
    for name in top:
        result.reasons.append(f"imports {name}, which the testbed does not have")
    for name in nested:
        result.warnings.append(
            f"imports {name} in a function or ImportError guard (fails if reached)"
        )

    with tempfile.TemporaryDirectory(prefix="rps-verify-") as tmp:
        folder = Path(tmp)
        report_path = folder / ".debug-report.json"
        env = {k: v for k, v in os.environ.items() if not k.startswith("RPS_SHIM_")}
        env["MPLBACKEND"] = "Agg"
        cmd = [
            sys.executable,
            "-m",
            "robotarium_shim",
            "--strict",
            "--fast",
            "--arena",
            "testbed",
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
    if rep is not None:
        if rep["too_close_iterations"] > MAX_TOO_CLOSE:
            result.reasons.append(
                f"{rep['too_close_iterations']} iterations with robots too close (limit "
                f"{MAX_TOO_CLOSE})"
            )
        if rep["out_of_bounds"] > MAX_OUT_OF_BOUNDS:
            result.reasons.append(
                f"{rep['out_of_bounds']} iterations with robots outside the arena (limit "
                f"{MAX_OUT_OF_BOUNDS})"
            )
        if rep["n_robots"] > MAX_ROBOTS:
            result.reasons.append(
                f"{rep['n_robots']} robots (the testbed runs at most {MAX_ROBOTS})"
            )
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
    return result


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot verify``."""
    parser.add_argument("script", help="the testbed script (e.g. from rps-pivot bundle)")
    parser.add_argument(
        "--declared-duration", type=float, metavar="S", help="declared duration, seconds"
    )
    parser.add_argument("--robots", type=_int, metavar="N", help="declared robot count")
    parser.add_argument(
        "--timeout", type=float, default=3600.0, metavar="S", help="wall-time limit, seconds"
    )


def run(args: argparse.Namespace) -> int:
    """``rps-pivot verify``: print the report; exit 1 if the testbed would reject the script."""
    if not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0 seconds, got {args.timeout!r}")
    result = verify_script(
        args.script,
        declared_duration=args.declared_duration,
        declared_robots=args.robots,
        timeout=args.timeout,
    )
    print("\n".join(result.lines()))
    return 0 if result.accepted else 1
