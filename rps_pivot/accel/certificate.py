"""The certificate's QP (:func:`rps_pivot.model.safety.project` then
:func:`~rps_pivot.model.safety.qp_rows`), compiled.

:func:`_bases` projects the robots' points and commands (from the headings' cos and sin, which
numpy takes) and computes the differences whose cubes make the barrier bounds (pairs, static
robots then wall points, arena walls), all in one array; numpy cubes it in one call (numpy's
``x ** 3`` is not the libm ``pow`` that numba calls, so it stays in numpy, and it gives each
element the same float wherever it sits in the array); :func:`_fill` writes ``A`` and ``b``
from the cubes. Each entry is the same arithmetic as in ``project`` and ``qp_rows`` (the same
operations in the same order), so ``vhat``, ``A`` and ``b`` are the same floats
(``tests/test_accel_certificate.py``). Written in the subset of Python that numba compiles;
:func:`rps_pivot.accel.certificate_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

_COMPILED = ("_bases", "_fill")
_NO_POINTS = np.zeros((2, 0))


def kernel_of(bases, fill):
    """The ``StaticPointCertificate.kernel``, ``(x, dxu, cos, sin, static, walls, bounds,
    params) -> (vhat, A, b)``, that runs the compiled ``bases`` and ``fill``."""
    from rps_pivot.model.safety import _BOUNDARY, _OCTAGON

    normals = np.ascontiguousarray(np.vstack([_BOUNDARY, _OCTAGON]))
    octagon = math.cos(math.pi / 8)

    def kernel(x, dxu, c, s, static, walls, bounds, params):
        r, rw, gamma = params.radius, params.wall_radius, params.barrier_gain
        x_min, x_max, y_min, y_max = bounds
        half = r / 2.0
        others = _NO_POINTS if walls is None else walls
        points, vhat, base = bases(
            x,
            dxu,
            c,
            s,
            static,
            others,
            params.projection_distance,
            r * r,
            rw * rw,
            y_max - half,
            y_min,
            x_max - half,
            x_min,
            half,
        )
        limit = params.magnitude_limit
        a, b = fill(
            points,
            static,
            others,
            base**3,
            gamma,
            params.boundary_gain * gamma,
            2.0,
            limit,
            limit * octagon,
            normals,
        )
        return vhat, a, b

    return kernel


def _bases(x, dxu, c, s, static, walls, ell, rr, rw2, y_top, y_min, x_top, x_min, half):
    n, ms, mw = x.shape[1], static.shape[1], walls.shape[1]
    points = np.empty((2, n))
    vhat = np.empty((2, n))
    for i in range(n):  # project
        points[0, i] = x[0, i] + ell * c[i]
        points[1, i] = x[1, i] + ell * s[i]
        vhat[0, i] = c[i] * dxu[0, i] - ell * s[i] * dxu[1, i]
        vhat[1, i] = s[i] * dxu[0, i] + ell * c[i] * dxu[1, i]
    px, py = points[0], points[1]
    # base: the pairs' h, then the static points' (robot-major), then the arena walls'
    base = np.empty(n * (n - 1) // 2 + n * (ms + mw) + 4 * n)
    p = 0
    for i in range(n):  # pairs i < j, i outer (np.triu_indices)
        for j in range(i + 1, n):
            e0 = px[i] - px[j]
            e1 = py[i] - py[j]
            base[p] = (e0 * e0 + e1 * e1) - rr
            p += 1
    for i in range(n):
        for o in range(ms + mw):  # static robots, then wall points
            gx = px[i] - (static[0, o] if o < ms else walls[0, o - ms])
            gy = py[i] - (static[1, o] if o < ms else walls[1, o - ms])
            base[p] = (gx * gx + gy * gy) - (rr if o < ms else rw2)
            p += 1
    for i in range(n):  # per robot: +y, -y, +x, -x walls
        base[p] = y_top - py[i]
        base[p + 1] = (py[i] - y_min) - half
        base[p + 2] = x_top - px[i]
        base[p + 3] = (px[i] - x_min) - half
        p += 4
    return points, vhat, base


def _fill(points, static, walls, cubes, gamma, kb, two, limit, octagon_bound, normals):
    px, py = points[0], points[1]
    n, ms, m = px.shape[0], static.shape[1], static.shape[1] + walls.shape[1]
    others = np.empty((2, m))  # static robots, then wall points
    others[:, :ms] = static
    others[:, ms:] = walls
    npair = n * (n - 1) // 2
    nstat = 0
    for i in range(n):
        for o in range(m):
            gx = px[i] - others[0, o]
            gy = py[i] - others[1, o]
            if gamma * cubes[npair + i * m + o] < two * math.sqrt(gx * gx + gy * gy) * limit:
                nstat += 1
    top = npair + nstat
    a = np.zeros((top + 12 * n, 2 * n))
    b = np.empty(top + 12 * n)
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            e0 = px[i] - px[j]
            e1 = py[i] - py[j]
            a[p, 2 * i] = -2.0 * e0
            a[p, 2 * i + 1] = -2.0 * e1
            a[p, 2 * j] = 2.0 * e0
            a[p, 2 * j + 1] = 2.0 * e1
            b[p] = gamma * cubes[p]
            p += 1
    row = npair
    for i in range(n):  # robot-major, as np.nonzero
        for o in range(m):
            gx = px[i] - others[0, o]
            gy = py[i] - others[1, o]
            bound = gamma * cubes[npair + i * m + o]
            if bound < two * math.sqrt(gx * gx + gy * gy) * limit:
                a[row, 2 * i] = -2.0 * gx
                a[row, 2 * i + 1] = -2.0 * gy
                b[row] = bound
                row += 1
    walls_at = npair + n * m
    for i in range(n):  # the boundary rows, then the octagon rows, of every robot
        for k in range(4):
            a[top + 4 * i + k, 2 * i] = normals[k, 0]
            a[top + 4 * i + k, 2 * i + 1] = normals[k, 1]
            b[top + 4 * i + k] = cubes[walls_at + 4 * i + k] * kb
        for k in range(8):
            a[top + 4 * n + 8 * i + k, 2 * i] = normals[4 + k, 0]
            a[top + 4 * n + 8 * i + k, 2 * i + 1] = normals[4 + k, 1]
            b[top + 4 * n + 8 * i + k] = octagon_bound
    return a, b
