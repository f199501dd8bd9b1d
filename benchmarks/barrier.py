"""Time per call of the OSQP unicycle barrier certificate (with boundary) against the testbed's way.

The baseline builds the same QP as the testbed does, in the same process: dense matrices filled
pair by pair, solved with ``cvxopt.solvers.qp`` at reltol = feastol = 1e-2 and at most 50
iterations. Targets: >= 10x faster at N = 16 and >= 20x at N = 50. Every OSQP solution is checked
against every constraint of the QP.

Run: ``python benchmarks/barrier.py [--calls K]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from robotarium_shim.utilities.barrier_certificates import (
    create_uni_barrier_certificate_with_boundary,
)
from robotarium_shim.utilities.misc import generate_random_poses

SIZES = (2, 6, 11, 16, 20, 50)
TARGETS = {16: 10.0, 50: 20.0}
SAFETY_RADIUS = 0.12
GAIN = 150.0
PROJ = 0.03
LIMIT = 0.2
BOUNDARY = np.array([-1.6, 1.6, -1.0, 1.0])


def _si_rows(points: np.ndarray, r: float, gain: float, limit: float, boundary: np.ndarray):
    """Dense (A, b) of the certified QP, assembled robot pair by robot pair as the testbed does."""
    n = points.shape[1]
    n_rows = n * (n - 1) // 2 + 4 * n + 8 * n
    A = np.zeros((n_rows, 2 * n))
    b = np.zeros(n_rows)
    row = 0
    for i in range(n - 1):
        for j in range(i + 1, n):
            e = points[:, i] - points[:, j]
            h = e @ e - r**2
            A[row, 2 * i : 2 * i + 2] = -2 * e
            A[row, 2 * j : 2 * j + 2] = 2 * e
            b[row] = gain * h**3
            row += 1
    xmin, xmax, ymin, ymax = boundary
    for k in range(n):
        A[row, 2 * k + 1] = 1
        b[row] = 0.4 * gain * (ymax - r / 2 - points[1, k]) ** 3
        A[row + 1, 2 * k + 1] = -1
        b[row + 1] = 0.4 * gain * (points[1, k] - ymin - r / 2) ** 3
        A[row + 2, 2 * k] = 1
        b[row + 2] = 0.4 * gain * (xmax - r / 2 - points[0, k]) ** 3
        A[row + 3, 2 * k] = -1
        b[row + 3] = 0.4 * gain * (points[0, k] - xmin - r / 2) ** 3
        row += 4
    bound = limit * np.cos(np.pi / 8)
    for k in range(n):
        for s in range(8):
            ang = s * np.pi / 4
            A[row, 2 * k] = np.cos(ang)
            A[row, 2 * k + 1] = np.sin(ang)
            b[row] = bound
            row += 1
    return A, b


def _map(dxu: np.ndarray, x: np.ndarray):
    c, s = np.cos(x[2]), np.sin(x[2])
    points = x[:2] + PROJ * np.vstack([c, s])
    dxi = np.vstack([c * dxu[0] - PROJ * s * dxu[1], s * dxu[0] + PROJ * c * dxu[1]])
    return points, dxi, c, s


def make_baseline():
    """The testbed's certificate: numpy dense assembly plus cvxopt, or None without cvxopt."""
    try:
        from cvxopt import matrix, solvers, sparse
    except ImportError:
        return None
    solvers.options.update(
        {"show_progress": False, "reltol": 1e-2, "feastol": 1e-2, "maxiters": 50}
    )
    r = SAFETY_RADIUS + 2 * PROJ

    def baseline(dxu: np.ndarray, x: np.ndarray) -> np.ndarray:
        n = x.shape[1]
        points, dxi, c, s = _map(dxu, x)
        norms = np.linalg.norm(dxi, axis=0)
        big = norms > LIMIT
        dxi[:, big] *= LIMIT / norms[big]
        A, b = _si_rows(points, r, GAIN, LIMIT, BOUNDARY)
        H = sparse(matrix(2 * np.identity(2 * n)))
        f = -2 * dxi.reshape(2 * n, order="F")
        res = solvers.qp(H, matrix(f), matrix(A), matrix(b))["x"]
        v = np.reshape(np.array(res), (2, n), order="F")
        return np.vstack([c * v[0] + s * v[1], (-s * v[0] + c * v[1]) / PROJ])

    return baseline


def _max_violation(dxu_safe: np.ndarray, x: np.ndarray) -> float:
    """Largest violation of any QP row by the certified command, in units of the row norm."""
    points, v, _, _ = _map(dxu_safe, x)
    A, b = _si_rows(points, SAFETY_RADIUS + 2 * PROJ, GAIN, LIMIT, BOUNDARY)
    viol = (A @ v.reshape(-1, order="F") - b) / np.maximum(np.linalg.norm(A, axis=1), 1e-12)
    return float(np.max(viol))


def _workload(n: int, calls: int, seed: int):
    """A closed-loop run, as a script uses the certificate: robots at random spaced poses drive
    to a random permutation of those positions (unicycle position controller, certified,
    Euler-integrated with dt = 0.033). Returns the (dxu, x) of every call."""
    gen = np.random.default_rng(seed)
    spacing = 0.3 if n <= 30 else 0.25
    x = generate_random_poses(n, spacing=spacing, width=2.8, height=1.6, rng=gen)
    goals = x[:2, gen.permutation(n)]
    cert = create_uni_barrier_certificate_with_boundary(
        SAFETY_RADIUS, GAIN, PROJ, LIMIT, boundary_points=BOUNDARY
    )
    out = []
    for _ in range(calls):
        err = goals - x[:2]
        heading = np.arctan2(err[1], err[0]) - x[2]
        dist = np.linalg.norm(err, axis=0)
        dxu = np.vstack([0.8 * dist * np.cos(heading), 3.0 * dist * np.sin(heading)])
        dxu[0] = np.clip(dxu[0], -0.15, 0.15)
        out.append((dxu, x.copy()))
        safe = cert(dxu, x)
        x = x + 0.033 * np.vstack([safe[0] * np.cos(x[2]), safe[0] * np.sin(x[2]), safe[1]])
    return out


def _time(fn, work) -> tuple[float, list[np.ndarray]]:
    outputs = []
    t0 = time.perf_counter()
    for dxu, x in work:
        outputs.append(fn(dxu, x))
    return (time.perf_counter() - t0) / len(work), outputs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=400, help="calls per size (default 400)")
    args = parser.parse_args(argv)
    baseline = make_baseline()
    if baseline is None:
        print("cvxopt is not installed: skipping the testbed (cvxopt) column")
    print(f"{'N':>4} {'osqp ms':>9} {'cvxopt ms':>10} {'ratio':>7} {'max viol':>10} {'target':>7}")
    ok = True
    for n in SIZES:
        work = _workload(n, args.calls, seed=n)
        cert = create_uni_barrier_certificate_with_boundary(
            safety_radius=SAFETY_RADIUS,
            barrier_gain=GAIN,
            projection_distance=PROJ,
            velocity_magnitude_limit=LIMIT,
            boundary_points=BOUNDARY,
        )
        cert(*work[0])  # set-up outside the timing
        cert.stats.reset()
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            t_osqp, outputs = _time(cert, work)
        # Every certified command of the timed run, against every row of the QP.
        viol = max(_max_violation(out, x) for out, (_, x) in zip(outputs, work, strict=True))
        if viol > 1e-6:
            ok = False
        line = f"{n:>4} {t_osqp * 1e3:>9.3f}"
        if baseline is not None:
            t_base, _ = _time(baseline, work[::4])
            ratio = t_base / t_osqp
            target = TARGETS.get(n)
            met = "" if target is None else ("ok" if ratio >= target else f"<{target:g}x")
            if target is not None and ratio < target:
                ok = False
            line += f" {t_base * 1e3:>10.3f} {ratio:>6.1f}x {viol:>10.2e} {met:>7}"
        else:
            line += f" {'-':>10} {'-':>7} {viol:>10.2e} {'-':>7}"
        print(line)
    print("all constraints met and targets reached" if ok else "FAILED: see the table")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
