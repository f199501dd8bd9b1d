"""Scenario speed: steps per second of Sc. 2 at N = 16 and 50 (cbf, headless), Table I wall time.

Run ``python benchmarks/scenario.py [--n N ...] [--steps K] [--seeds S] [--table] [--phases]
[--profile P]``.

Printed against baselines measured in the same process:

* the bare loop: Robotarium stepping with the unicycle barrier certificate and nothing else
  (no coverage, sensing or controllers), *replaying the mission's own poses*: each step the
  robots are put where the mission had them and driven with the mission's recorded motion, so
  the certificate sees the same close pairs (active pair constraints) as in the mission, not a
  spread-out ring. It bounds what the mission can reach on this machine, and the ratio to it
  does not depend on how busy the machine is;
* real time on the testbed (1 / TIME_STEP = 30.3 steps/s).

Targets: at least 1500 steps/s for the mission at N = 16 and 400 at N = 50 (absolute, so the
load average and the ratio to the bare loop are printed beside them: on a busy machine the
ratio is the measure). Both loops are timed ``--repeat`` times, interleaved; the best of each
is used.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from rps_pivot.studies.scenarios import TABLE_I, run_local, scenario_config

#: steps/s the mission must reach, by team size
TARGETS = {16: 1500.0, 50: 400.0}
DT = 0.033


def replay_velocities(poses: np.ndarray) -> np.ndarray:
    """Unicycle commands (K - 1, 2, N) that move ``poses`` (K, 3, N) from step to step."""
    step = np.diff(poses.astype(float), axis=0)
    th = poses[:-1, 2].astype(float)
    v = (step[:, 0] * np.cos(th) + step[:, 1] * np.sin(th)) / DT
    w = np.angle(np.exp(1j * step[:, 2])) / DT
    return np.stack([v, w], axis=1)


def bare_loop_steps_per_second(poses: np.ndarray) -> float:
    """Steps/s of the Robotarium + barrier certificate alone, replaying ``poses`` (K, 3, N)."""
    from robotarium_shim._sim import alias
    from robotarium_shim._sim.settings import use_settings

    alias.install()
    import rps.robotarium as robotarium
    from rps.utilities.barrier_certificates import create_uni_barrier_certificate_with_boundary

    poses = np.asarray(poses, float)
    n = poses.shape[2]
    dxu_all = replay_velocities(poses)
    with use_settings(arena="paper", fast=True, show_figure=False):
        r = robotarium.Robotarium(
            number_of_robots=n, initial_conditions=poses[0].copy(), skip_initialization=True
        )
        certify = create_uni_barrier_certificate_with_boundary()
        ids = np.arange(n)
        t0 = time.perf_counter()
        for k in range(dxu_all.shape[0]):
            r.poses[:] = poses[k]  # where the mission had them
            x = r.get_poses()
            r.set_velocities(ids, certify(dxu_all[k], x))
            r.step()
        wall = time.perf_counter() - t0
    return dxu_all.shape[0] / wall


def close_pairs(poses: np.ndarray, within: float = 0.25) -> float:
    """Mean number of robot pairs closer than ``within`` per step of ``poses`` (K, 3, N)."""
    xy = poses[:, :2, :]
    gap = np.hypot(*(xy[:, :, :, None] - xy[:, :, None, :]).transpose(1, 0, 2, 3))
    iu = np.triu_indices(poses.shape[2], 1)
    return float((gap[:, iu[0], iu[1]] < within).sum(axis=1).mean())


def mission_run(n: int, steps: int, seed: int = 0, profile: str = "improved"):
    """Sc. 2 mission loop (coverage, sensing, controllers, certificate, metrics)."""
    config = scenario_config("sc2", n_robots=n, seed=seed, max_iterations=steps, profile=profile)
    return run_local(config)


PHASES = ("record", "operator", "sense", "decide", "certify", "actuate")


def phase_times(n: int, steps: int, profile: str) -> dict[str, float]:
    """Microseconds per step of each phase of ``CoverageMission`` (and of its largest parts),
    from ``perf_counter`` timers around them in one mission run (the timers cost a little)."""
    from rps_pivot.mission.loop import CoverageMission
    from rps_pivot.model import control
    from rps_pivot.model.sensing import ObservationBuilder
    from rps_pivot.model.world import SpillWorld

    spent: dict[str, float] = {}
    patched = [(CoverageMission, name, name) for name in PHASES] + [
        (SpillWorld, "sweep", "  sweep (in record)"),
        (ObservationBuilder, "build", "  observations (in sense)"),
        (control, "perceive", "  perception (in decide)"),
    ]

    def timed(f, key):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0

        return call

    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in patched]
    try:
        for owner, name, key in patched:
            setattr(owner, name, timed(getattr(owner, name), key))
        iters = int(mission_run(n, steps, profile=profile).summary["iterations"])
    finally:
        for owner, name, f in originals:
            setattr(owner, name, f)
    order = [key for _, _, key in patched]
    return {key: 1e6 * spent.get(key, 0.0) / iters for key in order}


def table_wall_time(seeds: int) -> tuple[float, dict[int, list[int | None]]]:
    """Wall time of the four Table I cases x ``seeds`` seeds, run one after the other."""
    k_stop: dict[int, list[int | None]] = {}
    t0 = time.perf_counter()
    for n in TABLE_I:
        for seed in range(seeds):
            res = run_local(scenario_config("sc2", n_robots=n, seed=seed))
            k_stop.setdefault(n, []).append(res.summary["k_stop"])
    return time.perf_counter() - t0, k_stop


def speed(n: int, steps: int, repeat: int, profile: str) -> dict:
    """The mission's and the bare loop's best steps/s at ``n`` robots, and the close pairs."""
    mission_run(n, 30, profile=profile)  # imports and caches warm
    best_mission, best_bare, pairs = 0.0, 0.0, 0.0
    for _ in range(repeat):
        res = mission_run(n, steps, profile=profile)
        best_mission = max(best_mission, float(res.summary["steps_per_second"]))
        poses = res.series["poses"]
        pairs = close_pairs(poses)
        best_bare = max(best_bare, bare_loop_steps_per_second(poses))
    return {"mission": best_mission, "bare": best_bare, "pairs": pairs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600, help="iterations timed (default 600)")
    parser.add_argument("--n", type=int, nargs="+", default=[16, 50], help="robots (16 50)")
    parser.add_argument("--profile", default="improved", help="controller profile (default)")
    parser.add_argument("--repeat", type=int, default=3, help="interleaved repetitions")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per Table I case")
    parser.add_argument("--table", action="store_true", help="also time Table I sequentially")
    parser.add_argument("--phases", action="store_true", help="also print us per step by phase")
    args = parser.parse_args()
    if any(n < 2 for n in args.n):
        parser.error(f"--n must be at least 2 (a pivot and a planet), got {args.n}")

    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    got = {n: speed(n, args.steps, args.repeat, args.profile) for n in args.n}
    print("load average after : {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print(f"Sc. 2 mission, cbf, headless, {args.profile}, {args.steps} iterations timed:")
    print("   N  mission steps/s  bare loop steps/s  ratio  pairs < 0.25 m  target")
    for n, g in got.items():
        target = TARGETS.get(n)
        verdict = (
            "-"
            if target is None
            else f"{target:.0f}: " + ("met" if g["mission"] >= target else "NOT met")
        )
        speeds = f"{g['mission']:15.1f}  {g['bare']:17.1f}  {g['mission'] / g['bare']:5.2f}"
        print(f"  {n:2d}  {speeds}  {g['pairs']:14.2f}  {verdict}")
    print(f"  (testbed real time: {1.0 / DT:.1f} steps/s)")
    for n in args.n if args.phases else ():
        print(f"us per step by phase (N={n}, {args.steps} iterations, timers included):")
        for key, us in phase_times(n, args.steps, args.profile).items():
            print(f"  {key:26s} {us:7.1f}")
    if args.table:
        wall, k_stop = table_wall_time(args.seeds)
        print(f"Table I, 4 cases x {args.seeds} seeds, sequential: {wall:.1f} s")
        for n, ks in k_stop.items():
            done = [k for k in ks if k is not None]
            mean = f"{np.mean(done):.0f}" if done else "-"
            print(f"  N={n:2d}: k_stop {ks} (mean {mean}; paper {TABLE_I[n]['k_stop']})")


if __name__ == "__main__":
    main()
