"""The stored runs of a sweep and their aggregation into ``results.csv``.

Each finished job is one JSON record ``OUT/runs/<id>.json``, written atomically
(:func:`write_record`); :func:`aggregate` turns the records into, per grid cell, the mean,
standard deviation and 95% t-interval of every numeric summary metric (:func:`describe`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rps_pivot.model.metrics import atomic_write

from .sweep_spec import CONFIG_FIELDS, SweepSpec, canonical


def runs_dir(out: Path) -> Path:
    return Path(out) / "runs"


def read_record(path: Path, job_id_: str | None = None) -> dict[str, Any] | None:
    """The record at ``path`` if it exists, parses and is complete; otherwise ``None``."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("summary"), dict):
        return None
    if job_id_ is not None and doc.get("id") != job_id_:
        return None
    return doc


def write_record(out: Path, record: Mapping[str, Any]) -> Path:
    """Write one run record atomically to ``out/runs/<id>.json``."""
    path = runs_dir(out) / f"{record['id']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(record, indent=1, sort_keys=True, allow_nan=False)
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def clean_temporaries(folder: Path) -> None:
    """Remove the temporary files a killed sweep left in ``folder``."""
    for tmp in folder.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def load_records(spec: SweepSpec, out: str | Path) -> list[dict[str, Any]]:
    """The stored records of ``spec``'s jobs, in job order (missing or corrupt ones left out)."""
    folder = runs_dir(Path(out))
    records = []
    for job in spec.jobs():
        record = read_record(folder / f"{job.id}.json", job.id)
        if record is not None:
            records.append(record)
    return records


def numeric_metrics(records: Sequence[Mapping[str, Any]]) -> list[str]:
    """Summary keys holding a number or None in every record, config echoes left out.

    A key that is None everywhere (``k_stop`` when no run reached 1%) stays, with ``n = 0``.
    """
    keys: set[str] = set()
    for record in records:
        for key, value in record["summary"].items():
            if key in CONFIG_FIELDS:
                continue
            if value is None or (isinstance(value, (int, float))):
                keys.add(key)
    return [
        key
        for key in sorted(keys)
        if all((v := r["summary"].get(key)) is None or isinstance(v, (int, float)) for r in records)
    ]


def describe(values: Sequence[float]) -> dict[str, float]:
    """n, mean, sample std and the 95% t-interval of the mean (NaN where undefined)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = x.size
    nan = math.nan
    if n == 0:
        return {"n": 0, "mean": nan, "std": nan, "ci95_low": nan, "ci95_high": nan}
    mean = float(x.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": nan, "ci95_low": nan, "ci95_high": nan}
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half}


STAT_NAMES = ("n", "mean", "std", "ci95_low", "ci95_high")


def aggregate_rows(
    spec: SweepSpec, records: Sequence[Mapping[str, Any]]
) -> tuple[list[str], list[dict[str, Any]]]:
    """Header and one row per grid cell with at least one record (grid values, n_runs, stats).

    A metric's ``<m>_n`` counts the runs where it is defined (``k_stop`` is None for a run that
    did not reach 1%); booleans count as 0/1, so ``completed_mean`` is the completion rate.
    """
    metrics = numeric_metrics(records)
    header = [*spec.grid_keys, "n_runs"] + [f"{m}_{s}" for m in metrics for s in STAT_NAMES]
    by_cell: dict[str, list[Mapping[str, Any]]] = {}
    for record in records:
        by_cell.setdefault(canonical(record["cell"]), []).append(record)
    rows = []
    for cell in spec.cells():
        group = by_cell.get(canonical(dict(cell)), [])
        if not group:
            continue
        row: dict[str, Any] = {**dict(cell), "n_runs": len(group)}
        for m in metrics:
            values = [float(r["summary"][m]) for r in group if r["summary"].get(m) is not None]
            for s, v in describe(values).items():
                row[f"{m}_{s}"] = v
        rows.append(row)
    return header, rows


def aggregate(spec: SweepSpec, out: str | Path) -> Path | None:
    """Rebuild ``out/results.csv`` atomically from the stored runs (``None`` if there are none)."""
    out = Path(out)
    records = load_records(spec, out)
    if not records:
        return None
    header, rows = aggregate_rows(spec, records)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=header, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_value(v) for k, v in row.items()})
    path = out / "results.csv"
    atomic_write(path, lambda f: f.write(buf.getvalue().encode()))
    return path


def _csv_value(value: Any) -> Any:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value
