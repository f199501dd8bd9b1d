"""Sweep throughput: the same batch of runs with 1 worker and with 2 workers, in one process.

    python benchmarks/sweep.py [--runs 8] [--n 6] [--iterations 800] [--workers 2] [--repeat 2]
    python benchmarks/sweep.py --table1 [--workers 2]


Both passes go through :func:`rps_pivot.studies.sweep.run_sweep` end to end (job building, worker
processes, atomic record writes, aggregation) into fresh temporary folders. The 1-worker pass
runs in-process and is the baseline; the first 2-worker pass includes starting the loky pool.
The target is a speed-up of at least 1.8x with 2 workers on 2 cores.

The runs are capped by ``--iterations`` below the scenario's k_stop, so every job has the same
length and the batch balances. All passes must give identical per-run summaries (wall-clock
fields aside). The passes are interleaved ``--repeat`` times; each repeat's ratio is printed
(the first with a cold pool, later ones reuse joblib's worker pool) and the verdict uses the best
wall time of each, which damps other load on the machine (the load average is printed: a ratio
measured on a busy machine means little).

``--table1`` instead times the packaged ``table1_sweep`` (Table I: 4 N x 10 seeds, 40 runs,
default profile) end to end with ``--workers`` workers, as ``rps-pivot sweep table1_sweep
--jobs 2`` runs it; target: at most 45 s wall on 2 cores (absolute: read it with the load
average printed beside it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from rps_pivot.studies.sweep import WALL_CLOCK_FIELDS, run_sweep
from rps_pivot.studies.sweep_spec import load_spec, parse_spec

TARGET = 1.8
TABLE1_TARGET_SECONDS = 45.0


def table1_wall(workers: int) -> int:
    """Time the packaged Table I sweep end to end; 0 if within the target."""
    spec = load_spec("table1_sweep")
    print(f"table1_sweep: {len(spec.jobs())} runs, {workers} workers, {os.cpu_count()} cores")
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        report = run_sweep(spec, Path(tmp) / "table1", jobs=workers, progress=False)
        wall = time.perf_counter() - t0
        runs = [json.loads(p.read_text()) for p in (Path(tmp) / "table1" / "runs").glob("*.json")]
    print("load average after : {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    busy = sum(d["summary"]["wall_seconds"] for d in runs)
    print(f"{report.line()}")
    print(f"wall {wall:.1f} s (target <= {TABLE1_TARGET_SECONDS:.0f} s)")
    print(f"sum of the runs' own wall times: {busy:.1f} s")
    return 0 if not report.failed and wall <= TABLE1_TARGET_SECONDS else 1


def _summaries(out: Path) -> dict[str, dict]:
    docs = {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}
    return {
        k: {m: v for m, v in d["summary"].items() if m not in WALL_CLOCK_FIELDS}
        for k, d in docs.items()
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs in the batch (seeds 0..runs-1)")
    parser.add_argument("--n", type=int, default=6, help="robots per run (sc2)")
    parser.add_argument("--iterations", type=int, default=800, help="iterations per run")
    parser.add_argument("--workers", type=int, default=2, help="workers of the parallel pass")
    parser.add_argument("--repeat", type=int, default=2, help="interleaved repetitions")
    parser.add_argument("--table1", action="store_true", help="time the Table I sweep instead")
    args = parser.parse_args(argv)
    if args.table1:
        return table1_wall(args.workers)

    spec = parse_spec(
        {
            "sweep": {
                "scenario": "sc2",
                "seeds": args.runs,
                "base": {"n_robots": args.n, "max_iterations": args.iterations},
            }
        },
        name="bench",
    )
    print(
        f"batch: {args.runs} sc2 runs, N={args.n}, {args.iterations} iterations each; "
        f"{os.cpu_count()} cores"
    )
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    walls: dict[int, list[float]] = {1: [], args.workers: []}
    summaries = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for workers in (1, args.workers):
                out = Path(tmp) / f"r{rep}-w{workers}"
                t0 = time.perf_counter()
                report = run_sweep(spec, out, jobs=workers, progress=False)
                walls[workers].append(time.perf_counter() - t0)
                if report.failed or report.computed != args.runs:
                    print(f"benchmark failed: {report.line()}", file=sys.stderr)
                    return 1
                summaries[rep, workers] = _summaries(out)
                print(f"repeat {rep}: {workers} worker(s): {walls[workers][-1]:7.2f} s")
    for rep in range(args.repeat):
        ratio = walls[1][rep] / walls[args.workers][rep]
        note = " (cold pool: includes starting the workers)" if rep == 0 else " (warm pool)"
        print(f"repeat {rep}: speed-up {ratio:.2f}x{note}")
    best = {w: min(t) for w, t in walls.items()}
    print("load average after: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    print(f"best wall: 1 worker {best[1]:.2f} s, {args.workers} workers {best[args.workers]:.2f} s")
    ratio = best[1] / best[args.workers]
    first = next(iter(summaries.values()))
    same = all(v == first for v in summaries.values())
    print(f"speed-up with {args.workers} workers: {ratio:.2f}x (target >= {TARGET}x)")
    print(f"per-run summaries identical across passes: {same}")
    return 0 if same and ratio >= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
