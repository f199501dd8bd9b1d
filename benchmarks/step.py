"""Simulator steps per second: 20 robots, headless, with the unicycle barrier certificate.

Each loop iteration is what a testbed script does: ``get_poses``, a nominal command, the
certificate (``create_uni_barrier_certificate_with_boundary``), ``set_velocities``, ``step``.
The baseline is plain stepping (the same loop without the certificate) in the same process;
the printed ratio is certified steps/s divided by plain steps/s (how much of the plain
stepping rate survives the QP).

Run: ``python benchmarks/step.py [--steps K] [--robots N]``.
"""

from __future__ import annotations

import argparse
import time

import matplotlib

matplotlib.use("Agg")

import numpy as np

from robotarium_shim._sim.settings import use_settings
from robotarium_shim.robotarium import Robotarium


def _robotarium(n: int) -> Robotarium:
    side = int(np.ceil(np.sqrt(n * 1.6)))
    xs, ys = np.meshgrid(np.linspace(-1.2, 1.2, side), np.linspace(-0.7, 0.7, side))
    ic = np.vstack([xs.ravel()[:n], ys.ravel()[:n], np.linspace(-np.pi, np.pi, n)])
    return Robotarium(
        number_of_robots=n,
        initial_conditions=ic,
        show_figure=False,
        sim_in_real_time=False,
        skip_initialization=True,
    )


def _rate(n: int, steps: int, certificate) -> float:
    r = _robotarium(n)
    ids = np.arange(n)
    rng = np.random.default_rng(0)
    nominal = np.vstack([rng.uniform(0.05, 0.2, n), rng.uniform(-1.0, 1.0, n)])
    # Warm up (solver set-up, first-call costs) outside the timed loop.
    for _ in range(5):
        x = r.get_poses()
        dxu = nominal if certificate is None else certificate(nominal.copy(), x)
        r.set_velocities(ids, dxu)
        r.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        x = r.get_poses()
        dxu = nominal if certificate is None else certificate(nominal.copy(), x)
        r.set_velocities(ids, dxu)
        r.step()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--robots", type=int, default=20)
    args = parser.parse_args()
    if args.steps < 1 or not 2 <= args.robots <= 50:
        parser.error(f"--steps={args.steps} must be >= 1 and --robots={args.robots} in 2..50")
    from robotarium_shim.utilities.barrier_certificates import (
        create_uni_barrier_certificate_with_boundary,
    )

    with use_settings(fast=True, show_figure=False):
        plain = _rate(args.robots, args.steps, None)
        cert = _rate(args.robots, args.steps, create_uni_barrier_certificate_with_boundary())
    print(f"robots: {args.robots}, steps timed: {args.steps}")
    print(f"plain stepping (baseline):        {plain:10.1f} steps/s")
    print(f"with uni barrier cert + boundary: {cert:10.1f} steps/s")
    print(f"ratio certified / plain:          {cert / plain:10.4f}")
    print(f"real-time factor (certified):     {cert * Robotarium.TIME_STEP:10.1f}x")


if __name__ == "__main__":
    main()
