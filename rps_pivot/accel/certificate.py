"""The certificate's QP (:func:`rps_pivot.model.safety.qp_rows` solved by the shim's exact
``solve_qp``), compiled: one exact least-distance solve per group of robots linked by rows.

A row holds one robot (static points, walls, the octagon) or two (a pair), so the projection
splits over the groups of robots that pair rows link. Rows that cannot bind are left out
(speeds are at most the octagon's L: pair rows bounded by ``4 ||e|| L`` or more, static ones
by ``2 ||e|| L``, walls by L), and, when stopping is feasible, rows with more slack than
``||vhat||``. Each group is Lawson and Hanson's least-distance problem, solved by their NNLS
(as ``solve_qp_exact`` solves the whole QP), warm-started from the last answer's active rows.
An answer that misses a row by more than :data:`ROW_TOLERANCE` is not settled (the numpy path
then answers). ``tests/test_accel.py``: 1e-9 m/s to numpy's on random crowds.
"""

from __future__ import annotations

import math

import numpy as np

_COMPILED = ("_least_squares", "_lhs", "_nnls", "_rows", "_project")
#: largest miss of a row (unit rows, m/s) of a settled answer: the shim's EXACT_TOLERANCE
ROW_TOLERANCE = 1e-9
_NO_POINTS = np.zeros((2, 0))
# statuses of _project
_FEASIBLE, _INFEASIBLE, _UNSURE = 0, 1, 2


def kernel_of(least_squares, lhs, nnls, rows, project):
    """The :data:`~rps_pivot.model.safety.CertificateKernel` that runs the compiled functions."""
    from rps_pivot.model.safety import BOUNDARY, OCTAGON, KernelAnswer

    normals = np.ascontiguousarray(np.vstack([BOUNDARY, OCTAGON]))

    def kernel(points, vhat, static, walls, bounds, params, floor, warm):
        (x_min, x_max, y_min, y_max), r, gamma = bounds, params.radius, params.barrier_gain
        walls = _NO_POINTS if walls is None else np.ascontiguousarray(walls)
        # the walls' lines (+y, -y, +x, -x), r^2, r_w^2, the gains, L, the octagon's bound
        c = [y_max - r / 2, y_min + r / 2, x_max - r / 2, x_min + r / 2, r * r]
        c += [params.wall_radius**2, gamma, params.boundary_gain * gamma]
        c += [params.magnitude_limit, params.magnitude_limit * math.cos(math.pi / 8)]
        static = np.ascontiguousarray(static)
        ri, rj, g, b, keys, relaxes = rows(points, static, walls, normals, np.array(c), floor)
        v, status, active = project(vhat, ri, rj, g, b, keys, np.sort(warm), ROW_TOLERANCE)
        if status == _INFEASIBLE:
            return KernelAnswer(None, relaxes, True, keys[:0])
        return KernelAnswer(v, relaxes, status == _FEASIBLE, keys[active])

    return kernel


def _rows(points, static, walls, normals, c, floor):
    """The rows ``g . (v_i - v_j) <= b`` (j = -1: ``g . v_i <= b``) that can bind, their keys,
    and whether a barrier bound is below 0 (floored at 0 with ``floor``)."""
    edges, rr, rw2, gamma, kb, limit, octagon = c[:4], c[4], c[5], c[6], c[7], c[8], c[9]
    n, ms, mw = points.shape[1], static.shape[1], walls.shape[1]
    size = n * (n - 1) // 2 + n * (ms + mw) + 12 * n
    ri = np.empty(size, dtype=np.int64)
    rj = np.full(size, -1, dtype=np.int64)
    key = np.empty(size, dtype=np.int64)  # i, then what the row holds i to (for warm starts)
    codes = n + ms + mw + 12
    g = np.empty((size, 2))
    b = np.empty(size)
    others = np.empty((2, n + ms + mw))  # the robots, static robots, wall points
    others[:, :n], others[:, n : n + ms], others[:, n + ms :] = points, static, walls
    m = 0
    relaxes = False
    for i in range(n):
        px, py = points[0, i], points[1, i]
        for o in range(i + 1, n + ms + mw):
            ex, ey = px - others[0, o], py - others[1, o]
            d2 = ex * ex + ey * ey
            h = d2 - (rw2 if o >= n + ms else rr)
            bound = gamma * h * h * h
            if bound >= (4.0 if o < n else 2.0) * math.sqrt(d2) * limit:
                continue  # cannot bind
            if not bound >= 0.0:
                relaxes = True
                bound = 0.0 if floor else bound
            ri[m], rj[m], g[m, 0], g[m, 1], b[m] = i, o if o < n else -1, -2 * ex, -2 * ey, bound
            key[m] = i * codes + o
            m += 1
        for k in range(12):  # +y, -y, +x, -x walls, then the octagon
            bound = octagon
            if k < 4:
                gap = edges[k] - (py if k < 2 else px)
                gap = gap if k % 2 == 0 else -gap
                bound = kb * gap * gap * gap
                if bound >= limit:
                    continue  # cannot bind
                if not bound >= 0.0:
                    relaxes = True
                    bound = 0.0 if floor else bound
            ri[m], g[m, 0], g[m, 1], b[m] = i, normals[k, 0], normals[k, 1], bound
            key[m] = i * codes + n + ms + mw + k
            m += 1
    return ri[:m], rj[:m], g[:m], b[:m], key[:m], relaxes


def _project(vhat, ri, rj, g, b, keys, warm, tolerance):
    """The projection of ``vhat`` (2, N) on the rows, group by group, its status and the rows
    active in it; ``warm``: the (sorted) keys of the rows to try first."""
    n, m = vhat.shape[1], ri.shape[0]
    v = vhat.copy()
    active = np.zeros(m, dtype=np.bool_)
    norm, slack = np.empty(m), np.empty(m)
    for q in range(m):  # unit rows: g / norm . (v_i - v_j) <= slack at vhat
        norm[q] = math.sqrt(g[q, 0] ** 2 + g[q, 1] ** 2) * (math.sqrt(2.0) if rj[q] >= 0 else 1.0)
        slack[q] = (b[q] - _lhs(g, ri, rj, q, vhat)) / norm[q] if norm[q] > 0.0 else np.inf
        if not (norm[q] > 0.0 or b[q] >= 0.0):
            return v, _INFEASIBLE, active
    keep = slack < np.inf
    if (b >= 0.0).all():  # stopping is feasible: the projection lies within ||vhat|| of vhat
        keep &= slack <= math.sqrt(np.sum(vhat * vhat))
    # groups of robots linked by pair rows (union-find), and which of them need a solve
    root = np.arange(n)
    for q in range(m):
        if keep[q] and rj[q] >= 0:
            a, c = ri[q], rj[q]
            while root[a] != a:
                a = root[a]
            while root[c] != c:
                c = root[c]
            root[max(a, c)] = min(a, c)
    for i in range(n):
        root[i] = root[root[i]]  # roots are below their members: one pass flattens
    violated = np.zeros(n, dtype=np.bool_)
    for q in range(m):
        if keep[q] and slack[q] < 0.0:
            violated[root[ri[q]]] = True
    at = np.empty(n, dtype=np.int64)  # a robot's place in its group
    for group in range(n):
        if not violated[group]:
            continue
        members = np.nonzero(root == group)[0]
        for k in range(members.shape[0]):
            at[members[k]] = k
        mine = np.nonzero(keep & (root[ri] == group))[0]
        size = 2 * members.shape[0]
        e = np.zeros((size + 1, mine.shape[0]))  # [-unit rows^T; -slack]
        for c in range(mine.shape[0]):
            q = mine[c]
            ux, uy = g[q, 0] / norm[q], g[q, 1] / norm[q]
            e[2 * at[ri[q]], c], e[2 * at[ri[q]] + 1, c] = -ux, -uy
            if rj[q] >= 0:
                e[2 * at[rj[q]], c], e[2 * at[rj[q]] + 1, c] = ux, uy
            e[size, c] = -slack[q]
        f = np.zeros(size + 1)
        f[size] = 1.0
        at_warm = np.minimum(np.searchsorted(warm, keys[mine]), max(warm.shape[0] - 1, 0))
        y, done = _nnls(e, f, warm[at_warm] == keys[mine] if warm.shape[0] else mine < 0)
        if not done:
            return v, _UNSURE, active
        res = e @ y - f
        # an LDP's residual is 1 / sqrt(1 + ||x||^2) when feasible, 0 when not
        if not np.sum(res * res) > 1e-12:
            return v, _INFEASIBLE, active
        for c in range(mine.shape[0]):
            active[mine[c]] = y[c] > 0.0
        for k in range(members.shape[0]):
            v[0, members[k]] -= res[2 * k] / res[size]
            v[1, members[k]] -= res[2 * k + 1] / res[size]
    for q in range(m):  # every row, those left out included
        if not _lhs(g, ri, rj, q, v) - b[q] <= tolerance * max(norm[q], 1e-300):
            return v, _UNSURE, active
    return v, _FEASIBLE, active


def _lhs(g, ri, rj, q, v):
    """Row ``q``'s ``g . (v_i - v_j)`` (``g . v_i`` for one robot)."""
    dx, dy = v[0, ri[q]], v[1, ri[q]]
    if rj[q] >= 0:
        dx, dy = dx - v[0, rj[q]], dy - v[1, rj[q]]
    return g[q, 0] * dx + g[q, 1] * dy


def _nnls(e, f, start):
    """Lawson and Hanson's NNLS: ``y >= 0`` minimising ``||e y - f||``, and whether it ended
    within its iteration limit. The columns of ``start`` are tried first: those whose least
    squares come out below 0 are dropped until the rest give ``y > 0``, its start."""
    m, n = e.shape
    y = np.zeros(n)
    passive = start.copy()
    tol = 10.0 * max(m, n) * 2.220446049250313e-16 * max(1.0, np.abs(e).sum(axis=0).max())
    while passive.any():
        cols = np.nonzero(passive)[0]
        z = _least_squares(e[:, cols], f)
        if z.min() > tol:
            y[cols] = z
            break
        for k in range(cols.shape[0]):
            passive[cols[k]] = z[k] > tol
    w = e.T @ (f - e @ y)
    for _ in range(3 * n + 1):
        j, best = -1, tol
        for k in range(n):
            if not passive[k] and w[k] > best:
                j, best = k, w[k]
        if j < 0:
            return y, True
        passive[j] = True
        solved = False
        for _ in range(3 * n + 1):
            cols = np.nonzero(passive)[0]
            z = _least_squares(e[:, cols], f)
            if z.min() > 0.0:
                y[:] = 0.0
                y[cols] = z
                solved = True
                break
            alpha = 1.0  # the longest step toward z that keeps y >= 0
            for k in range(cols.shape[0]):
                if z[k] <= 0.0:
                    step = y[cols[k]] - z[k]
                    alpha = min(alpha, y[cols[k]] / step if step > 0.0 else 0.0)
            for k in range(cols.shape[0]):
                y[cols[k]] += alpha * (z[k] - y[cols[k]])
                if y[cols[k]] <= tol:
                    y[cols[k]] = 0.0
                    passive[cols[k]] = False
        if not solved:
            return y, False
        w = e.T @ (f - e @ y)
    return y, False


def _least_squares(a, f):
    """``z`` minimising ``||a z - f||`` (a: (m, p), full column rank), by Householder QR."""
    m, p = a.shape
    r = a.copy()
    t = f.copy()
    for k in range(min(p, m)):
        norm = 0.0
        for i in range(k, m):
            norm += r[i, k] * r[i, k]
        norm = math.sqrt(norm)
        if norm == 0.0:
            continue
        alpha = -norm if r[k, k] > 0.0 else norm
        uu = norm * norm - r[k, k] * r[k, k] + (r[k, k] - alpha) ** 2
        r[k, k] -= alpha  # column k below the diagonal is now the reflector u
        for c in range(k + 1, p):
            dot = 0.0
            for i in range(k, m):
                dot += r[i, k] * r[i, c]
            dot *= 2.0 / uu
            for i in range(k, m):
                r[i, c] -= dot * r[i, k]
        dot = 0.0
        for i in range(k, m):
            dot += r[i, k] * t[i]
        dot *= 2.0 / uu
        for i in range(k, m):
            t[i] -= dot * r[i, k]
        r[k, k] = alpha
    z = np.zeros(p)
    for k in range(min(p, m) - 1, -1, -1):
        if r[k, k] != 0.0:
            acc = t[k]
            for c in range(k + 1, p):
                acc -= r[k, c] * z[c]
            z[k] = acc / r[k, k]
    return z
