"""The spill world: the raster of what is left, and the laws of cleaning it (eqs. 3-4).

Which cells a step sweeps is :mod:`rps_pivot.model.raster`'s; this module keeps the spill left
in each cell and applies the laws of the world to every step.

Laws of the world enforced by :meth:`SpillWorld.sweep`:

* **Remaining fraction.** Each cell holds the fraction of its area still spilled (float, 1 at the
  start on spilled cells). A step's strip covers a share ``f`` of each cell it touches, measured
  exactly in x along ``lines_per_cell`` scanlines per raster row
  (:func:`~rps_pivot.model.raster.sweep_coverage`); it can remove up to ``f`` of that cell's
  area, at most what is left.
* **Processing capacity** (eq. 3, dC = v d dt = V dt). A robot removes at most ``capacity``
  (V dt) of spill per step. When the spill under its strip exceeds it, the robot takes the
  spill of the cells nearest to it first (by cell centre) until its capacity is used; the cell
  where it runs out is cleaned in part, the farther ones stay as they were. (A strip driven too
  fast over full spill thus cleans a narrower band along the robot, never a thin film of
  residue over the whole strip.)
  When several robots sweep one cell in the same step, the cell gives at most its remainder and
  at most the largest share of it that one of them swept (what they swept in common counts
  once); when their demands exceed that, it is split between them in proportion to them. No
  robot ever removes more than its capacity.
* **Spill threshold.** A cell whose remaining fraction is at most ``clean_below`` no longer
  counts as spill: not for vision (:attr:`SpillWorld.spill`), hence not for "none sees spill",
  and not for A(t). What is left below it is reported as :meth:`SpillWorld.residue_area`.

Imports only numpy and shapely (inlined into testbed scripts).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from .geometry import Packing
from .raster import CLEAN_BELOW, SWEEP_LINES, cell_grid, check_poses, strip_pieces

__all__ = [
    "SpillWorld",
    "SweepKernel",
]

#: kernel(world, prev_pose, pose, active, d, capacity) -> (removed (N,), change of the spill
#: counted anywhere, change of the spill counted in the packing) (the changes in cells)
SweepKernel = Callable[..., tuple[np.ndarray, float, float]]


class SpillWorld:
    """Spill raster over the arena and the coverage bookkeeping (see the module docstring).

    Attributes
    ----------
    bounds : (x_min, x_max, y_min, y_max) of the raster (m).
    resolution : cell size (m).
    xs, ys : cell-centre coordinates (nx,), (ny,).
    remaining : (ny, nx) float, fraction of each cell's area still spilled.
    spill : (ny, nx) bool, cells that count as spill (``remaining > clean_below``), S_W.
    initial_spill : (ny, nx) bool, spill at construction.
    in_packing : (ny, nx) bool, the current packing area P_i.
    swept : (ny, nx) float, how many times each originally spilled cell's area was swept
        (fractions of the cell add up: one full pass over a cell adds 1).
    initial_area : area of S_i when the current packing was set (m^2).
    packing : the current Packing.
    clean_below : remaining fraction at or below which a cell reads as clean.
    lines_per_cell : scanlines per raster row along which the swept strips are measured.
    """

    def __init__(
        self,
        bounds: Sequence[float],
        spill: np.ndarray,
        packing: Packing,
        resolution: float = 0.01,
        clean_below: float = CLEAN_BELOW,
        lines_per_cell: int = SWEEP_LINES,
    ) -> None:
        if not isinstance(packing, Packing):
            raise TypeError(f"packing must be a Packing, got {type(packing).__name__}")
        self.bounds, res, self.nx, self.ny = cell_grid(bounds, resolution)
        self.resolution = res
        if not (isinstance(clean_below, (int, float)) and 0.0 <= clean_below < 1.0):
            raise ValueError(f"clean_below must be a number in [0, 1), got {clean_below!r}")
        if not (isinstance(lines_per_cell, int) and 1 <= lines_per_cell <= 16):
            raise ValueError(f"lines_per_cell must be an integer in 1..16, got {lines_per_cell!r}")
        self.clean_below = float(clean_below)
        self.lines_per_cell = lines_per_cell
        x_min, _, y_min, _ = self.bounds
        self.xs = x_min + (np.arange(self.nx) + 0.5) * res
        self.ys = y_min + (np.arange(self.ny) + 0.5) * res
        spill = np.asarray(spill)
        if spill.shape != (self.ny, self.nx):
            raise ValueError(
                f"spill raster must have shape {(self.ny, self.nx)} for bounds {bounds!r} at "
                f"resolution {res}, got {spill.shape}"
            )
        remaining = np.ascontiguousarray(spill, dtype=float).copy()
        if not np.all((remaining >= 0.0) & (remaining <= 1.0)):
            raise ValueError("spill raster values must be fractions in [0, 1]")
        self.remaining = remaining
        self.spill = remaining > self.clean_below
        self.initial_spill = self.spill.copy()
        self.swept = np.zeros((self.ny, self.nx))
        self._cell_area = res * res
        self._mass_total = float(remaining[self.spill].sum())
        #: a compiled body of :meth:`sweep` (e.g. ``rps_pivot.accel.kernel("sweep")``) with the
        #: results of :meth:`_sweep_numpy` (called with the world first); None: numpy
        self.kernel: SweepKernel | None = None
        self.set_packing(packing)

    @classmethod
    def from_geometry(
        cls,
        bounds: Sequence[float],
        spill: BaseGeometry,
        packing: Packing,
        resolution: float = 0.01,
        clean_below: float = CLEAN_BELOW,
        lines_per_cell: int = SWEEP_LINES,
    ) -> SpillWorld:
        """Rasterise a shapely spill: a cell is spilled when its centre lies inside ``spill``."""
        if not isinstance(spill, BaseGeometry):
            raise TypeError(f"spill must be a shapely geometry, got {type(spill).__name__}")
        b, res, nx, ny = cell_grid(bounds, resolution)
        xs = b[0] + (np.arange(nx) + 0.5) * res
        ys = b[2] + (np.arange(ny) + 0.5) * res
        gx, gy = np.meshgrid(xs, ys)
        shapely.prepare(spill)
        raster = shapely.contains_xy(spill, gx, gy)
        return cls(b, raster, packing, res, clean_below, lines_per_cell)

    # ------------------------------------------------------------------ packings and areas

    def set_packing(self, packing: Packing) -> None:
        """Move to packing P_i: recompute ``in_packing`` and ``initial_area`` (A(0) of P_i)."""
        if not isinstance(packing, Packing):
            raise TypeError(f"packing must be a Packing, got {type(packing).__name__}")
        self.packing = packing
        gx, gy = np.meshgrid(self.xs, self.ys)
        self.in_packing = np.asarray(packing.contains(gx, gy), dtype=bool)
        self._recount()
        self.initial_area = self._mass_in * self._cell_area

    def exclude(self, mask: np.ndarray) -> None:
        """Leave the cells of ``mask`` out of the current packing's evaluated area."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.in_packing.shape:
            raise ValueError(
                f"mask shape {mask.shape} does not match the raster {self.in_packing.shape}"
            )
        self.in_packing = self.in_packing & ~mask
        self._recount()

    def _recount(self) -> None:
        self._mass_in = float(self.remaining[self.spill & self.in_packing].sum())

    @property
    def cell_area(self) -> float:
        """Area of one cell (m^2)."""
        return self._cell_area

    def remaining_area(self) -> float:
        """A(t): spill area left in the current packing, cells above ``clean_below`` (m^2)."""
        return max(self._mass_in, 0.0) * self._cell_area

    def total_remaining_area(self) -> float:
        """Spill area left anywhere, cells above ``clean_below`` (m^2)."""
        return max(self._mass_total, 0.0) * self._cell_area

    def residue_area(self) -> float:
        """Spill area left in cells at or below ``clean_below`` (not counted as spill, m^2)."""
        return float(self.remaining[~self.spill].sum()) * self._cell_area

    def overlap_ratio(self) -> float:
        """Area swept more than once over area swept, over originally spilled cells (0 if none)."""
        once = float(np.minimum(self.swept, 1.0).sum())
        if once <= 0.0:
            return 0.0
        return float(np.clip(self.swept - 1.0, 0.0, 1.0).sum()) / once

    # ------------------------------------------------------------------------------ indices

    def world_to_index(
        self, x: np.ndarray | float, y: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cells containing (x, y); may lie outside the raster."""
        row = np.floor((np.asarray(y, dtype=float) - self.bounds[2]) / self.resolution)
        col = np.floor((np.asarray(x, dtype=float) - self.bounds[0]) / self.resolution)
        return row.astype(np.intp), col.astype(np.intp)

    def index_to_world(
        self, row: np.ndarray | int, col: np.ndarray | int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre (x, y) of cells (row, col)."""
        x = self.bounds[0] + (np.asarray(col, dtype=float) + 0.5) * self.resolution
        y = self.bounds[2] + (np.asarray(row, dtype=float) + 0.5) * self.resolution
        return x, y

    def patch(
        self, x: float, y: float, radius: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Window of cells with centres in [x - radius, x + radius] x [y - radius, y + radius].

        Returns views (no copies): x coords (w,), y coords (h,), spill (h, w), in_packing (h, w).
        The window is clipped to the raster and may be empty.
        """
        res = self.resolution
        x_min, _, y_min, _ = self.bounds
        c0 = max(0, math.ceil((x - radius - x_min) / res - 0.5))
        c1 = min(self.nx, math.floor((x + radius - x_min) / res - 0.5) + 1)
        r0 = max(0, math.ceil((y - radius - y_min) / res - 0.5))
        r1 = min(self.ny, math.floor((y + radius - y_min) / res - 0.5) + 1)
        c1, r1 = max(c0, c1), max(r0, r1)
        rs, cs = slice(r0, r1), slice(c0, c1)
        return self.xs[cs], self.ys[rs], self.spill[rs, cs], self.in_packing[rs, cs]

    # ------------------------------------------------------------------------------ coverage

    def sweep(
        self,
        prev_pose: np.ndarray,
        pose: np.ndarray,
        active: np.ndarray,
        d: float,
        capacity: float | None = None,
    ) -> np.ndarray:
        """Apply one step of the coverage model for all robots, under the processing capacity.

        Parameters
        ----------
        prev_pose, pose : (3, N) poses before and after the step.
        active : (N,) bool; inactive robots clean nothing.
        d : cleaning width to each robot's left (m), > 0.
        capacity : most spill area one robot removes in this step (V dt, m^2); ``None``: no
            limit (pure geometry).

        Returns
        -------
        (N,) spill area removed by each robot this step (m^2), anywhere in the arena; each entry
        is at most ``capacity``. Sharing rules: see the module docstring.
        """
        prev_pose = check_poses("prev_pose", prev_pose)
        pose = check_poses("pose", pose)
        n = pose.shape[1]
        if prev_pose.shape != pose.shape:
            raise ValueError(
                f"prev_pose shape {prev_pose.shape} does not match pose shape {pose.shape}"
            )
        active = np.asarray(active)
        if active.shape != (n,):
            raise ValueError(f"active must have shape ({n},), got shape {active.shape}")
        d = float(d)
        if not math.isfinite(d) or d <= 0.0:
            raise ValueError(f"d must be a finite value > 0, got {d!r}")
        if capacity is not None and not (math.isfinite(capacity) and capacity >= 0.0):
            raise ValueError(f"capacity must be None or a finite value >= 0, got {capacity!r}")
        if self.kernel is None:
            out, total, inside = self._sweep_numpy(prev_pose, pose, active, d, capacity)
        else:
            out, total, inside = self.kernel(self, prev_pose, pose, active, d, capacity)
        self._mass_total += total
        self._mass_in += inside
        return out

    def _sweep_numpy(
        self,
        prev_pose: np.ndarray,
        pose: np.ndarray,
        active: np.ndarray,
        d: float,
        capacity: float | None,
    ) -> tuple[np.ndarray, float, float]:
        """:meth:`sweep` on checked input, in numpy: the removal of each robot (N,), and the
        change of the spill counted anywhere and in the packing (in cells: numpy's sums over
        the cells whose remainder changed, in ascending order). A :attr:`kernel` replaces
        it, compiled and held to it at stated tolerances."""
        n = pose.shape[1]
        none = 0.0, 0.0
        slot, cell, share, robots, box = strip_pieces(
            prev_pose,
            pose,
            active,
            d,
            (self.bounds[0], self.bounds[2]),
            self.resolution,
            (self.ny, self.nx),
            self.lines_per_cell,
        )
        out = np.zeros(n)
        if cell.size == 0:
            return (out, *none)
        nx = self.nx
        orig = self.initial_spill.reshape(-1)[cell]
        np.add.at(self.swept.reshape(-1), cell[orig], share[orig])
        rem = self.remaining.reshape(-1)
        wet = rem[cell] > 0.0
        if not wet.any():
            return (out, *none)
        # (robot, cell) pairs in (robot, row, col) order, each strip's share of each summed in
        # the order of its pieces: a dense count over each strip's box of cells
        slot, cell = slot[wet], cell[wet]
        r0, c0, height, width = box
        start = np.cumsum(height * width) - height * width
        row, col = np.divmod(cell, nx)
        local = start[slot] + (row - r0[slot]) * width[slot] + (col - c0[slot])
        size = int(start[-1] + height[-1] * width[-1])
        pair = np.flatnonzero(np.bincount(local, minlength=size))
        frac = np.minimum(np.bincount(local, weights=share[wet], minlength=size)[pair], 1.0)
        k = np.searchsorted(start, pair, side="right") - 1
        dr, dc = np.divmod(pair - start[k], width[k])
        rid, flat = robots[k], (r0[k] + dr) * nx + c0[k] + dc
        left = rem[flat]
        # each robot's demand: up to the swept share of every cell, within its capacity taken
        # from the cells nearest to it first
        demand = np.minimum(left, frac)
        if capacity is not None:
            want = np.bincount(rid, weights=demand, minlength=n) * self._cell_area
            if (want > capacity).any():
                cx, cy = self.index_to_world(flat // self.nx, flat % self.nx)
                near = np.hypot(cx - pose[0, rid], cy - pose[1, rid])
                order = np.lexsort((near, rid))
                cap = capacity / self._cell_area
                dem = demand[order]
                cum = np.cumsum(dem)
                start = np.searchsorted(rid[order], rid[order], side="left")
                before_me = cum - dem - (cum[start] - dem[start])
                demand[order] = np.minimum(np.maximum(cap - before_me, 0.0), dem)
        if rid[0] == rid[-1]:  # one robot: its cells are distinct
            cells, inv = flat, np.arange(flat.size)
        else:
            cells, inv = np.unique(flat, return_inverse=True)
        asked = np.bincount(inv, weights=demand)
        before = rem[cells]
        # what the cell can give: its remainder, at most the largest share any one robot swept
        avail = before
        if cells.size < flat.size:
            most = np.zeros(cells.size)
            np.maximum.at(most, inv, frac)
            avail = np.minimum(before, most)
        # a cell asked for more than it can give splits it in proportion to the demands
        ratio = np.where(asked > avail, avail / np.maximum(asked, 1e-300), 1.0)
        taken = demand * ratio[inv]
        out += np.bincount(rid, weights=taken, minlength=n) * self._cell_area
        after = np.maximum(before - np.minimum(asked, avail), 0.0)
        rem[cells] = after
        was = before > self.clean_below
        now = after > self.clean_below
        self.spill.reshape(-1)[cells] = now
        delta = np.where(now, after, 0.0) - np.where(was, before, 0.0)
        inside = delta[self.in_packing.reshape(-1)[cells]]
        return out, float(delta.sum()), float(inside.sum())
