"""Table I of the paper from the reproduction's runs: k_stop and distance per team size.

Per N and parameter profile, :func:`table1_rows` gives n/mean/std of k_stop and of the distance
traveled up to it over the barrier-certified Sc. 2 runs, the completions and the area-rate
bound; :func:`table1_markdown` writes the table with the computed comparison of the trends with
the paper's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rps_pivot.model.metrics import STOP_FRACTION

from .compare_cases import Case, sc2_case
from .report import fmt_mean_std, markdown_table

#: the share of A(0) removed at k_stop
STOP_AREA = 1.0 - STOP_FRACTION


TABLE1_HEADER = (
    "N",
    "runs",
    "completed",
    "k_stop (ours)",
    "k_stop (paper)",
    "ours / paper",
    "area-rate bound",
    "ours / bound",
    "distance to k_stop, m (ours)",
    "distance, m (paper)",
)


#: one line per profile for the report: which of the project's extensions it uses
PROFILE_LINES = {
    "paper": "`paper`: the strict reading: speed V/d in States 3 and 4, only Fig. 3's transitions, "
    "eq. 17 as written (no gap), eq. 12 without a slide, cleaning only in States 3 and 4, no "
    "operator action; the pivot ends a packing from its planets' radio reports.",
    "improved": "`improved` (default): the project's extensions `capacity_speed` (up to "
    "`capacity_target` x V of spill swept per second, faster over partly clean strips), "
    "`clean_while_deploying`, `state_2_3_transitions`, `spacing_gap`, `gather_slide`, "
    "`obstacle_slide`; no operator action either (the options `operator_rounds`, "
    "`operator_end`, `operator_stall`, `operator_revisit` are off, counted when used).",
}


def sc2_profile_case(n_robots: int, profile: str) -> Case:
    """Sc. 2 with ``n_robots`` in a profile (``improved`` is the default case of Sc. 2)."""
    if profile == "improved":
        return sc2_case(n_robots)
    return Case(f"sc2-n{n_robots}-{profile}", "sc2", (("n_robots", n_robots), ("profile", profile)))


def table1_rows(
    records: Sequence[Mapping[str, Any]], sizes: Sequence[int], profile: str = "improved"
) -> list[dict]:
    """Per N: n/mean/std of k_stop and distance_to_k_stop over the barrier-certified sc2 runs
    of ``profile``, their completion count and the area-rate bound 0.99 A / (n_planets V dt)."""
    from .scenarios import TABLE_I
    from .sweep_records import describe

    rows = []
    for n in sizes:
        label = sc2_profile_case(n, profile).label
        group = [r for r in records if r["case"] == label and r["safety"] == "cbf"]
        row: dict[str, Any] = {"profile": profile, "n_robots": n, "n_runs": len(group)}
        row["completed_n"] = sum(bool(r["summary"].get("completed")) for r in group)
        bounds = [
            STOP_AREA * r["summary"]["a0"] / ((n - 1) * r["summary"]["capacity_per_step"])
            for r in group
            if r["summary"].get("capacity_per_step")
        ]
        row["bound_k_stop"] = float(np.mean(bounds)) if bounds else None
        for key in ("k_stop", "distance_to_k_stop"):
            # distance up to k_stop: only the runs that reached k_stop
            vals = [
                float(r["summary"][key]) for r in group if r["summary"].get("k_stop") is not None
            ]
            d = describe(vals)
            row.update({f"{key}_n": d["n"], f"{key}_mean": d["mean"], f"{key}_std": d["std"]})
        paper = TABLE_I.get(n, {})
        row["paper_k_stop"] = paper.get("k_stop")
        row["paper_distance"] = paper.get("distance")
        rows.append(row)
    return rows


def _trend(values: Sequence[float]) -> str:
    diffs = np.diff(np.asarray(values, dtype=float))
    if diffs.size == 0 or np.isnan(diffs).any():
        return "undetermined"
    if (diffs > 0).all():
        return "rises"
    if (diffs < 0).all():
        return "falls"
    return "is not monotonic"


def table1_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """Table I in Markdown with a computed comparison of the trends with N."""
    cells = []
    for r in rows:
        n = r["n_runs"]
        ks = fmt_mean_std(r["k_stop_mean"], r["k_stop_std"], 0)
        if r["k_stop_n"] != n:
            ks += f" ({r['k_stop_n']}/{n} reached 1%)"
        ratio = (
            f"{r['k_stop_mean'] / r['paper_k_stop']:.2f}"
            if r["paper_k_stop"] and r["k_stop_n"]
            else "—"
        )
        dist = fmt_mean_std(r["distance_to_k_stop_mean"], r["distance_to_k_stop_std"], 2)
        bound = r.get("bound_k_stop")
        cells.append(
            [
                r["n_robots"],
                n,
                f"{r.get('completed_n', 0)}/{n}",
                ks,
                r["paper_k_stop"] if r["paper_k_stop"] is not None else "—",
                ratio,
                f"{bound:.0f}" if bound else "—",
                f"{r['k_stop_mean'] / bound:.2f}" if bound and r["k_stop_n"] else "—",
                dist,
                r["paper_distance"] if r["paper_distance"] is not None else "—",
            ]
        )
    with_paper = [r for r in rows if r["paper_k_stop"] is not None]
    notes = []
    if len(with_paper) >= 2:
        for key, paper_key, what in (
            ("k_stop_mean", "paper_k_stop", "k_stop"),
            ("distance_to_k_stop_mean", "paper_distance", "the distance traveled"),
        ):
            ours = _trend([r[key] for r in with_paper])
            theirs = _trend([r[paper_key] for r in with_paper])
            agree = "as in the paper" if ours == theirs else f"while in the paper it {theirs}"
            notes.append(f"With N, {what} {ours} here, {agree}.")
    text = markdown_table(TABLE1_HEADER, cells)
    text += (
        "\nThe area-rate bound is the fewest iterations in which the planets can clean 99% of "
        "A(0) at full processing capacity, 0.99 A(0) / (n_planets V dt). The paper's distance "
        "column is not consistent with a single speed bound (see docs/paper.md), so compare it "
        "by trend, not by value. " + " ".join(notes) + "\n"
    )
    return text
