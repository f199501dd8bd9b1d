"""Writing result tables and reports: atomic text files, staged output folders, Markdown.

Everything a command writes goes into a temporary folder next to the target (:func:`staged_folder`)
that is renamed into place only when every file is written, so a failed run leaves no half-written
output folder. Inside, each file is written atomically as well (:func:`write_text`).
"""

from __future__ import annotations

import csv
import io
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rps_pivot.model.metrics import atomic_write

__all__ = [
    "check_target",
    "fmt_mean_std",
    "markdown_table",
    "staged_folder",
    "write_csv",
    "write_text",
]


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))
    return path


def _csv_cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return value


def write_csv(path: str | Path, header: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write ``rows`` (dicts keyed by ``header``) as CSV atomically; NaN and None become empty."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(header), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_cell(row.get(k)) for k in header})
    return write_text(path, buf.getvalue())


def fmt_mean_std(mean: float, std: float, digits: int) -> str:
    """``"m ± s"`` with ``digits`` decimals; ``"m"`` alone when ``std`` is undefined (one run),
    ``"—"`` when the mean is undefined (no run defines the metric).
    """
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "—"
    if std is None or (isinstance(std, float) and math.isnan(std)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table (cells converted with ``str``, pipes escaped)."""

    def cell(v: Any) -> str:
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"table row has {len(row)} cells, header has {len(header)}")
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def check_target(target: str | Path, force: bool) -> Path:
    """``target`` as a Path; ``ValueError`` if it is a file, or a non-empty folder without force."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ValueError(f"output path {str(target)!r} exists and is not a folder")
    if target.is_dir() and any(target.iterdir()) and not force:
        raise ValueError(f"output folder {str(target)!r} is not empty; pass --force to replace it")
    return target


@contextmanager
def staged_folder(target: str | Path, force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder next to ``target``; rename it to ``target`` on success.

    On any exception the temporary folder (and any parent folders this call created) is removed
    and ``target`` is left as it was.
    """
    target = check_target(target, force)
    parent = target.parent
    made = [p for p in (parent, *parent.parents) if not p.exists()]
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.tmp-"))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the output is an ordinary folder
        yield tmp
        if target.exists():
            shutil.rmtree(target)
        os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made:  # innermost first
            try:
                p.rmdir()
            except OSError:
                break
        raise
