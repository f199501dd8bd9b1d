"""GIF animation of a run: robots, trails and the remaining spill, from a :class:`RunResult`.

Frames are drawn at evenly spaced iterations from the result's ``poses``; the spill shown in a
frame is the latest stored snapshot at or before that iteration (none if the run stored no
snapshots). The packing outline is drawn for single-packing runs only. The file is written with
:class:`matplotlib.animation.PillowWriter` into a temporary file that is renamed into place.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rps_pivot.model.metrics import RunResult, atomic_path

__all__ = ["frame_iterations", "write_gif"]


def frame_iterations(n_steps: int, max_frames: int) -> np.ndarray:
    """Iterations drawn: evenly spaced over ``0..n_steps-1``, the last one included.

    At most ``max_frames`` frames, no iteration twice.
    """
    if not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    if not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
        raise ValueError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    if n_steps <= max_frames:
        return np.arange(n_steps)
    return np.unique(np.linspace(0, n_steps - 1, max_frames).round().astype(int))


def write_gif(
    result: RunResult,
    path: str | Path,
    max_frames: int = 100,
    fps: int = 10,
    dpi: int = 70,
    trail: int = 400,
) -> tuple[Path, int]:
    """Animate ``result`` into the GIF ``path``; returns the path and the number of frames.

    Parameters
    ----------
    max_frames : upper bound on frames (see :func:`frame_iterations`).
    fps : frames per second of the GIF.
    dpi : resolution of each frame.
    trail : iterations of trajectory shown behind each planet.
    """
    from matplotlib.animation import PillowWriter
    from matplotlib.figure import Figure

    from rps_pivot.mission.display import robot_colours, spill_rgba

    from .plotting import PIVOT, arena_bounds, packing_of

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"write_gif writes .gif files; got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"folder {str(path.parent)!r} does not exist")
    if not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
    if not isinstance(trail, int) or trail < 1:
        raise ValueError(f"trail must be an integer >= 1, got {trail!r}")
    poses = np.asarray(result.series.get("poses", np.zeros((0, 3, 0))))
    if poses.ndim != 3 or poses.shape[0] == 0 or poses.shape[1] != 3:
        raise ValueError(f"result has no (K, 3, N) poses series (got shape {poses.shape})")
    ks = frame_iterations(poses.shape[0], max_frames)
    n = poses.shape[2]
    snap_ks = np.array(sorted(result.snapshots), dtype=int)

    fig = Figure(figsize=(5, 5), layout="constrained")
    ax = fig.add_subplot()
    bounds = arena_bounds(result)
    ax.set_xlim(bounds[0], bounds[1])
    ax.set_ylim(bounds[2], bounds[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if result.config.get("tiling", "single") == "single":  # one packing, centred
        outline = np.asarray(packing_of(result).polygon().exterior.coords)
        ax.plot(outline[:, 0], outline[:, 1], "k--", lw=1.0)
    image = None
    buffer = None
    if snap_ks.size:
        first = result.snapshots[int(snap_ks[0])]
        buffer = spill_rgba(first)
        image = ax.imshow(buffer, extent=bounds, origin="lower", interpolation="nearest")
    colours = robot_colours(n)
    trails = [ax.plot([], [], "-", lw=1.0, color=colours[i])[0] for i in range(n)]
    dots = ax.scatter(poses[0, 0], poses[0, 1], s=40, c=colours, edgecolors="k", zorder=5)
    cfg = result.config
    title = ax.set_title("")
    label = f"{cfg.get('shape')} packing, N = {cfg.get('n_robots')}, {cfg.get('safety')}"

    with atomic_path(path, suffix=".tmp.gif") as tmp:
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, tmp, dpi):
            shown = None
            for k in ks:
                if image is not None:
                    before = snap_ks[snap_ks <= k]
                    sk = int(before[-1]) if before.size else int(snap_ks[0])
                    if sk != shown:
                        image.set_data(spill_rgba(result.snapshots[sk], out=buffer))
                        shown = sk
                lo = max(0, int(k) - trail)
                for i, line in enumerate(trails):
                    if i != PIVOT:
                        line.set_data(poses[lo : k + 1, 0, i], poses[lo : k + 1, 1, i])
                dots.set_offsets(poses[k, :2].T)
                title.set_text(f"{label}: k = {int(k)}")
                writer.grab_frame()
    return path, int(ks.size)
