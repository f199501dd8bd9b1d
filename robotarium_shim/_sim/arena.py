"""Arena profiles: the testbed's 3.2 m x 2.0 m floor and the paper's 3 m x 3 m square.

A profile fixes ``BOUNDARIES`` and everything derived from it: the charger start poses
and the box in which random well-spaced initial poses are drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PROFILES", "ArenaProfile", "get_profile"]

#: Number of charger x positions across the arena width (per row).
CHARGERS_PER_ROW = 11
#: Distance between charger rows added inward when more than 22 robots are requested.
EXTRA_ROW_SPACING = 0.3
#: The testbed draws random initial poses in a 2.75 m x 1.75 m box of its 3.2 m x 2.0 m arena.
_RANDOM_BOX_FRACTION = (2.75 / 3.2, 1.75 / 2.0)
#: Largest robot count the simulator accepts.
MAX_ROBOTS = 50


@dataclass(frozen=True)
class ArenaProfile:
    """A rectangular arena.

    Parameters
    ----------
    name : str
        Profile name.
    boundaries : tuple of float
        ``(x_min, x_max, y_min, y_max)`` in metres.
    """

    name: str
    boundaries: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        b = tuple(float(v) for v in self.boundaries)
        if len(b) != 4 or not all(math.isfinite(v) for v in b):
            raise ValueError(
                f"boundaries={self.boundaries!r} must be four finite numbers (x_min, x_max, "
                "y_min, y_max)"
            )
        if not (b[0] < b[1] and b[2] < b[3]):
            raise ValueError(
                f"boundaries={self.boundaries!r} must satisfy x_min < x_max and y_min < y_max"
            )
        object.__setattr__(self, "boundaries", b)

    @property
    def width(self) -> float:
        """Arena width (x extent) in metres."""
        return self.boundaries[1] - self.boundaries[0]

    @property
    def height(self) -> float:
        """Arena height (y extent) in metres."""
        return self.boundaries[3] - self.boundaries[2]

    @property
    def center(self) -> tuple[float, float]:
        """Arena centre ``(x, y)``."""
        return (
            0.5 * (self.boundaries[0] + self.boundaries[1]),
            0.5 * (self.boundaries[2] + self.boundaries[3]),
        )

    @property
    def random_box(self) -> tuple[float, float]:
        """``(width, height)`` of the centred box for random initial poses."""
        return (self.width * _RANDOM_BOX_FRACTION[0], self.height * _RANDOM_BOX_FRACTION[1])

    def charger_slots(self, n: int, robot_diameter: float = 0.11) -> np.ndarray:
        """All charger poses needed to seat ``n`` robots, row pairs from the walls inward.

        Parameters
        ----------
        n : int
            Number of robots to seat (0..50).
        robot_diameter : float
            Robot diameter; the outer rows sit at ``y = +-(height - diameter) / 2``.

        Returns
        -------
        numpy.ndarray
            3 x (22 k) poses for the smallest ``k`` row pairs holding ``n`` robots; top rows face
            ``-pi/2`` and bottom rows ``+pi/2`` (into the arena).
        """
        n = _check_count(n)
        pairs = max(1, math.ceil(n / (2 * CHARGERS_PER_ROW)))
        _, cy = self.center
        # The testbed's generate_initial_poses(N, width - d, height - d): 11 x positions evenly
        # spread over the width less one diameter, rows half a diameter in from the walls.
        half = 0.5 * robot_diameter
        xs = np.linspace(self.boundaries[0] + half, self.boundaries[1] - half, CHARGERS_PER_ROW)
        outer = 0.5 * (self.height - robot_diameter)
        blocks = []
        for k in range(pairs):
            offset = outer - k * EXTRA_ROW_SPACING
            if offset <= 0.5 * EXTRA_ROW_SPACING:
                raise ValueError(f"n={n} robots do not fit the charger rows of arena {self.name!r}")
            for side in (1.0, -1.0):
                blocks.append(
                    np.vstack(
                        [
                            xs,
                            np.full(CHARGERS_PER_ROW, cy + side * offset),
                            np.full(CHARGERS_PER_ROW, -side * np.pi / 2),
                        ]
                    )
                )
        return np.hstack(blocks)

    def charger_poses(
        self, n: int, rng: np.random.Generator, robot_diameter: float = 0.11
    ) -> np.ndarray:
        """Draw ``n`` charger start poses without replacement.

        Parameters
        ----------
        n : int
            Number of robots (0..50).
        rng : numpy.random.Generator
            The run's generator.
        robot_diameter : float
            Robot diameter.

        Returns
        -------
        numpy.ndarray
            3 x n poses.
        """
        slots = self.charger_slots(n, robot_diameter)
        idx = rng.choice(slots.shape[1], size=n, replace=False)
        return slots[:, idx]

    def random_poses(self, n: int, rng: np.random.Generator, spacing: float = 0.5) -> np.ndarray:
        """3 x ``n`` random well-spaced poses on a grid in the centred :attr:`random_box`.

        Grid cells of side ``spacing`` (m, between robot centres) are drawn with ``rng`` without
        replacement; when the box holds fewer than ``n`` cells (0..50) the spacing shrinks until
        it does. Headings are uniform in (-pi, pi].
        """
        n = _check_count(n)
        if not (math.isfinite(spacing) and spacing > 0):
            raise ValueError(f"spacing={spacing!r} must be a positive number")
        width, height = self.random_box
        s = float(spacing)
        while True:
            nx = math.floor(width / s + 1e-9) + 1
            ny = math.floor(height / s + 1e-9) + 1
            if nx * ny >= n:
                break
            s *= 0.95
        cells = rng.choice(nx * ny, size=n, replace=False)
        cx, cy = self.center
        x = cx + (cells % nx - (nx - 1) / 2) * s
        y = cy + (cells // nx - (ny - 1) / 2) * s
        theta = np.pi - rng.uniform(0.0, 2 * np.pi, size=n)
        return np.vstack([x, y, theta])


def _check_count(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"n={n!r} must be an int")
    if not 0 <= n <= MAX_ROBOTS:
        raise ValueError(f"n={n!r} robots requested; expected 0..{MAX_ROBOTS}")
    return int(n)


PROFILES: dict[str, ArenaProfile] = {
    "testbed": ArenaProfile("testbed", (-1.6, 1.6, -1.0, 1.0)),
    "paper": ArenaProfile("paper", (-1.5, 1.5, -1.5, 1.5)),
}


def get_profile(name: str) -> ArenaProfile:
    """Return the arena profile called ``name``.

    Raises
    ------
    ValueError
        If ``name`` is not a known profile; the message lists the valid names.
    """
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise ValueError(f"arena {name!r} is unknown; expected one of {sorted(PROFILES)}") from None
