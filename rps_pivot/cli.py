"""The ``rps-pivot`` command.

    rps-pivot run SCENARIO [--n N] [--shape S] [--safety apf|cbf|cbf-local]
                  [--arena paper|testbed] [--radius R] [--seed S] [--max-iterations K]
                  [--profile P] [--config FILE.toml] [--set KEY=VALUE ...] [--print-config]
                  [--out DIR] [--force] [--snapshot-every K] [--snapshots K1,K2,...] [--gif]
                  [--figure] [--no-plots] [--quiet]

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
import dataclasses
import importlib
import sys
from collections.abc import Mapping, Sequence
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
    to_mapping,
    to_toml,
    tomllib,
)
from rps_pivot.studies.cmdline import (
    check_output_folder,
    check_path,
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
        cmd.set_defaults(command_run=module.run)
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
        return int(args.command_run(args))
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


def _preset_default(name: str, shown: Any = None) -> str:
    """``(default: V; sc5: W, ...)``: a ScenarioConfig field's default and the presets that
    set another value."""
    from rps_pivot.studies.scenarios import PRESETS

    default = next(f.default for f in dataclasses.fields(ScenarioConfig) if f.name == name)
    others = {p: v[name] for p, v in PRESETS.items() if name in v and v[name] != default}
    text = f"{default if shown is None else shown}"
    if others:
        text += "; " + ", ".join(f"{p}: {v}" for p, v in others.items())
    return f" (default: {text})"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot run``."""
    from rps_pivot.studies.scenarios import PRESETS

    parser.add_argument("scenario", choices=sorted(PRESETS), help="named scenario of the paper")
    parser.add_argument(
        "--n", type=integer, help="robots, pivot included (2..50)" + _preset_default("n_robots")
    )
    parser.add_argument("--shape", choices=SHAPES, help="packing shape" + _preset_default("shape"))
    parser.add_argument(
        "--safety", choices=SAFETY_MODES, help="safety mode" + _preset_default("safety")
    )
    parser.add_argument(
        "--arena",
        choices=tuple(ARENAS),
        help="arena profile: paper 3 m x 3 m, testbed 3.2 m x 2 m" + _preset_default("arena"),
    )
    parser.add_argument(
        "--radius",
        type=float,
        help="packing circumradius, m (the testbed arena takes <= 0.95)"
        + _preset_default("packing_radius"),
    )
    parser.add_argument(
        "--seed", type=integer, help="seed of every random draw" + _preset_default("seed")
    )
    parser.add_argument(
        "--max-iterations", type=integer, help="iteration cap" + _preset_default("max_iterations")
    )
    parser.add_argument(
        "--profile", choices=PROFILES, help=f"parameter profile (default: {DEFAULT_PROFILE})"
    )
    parser.add_argument(
        "--config",
        metavar="FILE.toml",
        help="TOML scenario keys applied over the preset (default: none; --print-config "
        "writes one)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="set one scenario key (a TOML value), after --config and before the flags above; "
        "repeatable, e.g. --set controller.d=0.3 --set spill=partial (default: none)",
    )
    parser.add_argument(
        "--print-config",
        action="store_true",
        help="print the scenario as the TOML that --config takes and exit without running",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: runs/<scenario>-<shape>-n<N>-<safety>-s<seed>)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing output folder")
    parser.add_argument(
        "--snapshot-every",
        type=integer,
        default=0,
        metavar="K",
        help="store the remaining-spill raster every K iterations (0: only the first and last)",
    )
    parser.add_argument(
        "--snapshots",
        type=iterations,
        metavar="K1,K2,...",
        help="also write snapshots.png: the run at these iterations (default: none)",
    )
    parser.add_argument(
        "--gif", action="store_true", help="also write animation.gif: the run animated"
    )
    parser.add_argument(
        "--figure", action="store_true", help="show the live Robotarium figure (needs a display)"
    )
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def iterations(text: str) -> tuple[int, ...]:
    """argparse type: a comma-separated list of iterations >= 0."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected iterations >= 0 separated by commas, got {text!r}"
        ) from None
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(
            f"expected iterations >= 0 separated by commas, got {text!r}"
        )
    return values


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """``data`` with each ``KEY=VALUE`` of ``overrides`` set (``controller.FIELD=VALUE`` in the
    controller table). VALUE is read as a TOML value, or else taken as a plain string."""
    data = dict(data)
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE (e.g. controller.d=0.3), got {item!r}")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        head, dot, field = key.partition(".")
        if not dot:
            data[key] = value
        elif head == "controller" and field and "." not in field:
            table = data.get("controller") or {}
            if not isinstance(table, Mapping):
                table = to_mapping(table)
            data["controller"] = {**table, field: value}
        else:
            raise ValueError(
                f"--set {item!r}: expected KEY=VALUE or controller.FIELD=VALUE "
                "(faults and obstacles go in a --config file)"
            )
    return data


def config_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """The scenario preset, then the ``--config`` file, then ``--set``, then the explicit flags."""
    from rps_pivot.studies.scenarios import PRESETS

    data: dict[str, Any] = dict(PRESETS[args.scenario])
    where = "scenario"
    if args.config is not None:
        data.update(read_toml(args.config))
        where = str(args.config)
        try:  # the file is a scenario of its own: a flag does not hide a bad value in it
            scenario_from_mapping(data, where=where)
        except ValueError as exc:
            text = str(exc)
            raise ValueError(text if where in text else f"{where}: {text}") from None
    overrides = getattr(args, "overrides", [])
    if overrides:
        data = apply_overrides(data, overrides)
        where = "--set" if args.config is None else f"{where} and --set"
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


#: what ``write_run_folder`` puts into a run folder (figures are ``*.png``, ``animation.gif``)
RUN_FILES = ("summary.json", "series.npz")
GIF = "animation.gif"
#: snapshots stored per run for --gif (its frames show the latest one at or before them)
GIF_SNAPSHOTS = 200


def is_run_folder(folder: Path) -> bool:
    """Whether ``folder`` holds exactly a previous ``rps-pivot run``'s output."""
    entries = list(folder.iterdir()) if folder.is_dir() else []
    names = {p.name for p in entries}
    ours = all(
        p.is_file() and (p.name in RUN_FILES or p.name == GIF or p.suffix == ".png")
        for p in entries
    )
    return ours and "summary.json" in names


def write_run_folder(
    result,
    target: Path,
    plots: bool = True,
    force: bool = False,
    gif: bool = False,
    snapshots: Sequence[int] = (),
) -> list[Path]:
    """Save ``result`` (and its figures) into ``target`` all at once.

    ``plots`` writes ``trajectories.png`` and ``area.png``, ``snapshots`` (iterations) a
    ``snapshots.png`` of the run at each of them, ``gif`` an ``animation.gif``. Everything is
    written into a temporary folder next to ``target`` that is renamed at the end, so an error
    never leaves a half-written output folder. Returns the written files (their final paths).
    """
    from rps_pivot.studies.plotting import save_figure, save_run_figures, snapshot_figure

    target = Path(target)
    with staged_folder(target, force) as tmp:
        result.save(tmp)
        files = [tmp / name for name in RUN_FILES]
        if plots:
            files += save_run_figures(result, tmp)
        if snapshots:
            files.append(save_figure(snapshot_figure(result, snapshots), tmp / "snapshots.png"))
        if gif:
            from rps_pivot.studies.animation import write_gif

            files.append(write_gif(result, tmp / GIF)[0])
    return [target / f.name for f in files]


def summary_line(result) -> str:
    """One line: k_stop, k_converge, too-close steps and the shim's verdict."""
    s = result.summary
    return (
        f"k_stop={s.get('k_stop')} k_converge={s.get('k_converge')} "
        f"too_close_steps={s.get('too_close_steps')} verdict={s.get('verdict', 'n/a')}"
    )


def check_figure_display() -> None:
    """``ValueError`` saying why unless matplotlib can open a window for ``--figure``."""
    import os

    import matplotlib

    from robotarium_shim._sim.figure import backend_is_interactive

    if not backend_is_interactive():
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        why = "no DISPLAY is set" if not display else "MPLBACKEND or matplotlibrc chose it"
        raise ValueError(
            f"--figure needs a window, but matplotlib's backend is {matplotlib.get_backend()!r} "
            f"({why}); run without --figure (the PNG figures are written) or with --gif"
        )


def print_config(args: argparse.Namespace, config: ScenarioConfig) -> None:
    """The scenario as TOML, with a header saying how to use it."""
    print(f"# rps-pivot run {args.scenario}: the whole scenario; edit it and pass it back with")
    print(f"#   rps-pivot run {args.scenario} --config FILE.toml")
    print(to_toml(config), end="")


def run(args: argparse.Namespace) -> int:
    """``rps-pivot run``: simulate, save metrics and figures, print where they went."""
    from tqdm import tqdm

    from rps_pivot.studies.cmdline import kernels_need_compiling
    from rps_pivot.studies.scenarios import run_local

    if args.snapshot_every < 0:
        raise ValueError(f"--snapshot-every must be >= 0, got {args.snapshot_every}")
    config = config_from_args(args)
    if args.print_config:
        print_config(args, config)
        return 0
    late = [k for k in args.snapshots or () if k >= config.max_iterations]
    if late:
        raise ValueError(
            f"--snapshots {late[0]} is not an iteration of a run capped at max_iterations = "
            f"{config.max_iterations}"
        )
    if args.figure:
        check_figure_display()
    if args.out is not None:
        target = check_path(args.out, "output folder")
    else:
        target = default_out(args.scenario, config)
    # the default folder of a run is replaced by the same run again; an explicit --out is not
    replaces = target.is_dir() and any(target.iterdir())
    force = args.force or (args.out is None and is_run_folder(target))
    check_output_folder(target, force)
    progress = show_progress(args.quiet)
    if progress and kernels_need_compiling():
        print(
            f"{PROG}: compiling the numba kernels (first run after an install, about 20 s; "
            "cached for later runs)",
            file=sys.stderr,
        )
    snapshot_every = args.snapshot_every
    if args.gif and not snapshot_every:
        snapshot_every = max(1, config.max_iterations // GIF_SNAPSHOTS)
    # the cap is the bar's total while running; a run that ends earlier ends it at 100%
    with tqdm(total=config.max_iterations, file=sys.stderr, disable=not progress, unit="it") as bar:
        result = run_local(
            config,
            show_figure=args.figure,
            snapshot_every=snapshot_every,
            snapshot_at=args.snapshots or (),
            progress=lambda _k: bar.update(1),
            preset=args.scenario,
        )
        bar.total = bar.n
        bar.refresh()
    files = write_run_folder(
        result,
        target,
        plots=not args.no_plots,
        force=force,
        gif=args.gif,
        snapshots=args.snapshots or (),
    )
    metrics = [str(f) for f in files if f.suffix in (".json", ".npz")]
    figures = [str(f) for f in files if f.suffix in (".png", ".gif")]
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
