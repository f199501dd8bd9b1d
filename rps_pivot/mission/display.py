"""Live drawing of a coverage mission on the Robotarium figure.

:class:`MissionDisplay` adds to the Robotarium's axes: the spill left in the packing (a
translucent raster), the packing outline, one trajectory line per planet in the colour of its
current state, the iteration counter and a legend of the states. The artists are created once;
:meth:`MissionDisplay.update` only replaces their data, so calling it every few steps costs
little. On the testbed the figure is projected onto the floor, so the spill and the
trails are seen in the experiment video.

Imports only numpy and matplotlib (inlined into testbed scripts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "SPILL_RGBA",
    "STATE_COLOURS",
    "STATE_NAMES",
    "TRAIL_LENGTH",
    "MissionDisplay",
    "robot_colours",
    "spill_rgba",
]

#: colour and opacity of the remaining spill (RGBA in [0, 1])
SPILL_RGBA = (0.45, 0.30, 0.10, 0.45)
#: how many of the latest positions a trajectory line shows
TRAIL_LENGTH = 300
#: colour of each hybrid state, by its code (rps_pivot.model.modes.Mode), in every figure
STATE_COLOURS = {
    0: "#7f7f7f",  # STOPPED
    1: "#1f77b4",  # DEPLOY (State 1)
    2: "#9467bd",  # TO_PIVOT (State 2)
    3: "#2ca02c",  # TRACK_PACKING (State 3)
    4: "#ff7f0e",  # TRACK_SPILL (State 4)
    5: "#17becf",  # HERD
}
#: legend name of each hybrid state, by its code
STATE_NAMES = {
    0: "stopped",
    1: "State 1: deploy",
    2: "State 2: to the pivot",
    3: "State 3: packing boundary",
    4: "State 4: spill edge",
    5: "herding",
}


def robot_colours(n: int) -> np.ndarray:
    """(n, 3) RGB colours, one per robot (the Robotarium's robot colour map: tab20 up to 20)."""
    import matplotlib.pyplot as plt

    if n < 0:
        raise ValueError(f"n must be >= 0, got {n!r}")
    cmap = plt.get_cmap("tab20" if n <= 20 else "turbo")
    vals = np.arange(n) if n <= 20 else np.linspace(0.05, 0.95, n)
    return np.asarray(cmap(vals))[:, :3]


def spill_rgba(
    mask: np.ndarray, colour: tuple[float, float, float, float] = SPILL_RGBA, out=None
) -> np.ndarray:
    """An (ny, nx, 4) float image: ``colour`` where ``mask`` is set, transparent elsewhere.

    ``out`` (an array of that shape) is filled in place and returned when given.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be a 2-D raster, got shape {mask.shape}")
    if out is None:
        out = np.empty((*mask.shape, 4))
        out[..., :3] = colour[:3]
    out[..., 3] = np.where(mask, colour[3], 0.0)
    return out


class MissionDisplay:
    """Spill, packing outline and planet trajectories drawn on the Robotarium axes.

    Parameters
    ----------
    axes : the Robotarium's ``_axes_handle`` (a matplotlib Axes).
    world : the mission's :class:`~rps_pivot.model.world.SpillWorld` (``spill``, ``in_packing``,
        ``bounds``).
    packing : the :class:`~rps_pivot.model.geometry.Packing` being covered.
    pivot_index : the pivot robot (no trajectory line).
    trail_length : number of latest positions each trajectory shows.
    """

    def __init__(
        self,
        axes: Any,
        world: Any,
        packing: Any,
        pivot_index: int = 0,
        trail_length: int = TRAIL_LENGTH,
    ) -> None:
        if not isinstance(trail_length, int) or trail_length < 2:
            raise ValueError(f"trail_length must be an integer >= 2, got {trail_length!r}")
        self.axes = axes
        self.world = world
        self.pivot_index = pivot_index
        self.trail_length = trail_length
        x_min, x_max, y_min, y_max = (float(b) for b in world.bounds)
        # imshow would reset the Robotarium's view limits; keep them.
        xlim, ylim = axes.get_xlim(), axes.get_ylim()
        self._rgba = spill_rgba(world.spill & world.in_packing)
        self.image = axes.imshow(
            self._rgba,
            extent=(x_min, x_max, y_min, y_max),
            origin="lower",
            interpolation="nearest",
            zorder=0.5,
        )
        outline = np.asarray(packing.polygon().exterior.coords)
        (self.outline,) = axes.plot(outline[:, 0], outline[:, 1], "k--", lw=1.0, zorder=1)
        axes.set_xlim(xlim)
        axes.set_ylim(ylim)
        self.counter = axes.text(
            0.01, 0.99, "k = 0", transform=axes.transAxes, ha="left", va="top", fontsize=9,
            zorder=6, bbox={"boxstyle": "round", "fc": "white", "alpha": 0.7, "lw": 0},
        )  # fmt: skip
        self.legend = self._add_legend(axes)
        self._updates = 0
        self._history: list[np.ndarray] = []
        self.lines: list[Any] = []
        self._n: int | None = None

    @staticmethod
    def _add_legend(axes: Any) -> Any:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = [
            Patch(color=SPILL_RGBA, label="spill left"),
            Line2D([], [], color="k", ls="--", label="packing"),
        ]
        handles += [
            Line2D([], [], color=STATE_COLOURS[m], lw=2, label=STATE_NAMES[m])
            for m in (1, 2, 3, 4, 0)
        ]
        return axes.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.7)

    def set_packing(self, packing: Any) -> None:
        """Move the outline to the packing now being covered (sequential coverage)."""
        outline = np.asarray(packing.polygon().exterior.coords)
        self.outline.set_data(outline[:, 0], outline[:, 1])

    def _make_lines(self, n: int) -> None:
        colours = robot_colours(n)
        for i in range(n):
            if i == self.pivot_index:
                continue
            (line,) = self.axes.plot([], [], "-", color=colours[i], lw=1.0, zorder=2)
            self.lines.append(line)
        self._n = n

    def update(self, poses: np.ndarray, recorder: Any = None) -> None:
        """Refresh the spill image and the trajectories in place.

        Parameters
        ----------
        poses : (3, N) current poses.
        recorder : the mission's :class:`~rps_pivot.model.metrics.Recorder`; its per-step ``poses``
            give the trails. Without it the trails join the poses passed to each update.
        """
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 2 or poses.shape[0] != 3:
            raise ValueError(f"poses must have shape (3, N), got shape {poses.shape}")
        n = poses.shape[1]
        if self._n is None:
            self._make_lines(n)
        elif n != self._n:
            raise ValueError(f"poses has {n} robots; the display was drawn for {self._n}")
        spill_rgba(self.world.spill & self.world.in_packing, out=self._rgba)
        self.image.set_data(self._rgba)

        recorded = getattr(recorder, "poses", None)
        self._updates += 1
        if recorded:
            trail = np.stack(recorded[-self.trail_length :])[:, :2, :]
            k = len(recorded) - 1
        else:
            self._history.append(poses[:2].copy())
            del self._history[: -self.trail_length]
            trail = np.stack(self._history)
            k = None
        self.counter.set_text(f"k = {k}" if k is not None else f"update {self._updates}")
        modes = getattr(recorder, "modes", None)
        now = np.asarray(modes[-1]) if modes else None
        planets = [i for i in range(n) if i != self.pivot_index]
        for line, i in zip(self.lines, planets, strict=True):
            line.set_data(trail[:, 0, i], trail[:, 1, i])
            if now is not None:
                line.set_color(STATE_COLOURS.get(int(now[i]), "k"))
