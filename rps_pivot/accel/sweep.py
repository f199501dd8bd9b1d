"""The body of :meth:`SpillWorld.sweep <rps_pivot.model.world.SpillWorld.sweep>`, compiled.

:func:`_core` does what ``SpillWorld._sweep_numpy`` and ``raster._strip_pieces`` do, operation
for operation and in the same order (the pieces of every strip's first even-odd interval on
each scanline, then of its second; sums accumulated in the order numpy's ``bincount`` and
``add.at`` take them; ``lexsort`` and ``unique`` as stable sorts), so it gives the same floats,
bit for bit; ``tests/test_accel.py`` compares the two on random steps and on whole runs. The
quads' vertices (the only transcendental functions) come from numpy
(``raster._quad_vertices``), and numpy sums the mass deltas it returns. Written in the subset of
Python that numba compiles; :func:`rps_pivot.accel.sweep_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

from rps_pivot.model.raster import _quad_vertices


def kernel_of(core):
    """The ``SpillWorld.kernel`` that runs the compiled ``core``."""

    def kernel(world, prev_pose, pose, active, d, capacity):
        robots = np.flatnonzero(np.asarray(active, dtype=bool))
        n = pose.shape[1]
        if robots.size == 0:
            return np.zeros(n), np.zeros(0, dtype=np.intp), np.zeros(0)
        qx, qy = _quad_vertices(prev_pose, pose, robots, d)
        return core(
            qx,
            qy,
            robots,
            np.ascontiguousarray(pose[0]),
            np.ascontiguousarray(pose[1]),
            world.bounds[0],
            world.bounds[2],
            world.resolution,
            world.nx,
            world.ny,
            world.lines_per_cell,
            world.initial_spill.reshape(-1),
            world.swept.reshape(-1),
            world.remaining.reshape(-1),
            world.spill.reshape(-1),
            world.clean_below,
            -1.0 if capacity is None else float(capacity),
            world.cell_area,
            n,
        )

    return kernel


def _core(
    qx,
    qy,
    robots,
    pose_x,
    pose_y,
    x0,
    y0,
    res,
    nx,
    ny,
    m,
    initial,
    swept,
    rem,
    spill,
    clean_below,
    capacity,
    cell_area,
    n,
):
    # one pass, kept whole so the order of the arithmetic is plain
    out = np.zeros(n)
    no_cells = np.zeros(0, dtype=np.int64)
    no_delta = np.zeros(0)
    k_count = qx.shape[0]
    h = res / m
    n_lines = ny * m
    # the quads' edges, endpoints ordered by (y, x) (raster._canonical_edges)
    y_lo = np.empty((k_count, 4))
    y_hi = np.empty((k_count, 4))
    x_lo = np.empty((k_count, 4))
    slope = np.empty((k_count, 4))
    j_lo = np.empty(k_count, dtype=np.int64)
    j_hi = np.empty(k_count, dtype=np.int64)
    total_rows = 0
    for k in range(k_count):
        q_min, q_max = qy[k, 0], qy[k, 0]
        for e in range(4):
            f = (e + 1) % 4
            ax, ay, bx, by = qx[k, e], qy[k, e], qx[k, f], qy[k, f]
            if ay > by or (ay == by and ax > bx):
                ax, ay, bx, by = bx, by, ax, ay
            y_lo[k, e], y_hi[k, e], x_lo[k, e] = ay, by, ax
            dy = by - ay
            slope[k, e] = (bx - ax) / (dy if dy > 0.0 else 1.0)
            q_min = min(q_min, qy[k, e])
            q_max = max(q_max, qy[k, e])
        j_lo[k] = int(max(np.floor((q_min - y0) / h - 0.5), 0.0))
        j_hi[k] = int(min(np.ceil((q_max - y0) / h - 0.5), float(n_lines - 1)))
        total_rows += max(j_hi[k] - j_lo[k] + 1, 0)
    if total_rows == 0:
        return out, no_cells, no_delta
    # each strip's box of cells
    r0 = np.empty(k_count, dtype=np.int64)
    c0b = np.empty(k_count, dtype=np.int64)
    height = np.empty(k_count, dtype=np.int64)
    width = np.empty(k_count, dtype=np.int64)
    for k in range(k_count):
        r0[k] = j_lo[k] // m
        height[k] = max(j_hi[k] // m - r0[k] + 1, 0)
        x_min_k, x_max_k = qx[k, 0], qx[k, 0]
        for e in range(4):
            x_min_k = min(x_min_k, qx[k, e])
            x_max_k = max(x_max_k, qx[k, e])
        a = int(np.floor((x_min_k - x0) / res)) - 1
        b = int(np.floor((x_max_k - x0) / res)) + 1
        a, b = min(max(a, 0), nx - 1), min(max(b, 0), nx - 1)
        c0b[k], width[k] = a, b - a + 1
    start = np.empty(k_count, dtype=np.int64)
    acc = 0
    for k in range(k_count):
        start[k] = acc
        acc += height[k] * width[k]
    size = acc
    count = np.zeros(size, dtype=np.int64)
    weight = np.zeros(size)
    # The even-odd intervals of every scanline row, first intervals, then second ones; each
    # kept interval split into pieces over the cells it spans, and each piece booked as the
    # world's bookkeeping does (SpillWorld._sweep_numpy) in that order: swept area of the
    # initial spill, then the count and share of wet cells in the strip's box.
    second_lo = np.empty(total_rows)
    second_hi = np.empty(total_rows)
    second_keep = np.empty(total_rows, dtype=np.bool_)
    x_max = x0 + nx * res
    v = np.empty(4)
    any_wet = False
    for half in range(2):
        row = 0
        for k in range(k_count):
            for line in range(j_lo[k], j_hi[k] + 1):
                if half == 0:
                    py = y0 + (line + 0.5) * h
                    for e in range(4):
                        if y_lo[k, e] <= py and py < y_hi[k, e]:
                            v[e] = x_lo[k, e] + (py - y_lo[k, e]) * slope[k, e]
                        else:
                            v[e] = np.inf
                    c0, c1 = min(v[0], v[1]), max(v[0], v[1])
                    c2, c3 = min(v[2], v[3]), max(v[2], v[3])
                    c0, c2 = min(c0, c2), max(c0, c2)
                    c1, c3 = min(c1, c3), max(c1, c3)
                    c1, c2 = min(c1, c2), max(c1, c2)
                    second_lo[row] = min(max(c2, x0), x_max)
                    second_hi[row] = min(max(c3, x0), x_max)
                    second_keep[row] = np.isfinite(c3) and second_hi[row] > second_lo[row]
                    lo = min(max(c0, x0), x_max)
                    hi = min(max(c1, x0), x_max)
                    keep = np.isfinite(c1) and hi > lo
                else:
                    lo, hi, keep = second_lo[row], second_hi[row], second_keep[row]
                row += 1
                if not keep:
                    continue
                c_lo = min(int(np.floor((lo - x0) / res)), nx - 1)
                c_hi = min(int(np.floor((hi - x0) / res)), nx - 1)
                r = line // m
                for col in range(c_lo, c_hi + 1):
                    left = max(lo, x0 + col * res)
                    right = min(hi, x0 + (col + 1) * res)
                    share = max(right - left, 0.0) / (res * m)
                    cell = r * nx + col
                    if initial[cell]:
                        swept[cell] += share
                    if rem[cell] > 0.0:
                        any_wet = True
                        local = start[k] + (r - r0[k]) * width[k] + (col - c0b[k])
                        count[local] += 1
                        weight[local] += share
    if not any_wet:
        return out, no_cells, no_delta
    n_pairs = 0
    for j in range(size):
        if count[j] > 0:
            n_pairs += 1
    rid = np.empty(n_pairs, dtype=np.int64)
    flat = np.empty(n_pairs, dtype=np.int64)
    frac = np.empty(n_pairs)
    demand = np.empty(n_pairs)
    q = 0
    for j in range(size):
        if count[j] > 0:
            k = np.searchsorted(start, j, side="right") - 1
            dr, dc = (j - start[k]) // width[k], (j - start[k]) % width[k]
            rid[q] = robots[k]
            flat[q] = (r0[k] + dr) * nx + c0b[k] + dc
            frac[q] = min(weight[j], 1.0)
            demand[q] = min(rem[flat[q]], frac[q])
            q += 1
    if capacity >= 0.0:
        want = np.zeros(n)
        for q in range(n_pairs):
            want[rid[q]] += demand[q]
        over = False
        for i in range(n):
            if want[i] * cell_area > capacity:
                over = True
        if over:
            near = np.empty(n_pairs)
            for q in range(n_pairs):
                cx = x0 + (flat[q] % nx + 0.5) * res
                cy = y0 + (flat[q] // nx + 0.5) * res
                near[q] = math.hypot(cx - pose_x[rid[q]], cy - pose_y[rid[q]])
            # lexsort((near, rid)): stable by near, then stable by robot. The pairs come robot
            # by robot (rid never decreases), so that is a stable sort by near within each
            # robot's run of pairs.
            order = np.empty(n_pairs, dtype=np.int64)
            first = 0
            for last in range(1, n_pairs + 1):
                if last == n_pairs or rid[last] != rid[first]:
                    order[first:last] = first + np.argsort(near[first:last], kind="mergesort")
                    first = last
            cap = capacity / cell_area
            cum = 0.0
            group_rid, group_base = -1, 0.0
            for t in range(n_pairs):
                q = order[t]
                dem = demand[q]
                cum += dem
                if rid[q] != group_rid:  # the first of its robot: cum[start] - dem[start]
                    group_rid, group_base = rid[q], cum - dem
                before_me = cum - dem - group_base
                demand[q] = min(max(cap - before_me, 0.0), dem)
    if rid[0] == rid[n_pairs - 1]:
        cells = flat.copy()
        inv = np.arange(n_pairs)
    else:
        cells = np.unique(flat)
        inv = np.searchsorted(cells, flat)
    n_cells = cells.size
    asked = np.zeros(n_cells)
    for q in range(n_pairs):
        asked[inv[q]] += demand[q]
    before = np.empty(n_cells)
    avail = np.empty(n_cells)
    for c in range(n_cells):
        before[c] = rem[cells[c]]
        avail[c] = before[c]
    if n_cells < n_pairs:
        most = np.zeros(n_cells)
        for q in range(n_pairs):
            most[inv[q]] = max(most[inv[q]], frac[q])
        for c in range(n_cells):
            avail[c] = min(before[c], most[c])
    taken = np.zeros(n)
    for q in range(n_pairs):
        c = inv[q]
        ratio = avail[c] / max(asked[c], 1e-300) if asked[c] > avail[c] else 1.0
        taken[rid[q]] += demand[q] * ratio
    for i in range(n):
        out[i] += taken[i] * cell_area
    delta = np.empty(n_cells)
    for c in range(n_cells):
        after = max(before[c] - min(asked[c], avail[c]), 0.0)
        rem[cells[c]] = after
        now = after > clean_below
        spill[cells[c]] = now
        delta[c] = (after if now else 0.0) - (before[c] if before[c] > clean_below else 0.0)
    return out, cells, delta
