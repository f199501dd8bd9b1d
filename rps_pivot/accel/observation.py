"""The per-planet arithmetic of :meth:`ObservationBuilder.build
<rps_pivot.model.sensing.ObservationBuilder.build>`, compiled.

:func:`_core` does what ``ObservationBuilder._local_numpy`` does, planet by planet: the cell of
each planet, the spill seen at each vision sample (cells off the raster see none), the
samples' body-frame coordinates (float32, as numpy keeps them), the spill under the planet,
the robots within r_vision (in ``nonzero``'s order) and the pivot's estimate from the noisy
range and bearing (NaN beyond radio range). The transcendental functions and the sensing noise
stay numpy's. It is held to the numpy code at stated tolerances (``tests/test_accel.py``).
``accel.kernel("observation")`` compiles it.
"""

from __future__ import annotations

import math

import numpy as np


def kernel_of(core):
    """The ``ObservationBuilder.kernel`` that runs the compiled ``core``."""

    def kernel(
        builder, x, y, planets, ci, si, spill, bounds, resolution, ok, rng, cos_b, sin_b, fix, turn
    ):
        if spill.dtype != np.bool_:
            raise TypeError(f"spill must be a boolean raster, got dtype {spill.dtype}")
        res = float(resolution)
        offsets, (ox32, oy32) = builder.vision_offsets(res), builder.scaled_offsets(res)
        flat = builder.flat_offsets(offsets, spill.shape[1])
        grid = float(bounds[0]), float(bounds[2]), res, offsets, flat, builder.reach_cells
        xy = np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64)
        radio = ok, rng, cos_b, sin_b, fix, turn
        vision = ox32[0], oy32[0], builder.r_vision**2
        return core(*xy, planets, ci, si, np.ascontiguousarray(spill), *radio, *grid, *vision)

    return kernel


def _core(x, y, planets, ci, si, spill, ok, rng, cos_b, sin_b, fix, turn, *grid_and_vision):
    x_min, y_min, res, offsets, flat, reach, ox32, oy32, r2 = grid_and_vision
    n = planets.shape[0]
    n_all = x.shape[0]
    k_count = offsets.shape[0]
    ny, nx = spill.shape
    cells = spill.reshape(-1).view(np.uint8)  # bytes: loads and stores of bool cost more
    seen = np.zeros((n, k_count), dtype=np.uint8)
    body_x = np.empty((n, k_count), dtype=np.float32)
    body_y = np.empty((n, k_count), dtype=np.float32)
    here = np.zeros(n, dtype=np.bool_)
    owner = np.empty(n * n_all, dtype=np.int64)
    other = np.empty(n * n_all, dtype=np.int64)
    nb = np.empty((n * n_all, 2))
    pivot = np.empty((n, 2))
    pivot_fix = np.empty(n, dtype=np.bool_)
    heading = np.empty(n)
    m = 0
    for i in range(n):
        p = planets[i]
        xp, yp = x[p], y[p]
        col0 = np.int64(math.floor((xp - x_min) / res))
        row0 = np.int64(math.floor((yp - y_min) / res))
        # the vision samples: spill seen (none off the raster), then the body frame
        if ok[i]:
            row = seen[i]
            if reach <= row0 < ny - reach and reach <= col0 < nx - reach:
                at = row0 * nx + col0
                for k in range(k_count):
                    row[k] = cells[at + flat[k]]
            else:
                for k in range(k_count):
                    r, c = row0 + offsets[k, 0], col0 + offsets[k, 1]
                    if 0 <= r < ny and 0 <= c < nx:
                        row[k] = cells[r * nx + c]
            if 0 <= row0 < ny and 0 <= col0 < nx:
                here[i] = cells[row0 * nx + col0] != 0
        cx = x_min + (col0 + 0.5) * res - xp
        cy = y_min + (row0 + 0.5) * res - yp
        c, s = ci[i], si[i]
        base_x = np.float32(c * cx + s * cy)
        base_y = np.float32(c * cy - s * cx)
        c32, s32 = np.float32(c), np.float32(s)
        bx, by = body_x[i], body_y[i]
        for k in range(k_count):
            bx[k] = base_x + c32 * ox32[k] + s32 * oy32[k]
        for k in range(k_count):
            by[k] = base_y + c32 * oy32[k] - s32 * ox32[k]
        # the robots within r_vision, in the planet's frame
        for j in range(n_all):
            rx, ry = x[j] - xp, y[j] - yp
            if j != p and rx * rx + ry * ry <= r2:
                owner[m], other[m] = i, j
                nb[m, 0] = c * rx + s * ry
                nb[m, 1] = -s * rx + c * ry
                m += 1
        # the pivot's estimate and heading (none without a fix)
        pivot_fix[i] = fix[p]
        if fix[p]:
            pivot[i, 0], pivot[i, 1] = rng[p] * cos_b[p], rng[p] * sin_b[p]
            heading[i] = turn[i]
        else:
            pivot[i, 0], pivot[i, 1] = np.nan, np.nan
            heading[i] = np.nan
    seen_bool = seen.view(np.bool_)
    return seen_bool, body_x, body_y, here, owner[:m], other[:m], nb[:m], pivot, pivot_fix, heading
