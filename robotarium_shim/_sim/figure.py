"""Drawing of the arena, robots, distance sensors and obstacles (Agg-safe).

Artists are created once and updated in place each step. On a non-interactive backend
(e.g. Agg) nothing is rendered per step; the artists still hold the current state, so a
``savefig`` shows it. On an interactive backend the canvas is flushed with a short
``plt.pause``.
"""

from __future__ import annotations

import matplotlib
import numpy as np

__all__ = ["ArenaFigure", "backend_is_interactive", "robot_colormap"]

_NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"}


def backend_is_interactive() -> bool:
    """Whether the active matplotlib backend can show windows."""
    backend = matplotlib.get_backend().lower()
    if backend.startswith("module://"):
        return "inline" not in backend and "agg" not in backend.rsplit(".", 1)[-1]
    return backend not in _NON_INTERACTIVE


def robot_colormap(n: int) -> np.ndarray:
    """N x 3 RGB colours, one distinct colour per robot."""
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab20" if n <= 20 else "turbo")
    vals = np.arange(n) if n <= 20 else np.linspace(0.05, 0.95, max(n, 1))[:n]
    return np.asarray(cmap(vals))[:, :3]


class ArenaFigure:
    """The simulator figure of one Robotarium.

    Parameters
    ----------
    boundaries : sequence of float
        ``(x_min, x_max, y_min, y_max)``.
    poses : numpy.ndarray
        3 x N initial poses.
    robot_diameter : float
        Robot disc diameter.
    obstacles : numpy.ndarray or None
        M x 2 x 2 segments.
    show_arena_boundaries, show_robot_patches, show_distance_endpoints, show_distance_rays,
    show_obstacles : bool
        Which layers are drawn.
    """

    def __init__(
        self,
        boundaries,
        poses: np.ndarray,
        robot_diameter: float,
        obstacles: np.ndarray | None = None,
        *,
        show_arena_boundaries: bool = True,
        show_robot_patches: bool = True,
        show_distance_endpoints: bool = True,
        show_distance_rays: bool = False,
        show_obstacles: bool = True,
    ) -> None:
        import matplotlib.patches as mpatches
        import matplotlib.pyplot as plt
        from matplotlib.collections import EllipseCollection, LineCollection

        x0, x1, y0, y1 = boundaries
        n = poses.shape[1]
        self.robot_diameter = robot_diameter
        self.fig, self.axes = plt.subplots()
        ax = self.axes
        ax.set_axis_off()
        ax.set_aspect("equal")
        ax.set_xlim(x0 - 0.1, x1 + 0.1)
        ax.set_ylim(y0 - 0.1, y1 + 0.1)
        self.fig.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.99)
        self.boundary_patch = None
        if show_arena_boundaries:
            self.boundary_patch = ax.add_patch(
                mpatches.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5)
            )
        self.obstacle_lines = None
        if show_obstacles and obstacles is not None and len(obstacles):
            self.obstacle_lines = ax.add_collection(
                LineCollection(np.asarray(obstacles), colors="k", linewidths=2.0)
            )
        self.robot_discs = None
        self.heading_lines = None
        if show_robot_patches:
            colours = robot_colormap(n)
            d = np.full(n, robot_diameter)
            self.robot_discs = EllipseCollection(
                d,
                d,
                np.zeros(n),
                units="xy",
                offsets=poses[:2].T,
                offset_transform=ax.transData,
                facecolors=colours,
                edgecolors="k",
                zorder=3,
            )
            ax.add_collection(self.robot_discs)
            self.heading_lines = ax.add_collection(
                LineCollection(self._heading_segments(poses), colors="k", linewidths=1.0, zorder=4)
            )
        self.endpoint_marks = None
        if show_distance_endpoints:
            (self.endpoint_marks,) = ax.plot([], [], "r.", markersize=3, zorder=5)
        self.ray_lines = None
        if show_distance_rays:
            self.ray_lines = ax.add_collection(
                LineCollection([], colors="r", linewidths=0.5, alpha=0.5, zorder=2)
            )
        self.interactive = backend_is_interactive()
        if self.interactive:
            plt.ion()
            plt.show(block=False)

    def _heading_segments(self, poses: np.ndarray) -> np.ndarray:
        tip = poses[:2] + 0.5 * self.robot_diameter * np.vstack(
            [np.cos(poses[2]), np.sin(poses[2])]
        )
        return np.stack([poses[:2].T, tip.T], axis=1)

    def update(
        self,
        poses: np.ndarray,
        endpoints: np.ndarray | None = None,
        origins: np.ndarray | None = None,
    ) -> None:
        """Move the artists to ``poses`` (and sensor endpoints/rays when given); flush if
        interactive."""
        if self.robot_discs is not None:
            self.robot_discs.set_offsets(poses[:2].T)
            self.heading_lines.set_segments(self._heading_segments(poses))
        if endpoints is not None:
            if self.endpoint_marks is not None:
                self.endpoint_marks.set_data(endpoints[0].ravel(), endpoints[1].ravel())
            if self.ray_lines is not None and origins is not None:
                ok = np.isfinite(endpoints[0])
                segs = np.stack([origins[:, ok].T, endpoints[:, ok].T], axis=1)
                self.ray_lines.set_segments(segs)
        if self.interactive:
            import matplotlib.pyplot as plt

            self.fig.canvas.draw_idle()
            plt.pause(1e-6)


def robot_scalar_mappable(n: int):
    """A ``matplotlib.cm.ScalarMappable`` over 0..n-1 whose colours are :func:`robot_colormap`'s.

    ``to_rgba(k)`` gives robot ``k``'s colour (the v2 ``robot_colormap()`` return type).
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    colours = robot_colormap(max(n, 1))
    return ScalarMappable(
        norm=Normalize(vmin=-0.5, vmax=max(n, 1) - 0.5), cmap=ListedColormap(colours)
    )
