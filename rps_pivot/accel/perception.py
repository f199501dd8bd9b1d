"""The passes of :func:`~rps_pivot.model.perception.perceive`, compiled.

:func:`_core` does what ``perception._passes`` does (``_vision_passes`` with
:func:`~rps_pivot.model.perception.edge_radii`, ``_spacing_speeds``, ``_repulsions``), robot by
robot and sample by sample: the spill and packing counts of the vision samples (in their dtype,
as numpy takes float32 samples with the constants cast to it), the near and far bands ahead
binned about the pivot and the spill edge on each, the nearest spill sample where the bands
show none, the capacity-speed strip sums, eq. 15's arc to the leader ahead and eq. 9's
repulsive sums, from the angles and distances numpy computed (``perception._sources``). It is
held to the numpy passes at stated tolerances (``tests/test_accel.py``).
:func:`rps_pivot.accel.perception_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

from rps_pivot.model.perception import (
    _S3,
    _S4,
    Passes,
    _edge_bins,
)
from rps_pivot.model.sensing import FAILED_SIGNAL, PIVOT_SIGNAL

# the in-packing flags of a circle (computed by the kernel)
_NO_FLAGS = np.zeros((0, 0), dtype=np.bool_)


def kernel_of(core):
    """The ``perceive`` kernel (a :data:`~rps_pivot.model.perception.PerceptionKernel`) that
    runs the compiled ``core``."""
    last: list = [None, None, None]  # params, speck_area and their constants, as last called

    def kernel(batch, p, radius, pivot, rho, e_t, in_packing, speck_area, sources):
        if pivot.dtype != np.float64:
            raise TypeError(
                f"the perception kernel takes a float64 pivot (as observations carry it), "
                f"got {pivot.dtype}"
            )
        if last[0] is not p or last[1] != speck_area:
            last[:] = p, speck_area, _constants(p, speck_area)
        floats, ints = last[2]
        vx, vy = batch.vision_x, batch.vision_y
        dt = vx.dtype
        given = in_packing is not None
        src = sources
        flags, values = core(
            vx,
            vy,
            batch.vision_spill,
            in_packing if given else _NO_FLAGS,
            given,
            pivot.astype(dt),
            e_t.astype(dt),
            dt.type(radius**2),
            dt.type(p.edge_band[0]),
            dt.type(p.edge_band[1]),
            dt.type(max(p.edge_band[1], p.edge_lookahead)),
            rho,
            floats,
            ints,
            src.lead_owner,
            src.lead_angle,
            src.lead_range,
            batch.neighbours,
            batch.neighbour_signals,
            batch.neighbour_owner,
            src.neighbour_range,
            src.hits,
            src.hit_owner,
            src.hit_range,
            pivot,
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


def _constants(p, speck_area) -> tuple[np.ndarray, np.ndarray]:
    """The float64 and int64 constants of :func:`_core` (its ``floats`` and ``ints``)."""
    nbins, k0 = _edge_bins(p.edge_bin, p.r_vision)
    floats = np.array(
        [
            p.vision_resolution**2,
            speck_area,
            p.edge_bin,
            p.r_vision,
            p.d,
            p.capacity_target * p.v_clean * p.d,
            p.capacity_target * p.v_clean,
            p.v_travel,
            p.v_clean,
            p.lane_width,
            p.xi4,
            p.spacing_gap,
            p.d0,
            1.0 / p.d0,
            p.xi2,
        ],
        dtype=np.float64,
    )
    # the signal codes too: numba's cache would keep another module's constants as compiled
    codes = [PIVOT_SIGNAL, FAILED_SIGNAL, _S3, _S4]
    ints = np.array([nbins, k0, p.capacity_speed, p.repel_equal_priority, *codes], np.int64)
    return floats, ints


def _core(
    vx,
    vy,
    vspill,
    given_in,
    given,
    p_t,
    t_t,
    r2_max,
    band_lo,
    band_hi,
    band_reach,
    rho,
    floats,
    ints,
    lead_owner,
    lead_angle,
    lead_range,
    nb,
    nb_signal,
    nb_owner,
    nb_range,
    hits,
    hit_owner,
    hit_range,
    pivot64,
):
    res2, speck_area, bin_width, reach, d, rate, bound_min, v_travel, v_clean = floats[:9]
    lane_width, xi4, spacing_gap, d0, inv_d0, xi2 = floats[9:]
    nbins, k0 = ints[0], ints[1]
    capacity_speed, repel_equal = ints[2] != 0, ints[3] != 0
    pivot_signal, failed_signal, s3, s4 = ints[4], ints[5], ints[6], ints[7]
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
        count = 0
        packed = 0
        m = 0
        wet_sum = 0.0
        lo_bins = rho[i] - reach
        lo_strip = rho[i] - d
        rho_div = rho[i] if not (rho[i] < 1e-9) else 1e-9  # np.maximum(rho, 1e-9), NaN kept
        # first passes (no branches): distances, flags, counts
        px, py, tx, ty = p_t[i, 0], p_t[i, 1], t_t[i, 0], t_t[i, 1]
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
    for i in range(n):
        slack = l_star[i] - spacing_gap
        spacing[i] = xi4 * (slack if not (slack < 0.0) else 0.0)
    # eq. 9's sums of the eq. 7 terms within d0, per robot from 0.0 in numpy's order (the
    # neighbours, the hits, for travel the pivot)
    m_count, h_count = nb.shape[0], hits.shape[0]
    for q in range(m_count + h_count + n):
        if q < m_count:
            x, y, r, o = nb[q, 0], nb[q, 1], nb_range[q], nb_owner[q]
            sig = nb_signal[q]
            to_clean = sig == failed_signal
            if repel_equal:
                to_travel = sig != pivot_signal
            else:
                to_travel = sig == s3 or sig == s4 or to_clean
        elif q < m_count + h_count:
            h = q - m_count
            x, y, r, o = hits[h, 0], hits[h, 1], hit_range[h], hit_owner[h]
            to_travel, to_clean = True, True
        else:
            o = q - m_count - h_count
            x, y, r = pivot64[o, 0], pivot64[o, 1], rho[o]
            to_travel, to_clean = True, False
        if r <= d0 and r > 1e-9:
            mag = xi2 * (1.0 / r - inv_d0) / (r * r)
            f = -(mag / r)
            if to_travel:
                travel[o, 0] += f * x
                travel[o, 1] += f * y
            if to_clean:
                clean[o, 0] += f * x
                clean[o, 1] += f * y
    return flags, values
