"""The rows of the mission's barrier certificate (:func:`rps_pivot.model.safety.qp_rows`), compiled.

:func:`_bases` computes, for the robots' projected points, the differences whose cubes make the
barrier bounds (pairs, static points, arena walls); numpy takes the cubes (numpy's ``x ** 3`` is
not the libm ``pow`` that numba calls, so it stays in numpy); :func:`_fill` writes ``A`` and
``b`` from them. Each entry is the same arithmetic as in ``qp_rows`` (the same operations in the
same order), so ``A`` and ``b`` are the same floats (``tests/test_accel_certificate.py``).
Written in the subset of Python that numba compiles; :func:`rps_pivot.accel.certificate_kernel`
compiles it.
"""

from __future__ import annotations

import math

import numpy as np

_COMPILED = ("_bases", "_fill")


def kernel_of(bases, fill):
    """The ``StaticPointCertificate.kernel`` (``qp_rows``' signature) that runs the compiled
    ``bases`` and ``fill``."""
    from rps_pivot.model.safety import _BOUNDARY, _OCTAGON

    normals = np.ascontiguousarray(np.vstack([_BOUNDARY, _OCTAGON]))

    def kernel(points, static, bounds, params, walls=None):
        others = static if walls is None else np.concatenate([static, walls], axis=1)
        radii = np.full(others.shape[1], params.wall_radius)
        radii[: static.shape[1]] = params.radius
        r, gamma = params.radius, params.barrier_gain
        x_min, x_max, y_min, y_max = bounds
        half = r / 2.0
        e0, e1, s_pair, gx, gy, d2, s_static, to_walls = bases(
            np.ascontiguousarray(points[0]),
            np.ascontiguousarray(points[1]),
            np.ascontiguousarray(others[0]),
            np.ascontiguousarray(others[1]),
            radii,
            r * r,
            y_max - half,
            y_min,
            x_max - half,
            x_min,
            half,
        )
        to_walls **= 3
        to_walls *= params.boundary_gain * gamma
        return fill(
            e0,
            e1,
            gamma * s_pair**3,
            gx,
            gy,
            d2,
            gamma * s_static**3,
            to_walls,
            2.0,
            params.magnitude_limit,
            params.magnitude_limit * math.cos(math.pi / 8),
            normals,
        )

    return kernel


def _bases(px, py, ox, oy, radii, rr, y_top, y_min, x_top, x_min, half):
    n, m = px.shape[0], ox.shape[0]
    npair = n * (n - 1) // 2
    e0 = np.empty(npair)
    e1 = np.empty(npair)
    s_pair = np.empty(npair)
    p = 0
    for i in range(n):  # pairs i < j, i outer (np.triu_indices)
        for j in range(i + 1, n):
            e0[p] = px[i] - px[j]
            e1[p] = py[i] - py[j]
            s_pair[p] = (e0[p] * e0[p] + e1[p] * e1[p]) - rr
            p += 1
    gx = np.empty((n, m))
    gy = np.empty((n, m))
    d2 = np.empty((n, m))
    s_static = np.empty((n, m))
    for i in range(n):
        for o in range(m):
            gx[i, o] = px[i] - ox[o]
            gy[i, o] = py[i] - oy[o]
            d2[i, o] = gx[i, o] * gx[i, o] + gy[i, o] * gy[i, o]
            s_static[i, o] = d2[i, o] - radii[o] * radii[o]
    to_walls = np.empty((n, 4))  # per robot: +y, -y, +x, -x walls
    for i in range(n):
        to_walls[i, 0] = y_top - py[i]
        to_walls[i, 1] = (py[i] - y_min) - half
        to_walls[i, 2] = x_top - px[i]
        to_walls[i, 3] = (px[i] - x_min) - half
    return e0, e1, s_pair, gx, gy, d2, s_static, to_walls


def _fill(e0, e1, b_pair, gx, gy, d2, b_static, to_walls, two, limit, octagon_bound, normals):
    n, m = gx.shape[0], gx.shape[1]
    npair = e0.shape[0]
    nstat = 0
    for i in range(n):
        for o in range(m):
            if b_static[i, o] < two * math.sqrt(d2[i, o]) * limit:
                nstat += 1
    top = npair + nstat
    a = np.zeros((top + 12 * n, 2 * n))
    b = np.empty(top + 12 * n)
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            a[p, 2 * i] = -2.0 * e0[p]
            a[p, 2 * i + 1] = -2.0 * e1[p]
            a[p, 2 * j] = 2.0 * e0[p]
            a[p, 2 * j + 1] = 2.0 * e1[p]
            b[p] = b_pair[p]
            p += 1
    row = npair
    for i in range(n):  # robot-major, as np.nonzero
        for o in range(m):
            if b_static[i, o] < two * math.sqrt(d2[i, o]) * limit:
                a[row, 2 * i] = -2.0 * gx[i, o]
                a[row, 2 * i + 1] = -2.0 * gy[i, o]
                b[row] = b_static[i, o]
                row += 1
    for i in range(n):  # the boundary rows, then the octagon rows, of every robot
        for k in range(4):
            a[top + 4 * i + k, 2 * i] = normals[k, 0]
            a[top + 4 * i + k, 2 * i + 1] = normals[k, 1]
            b[top + 4 * i + k] = to_walls[i, k]
        for k in range(8):
            a[top + 4 * n + 8 * i + k, 2 * i] = normals[4 + k, 0]
            a[top + 4 * n + 8 * i + k, 2 * i + 1] = normals[4 + k, 1]
            b[top + 4 * n + 8 * i + k] = octagon_bound
    return a, b
