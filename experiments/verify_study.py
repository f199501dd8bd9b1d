"""Verify study: every bundle scenario through ``rps-pivot verify`` over several charger draws.

    python experiments/verify_study.py --out FOLDER [--starts 10] [--seed 0] [--solver testbed]
                                       [--jobs 2] [--only LABEL ...]

For every scenario of :data:`rps_pivot.testbed.presets.BUNDLE_SCENARIOS` it writes the bundle
(``FOLDER/<label>.py``, as ``rps-pivot bundle`` does), runs
:func:`rps_pivot.testbed.verify.verify_script`
on it over ``--starts`` draws, saves the report (``FOLDER/<label>.verify.txt``) and prints one
Markdown row: start-up iterations (max over the draws that reach their initial conditions,
and on how many draws the drive never does), too-close pair-counts, out-of-bounds and actuator
steps (worst start), failed QPs of the mission's certificate, the minimum coverage and the
worst verdict. The table is also
written to ``FOLDER/verify_table.md``. CPU heavy: one full run per start and scenario.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rps_pivot.testbed.bundle import write_bundle
from rps_pivot.testbed.presets import BUNDLE_SCENARIOS, testbed_config
from rps_pivot.testbed.verify import NEVER_REACHES, verify_script

HEADER = [
    "| bundle | starts | start-up it. (max) | too-close (worst) | out-of-bounds (worst) | "
    "actuator (worst) | QP failures (worst) | coverage (min) | rejected starts | verdict |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def _worst(values) -> str:
    known = [v for v in values if v is not None]
    return str(max(known)) if known else "-"


def table_row(label: str, result) -> str:
    """The study's Markdown row for one :class:`~rps_pivot.testbed.verify.Verification`."""
    starts = result.starts
    never = sum(any(NEVER_REACHES in r for r in s.reasons) for s in starts)
    startup = _worst(s.count("startup_iterations") for s in starts)
    if never:
        startup += f"; never on {never}"
    covs = [s.coverage for s in starts if s.coverage is not None]
    cov = f"{100 * min(covs):.2f}%" if covs else "-"
    return (
        f"| {label} | {len(starts)} | {startup} | {_worst(s.count('too_close') for s in starts)} "
        f"| {_worst(s.count('out_of_bounds') for s in starts)} "
        f"| {_worst(s.count('actuator') for s in starts)} "
        f"| {_worst(s.summary.get('qp_failures') for s in starts)} | {cov} "
        f"| {sum(not s.accepted for s in starts)} | {result.worst} |"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for the bundles and reports")
    parser.add_argument("--starts", type=int, default=10, help="charger draws (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    parser.add_argument("--solver", default="testbed", help="osqp or testbed (default testbed)")
    parser.add_argument("--jobs", type=int, default=2, help="starts at once (default 2)")
    parser.add_argument("--only", nargs="*", help="labels to run (default: all)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(HEADER)
    print("\n".join(rows), flush=True)
    for label, scenario, overrides in BUNDLE_SCENARIOS:
        if args.only and label not in args.only:
            continue
        script = out / f"{label}.py"
        flags = " ".join(f"--{k.replace('n_robots', 'n')} {v}" for k, v in overrides.items())
        write_bundle(
            testbed_config(scenario, **overrides),
            script,
            scenario=scenario,
            command=f"rps-pivot bundle {scenario} {flags} -o {script.name}".replace("  ", " "),
            force=True,
        )
        t0 = time.perf_counter()
        result = verify_script(
            script, starts=args.starts, seed=args.seed, solver=args.solver, jobs=args.jobs
        )
        (out / f"{label}.verify.txt").write_text("\n".join(result.lines()) + "\n")
        row = table_row(label, result)
        rows.append(row)
        print(row, f"<!-- {time.perf_counter() - t0:.0f} s -->", flush=True)
        (out / "verify_table.md").write_text("\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
