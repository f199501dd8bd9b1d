"""The body of :meth:`SpillWorld.sweep <rps_pivot.model.world.SpillWorld.sweep>`, compiled.

:func:`_core` gives what ``SpillWorld._sweep_numpy`` and ``raster._strip_pieces`` give, the same
floats bit for bit (``tests/test_accel.py`` compares the two on random steps and on whole runs):
every value is computed by the same operations on the same operands, and every sum takes its
terms in the order numpy takes them. Only the order in which independent values are computed
differs:

* The strips are cut one by one, raster row by raster row. On each row the even-odd intervals
  of its scanlines are found as ``_strip_pieces`` finds them; then, cell by cell, the pieces
  the intervals cut from it (first intervals, scanline by scanline, then second intervals) add
  to the strip's share of the cell (``bincount``) and to the cell's swept area; the second
  intervals' swept area is booked in a second pass after all strips' first intervals
  (``add.at`` takes them in that order).
* The (robot, cell) pairs come out in (robot, row, column) order, as numpy's dense count over
  the strips' boxes gives them, without the boxes.
* The stable sorts give numpy's permutations by other means: ``lexsort((near, rid))`` of the
  nearest-first rationing is a counting sort by robot and bin of distance, then an insertion
  sort within each bin; ``unique``'s sort of the cells is a counting sort by column, then one
  by row.

The transcendental functions (the sines and cosines of the headings, for the whole team: numpy
computes them element by element) come from numpy. The changes of the counted spill are summed
in numpy's pairwise order (``sum`` of a contiguous float64 array). Written in the subset of
Python that numba compiles; :func:`rps_pivot.accel.sweep_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np


def kernel_of(core):
    """The ``SpillWorld.kernel`` that runs the compiled ``core``."""

    def kernel(world, prev_pose, pose, active, d, capacity):
        # the headings before and after, contiguous as raster._quad_vertices has them
        headings = np.concatenate((prev_pose[2], pose[2]))
        return core(
            prev_pose,
            pose,
            np.asarray(active, dtype=bool),
            np.sin(headings),
            np.cos(headings),
            d,
            -1.0 if capacity is None else float(capacity),
            world.bounds[0],
            world.bounds[2],
            world.resolution,
            world.lines_per_cell,
            world.initial_spill,
            world.swept,
            world.remaining,
            world.spill,
            world.in_packing,
            world.clean_below,
            world.cell_area,
        )

    return kernel


def _core(
    prev_pose,
    pose,
    active,
    sines,
    cosines,
    d,
    capacity,
    x0,
    y0,
    res,
    m,
    initial_2d,
    swept_2d,
    rem_2d,
    spill_2d,
    packing_2d,
    clean_below,
    cell_area,
):
    n = pose.shape[1]
    ny, nx = rem_2d.shape
    initial = initial_2d.reshape(-1)
    swept = swept_2d.reshape(-1)
    rem = rem_2d.reshape(-1)
    spill = spill_2d.reshape(-1)
    in_packing = packing_2d.reshape(-1)
    out = np.zeros(n)
    h = res / m
    n_lines = ny * m
    unit = res * m
    x_max = x0 + nx * res
    k_count = 0
    for i in range(n):
        if active[i]:
            k_count += 1
    if k_count == 0:
        return out, 0.0, 0.0
    # the quads A, B, B + d left(th_B), A + d left(th_A) (raster._quad_vertices), their scanline
    # range, and a bound on their pairs: their box of cells (raster._strip_pieces)
    # (the arrays of one size share one allocation: numba's allocations cost)
    per_strip = np.empty((3, k_count), dtype=np.int64)
    robots, j_lo, j_hi = per_strip[0], per_strip[1], per_strip[2]
    quads = np.empty((2, k_count, 4))
    qx, qy = quads[0], quads[1]
    size = 0
    k = 0
    for i in range(n):
        if not active[i]:
            continue
        robots[k] = i
        qx[k, 0], qx[k, 1] = prev_pose[0, i], pose[0, i]
        qy[k, 0], qy[k, 1] = prev_pose[1, i], pose[1, i]
        qx[k, 2] = pose[0, i] - d * sines[n + i]
        qx[k, 3] = prev_pose[0, i] - d * sines[i]
        qy[k, 2] = pose[1, i] + d * cosines[n + i]
        qy[k, 3] = prev_pose[1, i] + d * cosines[i]
        q_min, q_max = qy[k, 0], qy[k, 0]
        x_lo_k, x_hi_k = qx[k, 0], qx[k, 0]
        for e in range(4):
            q_min = min(q_min, qy[k, e])
            q_max = max(q_max, qy[k, e])
            x_lo_k = min(x_lo_k, qx[k, e])
            x_hi_k = max(x_hi_k, qx[k, e])
        j_lo[k] = int(max(np.floor((q_min - y0) / h - 0.5), 0.0))
        j_hi[k] = int(min(np.ceil((q_max - y0) / h - 0.5), float(n_lines - 1)))
        a = min(max(int(np.floor((x_lo_k - x0) / res)) - 1, 0), nx - 1)
        b = min(max(int(np.floor((x_hi_k - x0) / res)) + 1, 0), nx - 1)
        size += max(j_hi[k] // m - j_lo[k] // m + 1, 0) * (b - a + 1)
        k += 1
    # the (robot, cell) pairs, strip by strip in (row, column) order
    per_pair = np.empty((4, size), dtype=np.int64)
    rid, flat, row_of, col_of = per_pair[0], per_pair[1], per_pair[2], per_pair[3]
    frac = np.empty(size)
    # one raster row: its scanlines' second even-odd intervals, then all of them (first ones,
    # then second ones) with their first and last column
    # (and the quad's edges)
    scratch = np.empty((8, max(2 * m, 4)))
    lo, hi, cut_lo, cut_hi = scratch[0], scratch[1], scratch[2], scratch[3]
    y_lo, y_hi, x_lo, slope = scratch[4], scratch[5], scratch[6], scratch[7]
    cut_ab = np.empty((2, 2 * m), dtype=np.int64)
    cut_a, cut_b = cut_ab[0], cut_ab[1]
    first_at = np.empty(8, dtype=np.int64)
    second = np.zeros(k_count, dtype=np.bool_)
    n_pairs = 0
    # Pass 0 cuts every strip: the pairs, and the swept area of the first intervals' pieces;
    # pass 1 cuts again the strips with second intervals and books their pieces' swept area
    # (numpy's add.at takes all first intervals' pieces before the second ones').
    for cut in range(2):
        for k in range(k_count):
            if cut == 1 and not second[k]:
                continue
            # the quad's edges, endpoints ordered by (y, x) (raster._canonical_edges)
            for e in range(4):
                f = (e + 1) % 4
                ax, ay, bx, by = qx[k, e], qy[k, e], qx[k, f], qy[k, f]
                if ay > by or (ay == by and ax > bx):
                    ax, ay, bx, by = bx, by, ax, ay
                y_lo[e], y_hi[e], x_lo[e] = ay, by, ax
                dy = by - ay
                slope[e] = (bx - ax) / (dy if dy > 0.0 else 1.0)
            ya0, ya1, ya2, ya3 = y_lo[0], y_lo[1], y_lo[2], y_lo[3]
            xa0, xa1, xa2, xa3 = x_lo[0], x_lo[1], x_lo[2], x_lo[3]
            sl0, sl1, sl2, sl3 = slope[0], slope[1], slope[2], slope[3]
            # which edges span a scanline (y_lo <= py < y_hi) changes only at the first line at
            # or above an edge's end (py rises with the line): edge e spans the lines
            # [first_at[e], first_at[4 + e])
            for i in range(8):
                bound = y_lo[i] if i < 4 else y_hi[i - 4]
                j = np.ceil((bound - y0) / h - 0.5)
                j = int(min(max(j, float(j_lo[k])), float(j_hi[k] + 1)))
                while j > j_lo[k] and y0 + (j - 1 + 0.5) * h >= bound:
                    j -= 1
                while j <= j_hi[k] and y0 + (j + 0.5) * h < bound:
                    j += 1
                first_at[i] = j
            s0 = s1 = s2 = s3 = between_long_sides = False
            change = j_lo[k]
            for r in range(j_lo[k] // m, j_hi[k] // m + 1):
                n_first, n_second = 0, 0
                for line in range(max(j_lo[k], r * m), min(j_hi[k], r * m + m - 1) + 1):
                    py = y0 + (line + 0.5) * h
                    if line >= change:
                        s0 = first_at[0] <= line and line < first_at[4]
                        s1 = first_at[1] <= line and line < first_at[5]
                        s2 = first_at[2] <= line and line < first_at[6]
                        s3 = first_at[3] <= line and line < first_at[7]
                        # between the long sides B, B + d left(th_B) and A + d left(th_A), A
                        between_long_sides = s1 and s3 and not (s0 or s2)
                        change = j_hi[k] + 1
                        for i in range(8):
                            if first_at[i] > line:
                                change = min(change, first_at[i])
                    if between_long_sides:  # what the sorting network gives for two crossings
                        v1 = xa1 + (py - ya1) * sl1
                        v3 = xa3 + (py - ya3) * sl3
                        c0, c1, c2, c3 = min(v1, v3), max(v1, v3), np.inf, np.inf
                    else:
                        v0 = xa0 + (py - ya0) * sl0 if s0 else np.inf
                        v1 = xa1 + (py - ya1) * sl1 if s1 else np.inf
                        v2 = xa2 + (py - ya2) * sl2 if s2 else np.inf
                        v3 = xa3 + (py - ya3) * sl3 if s3 else np.inf
                        c0, c1 = min(v0, v1), max(v0, v1)
                        c2, c3 = min(v2, v3), max(v2, v3)
                        c0, c2 = min(c0, c2), max(c0, c2)
                        c1, c3 = min(c1, c3), max(c1, c3)
                        c1, c2 = min(c1, c2), max(c1, c2)
                    if np.isfinite(c1):
                        lo_x, hi_x = min(max(c0, x0), x_max), min(max(c1, x0), x_max)
                        if hi_x > lo_x:
                            cut_lo[n_first], cut_hi[n_first] = lo_x, hi_x
                            n_first += 1
                    if np.isfinite(c3):
                        lo_x, hi_x = min(max(c2, x0), x_max), min(max(c3, x0), x_max)
                        if hi_x > lo_x:
                            lo[n_second], hi[n_second] = lo_x, hi_x
                            n_second += 1
                if n_second > 0:
                    second[k] = True
                # the intervals, first ones then second ones, and their columns
                n_cut, col_min, col_max = n_first + n_second, nx, -1
                for u in range(n_cut):
                    if u >= n_first:
                        cut_lo[u], cut_hi[u] = lo[u - n_first], hi[u - n_first]
                    cut_a[u] = min(int(np.floor((cut_lo[u] - x0) / res)), nx - 1)
                    cut_b[u] = min(int(np.floor((cut_hi[u] - x0) / res)), nx - 1)
                    col_min, col_max = min(col_min, cut_a[u]), max(col_max, cut_b[u])
                if col_max < col_min:
                    continue
                if cut == 0 and n_pairs + col_max - col_min + 1 > size:
                    raise RuntimeError("sweep kernel: a strip reaches beyond its box of cells")
                # each cell's pieces in that order: the strip's share of the cell, and its swept
                # area (in pass 0 the first intervals', in pass 1 the second ones')
                for col in range(col_min, col_max + 1):
                    left_edge, right_edge = x0 + col * res, x0 + (col + 1) * res
                    cell = r * nx + col
                    area, weight, hit = swept[cell], 0.0, False
                    for u in range(n_cut):
                        if cut_a[u] <= col and col <= cut_b[u]:
                            left = max(cut_lo[u], left_edge)
                            right = min(cut_hi[u], right_edge)
                            share = max(right - left, 0.0) / unit
                            hit = True
                            weight += share
                            if (u < n_first) == (cut == 0):
                                area += share
                    if initial[cell]:
                        swept[cell] = area
                    if cut == 0 and hit and rem[cell] > 0.0:
                        rid[n_pairs] = robots[k]
                        flat[n_pairs] = cell
                        row_of[n_pairs], col_of[n_pairs] = r, col
                        frac[n_pairs] = min(weight, 1.0)
                        n_pairs += 1
    if n_pairs == 0:
        return out, 0.0, 0.0
    team = np.zeros((2, n))
    want, taken = team[0], team[1]
    by_pair = np.zeros((2, n_pairs))
    demand, near = by_pair[0], by_pair[1]
    for q in range(n_pairs):
        demand[q] = min(rem[flat[q]], frac[q])
    over = False
    if capacity >= 0.0:
        for q in range(n_pairs):
            want[rid[q]] += demand[q]
        for i in range(n):
            if want[i] * cell_area > capacity:
                over = True
    near_max = 0.0
    if over:
        for q in range(n_pairs):
            cx = x0 + (col_of[q] + 0.5) * res  # index_to_world(flat // nx, flat % nx)
            cy = y0 + (row_of[q] + 0.5) * res
            near[q] = math.hypot(cx - pose[0, rid[q]], cy - pose[1, rid[q]])
            near_max = max(near_max, near[q])
    # Two stable sorts. The rationing's lexsort((near, rid)): a counting sort by robot and bin
    # of near (the bins rise with near), then an insertion sort by near within each bin.
    # unique(flat, return_inverse=True)'s sort of the cells: counting sorts by column, then by
    # row (one robot's cells are distinct and ascending already).
    sorting = np.empty((5, n_pairs), dtype=np.int64)
    group, order, sorted_, cells, inv = sorting[0], sorting[1], sorting[2], sorting[3], sorting[4]
    for q in range(n_pairs):
        cells[q], inv[q] = flat[q], q
    n_cells = n_pairs
    bins = 64
    start = np.empty(max(n * bins, nx, ny) + 1, dtype=np.int64)
    scale = (bins - 1) / near_max if near_max > 0.0 else 0.0
    for task in range(2):
        if (task == 0 and not over) or (task == 1 and rid[0] == rid[n_pairs - 1]):
            continue
        for q in range(n_pairs):
            order[q] = q
        for by in range(1 if task == 0 else 2):
            for q in range(n_pairs):
                if task == 0:
                    group[q] = rid[q] * bins + min(int(near[q] * scale), bins - 1)
                else:
                    group[q] = col_of[q] if by == 0 else row_of[q]
            n_groups = n * bins if task == 0 else (nx if by == 0 else ny)
            start[: n_groups + 1] = 0
            for q in range(n_pairs):
                start[group[q] + 1] += 1
            for g in range(n_groups):
                start[g + 1] += start[g]
            for t in range(n_pairs):
                q = order[t]
                sorted_[start[group[q]]] = q
                start[group[q]] += 1
            order[:] = sorted_
        if task == 0:
            for t in range(1, n_pairs):
                q = order[t]
                u = t
                while u > 0 and group[order[u - 1]] == group[q] and near[order[u - 1]] > near[q]:
                    order[u] = order[u - 1]
                    u -= 1
                order[u] = q
        if task == 0:
            # each robot takes its demands nearest first, up to its capacity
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
        else:
            n_cells = 0
            for t in range(n_pairs):
                q = order[t]
                if n_cells == 0 or flat[q] != cells[n_cells - 1]:
                    cells[n_cells] = flat[q]
                    n_cells += 1
                inv[q] = n_cells - 1
    by_cell = np.zeros((6, n_cells))
    asked, before, avail, most = by_cell[0], by_cell[1], by_cell[2], by_cell[3]
    for q in range(n_pairs):
        asked[inv[q]] += demand[q]
    for c in range(n_cells):
        before[c] = rem[cells[c]]
        avail[c] = before[c]
    if n_cells < n_pairs:
        for q in range(n_pairs):
            most[inv[q]] = max(most[inv[q]], frac[q])
        for c in range(n_cells):
            avail[c] = min(before[c], most[c])
    for q in range(n_pairs):
        c = inv[q]
        ratio = avail[c] / max(asked[c], 1e-300) if asked[c] > avail[c] else 1.0
        taken[rid[q]] += demand[q] * ratio
    for i in range(n):
        out[i] += taken[i] * cell_area
    delta, inside = by_cell[4], by_cell[5]
    n_inside = 0
    for c in range(n_cells):
        after = max(before[c] - min(asked[c], avail[c]), 0.0)
        rem[cells[c]] = after
        now = after > clean_below
        spill[cells[c]] = now
        delta[c] = (after if now else 0.0) - (before[c] if before[c] > clean_below else 0.0)
        if in_packing[cells[c]]:
            inside[n_inside] = delta[c]
            n_inside += 1
    # float(delta.sum()), float(delta[in_packing[cells]].sum()): numpy's pairwise sums (blocks
    # of at most 128 summed in 8 lanes, longer runs halved at a multiple of 8, the halves
    # added), the recursion unrolled on a stack of (start, length, halves done)
    sums = np.zeros(2 + 64 + 8)
    partial, lane = sums[2:66], sums[66:]
    frame = np.zeros((64, 3), dtype=np.int64)
    for which in range(2):
        values = by_cell[4 + which]
        count = n_cells if which == 0 else n_inside
        depth, n_partial = 1, 0
        frame[0, 0], frame[0, 1], frame[0, 2] = 0, count, 0
        while depth > 0:
            first, length, done = frame[depth - 1, 0], frame[depth - 1, 1], frame[depth - 1, 2]
            if length <= 128:
                depth -= 1
                if length < 8:
                    total = 0.0
                    for i in range(first, first + length):
                        total += values[i]
                else:
                    lane[:] = values[first : first + 8]
                    i = first + 8
                    while i < first + length - length % 8:
                        for j in range(8):
                            lane[j] += values[i + j]
                        i += 8
                    total = ((lane[0] + lane[1]) + (lane[2] + lane[3])) + (
                        (lane[4] + lane[5]) + (lane[6] + lane[7])
                    )
                    for rest in range(i, first + length):
                        total += values[rest]
                partial[n_partial] = total
                n_partial += 1
                continue
            half = length // 2 - (length // 2) % 8
            if done == 2:
                depth -= 1
                n_partial -= 1
                partial[n_partial - 1] = partial[n_partial - 1] + partial[n_partial]
                continue
            frame[depth - 1, 2] = done + 1
            frame[depth, 0] = first if done == 0 else first + half
            frame[depth, 1] = half if done == 0 else length - half
            frame[depth, 2] = 0
            depth += 1
        sums[which] = 0.0 + partial[0]
    return out, sums[0], sums[1]
