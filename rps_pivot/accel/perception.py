"""The passes of :func:`~rps_pivot.model.perception.perceive`, compiled.

:func:`_core` does what ``perception._passes`` does (``_vision_passes`` with
:func:`~rps_pivot.model.perception.edge_radii`, ``_spacing_speeds``, ``_repulsions``), robot by
robot and sample by sample: the spill and packing counts of the vision samples (in their dtype,
as numpy takes float32 samples with the constants cast to it), the near and far bands ahead
binned about the pivot and the spill edge on each, the nearest spill sample where the bands
show none, the capacity-speed strip sums, eq. 15's arc to the leader ahead and eq. 9's
repulsive sums, from the angles and distances numpy computed (``perception._sources``). It is
held to the numpy passes at stated tolerances (``tests/test_accel.py``).
``accel.kernel("perception")`` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

from rps_pivot.model.perception import S3, S4, Passes, edge_bins
from rps_pivot.model.sensing import FAILED_SIGNAL, PIVOT_SIGNAL

# the in-packing flags of a circle (computed by the kernel)
_NO_FLAGS = np.zeros((0, 0), dtype=np.bool_)


def _constants(p, speck_area: float) -> tuple[np.ndarray, np.ndarray]:
    """The floats and ints _core reads (unpacked there by name: unboxing a named tuple of them
    cost more than the passes); the signal codes too, which numba's cache would keep."""
    nbins, k0 = edge_bins(p.edge_bin, p.r_vision)
    rate, low = p.capacity_target * p.v_clean * p.d, p.capacity_target * p.v_clean
    values = (p.vision_resolution**2, speck_area, p.edge_bin, p.r_vision, p.d, rate, low)
    values += (p.v_travel, p.v_clean, p.lane_width, p.xi4, p.spacing_gap, p.d0, p.xi2)
    ints = (nbins, k0, p.capacity_speed, p.repel_equal_priority)
    ints += (PIVOT_SIGNAL, FAILED_SIGNAL, S3, S4)
    return np.array(values, dtype=np.float64), np.array(ints, dtype=np.int64)


def kernel_of(core):
    """The ``perceive`` kernel (a :data:`~rps_pivot.model.perception.PerceptionKernel`) that
    runs the compiled ``core``."""
    last: list = [None, None, None]  # params, speck_area and their constants, as last called

    def kernel(batch, p, radius, pivot, rho, e_t, in_packing, speck_area, sources):
        if pivot.dtype != np.float64:
            raise TypeError(f"the perception kernel takes a float64 pivot, got {pivot.dtype}")
        if last[0] is not p or last[1] != speck_area:
            last[:] = p, speck_area, _constants(p, speck_area)
        dt = batch.vision_x.dtype
        # the packing's radius^2 and the bands' limits in the samples' dtype, as numpy has them
        limits = np.array([radius**2, *p.edge_band, max(p.edge_band[1], p.edge_lookahead)], dt)
        given = in_packing is not None
        b = batch
        vision = b.vision_x, b.vision_y, b.vision_spill, in_packing if given else _NO_FLAGS, given
        frame = pivot.astype(dt), e_t.astype(dt), limits, rho, *last[2], sources
        flags, values = core(
            *vision, *frame, b.neighbours, b.neighbour_signals, b.neighbour_owner, pivot
        )
        n = rho.shape[0]
        return Passes(
            spill_seen=flags[0],
            boundary_seen=flags[1],
            edge=values[:n],
            nearest_ahead=flags[2],
            nearest_radius=values[n : 2 * n],
            speed_bound=values[2 * n : 3 * n],
            spacing_speed=values[3 * n : 4 * n],
            repulsion_travel=values[4 * n : 6 * n].reshape(n, 2),
            repulsion_clean=values[6 * n :].reshape(n, 2),
        )

    return kernel


def _core(
    vx, vy, vspill, given_in, given, p_t, t_t, limits, rho, fl, it, src, nb, nb_sig, nb_own, piv
):
    r2_max, band_lo, band_hi, band_reach = limits[0], limits[1], limits[2], limits[3]
    res2, speck_area, bin_width, reach, d, rate, bound_min, v_travel, v_clean = fl[:9]
    lane_width, xi4, spacing_gap, d0, xi2 = fl[9], fl[10], fl[11], fl[12], fl[13]
    nbins, k0, capacity_speed, repel_equal = it[0], it[1], it[2] != 0, it[3] != 0
    pivot_signal, failed_signal, s3, s4 = it[4], it[5], it[6], it[7]
    n, k_count = vx.shape
    # two arrays out (each one returned costs a boxing): the flags, then the floats
    flags = np.zeros((3, n), dtype=np.bool_)
    spill_seen, boundary_seen, nearest_ahead = flags[0], flags[1], flags[2]
    values = np.zeros(8 * n)
    edge, nearest_radius, speed_bound = values[:n], values[n : 2 * n], values[2 * n : 3 * n]
    spacing = values[3 * n : 4 * n]
    travel = values[4 * n : 6 * n].reshape((n, 2))
    clean = values[6 * n :].reshape((n, 2))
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
        count, packed, m, wet_sum = 0, 0, 0, 0.0
        lo_bins, lo_strip = rho[i] - reach, rho[i] - d
        rho_div = rho[i] if not (rho[i] < 1e-9) else 1e-9  # np.maximum(rho, 1e-9), NaN kept
        # first pass: distances, flags, counts
        px, py, tx, ty = p_t[i, 0], p_t[i, 1], t_t[i, 0], t_t[i, 1]
        for k in range(k_count):
            rel_x, rel_y = vx[i, k] - px, vy[i, k] - py
            r2_row[k] = rel_x * rel_x + rel_y * rel_y
            along_row[k] = vx[i, k] * tx + vy[i, k] * ty
            in_row[k] = given_in[i, k] if given else r2_row[k] <= r2_max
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
                x = (radius - lo_bins) / bin_width  # its bin, within the band (NaN: the first)
                j = 0 if not x >= 0.0 else (nbins - 1 if x >= nbins - 1 else int(x))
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
            has_below, has_above, last_below, first_above = False, False, 0, k0 + 1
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
    for q in range(src.lead_owner.shape[0]):
        o, dphi = src.lead_owner[q], src.lead_angle[q]
        if dphi > 0 and dphi < math.pi / 2 and abs(src.lead_range[q] - rho[o]) < lane_width:
            arc = rho[o] * dphi
            if arc < l_star[o] or arc != arc:
                l_star[o] = arc
    for i in range(n):
        slack = l_star[i] - spacing_gap
        spacing[i] = xi4 * (slack if not (slack < 0.0) else 0.0)
    # eq. 9's sums of the eq. 7 terms within d0, per robot from 0.0 in numpy's order (the
    # neighbours, the src.hits, for travel the pivot)
    m_count, h_count = nb.shape[0], src.hits.shape[0]
    for q in range(m_count + h_count + n):
        if q < m_count:
            x, y, r, o = nb[q, 0], nb[q, 1], src.neighbour_range[q], nb_own[q]
            sig = nb_sig[q]
            to_clean = sig == failed_signal
            if repel_equal:
                to_travel = sig != pivot_signal
            else:
                to_travel = sig == s3 or sig == s4 or to_clean
        elif q < m_count + h_count:
            h = q - m_count
            x, y, r, o = src.hits[h, 0], src.hits[h, 1], src.hit_range[h], src.hit_owner[h]
            to_travel, to_clean = True, True
        else:
            o = q - m_count - h_count
            x, y, r = piv[o, 0], piv[o, 1], rho[o]
            to_travel, to_clean = True, False
        if r <= d0 and r > 1e-9:
            mag = xi2 * (1.0 / r - 1.0 / d0) / (r * r)
            f = -(mag / r)
            if to_travel:
                travel[o, 0] += f * x
                travel[o, 1] += f * y
            if to_clean:
                clean[o, 0] += f * x
                clean[o, 1] += f * y
    return flags, values
