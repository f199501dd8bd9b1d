"""Scenario speed: steps per second of Sc. 2 at N = 16 (cbf, headless), and Table I wall time.

Run ``python benchmarks/scenario.py [--steps K] [--seeds S] [--skip-table]``.

Printed against baselines measured in the same process:

* the bare loop (Robotarium stepping with the unicycle barrier certificate, no coverage), which
  bounds what the mission can reach on this machine;
* real time on the testbed (1 / TIME_STEP = 30.3 steps/s).

Target: at least 500 steps/s for the mission at N = 16.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rps_pivot.scenarios import TABLE_I, run_local, scenario_config


def bare_loop_steps_per_second(n: int, steps: int) -> float:
    """Robotarium + barrier certificate alone, driving robots round a circle."""
    from robotarium_shim import alias
    from robotarium_shim.settings import use_settings

    alias.install()
    import rps.robotarium as robotarium
    from rps.utilities.barrier_certificates import create_uni_barrier_certificate_with_boundary

    with use_settings(arena="paper", fast=True, show_figure=False):
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
        ic = np.vstack([0.9 * np.cos(angles), 0.9 * np.sin(angles), angles + np.pi / 2])
        r = robotarium.Robotarium(
            number_of_robots=n, initial_conditions=ic, skip_initialization=True
        )
        certify = create_uni_barrier_certificate_with_boundary()
        ids = np.arange(n)
        t0 = time.perf_counter()
        for _ in range(steps):
            x = r.get_poses()
            dxu = np.vstack([np.full(n, 0.075), np.full(n, 0.075 / 0.9)])
            r.set_velocities(ids, certify(dxu, x))
            r.step()
        return steps / (time.perf_counter() - t0)


def mission_steps_per_second(n: int, steps: int, seed: int = 0) -> tuple[float, int]:
    """Sc. 2 mission loop (coverage, sensing, controllers, certificate, metrics)."""
    config = scenario_config("sc2", n_robots=n, seed=seed, max_iterations=steps)
    result = run_local(config)
    return float(result.summary["steps_per_second"]), int(result.summary["iterations"])


def table_wall_time(seeds: int) -> tuple[float, dict[int, list[int | None]]]:
    """Wall time of the four Table I cases x ``seeds`` seeds, run one after the other."""
    k_stop: dict[int, list[int | None]] = {}
    t0 = time.perf_counter()
    for n in TABLE_I:
        for seed in range(seeds):
            res = run_local(scenario_config("sc2", n_robots=n, seed=seed))
            k_stop.setdefault(n, []).append(res.summary["k_stop"])
    return time.perf_counter() - t0, k_stop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="iterations timed (default 600)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per Table I case")
    parser.add_argument("--skip-table", action="store_true", help="only the N = 16 speed")
    args = parser.parse_args()

    bare = bare_loop_steps_per_second(16, args.steps)
    mission, iters = mission_steps_per_second(16, args.steps)
    real_time = 1.0 / 0.033
    print(f"bare Robotarium + certificate, N=16: {bare:8.1f} steps/s")
    print(f"Sc. 2 mission, N=16, cbf, headless : {mission:8.1f} steps/s ({iters} iterations)")
    print(f"  ratio to the bare loop           : {mission / bare:8.2f}")
    print(f"  ratio to testbed real time       : {mission / real_time:8.1f}x")
    print(f"  target 500 steps/s               : {'met' if mission >= 500 else 'NOT met'}")
    if not args.skip_table:
        wall, k_stop = table_wall_time(args.seeds)
        print(f"Table I, 4 cases x {args.seeds} seeds, sequential: {wall:.1f} s")
        for n, ks in k_stop.items():
            done = [k for k in ks if k is not None]
            mean = f"{np.mean(done):.0f}" if done else "-"
            print(f"  N={n:2d}: k_stop {ks} (mean {mean}; paper {TABLE_I[n]['k_stop']})")


if __name__ == "__main__":
    main()
