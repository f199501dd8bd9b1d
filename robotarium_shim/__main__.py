"""Run an unmodified testbed script on the local simulator.

    python -m robotarium_shim SCRIPT.py [--arena testbed|paper] [--fast] [--no-figure]
                                        [--seed S] [script args...]

Runner options may come before or right after the script; everything else (and everything
after ``--``) is passed to the script as ``sys.argv[1:]``. Exit code 1 when the script's last
``debug()`` verdict is ``will_not_run``; bad runner arguments print one line and exit 2.
"""

from __future__ import annotations

import os
import runpy
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

USAGE = (
    "usage: python -m robotarium_shim SCRIPT.py [--arena testbed|paper] [--fast] "
    "[--no-figure] [--seed S] [script args...]"
)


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
    from robotarium_shim.arena import PROFILES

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
        if key in ("--arena", "--seed"):
            if eq:
                value = inline
            elif i + 1 < len(args):
                i += 1
                value = args[i]
            else:
                raise UsageError(f"{key} needs a value")
            if key == "--arena":
                if value not in PROFILES:
                    raise UsageError(
                        f"--arena {value!r} is unknown; expected one of {sorted(PROFILES)}"
                    )
                overrides["arena"] = value
            else:
                try:
                    seed = int(value)
                except ValueError:
                    raise UsageError(f"--seed {value!r} is not an integer") from None
                if seed < 0:
                    raise UsageError(f"--seed {value!r} must be a non-negative integer")
                overrides["seed"] = seed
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
        raise UsageError("no script given")
    if not os.path.isfile(script):
        raise UsageError(f"script {script!r} does not exist")
    return RunnerArgs(script, overrides, rest)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the runner; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    try:
        parsed = parse_args(argv)
        from robotarium_shim.settings import current_settings, use_settings

        current_settings()  # bad environment values fail here, before the script starts
    except UsageError as exc:
        if str(exc) == "help":
            print(USAGE)
            return 0
        print(f"robotarium_shim: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"robotarium_shim: error: {exc}", file=sys.stderr)
        return 2

    if parsed.overrides.get("show_figure") is False:
        import matplotlib

        matplotlib.use("Agg")

    from robotarium_shim import alias
    from robotarium_shim.robotarium import _last_report

    alias.install()
    script = os.path.abspath(parsed.script)
    old_argv = sys.argv
    sys.argv = [parsed.script, *parsed.script_args]
    sys.path.insert(0, os.path.dirname(script))
    token = _last_report.set(None)
    try:
        with use_settings(**parsed.overrides):
            runpy.run_path(script, run_name="__main__")
        report = _last_report.get()
    finally:
        _last_report.reset(token)
        sys.argv = old_argv
        if sys.path and sys.path[0] == os.path.dirname(script):
            del sys.path[0]
    if report is not None and report.verdict == "will_not_run":
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
