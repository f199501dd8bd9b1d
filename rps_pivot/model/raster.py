"""The coverage model of eqs. 3-4 on the spill raster: which cells a robot's step sweeps.

Between two poses a robot cleans the region swept by the segment from its centre to the point
``d`` to its left, ``q + d (-sin th, cos th)``, i.e. the quadrilateral ``A, B, B + d left(th_B),
A + d left(th_A)`` (eq. 3, with D from eq. 4; :func:`strip_quads`). The share of each cell a
strip covers is measured exactly in x along ``lines_per_cell`` scanlines per raster row
(:func:`sweep_coverage`), under an even-odd, half-open crossing rule whose shared edges are
evaluated bit-identically, so consecutive quadrilaterals tile the strip: no gaps, nothing twice.
The bookkeeping of what is left is :class:`~rps_pivot.model.world.SpillWorld`'s.

Imports only numpy (inlined into testbed scripts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: a cell with at most this fraction of its spill left reads as clean (vision, A(t))
CLEAN_BELOW = 0.05


#: scanlines per raster row along which the swept strips are measured (exactly, in x)
SWEEP_LINES = 8


def check_poses(name: str, pose: np.ndarray) -> np.ndarray:
    arr = np.asarray(pose, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != 3:
        raise ValueError(f"{name} must have shape (3, N), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def cell_grid(
    bounds: Sequence[float], resolution: float
) -> tuple[tuple[float, float, float, float], float, int, int]:
    """Validated (bounds, resolution, nx, ny)."""
    try:
        x_min, x_max, y_min, y_max = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be (x_min, x_max, y_min, y_max), got {bounds!r}") from None
    if not all(math.isfinite(v) for v in (x_min, x_max, y_min, y_max)):
        raise ValueError(f"bounds must be finite, got {bounds!r}")
    if not (x_min < x_max and y_min < y_max):
        raise ValueError(f"bounds must satisfy x_min < x_max and y_min < y_max, got {bounds!r}")
    try:
        res = float(resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be a number > 0, got {resolution!r}") from None
    if not math.isfinite(res) or res <= 0.0:
        raise ValueError(f"resolution must be a finite value > 0, got {resolution!r}")
    nx = max(1, round((x_max - x_min) / res))
    ny = max(1, round((y_max - y_min) / res))
    return (x_min, x_max, y_min, y_max), res, nx, ny


def strip_quads(prev_pose: np.ndarray, pose: np.ndarray, d: float) -> np.ndarray:
    """The swept quadrilaterals A, B, B + d left(th_B), A + d left(th_A).

    Parameters
    ----------
    prev_pose, pose : (3, N) poses (x, y, theta) before and after the step.
    d : cleaning width to the robot's left (m).

    Returns
    -------
    (N, 4, 2) vertices.
    """
    ax, ay, ath = prev_pose
    bx, by, bth = pose
    quads = np.empty((ax.shape[0], 4, 2))
    quads[:, 0, 0], quads[:, 0, 1] = ax, ay
    quads[:, 1, 0], quads[:, 1, 1] = bx, by
    quads[:, 2, 0] = bx - d * np.sin(bth)
    quads[:, 2, 1] = by + d * np.cos(bth)
    quads[:, 3, 0] = ax - d * np.sin(ath)
    quads[:, 3, 1] = ay + d * np.cos(ath)
    return quads


def _canonical_edges(qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """(4, N, 4) edges of quads with vertices (qx, qy) (N, 4): the fields y_lo, y_hi, x_at_y_lo
    and dx/dy (first axis) of each quad's four edges.

    Endpoints are ordered by (y, x), so an edge shared by two quadrilaterals evaluates to the same
    floats whichever quadrilateral it belongs to: the crossing rule then partitions the plane
    exactly. Horizontal edges get a finite slope; they never span a scanline.
    """
    nx_ = np.concatenate((qx[:, 1:], qx[:, :1]), axis=1)
    ny_ = np.concatenate((qy[:, 1:], qy[:, :1]), axis=1)
    swap = (qy > ny_) | ((qy == ny_) & (qx > nx_))
    out = np.empty((4, *qx.shape))
    y_lo, y_hi, x_lo, slope = out
    np.copyto(y_lo, np.where(swap, ny_, qy))
    np.copyto(y_hi, np.where(swap, qy, ny_))
    np.copyto(x_lo, np.where(swap, nx_, qx))
    dy = y_hi - y_lo
    np.divide(np.where(swap, qx, nx_) - x_lo, np.where(dy > 0.0, dy, 1.0), out=slope)
    return out


def _scanlines(
    qx: np.ndarray, qy: np.ndarray, y0: float, h: float, n_lines: int
) -> tuple[np.ndarray, ...]:
    """Crossings of each quad (vertices (n, 4)) with the scanlines ``y0 + (j + 0.5) h``.

    Returns the quad of each scanline row, the scanline index, the row's crossing x (rows, 4),
    which edges span it (even-odd, half-open: see :func:`_canonical_edges`) and each quad's
    first and last scanline.
    """
    edges = _canonical_edges(qx, qy)  # (4, n, 4): y_lo, y_hi, x_at_y_lo, dx/dy
    j_lo = np.maximum(np.floor((qy.min(axis=1) - y0) / h - 0.5), 0).astype(np.intp)
    j_hi = np.minimum(np.ceil((qy.max(axis=1) - y0) / h - 0.5), n_lines - 1).astype(np.intp)
    n_rows = np.maximum(j_hi - j_lo + 1, 0)
    total_rows = int(n_rows.sum())
    kr = np.repeat(np.arange(qx.shape[0]), n_rows)
    line = np.arange(total_rows) - np.repeat(np.cumsum(n_rows) - n_rows - j_lo, n_rows)
    py = (y0 + (line + 0.5) * h)[:, None]
    fields = edges.take(kr, axis=1)  # each field a contiguous (rows, 4) array
    y_lo = fields[0]
    span = (y_lo <= py) & (py < fields[1])
    x_cut = fields[2] + (py - y_lo) * fields[3]
    return kr, line, x_cut, span, j_lo, j_hi


def _sort4(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four columns of ``a`` (rows, 4) sorted per row (a sorting network: exact)."""
    c0, c1, c2, c3 = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    c0, c1 = np.minimum(c0, c1), np.maximum(c0, c1)
    c2, c3 = np.minimum(c2, c3), np.maximum(c2, c3)
    c0, c2 = np.minimum(c0, c2), np.maximum(c0, c2)
    c1, c3 = np.minimum(c1, c3), np.maximum(c1, c3)
    c1, c2 = np.minimum(c1, c2), np.maximum(c1, c2)
    return c0, c1, c2, c3


def sweep_coverage(
    prev_pose: np.ndarray,
    pose: np.ndarray,
    active: np.ndarray,
    d: float,
    origin: Sequence[float],
    resolution: float,
    grid_shape: Sequence[int],
    lines_per_cell: int = SWEEP_LINES,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Share of each raster cell that each active robot's swept strip covers (eqs. 3-4).

    The strip of a step is measured along ``lines_per_cell`` horizontal scanlines per raster
    row: on each scanline its extent in x is exact (the even-odd intervals between the quad's
    edge crossings), split over the cells it spans. Consecutive strips share their edges
    bit-identically, so the shares of a pass over a cell add up to what the pass covered.
    Vectorised over all robots; only the cells under each strip are visited.

    Returns
    -------
    robot, cell, share : one entry per (robot, cell, scanline piece); ``cell`` is the flat
        index ``row * nx + col``, ``share`` the covered fraction of the cell's area.
    """
    slot, cell, share, robots, _ = strip_pieces(
        prev_pose, pose, active, d, origin, resolution, grid_shape, lines_per_cell
    )
    return robots[slot], cell, share


def _quad_vertices(
    prev_pose: np.ndarray, pose: np.ndarray, robots: np.ndarray, d: float
) -> tuple[np.ndarray, np.ndarray]:
    """x and y (n, 4 each) of the quads A, B, B + d left(th_B), A + d left(th_A) of ``robots``
    (as :func:`strip_quads`)."""
    a, b = prev_pose[:, robots], pose[:, robots]
    qx, qy = np.empty((robots.size, 4)), np.empty((robots.size, 4))
    qx[:, 0], qx[:, 1], qy[:, 0], qy[:, 1] = a[0], b[0], a[1], b[1]
    qx[:, 2] = b[0] - d * np.sin(b[2])
    qx[:, 3] = a[0] - d * np.sin(a[2])
    qy[:, 2] = b[1] + d * np.cos(b[2])
    qy[:, 3] = a[1] + d * np.cos(a[2])
    return qx, qy


def strip_pieces(
    prev_pose: np.ndarray,
    pose: np.ndarray,
    active: np.ndarray,
    d: float,
    origin: Sequence[float],
    resolution: float,
    grid_shape: Sequence[int],
    lines_per_cell: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple | None]:
    """:func:`sweep_coverage`'s pieces: the active robot (its position in ``robots``) of each
    piece, its cell and share, the active robots, and each strip's box of cells
    ``(row0, col0, height, width)`` (``None`` when there are no pieces)."""
    prev_pose = np.asarray(prev_pose, dtype=float)
    pose = np.asarray(pose, dtype=float)
    robots = np.flatnonzero(np.asarray(active, dtype=bool))
    x0, y0 = float(origin[0]), float(origin[1])
    res = float(resolution)
    ny, nx = int(grid_shape[0]), int(grid_shape[1])
    empty = np.zeros(0, dtype=np.intp)
    none = (empty, empty, np.zeros(0), robots, None)
    if robots.size == 0:
        return none
    qx, qy = _quad_vertices(prev_pose, pose, robots, d)
    m = int(lines_per_cell)
    kr, line, x_cut, span, j_lo, j_hi = _scanlines(qx, qy, y0, res / m, ny * m)
    if kr.size == 0:
        return none
    # even-odd intervals: sorted crossings, paired (0, 1) and (2, 3)
    x_0, x_1, x_2, x_3 = _sort4(np.where(span, x_cut, np.inf))
    lo = np.concatenate((x_0, x_2))
    hi = np.concatenate((x_1, x_3))
    owner = np.concatenate((kr, kr))
    lines = np.concatenate((line, line))
    x_max = x0 + nx * res
    # (np.minimum/np.maximum: np.clip's Python wrapper costs more than the clipping)
    lo = np.minimum(np.maximum(lo, x0), x_max)
    hi = np.minimum(np.maximum(hi, x0), x_max)
    keep = np.concatenate((np.isfinite(x_1), np.isfinite(x_3))) & (hi > lo)
    lo, hi, owner, lines = lo[keep], hi[keep], owner[keep], lines[keep]
    if lo.size == 0:
        return none
    c_lo = np.minimum(np.floor((lo - x0) / res).astype(np.intp), nx - 1)
    c_hi = np.minimum(np.floor((hi - x0) / res).astype(np.intp), nx - 1)
    n_c = c_hi - c_lo + 1
    piece = np.repeat(np.arange(lo.size), n_c)
    col = np.arange(int(n_c.sum())) - np.repeat(np.cumsum(n_c) - n_c - c_lo, n_c)
    left = np.maximum(lo[piece], x0 + col * res)
    right = np.minimum(hi[piece], x0 + (col + 1) * res)
    share = np.maximum(right - left, 0.0) / (res * m)
    cell = (lines[piece] // m) * nx + col
    # each strip's box of cells (rows of its scanlines; columns of its vertices, one spare
    # column each side for the rounding of the crossings): every piece lies in its box
    r0 = j_lo // m
    height = np.maximum(j_hi // m - r0 + 1, 0)
    c0 = np.floor((qx.min(axis=1) - x0) / res).astype(np.intp) - 1
    c1 = np.floor((qx.max(axis=1) - x0) / res).astype(np.intp) + 1
    c0, c1 = np.minimum(np.maximum(c0, 0), nx - 1), np.minimum(np.maximum(c1, 0), nx - 1)
    width = c1 - c0 + 1
    return owner[piece], cell, share, robots, (r0, c0, height, width)
