"""``python -m robotarium_shim``: run an unmodified testbed script on the local simulator.

    python -m robotarium_shim SCRIPT.py [--arena testbed|paper] [--fast] [--no-figure]
                                        [--seed S] [--strict] [--report FILE.json]
                                        [--hardware gternal|off] [--hardware-draw M]
                                        [script args...]

Runner options may come before or right after the script; everything else (and everything
after ``--``) is passed to the script as ``sys.argv[1:]``. Exit code 1 when the script's last
``debug()`` verdict is ``will_not_run``; bad runner arguments print one line and exit 2; a
script that raises prints its own traceback (without the runner's frames) and exits 3;
Ctrl-C prints one line and exits 130.

``--strict`` runs the script as the testbed would: the rps API v1 names are absent, and the
script cannot import what the testbed lacks (:data:`TESTBED_MISSING`: osqp, cvxpy, tqdm, dask,
rps_pivot, robotarium_shim by name, ...); ``import rps`` still works. The shim itself may still
use osqp for its barrier certificates (it stands in for the testbed's cvxopt-based ``rps``).
``--report`` makes ``debug()`` also write its report as JSON.
"""

from __future__ import annotations

import ast
import builtins
import contextlib
import importlib.abc
import os
import runpy
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

USAGE = (
    "usage: python -m robotarium_shim SCRIPT.py [--arena testbed|paper] [--fast] "
    "[--no-figure] [--seed S] [--strict] [--report FILE.json] [--hardware gternal|off] "
    "[--hardware-draw M] [script args...]"
)

#: exit codes of the runner
EXIT_OK, EXIT_WILL_NOT_RUN, EXIT_USAGE, EXIT_SCRIPT_RAISED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

HELP = f"""{USAGE}

Run an unmodified Robotarium testbed script (one that does `import rps.robotarium ...`) on the
local simulator robotarium_shim.

positional arguments:
  SCRIPT.py           the script to run (a non-empty Python file)
  script args...      passed to the script as sys.argv[1:]: everything after the runner's
                      own options, or after --

options:
  -h, --help          show this help and exit
  --arena NAME        arena profile: testbed (3.2 m x 2 m, the default) or paper (3 m x 3 m)
                      (also RPS_SHIM_ARENA)
  --fast              do not wait: without it a Robotarium made with sim_in_real_time=True
                      (the testbed default) takes 0.033 s of wall time per step, as on the
                      testbed (also RPS_SHIM_FAST=1)
  --no-figure         no figure window, whatever the script's show_figure says (drawing goes
                      to the headless Agg backend)
  --seed S            seed (integer >= 0) of the simulated sensor noise and start poses
                      (also RPS_SHIM_SEED; default 0)
  --strict            run as the testbed would: the rps API v1 names are absent and packages
                      the testbed lacks (osqp, cvxpy, tqdm, dask, rps_pivot, ...) cannot be
                      imported
  --report FILE.json  r.debug() also writes its report to FILE.json (the folder must exist)
  --hardware NAME     gternal: the robots' actuation, latency, tracking noise, loop stretch
                      and timeout brake (docs/hardware.md); off (the default): the exact
                      simulator (also RPS_SHIM_HARDWARE)
  --hardware-draw M   which draw (integer >= 0) of the hardware's per-robot errors
                      (also RPS_SHIM_HARDWARE_DRAW; default 0)

exit status: 0 when the script ran, 1 when its last r.debug() verdict is "will NOT run",
2 for bad runner arguments or a script that is missing, empty or not Python, 3 when the
script raised an exception (its traceback is printed), 130 when interrupted (Ctrl-C).
"""

#: top-level packages a testbed script cannot import (the testbed has numpy, scipy,
#: matplotlib, cvxopt, shapely, networkx, scikit-learn, joblib, opencv, torch and ``rps``)
TESTBED_MISSING = frozenset(
    {
        "osqp",
        "cvxpy",
        "tqdm",
        "dask",
        "distributed",
        "rps_pivot",
        "robotarium_shim",
        "hypothesis",
        "pytest",
        "tomli",
        "numba",
        "jax",
        "pandas",
    }
)

#: the shim (standing in for the testbed's ``rps``) and the import machinery may import these
_TRUSTED_IMPORTERS = ("robotarium_shim", "importlib", "_frozen_importlib", "rps")


def _importer_name(depth: int) -> str:
    """``__name__`` of the nearest frame outside the import machinery, ``depth`` frames up."""
    frame = sys._getframe(depth)
    while frame is not None:
        name = frame.f_globals.get("__name__", "") or ""
        filename = frame.f_code.co_filename
        machinery = name.startswith("importlib") or name == "_frozen_importlib"
        if not machinery and not filename.startswith("<frozen importlib"):
            if filename == __file__:  # the blocker itself (this module may run as __main__)
                return "robotarium_shim._sim.runner"
            return name
        frame = frame.f_back
    return ""


def _blocked(fullname: str, importer: str) -> bool:
    top = fullname.partition(".")[0]
    if top not in TESTBED_MISSING:
        return False
    root = importer.partition(".")[0]
    return not (root in _TRUSTED_IMPORTERS or root == top)


def _missing(fullname: str) -> ModuleNotFoundError:
    top = fullname.partition(".")[0]
    return ModuleNotFoundError(
        f"No module named {top!r} (strict testbed mode: the testbed does not provide it)",
        name=top,
    )


class _TestbedImportBlocker(importlib.abc.MetaPathFinder):
    """Refuses first imports of :data:`TESTBED_MISSING` packages by anything but the shim."""

    def find_spec(self, fullname, path=None, target=None):
        if _blocked(fullname, _importer_name(2)):
            raise _missing(fullname)
        return None


@contextlib.contextmanager
def testbed_imports() -> Iterator[None]:
    """Inside the block, user code cannot import what the testbed lacks (see the module doc).

    A finder at the front of ``sys.meta_path`` refuses modules not yet imported; a wrapper of
    ``builtins.__import__`` refuses those already in ``sys.modules`` (the shim's own osqp).
    """
    finder = _TestbedImportBlocker()
    original = builtins.__import__

    def guarded_import(name, globals=None, locals=None, fromlist=(), level=0):
        if level == 0:
            importer = (globals or {}).get("__name__", "") or ""
            if _blocked(name, importer):
                raise _missing(name)
        return original(name, globals, locals, fromlist, level)

    sys.meta_path.insert(0, finder)
    builtins.__import__ = guarded_import
    try:
        yield
    finally:
        builtins.__import__ = original
        if finder in sys.meta_path:
            sys.meta_path.remove(finder)


class UsageError(ValueError):
    """Bad runner arguments."""


@dataclass
class RunnerArgs:
    """Parsed runner arguments."""

    script: str
    overrides: dict = field(default_factory=dict)
    script_args: list[str] = field(default_factory=list)


def parse_args(argv: Sequence[str]) -> RunnerArgs:
    """Split ``argv`` into the script, settings overrides and the script's own arguments."""
    from robotarium_shim._sim.arena import PROFILES

    overrides: dict = {}
    script: str | None = None
    rest: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--":
            rest.extend(args[i + 1 :])
            break
        key, eq, inline = a.partition("=")
        if key in ("--arena", "--seed", "--report", "--hardware", "--hardware-draw"):
            if eq:
                value = inline
            elif i + 1 < len(args):
                i += 1
                value = args[i]
            else:
                raise UsageError(f"{key} needs a value")
            if key == "--report":
                if not value:
                    raise UsageError("--report needs a file name")
                overrides["report_path"] = _writable_report(value)
            elif key == "--hardware":
                from robotarium_shim._sim.hardware import resolve_hardware

                try:
                    overrides["hardware"] = resolve_hardware(value)
                except ValueError:
                    raise UsageError(
                        f"--hardware {value!r} is unknown; expected gternal or off"
                    ) from None
            elif key == "--hardware-draw":
                overrides["hardware_draw"] = _non_negative_int(key, value)
            elif key == "--arena":
                if value not in PROFILES:
                    raise UsageError(
                        f"--arena {value!r} is unknown; expected one of {sorted(PROFILES)}"
                    )
                overrides["arena"] = value
            else:
                overrides["seed"] = _non_negative_int(key, value)
        elif a == "--strict":
            overrides["strict"] = True
        elif a == "--fast":
            overrides["fast"] = True
        elif a == "--no-figure":
            overrides["show_figure"] = False
        elif a in ("-h", "--help") and script is None:
            raise UsageError("help")
        elif script is None:
            if a.startswith("-"):
                raise UsageError(f"unknown option {a!r} before the script")
            script = a
        else:
            # First argument the runner does not know: it and the rest belong to the script.
            rest.extend(args[i:])
            break
        i += 1
    if script is None:
        raise UsageError("no script given (python -m robotarium_shim --help)")
    check_script(script)
    return RunnerArgs(script, overrides, rest)


def _non_negative_int(key: str, value: str) -> int:
    """``value`` of option ``key`` as an integer >= 0; ``UsageError`` naming it otherwise."""
    try:
        number = int(value)
    except ValueError:
        raise UsageError(f"{key} {value!r} is not an integer") from None
    if number < 0:
        raise UsageError(f"{key} {value!r} must be a non-negative integer")
    return number


def _writable_report(value: str) -> str:
    """The absolute report path; ``UsageError`` unless a file can be written there."""
    import tempfile

    path = os.path.abspath(value)
    folder = os.path.dirname(path)
    if os.path.isdir(path):
        raise UsageError(f"--report {value!r} is a folder; expected a file name")
    if not os.path.isdir(folder):
        raise UsageError(f"--report {value!r}: folder {folder!r} does not exist")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".report.", suffix=".probe")
    except OSError as exc:
        raise UsageError(
            f"--report {value!r}: cannot create files in {folder!r} ({exc.strerror})"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return path


def check_script(script: str) -> ast.Module:
    """The parsed script; ``UsageError`` if it is missing, empty or not Python source."""
    if not os.path.exists(script):
        raise UsageError(f"script {script!r} does not exist")
    if not os.path.isfile(script):
        raise UsageError(f"script {script!r} is not a file")
    try:
        with open(script, "rb") as f:
            source = f.read()
    except OSError as exc:
        raise UsageError(f"script {script!r} cannot be read ({exc.strerror})") from None
    if not source.strip():
        raise UsageError(f"script {script!r} is empty")
    try:
        return ast.parse(source, filename=script)
    except (SyntaxError, ValueError) as exc:  # ValueError: null bytes (a binary file)
        where = f" (line {exc.lineno})" if getattr(exc, "lineno", None) else ""
        raise UsageError(f"script {script!r} is not Python source{where}") from None


def declared_seconds(tree: ast.Module) -> float | None:
    """The script's ``DECLARED_DURATION_S = <number>`` (as ``rps-pivot bundle`` writes), if any."""
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "DECLARED_DURATION_S" for t in node.targets)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, (int, float))
        ):
            return float(node.value.value)
    return None


def real_time_notice(declared: float | None) -> str:
    """The line printed when the script's steps wait for real time."""
    estimate = f", up to about {declared:.0f} s for this script" if declared else ""
    return (
        "robotarium_shim: running in real time as on the testbed (0.033 s per step"
        f"{estimate}); pass --fast to skip the waiting"
    )


@contextlib.contextmanager
def step_progress(stream, declared: float | None, every: float = 0.5) -> Iterator[None]:
    """While the block runs, redraw one status line on ``stream``: steps and wall time.

    The line is ended before ``debug()`` prints its report and when the block ends.
    """
    import time

    from robotarium_shim.robotarium import Robotarium

    step, debug = Robotarium.step, Robotarium.debug
    t0 = time.monotonic()
    state = {"drawn": 0.0, "steps": 0, "open": False}
    total = f" of ~{declared:.0f} s" if declared else ""

    def end_line() -> None:
        if state["open"]:
            stream.write("\n")
            stream.flush()
            state["open"] = False

    def timed_step(self) -> None:
        step(self)
        state["steps"] += 1
        now = time.monotonic()
        if now - state["drawn"] >= every:
            state["drawn"], state["open"] = now, True
            stream.write(f"\rrobotarium_shim: step {state['steps']}, {now - t0:.0f} s{total} ")
            stream.flush()

    def reported_debug(self, *args, **kwargs):
        end_line()
        return debug(self, *args, **kwargs)

    Robotarium.step, Robotarium.debug = timed_step, reported_debug
    try:
        yield
    finally:
        Robotarium.step, Robotarium.debug = step, debug
        end_line()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the runner; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        parsed = parse_args(argv)
        from robotarium_shim._sim.settings import current_settings, use_settings

        current_settings()  # bad environment values fail here, before the script starts
    except UsageError as exc:
        if str(exc) == "help":
            print(HELP, end="")
            return EXIT_OK
        print(f"robotarium_shim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, TypeError) as exc:
        print(f"robotarium_shim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE

    if parsed.overrides.get("show_figure") is False:
        import matplotlib

        matplotlib.use("Agg")

    from robotarium_shim._sim import alias
    from robotarium_shim._sim.verdict import fresh_report, last_debug_report

    alias.install()
    script = os.path.abspath(parsed.script)
    old_argv = sys.argv
    sys.argv = [parsed.script, *parsed.script_args]
    sys.path.insert(0, os.path.dirname(script))
    try:
        with (
            fresh_report(),
            use_settings(**parsed.overrides) as settings,
            contextlib.ExitStack() as stack,
        ):
            if not settings.fast:
                declared = declared_seconds(check_script(script))
                print(real_time_notice(declared), file=sys.stderr, flush=True)
                if sys.stderr.isatty():
                    stack.enter_context(step_progress(sys.stderr, declared))
            if settings.strict:
                # Load the shim's modules before user code is guarded: the certificates use
                # osqp, and the alias cannot look up a shim module once imports are guarded.
                import robotarium_shim.robotarium
                import robotarium_shim.utilities.barrier_certificates  # noqa: F401
                from robotarium_shim._sim.deprecation import hidden_v1_names

                stack.enter_context(hidden_v1_names())
                stack.enter_context(testbed_imports())
            runpy.run_path(script, run_name="__main__")
            report = last_debug_report()
    except KeyboardInterrupt:
        print("robotarium_shim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        print_script_traceback(exc, script, sys.stderr)
        return EXIT_SCRIPT_RAISED
    finally:
        sys.argv = old_argv
        if sys.path and sys.path[0] == os.path.dirname(script):
            del sys.path[0]
    if report is not None and report.verdict == "will_not_run":
        return EXIT_WILL_NOT_RUN
    return EXIT_OK


def print_script_traceback(exc: BaseException, script: str, stream) -> None:
    """Print ``exc``'s traceback from the script's first frame on (not the runner's frames)."""
    import traceback

    tb = exc.__traceback__
    while tb is not None and os.path.abspath(tb.tb_frame.f_code.co_filename) != script:
        tb = tb.tb_next
    # an exception raised before the script's first line ran keeps the whole traceback
    traceback.print_exception(type(exc), exc, tb or exc.__traceback__, file=stream)
