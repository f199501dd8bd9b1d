"""The body of :meth:`SpillWorld.sweep <rps_pivot.model.world.SpillWorld.sweep>`, compiled.

:func:`_core` does what ``SpillWorld._sweep_numpy`` and ``raster.strip_pieces`` do, strip by
strip and scanline by scanline instead of over arrays: the quads' canonical edges (so that
consecutive strips still tile), their even-odd intervals on each scanline, the pieces they cut
from the cells, the (robot, cell) pairs with the strip's share of each, the capacity's
nearest-first rationing, the split of cells swept by several robots and the changes of the
counted spill. It is held to the numpy code at 1e-12 (``tests/test_accel.py``); sums are taken
in its own order. ``accel.kernel("sweep")`` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

_COMPILED = ("_grown", "_core")


def kernel_of(grown, core):
    """The ``SpillWorld.kernel`` that runs the compiled ``core``."""

    def kernel(world, prev_pose, pose, active, d, capacity):
        w, cap = world, -1.0 if capacity is None else float(capacity)
        a, b, on = np.ascontiguousarray(prev_pose), np.ascontiguousarray(pose), active.astype(bool)
        x0, y0, res, m = w.bounds[0], w.bounds[2], w.resolution, w.lines_per_cell
        rasters = w.initial_spill, w.swept, w.remaining, w.spill, w.in_packing
        return core(a, b, on, d, cap, x0, y0, res, m, *rasters, w.clean_below, w.cell_area)

    return kernel


def _core(prev_pose, pose, active, d, capacity, x0, y0, res, m, *rasters_and_cells):
    initial_2d, swept_2d, rem_2d, spill_2d, packing_2d, clean_below, cell_area = rasters_and_cells
    n = pose.shape[1]
    ny, nx = rem_2d.shape
    initial, swept = initial_2d.reshape(-1), swept_2d.reshape(-1)
    rem, spill, in_packing = rem_2d.reshape(-1), spill_2d.reshape(-1), packing_2d.reshape(-1)
    out = np.zeros(n)
    h, unit, x_max = res / m, res * m, x0 + nx * res
    qx, qy = np.empty(4), np.empty(4)
    y_lo, y_hi, x_lo, slope = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    cut = np.empty(4)
    los, his = np.empty(2 * m), np.empty(2 * m)
    col_a, col_b = np.empty(2 * m, dtype=np.int64), np.empty(2 * m, dtype=np.int64)
    rid = np.empty(0, dtype=np.int64)
    flat = np.empty(0, dtype=np.int64)
    frac = np.empty(0)
    n_pairs = 0
    for i in range(n):
        if not active[i]:
            continue
        # the quad A, B, B + d left(th_B), A + d left(th_A) and its edges, endpoints by (y, x)
        qx[0], qy[0], qx[1], qy[1] = prev_pose[0, i], prev_pose[1, i], pose[0, i], pose[1, i]
        qx[2], qy[2] = pose[0, i] - d * math.sin(pose[2, i]), pose[1, i] + d * math.cos(pose[2, i])
        qx[3] = prev_pose[0, i] - d * math.sin(prev_pose[2, i])
        qy[3] = prev_pose[1, i] + d * math.cos(prev_pose[2, i])
        for e in range(4):
            ax, ay, bx, by = qx[e], qy[e], qx[(e + 1) % 4], qy[(e + 1) % 4]
            if ay > by or (ay == by and ax > bx):
                ax, ay, bx, by = bx, by, ax, ay
            y_lo[e], y_hi[e], x_lo[e] = ay, by, ax
            slope[e] = (bx - ax) / (by - ay if by > ay else 1.0)
        j_lo = int(max(math.floor((qy.min() - y0) / h - 0.5), 0.0))
        j_hi = int(min(math.ceil((qy.max() - y0) / h - 0.5), ny * m - 1.0))
        if j_hi < j_lo:
            continue
        # the strip's box of cells (a spare column each side for the rounding of crossings)
        r0, height = j_lo // m, j_hi // m - j_lo // m + 1
        c0 = min(max(math.floor((qx.min() - x0) / res) - 1, 0), nx - 1)
        width = min(max(math.floor((qx.max() - x0) / res) + 1, 0), nx - 1) - c0 + 1
        share_of = np.zeros(height * width)
        hit = np.zeros(height * width, dtype=np.bool_)
        for r in range(r0, r0 + height):
            # the even-odd intervals (half open) of the row's scanlines
            n_cut = 0
            for j in range(max(j_lo, r * m), min(j_hi, r * m + m - 1) + 1):
                py = y0 + (j + 0.5) * h
                for e in range(4):
                    spans = y_lo[e] <= py and py < y_hi[e]
                    cut[e] = x_lo[e] + (py - y_lo[e]) * slope[e] if spans else np.inf
                c0_, c1_ = min(cut[0], cut[1]), max(cut[0], cut[1])  # a sorting network
                c2_, c3_ = min(cut[2], cut[3]), max(cut[2], cut[3])
                c0_, c2_ = min(c0_, c2_), max(c0_, c2_)
                c1_, c3_ = min(c1_, c3_), max(c1_, c3_)
                c1_, c2_ = min(c1_, c2_), max(c1_, c2_)
                for lo, hi in ((c0_, c1_), (c2_, c3_)):
                    lo, hi = min(max(lo, x0), x_max), min(max(hi, x0), x_max)
                    if math.isfinite(hi) and hi > lo:
                        los[n_cut], his[n_cut] = lo, hi
                        col_a[n_cut] = min(math.floor((lo - x0) / res), nx - 1)
                        col_b[n_cut] = min(math.floor((hi - x0) / res), nx - 1)
                        n_cut += 1
            if n_cut == 0:
                continue
            lo_col, hi_col = col_a[:n_cut].min(), col_b[:n_cut].max()
            if lo_col < c0 or hi_col >= c0 + width:
                raise RuntimeError("sweep kernel: a strip reaches beyond its box of cells")
            for col in range(lo_col, hi_col + 1):
                left, right = x0 + col * res, x0 + (col + 1) * res
                share, touched = 0.0, False
                for u in range(n_cut):
                    if col_a[u] <= col and col <= col_b[u]:
                        share += max(min(his[u], right) - max(los[u], left), 0.0) / unit
                        touched = True
                cell = r * nx + col
                if touched and initial[cell]:
                    swept[cell] += share
                if touched and rem[cell] > 0.0:
                    at = (r - r0) * width + col - c0
                    share_of[at] += share
                    hit[at] = True
        grow = n_pairs + int(hit.sum())
        if grow > rid.shape[0]:
            rid, flat, frac = _grown(rid, grow), _grown(flat, grow), _grown(frac, grow)
        for at in range(height * width):
            if hit[at]:
                rid[n_pairs] = i
                flat[n_pairs] = (r0 + at // width) * nx + c0 + at % width
                frac[n_pairs] = min(share_of[at], 1.0)
                n_pairs += 1
    if n_pairs == 0:
        return out, 0.0, 0.0
    rid, flat, frac = rid[:n_pairs], flat[:n_pairs], frac[:n_pairs]
    demand = np.minimum(rem[flat], frac)
    if capacity >= 0.0:
        want = np.zeros(n)
        for q in range(n_pairs):
            want[rid[q]] += demand[q]
        if (want * cell_area > capacity).any():
            # each robot (its pairs are together) takes its cells nearest first
            near = np.empty(n_pairs)
            for q in range(n_pairs):
                cx = x0 + (flat[q] % nx + 0.5) * res
                cy = y0 + (flat[q] // nx + 0.5) * res
                near[q] = math.hypot(cx - pose[0, rid[q]], cy - pose[1, rid[q]])
            start = 0
            for q in range(1, n_pairs + 1):
                if q < n_pairs and rid[q] == rid[start]:
                    continue
                left = capacity / cell_area
                for t in start + np.argsort(near[start:q], kind="mergesort"):
                    left, demand[t] = left - demand[t], min(max(left, 0.0), demand[t])
                start = q
    # the cells (unique), what each is asked for and can give
    order = np.argsort(flat, kind="mergesort")
    inv, cells, n_cells = np.empty(n_pairs, np.int64), np.empty(n_pairs, np.int64), 0
    for q in order:
        if n_cells == 0 or flat[q] != cells[n_cells - 1]:
            cells[n_cells] = flat[q]
            n_cells += 1
        inv[q] = n_cells - 1
    asked, most = np.zeros(n_cells), np.zeros(n_cells)
    for q in range(n_pairs):
        asked[inv[q]] += demand[q]
        most[inv[q]] = max(most[inv[q]], frac[q])
    total, inside = 0.0, 0.0
    for c in range(n_cells):
        before = rem[cells[c]]
        avail = min(before, most[c]) if n_cells < n_pairs else before
        most[c] = avail / max(asked[c], 1e-300) if asked[c] > avail else 1.0  # the ratio
        after = max(before - min(asked[c], avail), 0.0)
        rem[cells[c]] = after
        spill[cells[c]] = after > clean_below
        delta = (after if after > clean_below else 0.0) - (before if before > clean_below else 0.0)
        total, inside = total + delta, inside + (delta if in_packing[cells[c]] else 0.0)
    for q in range(n_pairs):
        out[rid[q]] += demand[q] * most[inv[q]] * cell_area
    return out, total, inside


def _grown(a, size):
    """``a`` in a new array of at least ``size`` (doubling)."""
    b = np.empty(max(size, 2 * a.shape[0]), dtype=a.dtype)
    b[: a.shape[0]] = a
    return b
