"""The vision passes of :func:`~rps_pivot.model.perception.perceive`, compiled.

:func:`_core` does what ``perception._vision_passes`` and :func:`~rps_pivot.model.perception.
edge_radii` do over the (n, K) vision samples, operation for operation: the samples about the
pivot and in the packing (a circle's test in the samples' dtype, as numpy's NEP 50 rules do it;
a polygon's flags come from numpy, whose ``arctan2`` this kernel leaves alone), the spill counts,
the near and far bands ahead binned by their radius about the pivot, the spill edge on each,
the nearest spill sample of a robot that sees spill but none on its bands, and the
capacity-speed strip sums (accumulated in sample order from 0.0, as ``np.bincount`` does). It
gives the same floats, bit for bit; ``tests/test_accel_perception.py`` compares the two on
random batches and whole runs. Written in the subset of Python that numba compiles;
:func:`rps_pivot.accel.perception_kernel` compiles it.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from rps_pivot.model.perception import Passes, _edge_bins, _repulsions, _spacing_speeds

#: numpy's float -> int64 cast (x86 cvttsd2si) gives this for NaN and out-of-range values
_INT_MIN = -9223372036854775808
_INT_LIMIT = 9.223372036854775807e18
# the in-packing flags of a circle: computed by the kernel
_NO_FLAGS = np.zeros((0, 0), dtype=np.bool_)


def kernel_of(core):
    """The ``perceive`` kernel (a :data:`~rps_pivot.model.perception.PerceptionKernel`) that
    runs the compiled ``core``."""

    def kernel(batch, p, radius, pivot, rho, e_t, in_packing, speck_area, sources):
        if pivot.dtype != np.float64:
            raise TypeError(
                f"the perception kernel takes a float64 pivot (as observations carry it), "
                f"got {pivot.dtype}"
            )
        vx, vy = batch.vision_x, batch.vision_y
        dt = vx.dtype
        given = in_packing is not None
        nbins, k0 = _edge_bins(p.edge_bin, p.r_vision)
        src = sources
        # float64 sources (the world's); others take numpy's arithmetic
        compiled = all(
            a.dtype == np.float64
            for a in (src.lead_angle, src.lead_range, src.travel_points, src.clean_points)
        )
        no_points, no_owner = np.zeros((0, 2)), np.zeros(0, np.int64)
        out = core(
            vx,
            vy,
            batch.vision_spill,
            in_packing if given else _NO_FLAGS,
            given,
            pivot.astype(dt),
            e_t.astype(dt),
            _operand(dt, radius**2),
            _operand(dt, p.edge_band[0]),
            _operand(dt, p.edge_band[1]),
            _operand(dt, max(p.edge_band[1], p.edge_lookahead)),
            rho,
            float(p.vision_resolution**2),
            float(speck_area),
            float(p.edge_bin),
            float(p.r_vision),
            nbins,
            k0,
            bool(p.capacity_speed),
            float(p.d),
            float(p.capacity_target * p.v_clean * p.d),
            float(p.capacity_target * p.v_clean),
            float(p.v_travel),
            float(p.v_clean),
            src.lead_owner if compiled else no_owner,
            src.lead_angle if compiled else no_owner[:0].astype(float),
            src.lead_range if compiled else no_owner[:0].astype(float),
            float(p.lane_width),
            float(p.xi4),
            float(p.spacing_gap),
            src.travel_points if compiled else no_points,
            src.travel_owner if compiled else no_owner,
            src.travel_range if compiled else no_points[:, 0],
            src.clean_points if compiled else no_points,
            src.clean_owner if compiled else no_owner,
            src.clean_range if compiled else no_points[:, 0],
            float(p.d0),
            float(1.0 / p.d0),
            float(p.xi2),
        )
        if not compiled:
            out = (*out[:6], _spacing_speeds(src, rho, p), *_repulsions(src, rho.shape[0], p))
        return Passes(*out)

    return kernel


@functools.lru_cache(maxsize=64, typed=True)
def _operand(dtype: np.dtype, value: float):
    """``value`` as numpy's NEP 50 rules make it when an array of ``dtype`` meets it (a Python
    float takes the array's dtype, a numpy float64 stays float64)."""
    return np.result_type(dtype, value).type(value)


def _core(
    vx,
    vy,
    vspill,
    given_in,
    given,
    pivot,
    e_t,
    r2_max,
    band_lo,
    band_hi,
    band_reach,
    rho,
    res2,
    speck_area,
    bin_width,
    reach,
    nbins,
    k0,
    capacity_speed,
    d,
    rate,
    bound_min,
    v_travel,
    v_clean,
    lead_owner,
    lead_angle,
    lead_range,
    lane_width,
    xi4,
    spacing_gap,
    travel_points,
    travel_owner,
    travel_range,
    clean_points,
    clean_owner,
    clean_range,
    d0,
    inv_d0,
    xi2,
):
    n, k_count = vx.shape
    spill_seen = np.zeros(n, dtype=np.bool_)
    boundary_seen = np.zeros(n, dtype=np.bool_)
    edge = np.empty(n)
    nearest_ahead = np.zeros(n, dtype=np.bool_)
    nearest_radius = np.zeros(n)
    speed_bound = np.empty(n)
    # per robot: the bins of the near band (row 0) and of the far band (row 1)
    total = np.zeros((2, nbins))
    spilled = np.zeros((2, nbins))
    frac = np.zeros(nbins)
    is_s = np.zeros(nbins, dtype=np.bool_)
    edges = np.empty(2)
    spill_row = np.zeros(k_count, dtype=np.bool_)
    in_row = np.zeros(k_count, dtype=np.bool_)
    r2_row = np.empty(k_count, dtype=vx.dtype)
    along_row = np.empty(k_count, dtype=vx.dtype)
    for i in range(n):
        total[:, :] = 0.0
        spilled[:, :] = 0.0
        count = 0
        packed = 0
        m = 0
        wet_sum = 0.0
        lo_bins = rho[i] - reach
        lo_strip = rho[i] - d
        rho_div = rho[i] if not (rho[i] < 1e-9) else 1e-9  # np.maximum(rho, 1e-9), NaN kept
        # first pass (no branches, so it vectorises): distances, flags, counts
        px, py, tx, ty = pivot[i, 0], pivot[i, 1], e_t[i, 0], e_t[i, 1]
        for k in range(k_count):
            rel_x = vx[i, k] - px
            rel_y = vy[i, k] - py
            r2_row[k] = rel_x * rel_x + rel_y * rel_y
            along_row[k] = vx[i, k] * tx + vy[i, k] * ty
        if given:
            for k in range(k_count):
                in_row[k] = given_in[i, k]
        else:
            for k in range(k_count):
                in_row[k] = r2_row[k] <= r2_max
        for k in range(k_count):
            spill_row[k] = vspill[i, k] & in_row[k]
            count += np.int64(spill_row[k])
            packed += np.int64(in_row[k])
        # second pass: the band samples
        for k in range(k_count):
            along = along_row[k]
            if along >= band_lo and along <= band_reach:
                sp = spill_row[k]
                radius = np.sqrt(r2_row[k])
                band = 1 if along > band_hi else 0
                x = (radius - lo_bins) / bin_width
                if x != x or x >= _INT_LIMIT or x < -_INT_LIMIT:
                    j = _INT_MIN
                else:
                    j = int(x)
                j = min(max(j, 0), nbins - 1)
                total[band, j] += 1.0
                if sp:
                    spilled[band, j] += 1.0
                if capacity_speed and band == 0 and radius <= rho[i] and radius >= lo_strip:
                    m += 1
                    if sp:
                        wet_sum += radius / rho_div
        seen = count > 0 and count * res2 >= speck_area
        spill_seen[i] = seen
        boundary_seen[i] = seen and packed > count

        # edge_radii on each band
        for band in range(2):
            here = False
            has_below = False
            has_above = False
            last_below = 0
            first_above = k0 + 1
            for j in range(nbins):
                t = total[band, j]
                frac[j] = spilled[band, j] / (t if t > 0 else 1.0)
                is_s[j] = t > 0 and frac[j] >= 0.5
            here = is_s[k0]
            for j in range(k0):
                if is_s[j]:
                    has_below = True
                    last_below = j
            for j in range(nbins - 1, k0, -1):
                if is_s[j]:
                    has_above = True
                    first_above = j
            if not (here or has_below or has_above):
                edges[band] = np.nan
                continue
            start = k0 if here else (last_below if has_below else first_above)
            top = nbins - 1
            for j in range(start, nbins):
                if not is_s[j]:
                    top = j - 1
                    break
            nxt = min(top + 1, nbins - 1)
            f0, f1 = frac[top], frac[nxt]
            centre = lo_bins + (top + 0.5) * bin_width
            if top + 1 < nbins and total[band, nxt] > 0:
                gap = f0 - f1
                step = bin_width * (f0 - 0.5) / (gap if not (gap < 1e-9) else 1e-9)
            else:
                step = 0.5 * bin_width
            edges[band] = centre + step
        near, far = edges[0], edges[1]
        if near != near or far > near:
            edge[i] = near if far != far else far
        else:
            edge[i] = near

        # the nearest spill sample, where the bands show none
        if k_count > 0 and seen and edge[i] != edge[i]:
            best_k = 0
            best = np.inf
            for k in range(k_count):
                if spill_row[k]:
                    d2 = vx[i, k] * vx[i, k] + vy[i, k] * vy[i, k]
                    if d2 != d2:  # argmin: the first NaN
                        best_k = k
                        break
                    if d2 < best:
                        best, best_k = d2, k
            nearest_ahead[i] = along_row[best_k] > 0
            nearest_radius[i] = np.sqrt(r2_row[best_k])

        # the capacity speed bound from the strip's wet share
        if capacity_speed and m > 0:
            width = d * wet_sum / m
            bound = rate / (width if not (width < 1e-9) else 1e-9)
            bound = bound if not (bound < bound_min) else bound_min
            speed_bound[i] = bound if not (bound > v_travel) else v_travel
        else:
            speed_bound[i] = v_clean

    # eqs. 14-17: the arc length to the leader ahead (np.minimum.at: NaN wins), the speed
    l_star = np.full(n, reach)
    for q in range(lead_owner.shape[0]):
        o, dphi = lead_owner[q], lead_angle[q]
        if dphi > 0 and dphi < math.pi / 2 and abs(lead_range[q] - rho[o]) < lane_width:
            arc = rho[o] * dphi
            if arc < l_star[o] or arc != arc:
                l_star[o] = arc
    spacing = np.empty(n)
    for i in range(n):
        slack = l_star[i] - spacing_gap
        spacing[i] = xi4 * (slack if not (slack < 0.0) else 0.0)
    # eq. 9's sums of the eq. 7 terms within d0, per robot in input order from 0.0 (bincount)
    travel = np.zeros((n, 2))
    clean = np.zeros((n, 2))
    for which in range(2):
        points, owner, dist, out = (
            (travel_points, travel_owner, travel_range, travel)
            if which == 0
            else (clean_points, clean_owner, clean_range, clean)
        )
        for q in range(points.shape[0]):
            r = dist[q]
            if r <= d0 and r > 1e-9:
                mag = xi2 * (1.0 / r - inv_d0) / (r * r)
                f = -(mag / r)
                out[owner[q], 0] += f * points[q, 0]
                out[owner[q], 1] += f * points[q, 1]
    return (
        spill_seen,
        boundary_seen,
        edge,
        nearest_ahead,
        nearest_radius,
        speed_bound,
        spacing,
        travel,
        clean,
    )
