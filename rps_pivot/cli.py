"""The ``rps-pivot`` command.

    rps-pivot run sc1|sc2|situation2 [--n N] [--shape S] [--safety apf|cbf]
                  [--arena paper|testbed] [--radius R] [--seed S] [--max-iterations K]
                  [--config FILE.toml] [--out DIR] [--force] [--snapshot-every K] [--figure]
                  [--no-plots] [--quiet]

Subcommands come from :data:`COMMANDS`, a map from the command name to the module that
implements it. Such a module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and
optionally ``HELP`` (one line); adding a command is one line in :data:`COMMANDS`. The ``run``
command lives in this module.

Bad input (``ValueError``/``TypeError`` from configs or arguments) becomes one line
``rps-pivot: error: ...`` on stderr and exit code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .config import ARENAS, SAFETY_MODES, SHAPES, ScenarioConfig, scenario_from_mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

PROG = "rps-pivot"

#: command name -> module exposing ``add_arguments(parser)`` and ``run(args) -> int``
COMMANDS: dict[str, str] = {
    "run": "rps_pivot.cli",
    "sweep": "rps_pivot.sweep",
    "bundle": "rps_pivot.bundle",
    "verify": "rps_pivot.verify",
    "compare-safety": "rps_pivot.compare",
    "reproduce": "rps_pivot.reproduce",
}

HELP = "run one scenario on the local Robotarium shim and save its metrics and figures"


class UsageError(ValueError):
    """Bad command-line arguments (reported like any other ``ValueError``)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise instead of printing usage and exiting."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(message)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rps-pivot")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per entry of :data:`COMMANDS`."""
    parser = _Parser(prog=PROG, description="Pivot-based collective coverage on the Robotarium.")
    parser.add_argument("--version", action="version", version=f"{PROG} {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        help_text = getattr(module, "HELP", None)
        if help_text is None and module.__doc__:
            help_text = module.__doc__.strip().splitlines()[0]
        cmd = sub.add_parser(name, help=help_text, description=help_text)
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
        return int(args._run(args))
    except (ValueError, TypeError) as exc:
        message = " ".join(str(exc).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------------------------
# the `run` command


def _int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``rps-pivot run``."""
    from .scenarios import PRESETS

    parser.add_argument("scenario", choices=sorted(PRESETS), help="named scenario of the paper")
    parser.add_argument("--n", type=_int, help="robots, pivot included (2..50)")
    parser.add_argument("--shape", choices=SHAPES, help="packing shape")
    parser.add_argument("--safety", choices=SAFETY_MODES, help="safety mode")
    parser.add_argument("--arena", choices=tuple(ARENAS), help="arena profile")
    parser.add_argument(
        "--radius", type=float, help="packing circumradius, m (the testbed arena takes <= 0.95)"
    )
    parser.add_argument("--seed", type=_int, help="seed of every random draw")
    parser.add_argument("--max-iterations", type=_int, help="iteration cap")
    from .config import PROFILES

    parser.add_argument("--profile", choices=PROFILES, help="parameter profile (default improved)")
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
        type=_int,
        default=0,
        metavar="K",
        help="store the remaining-spill raster every K iterations (0: never)",
    )
    parser.add_argument("--figure", action="store_true", help="show the live Robotarium figure")
    parser.add_argument("--no-plots", action="store_true", help="do not write PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _read_toml(path: str) -> dict[str, Any]:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"config file {path!r} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"config file {path!r} is a directory") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config file {path!r} is not valid TOML: {exc}") from None


def config_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """The scenario preset, then the ``--config`` file, then the explicit flags."""
    from .scenarios import PRESETS

    data: dict[str, Any] = dict(PRESETS[args.scenario])
    where = "scenario"
    if args.config is not None:
        data.update(_read_toml(args.config))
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
    """``runs/<scenario>-<shape>-n<N>-<safety>-s<seed>``."""
    name = f"{scenario}-{config.shape}-n{config.n_robots}-{config.safety}-s{config.seed}"
    return Path("runs") / name


def _check_target(target: Path, force: bool) -> None:
    if target.exists() and not target.is_dir():
        raise ValueError(f"output path {str(target)!r} exists and is not a folder")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise ValueError(f"output folder {str(target)!r} is not empty; pass --force to replace it")


def write_run_folder(result, target: Path, plots: bool = True, force: bool = False) -> list[Path]:
    """Save ``result`` (and its figures) into ``target`` all at once.

    Everything is written into a temporary folder next to ``target`` that is renamed at the end,
    so an error never leaves a half-written output folder. Returns the written files (their
    final paths).
    """
    from .plotting import save_run_figures

    target = Path(target)
    _check_target(target, force)
    parent = target.parent
    made = [p for p in (parent, *parent.parents) if not p.exists()]
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.tmp-"))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the result is an ordinary folder
        result.save(tmp)
        files = [tmp / "summary.json", tmp / "series.npz"]
        if plots:
            files += save_run_figures(result, tmp)
        if target.exists():
            shutil.rmtree(target)
        tmp.rename(target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made:  # parents this call created, innermost first
            try:
                p.rmdir()
            except OSError:
                break
        raise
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

    from .scenarios import run_local

    if args.snapshot_every < 0:
        raise ValueError(f"--snapshot-every must be >= 0, got {args.snapshot_every}")
    config = config_from_args(args)
    target = Path(args.out) if args.out is not None else default_out(args.scenario, config)
    _check_target(target, args.force)
    quiet = args.quiet or not sys.stderr.isatty()
    with tqdm(total=config.max_iterations, file=sys.stderr, disable=quiet, unit="it") as bar:
        result = run_local(
            config,
            show_figure=args.figure,
            snapshot_every=args.snapshot_every,
            progress=lambda _k: bar.update(1),
        )
    files = write_run_folder(result, target, plots=not args.no_plots, force=args.force)
    metrics = [str(f) for f in files if f.suffix in (".json", ".npz")]
    figures = [str(f) for f in files if f.suffix == ".png"]
    print(f"metrics: {', '.join(metrics)}")
    print(f"figures: {', '.join(figures) if figures else '(none, --no-plots)'}")
    print(
        f"{args.scenario} {config.shape} N={config.n_robots} {config.safety} "
        f"seed={config.seed}: {summary_line(result)}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
