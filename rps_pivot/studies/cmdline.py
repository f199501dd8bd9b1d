"""What every command shares: output checks before any work, progress bars, argument types.

Commands check their output paths (:func:`check_output_folder`, :func:`check_writable`) before
any simulation, draw progress bars only on a terminal (:func:`show_progress`) and name their
version with :func:`version`.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from .report import check_target


def version() -> str:
    """The installed rps-pivot version (``unknown`` when it is not installed)."""
    from importlib import metadata

    try:
        return metadata.version("rps-pivot")
    except metadata.PackageNotFoundError:
        return "unknown"


def check_writable(path: str | Path, what: str = "output", inside: bool = False) -> Path:
    """``path`` as a Path; ``ValueError`` naming it unless it can be written, before any work.

    The entry is created in ``path``'s folder (in ``path`` itself with ``inside``), or in the
    nearest folder above that exists (missing ones are made). That folder is probed by creating
    and removing an empty temporary folder, so permissions, read-only and pseudo file systems
    (``/proc``) all count, for root too.
    """
    path = Path(path)
    start = path if inside else path.parent
    place = next((p for p in (start, *start.parents) if p.exists()), Path("."))
    if not place.is_dir():
        raise ValueError(f"cannot write {what} {str(path)!r}: {str(place)!r} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(dir=place, prefix=".rps-pivot-probe-"))
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ValueError(
            f"cannot write {what} {str(path)!r}: cannot create files in {str(place)!r} ({reason})"
        ) from None
    return path


def check_output_folder(target: str | Path, force: bool) -> Path:
    """``target`` as a Path, checked before any work: a folder that can be (re)placed there.

    ``ValueError`` if it is a file, a non-empty folder without ``force``, or not writable.
    """
    return check_writable(check_target(target, force), "output folder")


def show_progress(quiet: bool) -> bool:
    """Whether a command draws its progress bar: not ``--quiet`` and stderr is a terminal.

    Bars redrawn with carriage returns would fill a log file or a pipe with lines.
    """
    return not quiet and sys.stderr.isatty()


def integer(text: str) -> int:
    """argparse type: an integer."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def default_jobs() -> int:
    """Worker processes by default: every core."""
    return os.cpu_count() or 1
