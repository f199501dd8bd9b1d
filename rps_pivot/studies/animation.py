"""GIF animation of a run: robots, trails and the remaining spill, from a :class:`RunResult`.

Frames are drawn at evenly spaced iterations from the result's ``poses``, each as the figure
``trajectories.png`` draws the run (:func:`~rps_pivot.studies.run_figures.draw_trajectories`); the
spill shown in a frame is the latest stored snapshot at or before that iteration. The file is
written with :class:`matplotlib.animation.PillowWriter` into a temporary file that is renamed
into place.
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
    trail: int | None = 400,
) -> tuple[Path, int]:
    """Animate ``result`` into the GIF ``path``; returns the path and the number of frames.

    Each frame is :func:`~rps_pivot.studies.plotting.draw_trajectories` at its iteration (the
    spill of the latest stored snapshot, paths by state, the obstacles present by then), with
    the legend of the whole run.

    Parameters
    ----------
    max_frames : upper bound on frames (see :func:`frame_iterations`).
    fps : frames per second of the GIF.
    dpi : resolution of each frame.
    trail : iterations of trajectory shown behind each planet (``None``: the whole path).
    """
    from matplotlib.animation import PillowWriter

    from .run_figures import draw_trajectories, poses_of, run_legend, run_title, trajectories_figure

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"write_gif writes .gif files; got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(f"folder {str(path.parent)!r} does not exist")
    for name, value in (("fps", fps), ("dpi", dpi)):
        if not _is_int(value) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if trail is not None and (not _is_int(trail) or trail < 1):
        raise ValueError(f"trail must be an integer >= 1 or None, got {trail!r}")
    ks = frame_iterations(poses_of(result).shape[0], max_frames)
    fig = trajectories_figure(result)  # sized to the arena, with the whole run's legend
    (ax,) = fig.axes
    whole = list(ax.get_legend().legend_handles)  # every state and obstacle of the run
    title = run_title(result)
    try:
        with atomic_path(path, suffix=".tmp.gif") as tmp:
            writer = PillowWriter(fps=fps)
            with writer.saving(fig, tmp, dpi):
                for k in ks:
                    ax.clear()
                    now = draw_trajectories(ax, result, upto=int(k), trail=trail)
                    run_legend(ax, _frame_legend(whole, now))
                    ax.set_title(f"{title}\nk = {int(k)}", fontsize=9)
                    writer.grab_frame()
    except OSError as exc:
        raise ValueError(
            f"cannot write GIF {str(path)!r}: {exc.strerror or type(exc).__name__}"
        ) from None
    return path, int(ks.size)


def _frame_legend(whole: list, now: list) -> list:
    """The whole run's legend entries, with the frame's own spill entry (none before any
    cleaning), so that the legend stays put while the frames play."""
    spill = [h for h in now if h.get_label().startswith("spill left")]
    kept = [h for h in whole if not h.get_label().startswith("spill left")]
    at = next((i for i, h in enumerate(kept) if h.get_label().startswith("spill")), -1) + 1
    return kept[:at] + spill + kept[at:]


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
