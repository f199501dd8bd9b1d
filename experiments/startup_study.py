"""Start-up study: does the testbed's start-up drive reach each bundle scenario's start poses?

    python experiments/startup_study.py [--seeds 10] [--limit 27000] [--jobs 2] [--out FILE.md]

For every scenario of :data:`rps_pivot.testbed.presets.BUNDLE_SCENARIOS` it lays out the mission's
start poses (``CoverageMission.initial_conditions``: the pivot on the first packing's centre, the
planets on a wide lattice within r_comm of it) and times the shim's copy of the testbed's
start-up drive (``robotarium_shim._sim.startup.startup_iterations``: charger draw, hybrid pose
controller, certificate, deadlock waypoints) over ``--seeds`` charger draws, given up at
``--limit`` iterations (the testbed's 900 s). Prints a Markdown table: spacing of the poses,
their farthest planet from the pivot against r_comm, draws reached and the iteration range.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from robotarium_shim._sim import alias

alias.install()

from robotarium_shim._sim.startup import startup_iterations  # noqa: E402
from rps_pivot.mission.loop import CoverageMission  # noqa: E402
from rps_pivot.testbed.presets import BUNDLE_SCENARIOS, testbed_config  # noqa: E402


def start_poses(scenario: str, overrides: dict) -> tuple[np.ndarray, float]:
    """The mission's initial conditions (3, N) and its r_comm."""
    mission = CoverageMission(testbed_config(scenario, **overrides))
    return mission.initial_conditions, mission.r_comm


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="charger draws (default 10)")
    parser.add_argument("--limit", type=int, default=27_000, help="give up after (default 27000)")
    parser.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--only", nargs="*", help="labels to run (default: all)")
    parser.add_argument("--out", help="also write the table to this Markdown file")
    args = parser.parse_args(argv)
    rows = [
        "| scenario | N | min spacing m | farthest planet m (r_comm) | reached | iterations "
        "min / median / max |",
        "|---|---|---|---|---|---|",
    ]
    print("\n".join(rows), flush=True)
    timed: dict[bytes, list] = {}  # scenarios with the same start poses are timed once
    for label, scenario, overrides in BUNDLE_SCENARIOS:
        if args.only and label not in args.only:
            continue
        ic, r_comm = start_poses(scenario, overrides)
        gap = np.hypot(*(ic[:2, :, None] - ic[:2, None, :]))
        np.fill_diagonal(gap, np.inf)
        far = float(np.hypot(*(ic[:2, 1:] - ic[:2, :1])).max())
        t0 = time.perf_counter()
        key = ic.tobytes()
        if key not in timed:
            timed[key] = Parallel(n_jobs=args.jobs)(
                delayed(startup_iterations)(ic, seed=s, limit=args.limit) for s in range(args.seeds)
            )
        its = timed[key]
        done = sorted(i for i in its if i is not None)
        spread = f"{done[0]} / {int(np.median(done))} / {done[-1]}" if done else "-"
        row = (
            f"| {label} | {ic.shape[1]} | {gap.min():.2f} | {far:.2f} ({r_comm:.2f}) | "
            f"{len(done)}/{args.seeds} | {spread} |"
        )
        rows.append(row)
        print(row, f"<!-- {time.perf_counter() - t0:.0f} s -->", flush=True)
    if args.out:
        Path(args.out).write_text("\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
