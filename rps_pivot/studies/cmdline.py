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


#: the default homes of the commands' outputs, made when missing (any other missing folder
#: that would hold an output is an error: a typo in a path never creates a tree)
DEFAULT_HOMES = (Path("runs"), Path("sweeps"))


def check_path(path: str | Path, what: str = "output") -> Path:
    """``path`` as a Path; ``ValueError`` if it is empty, a broken symlink or symlink loop, or
    the current folder (or one above it), which an output would replace."""
    if not isinstance(path, (str, Path)) or str(path).strip() == "":
        raise ValueError(f"{what} must be a non-empty path, got {path!r}")
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise ValueError(f"{what} {str(path)!r} is a broken symbolic link or a symlink loop")
    try:
        resolved, here = path.resolve(strict=False), Path.cwd().resolve()
    except (OSError, RuntimeError) as exc:  # a symlink loop further up
        raise ValueError(f"{what} {str(path)!r} cannot be resolved: {exc}") from None
    if resolved == here or resolved in here.parents:
        raise ValueError(
            f"{what} {str(path)!r} is the current folder or holds it; name a new folder"
        )
    return path


def check_writable(path: str | Path, what: str = "output", inside: bool = False) -> Path:
    """``path`` as a Path; ``ValueError`` naming it unless it can be written, before any work.

    The entry is created in ``path``'s folder (in ``path`` itself with ``inside``), which must
    exist, unless it is one of :data:`DEFAULT_HOMES` (made when missing). That folder (or the
    nearest existing one above a default home) is probed by creating and removing an empty
    temporary folder, so permissions, read-only and pseudo file systems (``/proc``) all count,
    for root too.
    """
    path = check_path(path, what)
    start = path if inside else path.parent
    place = next((p for p in (start, *start.parents) if p.exists()), Path("."))
    missing = [p for p in (start, *start.parents) if not p.exists() and p != Path(".")]
    if place.is_dir() and not all(p in DEFAULT_HOMES or p == path for p in missing):
        raise ValueError(
            f"cannot write {what} {str(path)!r}: the folder {str(missing[-1])!r} does not "
            "exist (create it first)"
        )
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
    check_path(target, "output folder")
    return check_writable(check_target(target, force), "output folder")


def kernels_need_compiling() -> bool:
    """Whether this run will compile the numba kernels first (numba installed, kernels on, and
    no compiled copy of some kernel module cached yet: the first run after an install)."""
    import importlib.util

    if importlib.util.find_spec("numba") is None:
        return False
    from rps_pivot import accel

    if os.environ.get(accel.ENV_VAR, "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    cache = Path(os.environ.get("NUMBA_CACHE_DIR") or Path(accel.__file__).parent / "__pycache__")
    modules = ("sweep", "vision", "perception", "certificate")
    return not all(any(cache.rglob(f"{m}.*.nbi")) for m in modules)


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
