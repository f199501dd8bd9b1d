"""Peak memory of a large run: Sc. 2 with N = 50 on the paper arena, no start-up drive.

    python benchmarks/memory.py [--n 50] [--iterations 1500] [--no-tracemalloc]

Prints the peak of Python-level allocations during the run (``tracemalloc``, numpy arrays
included) and the process's peak resident set (``resource.getrusage`` maxrss, imports and
interpreter included). Target: both under 1 GB.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc

from rps_pivot.studies.scenarios import run_local, scenario_config

TARGET_BYTES = 1 << 30


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=50, help="robots (default 50)")
    parser.add_argument("--iterations", type=int, default=1500, help="iteration cap")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-tracemalloc", action="store_true", help="only maxrss (tracemalloc slows the run)"
    )
    args = parser.parse_args(argv)

    config = scenario_config(
        "sc2", n_robots=args.n, seed=args.seed, max_iterations=args.iterations, arena="paper"
    )
    if not args.no_tracemalloc:
        tracemalloc.start()
    t0 = time.perf_counter()
    result = run_local(config)  # skip_initialization: no start-up drive
    wall = time.perf_counter() - t0
    peak = None
    if not args.no_tracemalloc:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    # ru_maxrss is in kilobytes on Linux, bytes on macOS
    scale = 1 if sys.platform == "darwin" else 1024
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale
    s = result.summary
    print(
        f"Sc. 2, N={args.n}, paper arena, seed {args.seed}: {s['iterations']} iterations in "
        f"{wall:.1f} s (k_stop {s['k_stop']}, completed {s['completed']})"
    )
    if peak is not None:
        print(f"peak traced allocations (tracemalloc): {peak / 2**20:8.1f} MiB")
    print(f"peak resident set (maxrss)           : {rss / 2**20:8.1f} MiB")
    worst = max(rss, peak or 0)
    print(f"target < 1 GiB: {'met' if worst < TARGET_BYTES else 'NOT met'}")
    return 0 if worst < TARGET_BYTES else 1


if __name__ == "__main__":
    sys.exit(main())
