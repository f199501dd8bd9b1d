"""Time per call of the OSQP unicycle barrier certificate (with boundary) against the testbed's QP.

The baseline is the testbed's own solver on the same formulation, in the same process: the shim's
``solver="testbed"`` certificate (dense rows in the testbed's order, ``cvxopt.solvers.qp`` at
reltol = feastol = 1e-2, at most 50 iterations). Its rows are assembled with vectorised numpy,
which is faster than the testbed's pair-by-pair loop, so the ratios are if anything low.
Targets: >= 20x at N = 16 and >= 10x at N = 6, on the median process CPU time per call of each
column (the OSQP column includes its occasional re-setups in the run); mean wall times are
printed too. Every OSQP solution of the timed run
is checked against every row of the QP.

Run: ``python benchmarks/barrier.py [--calls K]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from robotarium_shim._sim.settings import use_settings
from robotarium_shim.utilities.barrier_certificates import (
    create_uni_barrier_certificate_with_boundary,
    testbed_rows,
)
from robotarium_shim.utilities.misc import generate_random_poses

SIZES = (2, 6, 11, 16, 20, 50)
TARGETS = {6: 10.0, 16: 20.0}
SAFETY_RADIUS = 0.12
GAIN = 150.0
PROJ = 0.03
LIMIT = 0.2
BOUNDARY = np.array([-1.6, 1.6, -1.0, 1.0])


def _certificate(solver: str):
    with use_settings(solver=solver):
        return create_uni_barrier_certificate_with_boundary(
            safety_radius=SAFETY_RADIUS,
            barrier_gain=GAIN,
            projection_distance=PROJ,
            velocity_magnitude_limit=LIMIT,
            boundary_points=BOUNDARY,
        )


def make_baseline():
    """The testbed's certificate (cvxopt at its settings), or None without cvxopt."""
    try:
        import cvxopt  # noqa: F401
    except ImportError:
        return None
    return _certificate("testbed")


def _map(dxu: np.ndarray, x: np.ndarray):
    c, s = np.cos(x[2]), np.sin(x[2])
    points = x[:2] + PROJ * np.vstack([c, s])
    dxi = np.vstack([c * dxu[0] - PROJ * s * dxu[1], s * dxu[0] + PROJ * c * dxu[1]])
    return points, dxi


def _max_violation(dxu_safe: np.ndarray, x: np.ndarray) -> float:
    """Largest violation of any QP row by the certified command, in units of the row norm."""
    points, v = _map(dxu_safe, x)
    A, b = testbed_rows(points, SAFETY_RADIUS + 2 * PROJ, GAIN, LIMIT, BOUNDARY)
    viol = (A @ v.T.reshape(-1) - b) / np.maximum(np.linalg.norm(A, axis=1), 1e-12)
    return float(np.max(viol))


def _workload(n: int, calls: int, seed: int):
    """A closed-loop run, as a script uses the certificate: robots at random spaced poses drive
    to a random permutation of those positions (unicycle position controller, certified,
    Euler-integrated with dt = 0.033). Returns the (dxu, x) of every call."""
    gen = np.random.default_rng(seed)
    spacing = 0.3 if n <= 30 else 0.25
    x = generate_random_poses(n, spacing=spacing, width=2.8, height=1.6, rng=gen)
    goals = x[:2, gen.permutation(n)]
    cert = _certificate("osqp")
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


def _time(fn, work) -> tuple[float, float, list[np.ndarray]]:
    """CPU time per call (s, median over ``work``), mean wall time per call (s), the outputs.

    Per-call process CPU time, for both columns alike: on a busy machine the scheduler pauses
    this process for 10-20 ms at a time, which wall time would charge mostly to the longer
    cvxopt calls. The mean wall time is printed beside it for reference.
    """
    outputs = []
    cpu = np.empty(len(work))
    w0 = time.perf_counter()
    for k, (dxu, x) in enumerate(work):
        t0 = time.process_time()
        outputs.append(fn(dxu, x))
        cpu[k] = time.process_time() - t0
    wall = (time.perf_counter() - w0) / len(work)
    return float(np.median(cpu)), wall, outputs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=400, help="calls per size (default 400)")
    args = parser.parse_args(argv)
    baseline = make_baseline()
    if baseline is None:
        print("cvxopt is not installed: skipping the testbed (cvxopt) column")
    print("CPU ms per call (median) and wall ms per call (mean), OSQP vs the testbed's cvxopt QP")
    print(
        f"{'N':>4} {'osqp cpu':>9} {'tb cpu':>9} {'ratio':>7} {'osqp wall':>10} {'tb wall':>9} "
        f"{'wall ratio':>10} {'max viol':>10} {'target':>7}"
    )
    ok = True
    for n in SIZES:
        work = _workload(n, args.calls, seed=n)
        cert = _certificate("osqp")
        cert(*work[0])  # set-up outside the timing
        cert.stats.reset()
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            t_osqp, w_osqp, outputs = _time(cert, work)
        # Every certified command of the timed run, against every row of the QP.
        viol = max(_max_violation(out, x) for out, (_, x) in zip(outputs, work, strict=True))
        if viol > 1e-6:
            ok = False
        line = f"{n:>4} {t_osqp * 1e3:>9.3f}"
        if baseline is not None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                t_base, w_base, _ = _time(baseline, work[::4])
            ratio = t_base / t_osqp
            target = TARGETS.get(n)
            met = "" if target is None else ("ok" if ratio >= target else f"<{target:g}x")
            if target is not None and ratio < target:
                ok = False
            line += (
                f" {t_base * 1e3:>9.3f} {ratio:>6.1f}x {w_osqp * 1e3:>10.3f} {w_base * 1e3:>9.3f} "
                f"{w_base / w_osqp:>9.1f}x {viol:>10.2e} {met:>7}"
            )
        else:
            line += f" {'-':>9} {'-':>7} {w_osqp * 1e3:>10.3f} {'-':>9} {'-':>10} {viol:>10.2e}"
        print(line)
    print("all constraints met and targets reached" if ok else "FAILED: see the table")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
