"""Per-step metrics of a coverage run and the :class:`RunResult` a simulation returns.

Metrics (docs/paper.md, "Metrics and stop condition"): remaining spill area A(t); k_stop, the first
iteration with A <= 1% of A(0); k_converge, the first iteration at which also every planet is
within epsilon of the pivot; distance traveled per robot; both Lyapunov candidates of eq. 18;
overlap ratio; time in each state; minimum pairwise distance; the Robotarium's error counts.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

STOP_FRACTION = 0.01
#: robot pairs x steps per chunk of the pairwise pose series (bounds their temporaries)
POSE_CHUNK_ELEMENTS = 1 << 20


def lyapunov_pairwise(planets_xy: np.ndarray) -> np.ndarray:
    """Eq. 18, first form: sum over ordered pairs i != j of planet distances.

    ``planets_xy`` is (..., n, 2); the result has the leading shape (one value per step).
    """
    diff = planets_xy[..., :, None, :] - planets_xy[..., None, :, :]
    return np.sqrt((diff**2).sum(axis=-1)).sum(axis=(-2, -1))


def lyapunov_pivot(planets_xy: np.ndarray, pivot_xy: np.ndarray) -> np.ndarray:
    """Eq. 18, second form: sum of planet distances to the pivot (``pivot_xy`` is (..., 2))."""
    diff = planets_xy - pivot_xy[..., None, :]
    return np.sqrt((diff**2).sum(axis=-1)).sum(axis=-1)


def min_pair_distance(xy: np.ndarray) -> np.ndarray:
    """Smallest distance between two robot centres for (..., n, 2) positions (inf for n < 2)."""
    n = xy.shape[-2]
    if n < 2:
        return np.full(xy.shape[:-2], math.inf)
    diff = xy[..., :, None, :] - xy[..., None, :, :]
    dist = np.sqrt((diff**2).sum(axis=-1))
    iu = np.triu_indices(n, 1)
    return dist[..., iu[0], iu[1]].min(axis=-1)


def pose_series(poses: np.ndarray, pivot_index: int = 0) -> dict[str, np.ndarray]:
    """Series derived from the poses (K, 3, N): Lyapunov candidates, min distance, distance.

    ``distance`` is (K, N), the cumulative path length of each robot.
    """
    xy = np.swapaxes(np.asarray(poses, float)[:, :2, :], 1, 2)  # (K, N, 2)
    planets = np.delete(xy, pivot_index, axis=1)
    steps = np.zeros(xy.shape[:2])
    if xy.shape[0] > 1:
        steps[1:] = np.sqrt((np.diff(xy, axis=0) ** 2).sum(axis=-1))
    # the pairwise series in chunks of steps, so that their (steps, n, n) temporaries stay
    # small for large teams and long runs (each step's value does not depend on the chunk)
    chunk = max(1, POSE_CHUNK_ELEMENTS // max(1, xy.shape[1] ** 2))
    parts = range(0, xy.shape[0], chunk)
    pairwise = [lyapunov_pairwise(planets[i : i + chunk]) for i in parts]
    closest = [min_pair_distance(xy[i : i + chunk]) for i in parts]
    return {
        "lyapunov_pairwise": np.concatenate(pairwise) if pairwise else np.zeros(0),
        "lyapunov_pivot": lyapunov_pivot(planets, xy[:, pivot_index]),
        "min_distance": np.concatenate(closest) if closest else min_pair_distance(xy),
        "distance": np.cumsum(steps, axis=0),
    }


SERIES = (
    "area",  # A(t) in the current packing, m^2
    "total_area",  # spill left anywhere, m^2
    "too_close",  # too-close pairs counted by the Robotarium at this step
    "out_of_bounds",  # 1 if the Robotarium counted an out-of-bounds step
    "cleaned",  # area removed at this step, m^2
    "qp_seconds",  # time in the barrier certificate this step
)


class Recorder:
    """Accumulates per-step metrics; :meth:`result` freezes them into a :class:`RunResult`.

    Per step it stores only what the step produced (scalars, poses, modes); the series that
    follow from the poses (:func:`pose_series`) are computed once, vectorised, at the end.
    """

    def __init__(self, n_robots: int, pivot_index: int = 0) -> None:
        self.n = n_robots
        self.pivot_index = pivot_index
        self.rows: dict[str, list[float]] = {name: [] for name in SERIES}
        self.poses: list[np.ndarray] = []
        self.modes: list[np.ndarray] = []
        self.cleaned_by: list[np.ndarray] = []
        self.events: list[dict[str, Any]] = []
        self.snapshots: dict[int, np.ndarray] = {}

    def record(
        self,
        poses: np.ndarray,
        modes: np.ndarray,
        area: float,
        total_area: float,
        cleaned: np.ndarray,
        too_close: int,
        out_of_bounds: int,
        qp_seconds: float,
    ) -> None:
        """Store one step; ``cleaned`` is the area (N,) each robot removed in it."""
        rows = self.rows
        rows["area"].append(area)
        rows["total_area"].append(total_area)
        rows["too_close"].append(too_close)
        rows["out_of_bounds"].append(out_of_bounds)
        rows["cleaned"].append(float(np.sum(cleaned)))
        self.cleaned_by.append(np.asarray(cleaned, dtype=float))
        rows["qp_seconds"].append(qp_seconds)
        self.poses.append(poses.astype(np.float32))
        self.modes.append(modes.astype(np.int8))

    def event(self, k: int, kind: str, **detail: Any) -> None:
        self.events.append({"k": int(k), "kind": kind, **detail})

    def snapshot(self, k: int, spill: np.ndarray) -> None:
        self.snapshots[int(k)] = spill.copy()

    def series(self) -> dict[str, np.ndarray]:
        """All series recorded so far, the pose-derived ones included."""
        out = {name: np.asarray(vals, dtype=float) for name, vals in self.rows.items()}
        poses = np.stack(self.poses) if self.poses else np.zeros((0, 3, self.n), np.float32)
        out["poses"] = poses
        out["modes"] = np.stack(self.modes) if self.modes else np.zeros((0, self.n), np.int8)
        out["cleaned_by"] = np.stack(self.cleaned_by) if self.cleaned_by else np.zeros((0, self.n))
        out.update(pose_series(poses, self.pivot_index))
        return out

    def result(self, config: dict[str, Any], summary: dict[str, Any]) -> RunResult:
        return RunResult(
            config=config,
            summary=summary,
            series=self.series(),
            events=list(self.events),
            snapshots=dict(self.snapshots),
        )


@dataclass
class RunResult:
    """What a simulation returns: its config, a summary, time series, events and snapshots.

    ``series`` maps names to arrays indexed by iteration: the scalars of :data:`SERIES`,
    ``lyapunov_pairwise``, ``lyapunov_pivot``, ``min_distance``, ``poses`` (K, 3, N),
    ``modes`` (K, N), ``cleaned_by`` (K, N) area each robot removed at each step and
    cumulative ``distance`` (K, N).
    ``snapshots`` maps an iteration to the remaining-spill raster at that iteration.

    Examples
    --------
    >>> import tempfile
    >>> from rps_pivot import run_local, scenario_config
    >>> from rps_pivot.model.metrics import RunResult
    >>> result = run_local(scenario_config("sc2", n_robots=3, max_iterations=20))
    >>> result.series["modes"].shape  # (iterations, robots)
    (20, 3)
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     back = RunResult.load(result.save(folder))
    >>> back.summary["iterations"] == result.summary["iterations"]
    True
    """

    config: dict[str, Any]
    summary: dict[str, Any]
    series: dict[str, np.ndarray]
    events: list[dict[str, Any]] = field(default_factory=list)
    snapshots: dict[int, np.ndarray] = field(default_factory=dict)

    def save(self, folder: str | Path) -> Path:
        """Write ``summary.json`` and ``series.npz`` into ``folder`` atomically."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        arrays = dict(self.series)
        for k, snap in self.snapshots.items():
            arrays[f"snapshot_{k}"] = snap
        atomic_write(folder / "series.npz", lambda f: np.savez_compressed(f, **arrays))
        doc = {"config": self.config, "summary": self.summary, "events": self.events}
        text = json.dumps(jsonable(doc), indent=2, sort_keys=True)
        atomic_write(folder / "summary.json", lambda f: f.write(text.encode()))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> RunResult:
        """Read a result written by :meth:`save`; ``ValueError`` naming the file that is missing
        or is not one :meth:`save` wrote."""
        folder = Path(folder)
        summary, arrays = folder / "summary.json", folder / "series.npz"
        for path in (summary, arrays):
            if not path.is_file():
                raise ValueError(f"{str(path)!r} does not exist; is {str(folder)!r} a run folder?")
        try:
            doc = json.loads(summary.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(
                f"{str(summary)!r} is not a run's summary (invalid JSON: {exc})"
            ) from None
        lacking = [k for k in ("config", "summary") if not isinstance(doc, dict) or k not in doc]
        if lacking:
            raise ValueError(f"{str(summary)!r} is not a run's summary (it lacks {lacking})")
        try:
            with np.load(arrays) as data:
                series = {k: data[k] for k in data.files if not k.startswith("snapshot_")}
                snaps = {
                    int(k.split("_")[1]): data[k] for k in data.files if k.startswith("snapshot_")
                }
        except (OSError, ValueError, EOFError) as exc:
            raise ValueError(f"{str(arrays)!r} is not a run's series (unreadable: {exc})") from None
        return cls(doc["config"], doc["summary"], series, doc.get("events", []), snaps)


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy values as Python ones, tuples as lists, non-finite floats as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary file next to ``path``; renamed to ``path`` (mode 644) on success.

    On any exception the temporary file is removed and ``path`` is left as it was: never half a
    file.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes the file private; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: str | Path, write: Callable[[Any], object]) -> None:
    """Write through a temporary file in the same folder, then rename: never half a file."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
