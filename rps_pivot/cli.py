"""The ``rps-pivot`` command.

    rps-pivot run SCENARIO [--n N] [--shape S] [--safety apf|cbf]
                  [--arena paper|testbed] [--radius R] [--seed S] [--max-iterations K]
                  [--config FILE.toml] [--out DIR] [--force] [--snapshot-every K] [--figure]
                  [--no-plots] [--quiet]

Subcommands come from :data:`COMMANDS`, a map from the command name to the module that
implements it. Such a module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and
optionally ``HELP`` (one line); adding a command is one line in :data:`COMMANDS`. The ``run``
command lives in this module.

Bad input (``ValueError``/``TypeError`` from configs or arguments) becomes one line
``rps-pivot: error: ...`` on stderr and exit code 2, without a traceback. Commands check their
output paths (:func:`check_output_folder`, :func:`check_writable`) before any simulation.
``run`` without ``--out`` replaces its own default folder when it holds only a previous run.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rps_pivot.model.config import (
    ARENAS,
    DEFAULT_PROFILE,
    PROFILES,
    SAFETY_MODES,
    SHAPES,
    ScenarioConfig,
    read_toml,
    scenario_from_mapping,
)
from rps_pivot.studies.cmdline import (
    check_output_folder,
    check_writable,
    integer,
    show_progress,
    version,
)
from rps_pivot.studies.report import staged_folder

PROG = "rps-pivot"

#: command name -> module exposing ``add_arguments(parser)`` and ``run(args) -> int``
COMMANDS: dict[str, str] = {
    "run": "rps_pivot.cli",
    "sweep": "rps_pivot.studies.sweep",
    "bundle": "rps_pivot.testbed.bundle",
    "verify": "rps_pivot.testbed.verify",
    "compare-safety": "rps_pivot.studies.compare",
    "reproduce": "rps_pivot.studies.reproduce",
}

#: command name -> check of its arguments run before the command (for modules kept as they are)
PREFLIGHT: dict[str, Any] = {
    "bundle": lambda args: check_writable(args.output, "output"),
}

HELP = "run one scenario on the local Robotarium shim and save its metrics and figures"


class UsageError(ValueError):
    """Bad command-line arguments (reported like any other ``ValueError``)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise instead of printing usage and exiting."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


class HelpFormatter(argparse.HelpFormatter):
    """Help that ends each option with its default, when it has a meaningful one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        hidden = default is None or default is False or default == argparse.SUPPRESS
        shown = not hidden and "default" not in text
        if shown and (action.option_strings or action.nargs in ("?", "*")):
            text += " (default: %(default)s)"
        return text


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per entry of :data:`COMMANDS`."""
    parser = _Parser(
        prog=PROG,
        description="Pivot-based collective coverage on the Robotarium.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        help_text = getattr(module, "HELP", None)
        if help_text is None and module.__doc__:
            help_text = module.__doc__.strip().splitlines()[0]
        cmd = sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=HelpFormatter
        )
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rps-pivot``; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help / --version
            return int(exc.code or 0)
        preflight = PREFLIGHT.get(args.command)
        if preflight is not None:
            preflight(args)
        return int(args._run(args))
    except (ValueError, TypeError) as exc:
        message = " ".join(str(exc).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file system refusal the command did not foresee
        where = f": {exc.filename!r}" if exc.filename else ""
        print(f"{PROG}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------------------------
# the `run` command


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot run``."""
    from rps_pivot.studies.scenarios import PRESETS

    parser.add_argument("scenario", choices=sorted(PRESETS), help="named scenario of the paper")
    parser.add_argument("--n", type=integer, help="robots, pivot included (2..50)")
    parser.add_argument("--shape", choices=SHAPES, help="packing shape")
    parser.add_argument("--safety", choices=SAFETY_MODES, help="safety mode")
    parser.add_argument("--arena", choices=tuple(ARENAS), help="arena profile")
    parser.add_argument(
        "--radius", type=float, help="packing circumradius, m (the testbed arena takes <= 0.95)"
    )
    parser.add_argument("--seed", type=integer, help="seed of every random draw")
    parser.add_argument("--max-iterations", type=integer, help="iteration cap")
    parser.add_argument(
        "--profile", choices=PROFILES, help=f"parameter profile (default {DEFAULT_PROFILE})"
    )
    parser.add_argument(
        "--config", metavar="FILE.toml", help="TOML scenario keys applied over the preset"
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default runs/<scenario>-<shape>-n<N>-<safety>-s<seed>)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument(
        "--snapshot-every",
        type=integer,
        default=0,
        metavar="K",
        help="store the remaining-spill raster every K iterations (0: never)",
    )
    parser.add_argument("--figure", action="store_true", help="show the live Robotarium figure")
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """The scenario preset, then the ``--config`` file, then the explicit flags."""
    from rps_pivot.studies.scenarios import PRESETS

    data: dict[str, Any] = dict(PRESETS[args.scenario])
    where = "scenario"
    if args.config is not None:
        data.update(read_toml(args.config))
        where = str(args.config)
    flags = {
        "n_robots": args.n,
        "shape": args.shape,
        "safety": args.safety,
        "arena": args.arena,
        "packing_radius": args.radius,
        "seed": args.seed,
        "max_iterations": args.max_iterations,
        "profile": args.profile,
    }
    data.update({k: v for k, v in flags.items() if v is not None})
    return scenario_from_mapping(data, where=where)


def default_out(scenario: str, config: ScenarioConfig) -> Path:
    """``runs/<scenario>-<shape>-n<N>-<safety>-s<seed>``, ``-<profile>`` after a non-default one."""
    name = f"{scenario}-{config.shape}-n{config.n_robots}-{config.safety}-s{config.seed}"
    if config.profile != DEFAULT_PROFILE:
        name += f"-{config.profile}"
    return Path("runs") / name


#: what ``write_run_folder`` puts into a run folder (figures are ``*.png``)
RUN_FILES = ("summary.json", "series.npz")


def is_run_folder(folder: Path) -> bool:
    """Whether ``folder`` holds exactly a previous ``rps-pivot run``'s output."""
    entries = list(folder.iterdir()) if folder.is_dir() else []
    names = {p.name for p in entries}
    ours = all(p.is_file() and (p.name in RUN_FILES or p.suffix == ".png") for p in entries)
    return ours and "summary.json" in names


def write_run_folder(result, target: Path, plots: bool = True, force: bool = False) -> list[Path]:
    """Save ``result`` (and its figures) into ``target`` all at once.

    Everything is written into a temporary folder next to ``target`` that is renamed at the end,
    so an error never leaves a half-written output folder. Returns the written files (their
    final paths).
    """
    from rps_pivot.studies.plotting import save_run_figures

    target = Path(target)
    with staged_folder(target, force) as tmp:
        result.save(tmp)
        files = [tmp / name for name in RUN_FILES]
        if plots:
            files += save_run_figures(result, tmp)
    return [target / f.name for f in files]


def summary_line(result) -> str:
    """One line: k_stop, k_converge, too-close steps and the shim's verdict."""
    s = result.summary
    return (
        f"k_stop={s.get('k_stop')} k_converge={s.get('k_converge')} "
        f"too_close_steps={s.get('too_close_steps')} verdict={s.get('verdict', 'n/a')}"
    )


def run(args: argparse.Namespace) -> int:
    """``rps-pivot run``: simulate, save metrics and figures, print where they went."""
    from tqdm import tqdm

    from rps_pivot.studies.scenarios import run_local

    if args.snapshot_every < 0:
        raise ValueError(f"--snapshot-every must be >= 0, got {args.snapshot_every}")
    config = config_from_args(args)
    target = Path(args.out) if args.out is not None else default_out(args.scenario, config)
    # the default folder of a run is replaced by the same run again; an explicit --out is not
    replaces = target.is_dir() and any(target.iterdir())
    force = args.force or (args.out is None and is_run_folder(target))
    check_output_folder(target, force)
    progress = show_progress(args.quiet)
    with tqdm(total=config.max_iterations, file=sys.stderr, disable=not progress, unit="it") as bar:
        result = run_local(
            config,
            show_figure=args.figure,
            snapshot_every=args.snapshot_every,
            progress=lambda _k: bar.update(1),
        )
    files = write_run_folder(result, target, plots=not args.no_plots, force=force)
    metrics = [str(f) for f in files if f.suffix in (".json", ".npz")]
    figures = [str(f) for f in files if f.suffix == ".png"]
    print(f"metrics: {', '.join(metrics)}")
    print(f"figures: {', '.join(figures) if figures else '(none, --no-plots)'}")
    print(
        f"{args.scenario} {config.shape} N={config.n_robots} {config.safety} "
        f"seed={config.seed}: {summary_line(result)}"
    )
    if replaces:
        print(f"replaced the previous run in {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
