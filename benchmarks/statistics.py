"""The statistics contract: record the reference, or re-run it and compare (docs/DEVELOPING.md).

    python benchmarks/statistics.py compare [--only sc2[,sc1]] [--profile paper] [--seeds K]
                                            [--jobs 2] [--reference FILE]
    python benchmarks/statistics.py record [--only ...] [--profile ...] [--jobs 2] [--reference F]
    python benchmarks/statistics.py show [--reference FILE]

``compare`` re-runs the reference's groups (the first K seeds of each with ``--seeds K``) and
prints, per group (preset/shape/N/profile) and metric, the reference's mean +- SE beside the new
one, z and a flag; then the pass rule's verdict. Exit code 0: passed; 1: failed (a hard failure,
or more flags than chance explains); 2: bad input. ``record`` re-records the reference
(``benchmarks/reference/statistics.json``) atomically; with ``--only``/``--profile`` it replaces
just those groups' runs and keeps the rest. A change that moves the statistics re-records the
reference in the same commit, with the comparison's table in its message. ``show`` prints the
reference's headline per group (completion, mean k_stop, k_converge, operator actions).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rps_pivot.studies import statistics as st
from rps_pivot.studies.cmdline import positive_int, show_progress

REFERENCE = st.REFERENCE


def _names(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of names, got {text!r}")
    return names


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (
        ("compare", "re-run the reference's groups and compare with it"),
        ("record", "re-record the reference (only the groups selected)"),
    ):
        p = sub.add_parser(name, help=text, description=text)
        p.add_argument("--only", type=_names, metavar="PRESET[,PRESET]", help="these presets")
        p.add_argument("--profile", type=_names, metavar="NAME[,NAME]", help="these profiles")
        p.add_argument("--seeds", type=positive_int, metavar="K", help="the first K seeds")
        p.add_argument("--jobs", type=positive_int, default=2, metavar="N", help="workers (2)")
        p.add_argument("--reference", type=Path, default=REFERENCE, metavar="FILE")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
    show = sub.add_parser("show", help="the reference's headline per group")
    show.add_argument("--reference", type=Path, default=REFERENCE, metavar="FILE")
    return parser


def _run(args: argparse.Namespace) -> tuple[list[dict], dict[str, str], float]:
    from tqdm import tqdm

    jobs = st.reference_jobs(args.seeds, args.only, args.profile)
    start = time.perf_counter()
    bar = tqdm(total=len(jobs), unit="run", file=sys.stderr, disable=not show_progress(args.quiet))
    with bar:
        rows, failed = st.run_rows(jobs, args.jobs, progress=lambda: bar.update(1))
    return rows, failed, time.perf_counter() - start


def record(args: argparse.Namespace) -> int:
    keep, history = [], []
    if (args.only or args.profile or args.seeds) and args.reference.exists():
        old, meta = st.read_reference(args.reference)
        history = meta.get("history", [])
        selected = {st.job_key(*pj) for pj in st.reference_jobs(None, args.only, args.profile)}
        keep = [r for r in old if st.key_of(r) not in selected]
    where = st.environment()  # before the runs: the tree they run, not one edited meanwhile
    rows, failed, seconds = _run(args)
    for jid, error in failed.items():
        print(f"failed: {jid}: {error}", file=sys.stderr)
    if failed:
        print(
            f"record: {len(failed)} runs failed; {args.reference} left as it was", file=sys.stderr
        )
        return 1
    entry = {
        **where,
        "runs": len(rows),
        "only": args.only,
        "profile": args.profile,
        "seeds": args.seeds,
        "jobs": args.jobs,
        "wall_seconds": round(seconds, 1),
    }
    metadata = {**entry, "history": [*history, entry]}
    path = st.write_reference(args.reference, keep + rows, metadata)
    print(f"record: {len(rows)} runs in {seconds:.0f} s -> {path} ({path.stat().st_size} bytes)")
    return 0


def compare(args: argparse.Namespace) -> int:
    from rps_pivot.studies import statistics_compare as sc

    reference, meta = st.read_reference(args.reference)
    st.check_covered(reference, st.reference_jobs(args.seeds, args.only, args.profile))
    rows, failed, seconds = _run(args)
    result = sc.compare(reference, rows, failed=failed)
    print(
        f"reference: {args.reference} (commit {meta.get('commit', '?')}, {meta.get('date', '?')})"
    )
    print(f"new: {len(rows)} runs in {seconds:.0f} s on {args.jobs} workers")
    print(result.table())
    return 0 if result.passed else 1


def show(args: argparse.Namespace) -> int:
    from rps_pivot.studies.statistics_compare import headline

    rows, meta = st.read_reference(args.reference)
    print(
        f"reference: {args.reference} (commit {meta.get('commit', '?')}, {meta.get('date', '?')})"
    )
    print(headline(rows))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"record": record, "compare": compare, "show": show}[args.command](args)
    except ValueError as exc:
        print(f"statistics: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
