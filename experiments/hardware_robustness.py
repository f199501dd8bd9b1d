"""Robustness of the three safety modes on the shim's GTernal hardware model (a study, not CI).

APF only (``apf``), the centralized barrier certificate (``cbf``) and each planet's own
certificate (``cbf-local``) on Sc. 1 (circle, N = 8) and Sc. 2 (N = 6, 16), on the hardware
model of :mod:`robotarium_shim._sim.hardware` varied **one factor at a time** around its defaults
(the full grid is 4 x 4 x 3 settings; one factor at a time is 1 + 3 + 3 + 3):

- gain sigma {0, 5, 10, 20} %: ``gain_sigma_v = gain_sigma_w = s`` with the couplings scaled
  in proportion to their defaults (``coupling_sigma_wv = 2 s``, ``coupling_sigma_vw = 0.1 s``);
- command latency {0, 1, 2, 4} iterations (the tracker's latency stays at its default);
- pose noise {0, 2, 5} mm (``pose_noise_xy``; ``pose_noise_theta`` = 5 rad/m of it);

plus the exact simulator as a reference. ``compute_time = 0`` (no loop stretch: that depends on
a script's computation on the testbed and is measured by ``rps-pivot verify --hardware``). Per
run: the too-close steps (true poses), the smallest collision-centre distance, the coverage and
k_stop. The safety break point of a mode on a factor is the smallest value tried at which some
run has a too-close step; the completion break point the smallest at which some run covers
under 99 % within the iteration cap ("holds" when none does).

    python experiments/hardware_robustness.py --out runs/hardware-robustness [--seeds 2]
        [--cases sc1-circle,sc2-n6,sc2-n16] [--max-iterations 4000] [--jobs 2]

Writes ``table.md`` (per case, mode and setting; break points), ``table.csv``,
``robustness.png`` and the run records in ``runs/`` into ``--out`` (staged: complete or absent).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotarium_shim._sim.hardware import GTernalModel
from rps_pivot.studies.compare import comparison_specs, run_all
from rps_pivot.studies.compare_cases import MODES, sc1_case, sc2_case
from rps_pivot.studies.report import staged_folder

COLLISION = 0.135
COVERAGE_TARGET = 0.99
GAINS = (0.0, 0.05, 0.10, 0.20)
LATENCIES = (0, 1, 2, 4)
NOISES = (0.0, 0.002, 0.005)
CASES = {"sc1-circle": sc1_case("circle"), "sc2-n6": sc2_case(6), "sc2-n16": sc2_case(16)}


@dataclass(frozen=True)
class Setting:
    """One point of the study: a factor, its value and the hardware model (None: exact)."""

    factor: str
    value: float
    model: GTernalModel | None

    @property
    def label(self) -> str:
        if self.factor in ("exact", "default"):
            return self.factor
        unit = {"gain": "%", "latency": "it", "noise": "mm"}[self.factor]
        scale = {"gain": 100, "latency": 1, "noise": 1000}[self.factor]
        return f"{self.factor}{self.value * scale:g}{unit}"


def settings(base: GTernalModel | None = None) -> list[Setting]:
    """The exact reference, the default, and each factor varied alone around the default."""
    base = base or GTernalModel(compute_time=0.0)
    out = [Setting("exact", 0.0, None), Setting("default", 0.0, base)]
    for s in GAINS:
        if s != base.gain_sigma_v:
            out.append(Setting("gain", s, gain_model(base, s)))
    for k in LATENCIES:
        if k != base.command_latency:
            out.append(Setting("latency", k, base.replace(command_latency=k)))
    for n in NOISES:
        if n != base.pose_noise_xy:
            out.append(Setting("noise", n, noise_model(base, n)))
    return out


def gain_model(base: GTernalModel, sigma: float) -> GTernalModel:
    """Gain errors of sigma ``sigma`` on v and w, couplings in proportion to the defaults."""
    return base.replace(
        gain_sigma_v=sigma,
        gain_sigma_w=sigma,
        coupling_sigma_wv=2.0 * sigma,
        coupling_sigma_vw=0.1 * sigma,
    )


def noise_model(base: GTernalModel, sigma: float) -> GTernalModel:
    """Tracking noise of ``sigma`` m per axis and 5 rad/m of it on the heading."""
    return base.replace(pose_noise_xy=sigma, pose_noise_theta=5.0 * sigma)


def default_value(factor: str, base: GTernalModel) -> float:
    return {
        "gain": base.gain_sigma_v,
        "latency": base.command_latency,
        "noise": base.pose_noise_xy,
    }[factor]


def run_study(cases, seeds, max_iterations, jobs, modes=MODES) -> list[dict]:
    """Every (setting, case, mode, seed) run; one row per run."""
    specs, where = [], {}
    for st in settings():
        batch = comparison_specs(
            cases,
            seeds,
            max_iterations,
            modes=modes,
            hardware=st.model,
            variant=st.label,
        )
        specs.extend(batch)
        where.update({s.id: st for s in batch})
    outcomes = run_all(specs, jobs)
    rows = []
    for spec in specs:
        s = outcomes[spec.id].record["summary"]
        st = where[spec.id]
        rows.append(
            {
                "case": spec.case.label,
                "mode": spec.safety,
                "seed": spec.seed,
                "setting": st.label,
                "factor": st.factor,
                "value": st.value,
                "too_close_steps": int(s.get("too_close_steps") or 0),
                "too_close_pairs": int(s.get("too_close_pairs") or 0),
                "min_distance": s.get("min_collision_distance"),
                "coverage": s.get("coverage"),
                "k_stop": s.get("k_stop"),
                "record": outcomes[spec.id].record,
            }
        )
    return rows


def aggregate(rows: list[dict]) -> list[dict]:
    """Per (case, mode, setting): too-close steps (mean), min distance, coverage, k_stop."""
    out = []
    keys = sorted({(r["case"], r["mode"], r["setting"]) for r in rows}, key=_order(rows))
    for case, mode, setting in keys:
        sel = [r for r in rows if (r["case"], r["mode"], r["setting"]) == (case, mode, setting)]
        ks = [r["k_stop"] for r in sel if r["k_stop"] is not None]
        dists = [r["min_distance"] for r in sel if r["min_distance"] is not None]
        covs = [r["coverage"] for r in sel if r["coverage"] is not None]
        out.append(
            {
                "case": case,
                "mode": mode,
                "setting": setting,
                "factor": sel[0]["factor"],
                "value": sel[0]["value"],
                "runs": len(sel),
                "too_close_steps": float(np.mean([r["too_close_steps"] for r in sel])),
                "runs_too_close": sum(r["too_close_steps"] > 0 for r in sel),
                "min_distance": min(dists) if dists else None,
                "coverage_min": min(covs) if covs else None,
                "k_stop_mean": float(np.mean(ks)) if ks else None,
                "k_stop_missing": len(sel) - len(ks),
            }
        )
    return out


def _order(rows):
    labels = [s.label for s in settings()]
    cases = list(dict.fromkeys(r["case"] for r in rows))

    def key(k):
        case, mode, setting = k
        return (cases.index(case), MODES.index(mode), labels.index(setting))

    return key


def unsafe(row: dict) -> bool:
    """A setting breaks a mode's safety when some run has a too-close step."""
    return row["runs_too_close"] > 0


def incomplete(row: dict) -> bool:
    """A setting breaks a mode's completion when some run covers under 99 % within the cap."""
    cov = row["coverage_min"]
    return cov is None or cov < COVERAGE_TARGET


def break_points(table: list[dict], broken=unsafe, base: GTernalModel | None = None) -> dict:
    """Per (mode, factor): the smallest value tried that ``broken`` holds for on any case."""
    base = base or GTernalModel(compute_time=0.0)
    out = {}
    modes = list(dict.fromkeys(r["mode"] for r in table))
    for mode in modes:
        for factor in ("gain", "latency", "noise"):
            values = {}
            for r in table:
                if r["mode"] != mode:
                    continue
                if r["factor"] == factor:
                    values.setdefault(r["value"], []).append(broken(r))
                elif r["factor"] == "default":
                    values.setdefault(default_value(factor, base), []).append(broken(r))
            bad = sorted(v for v, b in values.items() if any(b))
            out[(mode, factor)] = bad[0] if bad else None
    return out


def fmt_value(factor: str, v: float) -> str:
    if factor == "gain":
        return f"{100 * v:g} %"
    if factor == "latency":
        return f"{v:g} it"
    return f"{1000 * v:g} mm"


def markdown(table: list[dict], seeds, max_iterations) -> str:
    lines = [
        "# Safety modes on the GTernal hardware model",
        "",
        f"{len(seeds)} seed(s) per setting (the hardware draw is the seed), iteration cap "
        f"{max_iterations}; one factor varied at a time around the default model "
        "(compute_time = 0). Too-close: steps with a pair of collision centres within 0.135 m "
        "(true poses); min dist: the smallest collision-centre distance over the runs; "
        "coverage: the smallest share of the spill cleaned; k_stop: mean over the runs that "
        "reached it (missing: runs that did not).",
        "",
        "| case | mode | setting | too-close steps (mean) | runs too close | min dist (m) | "
        "coverage min | k_stop mean (missing) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        cov = "-" if r["coverage_min"] is None else f"{100 * r['coverage_min']:.2f} %"
        md = "-" if r["min_distance"] is None else f"{r['min_distance']:.3f}"
        ks = "-" if r["k_stop_mean"] is None else f"{r['k_stop_mean']:.0f}"
        lines.append(
            f"| {r['case']} | {r['mode']} | {r['setting']} | {r['too_close_steps']:.1f} | "
            f"{r['runs_too_close']}/{r['runs']} | {md} | {cov} | {ks} ({r['k_stop_missing']}) |"
        )
    for title, test in (
        ("safety: the smallest value with a too-close step", unsafe),
        ("completion: the smallest value with a coverage under 99 % within the cap", incomplete),
    ):
        points = break_points(table, test)
        lines += [
            "",
            f"## Break points ({title})",
            "",
            "| mode | gain sigma | command latency | pose noise |",
            "|---|---|---|---|",
        ]
        for mode in dict.fromkeys(m for m, _ in points):
            cells = []
            for factor in ("gain", "latency", "noise"):
                v = points[(mode, factor)]
                cells.append("holds" if v is None else f"breaks at {fmt_value(factor, v)}")
            lines.append(f"| {mode} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(table: list[dict], path: Path, base: GTernalModel | None = None) -> None:
    """Smallest collision-centre distance per mode against each factor (all cases)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rps_pivot.studies.compare_cases import MODE_COLOURS, MODE_NAMES

    base = base or GTernalModel(compute_time=0.0)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharey=True)
    for ax, factor in zip(axes, ("gain", "latency", "noise"), strict=True):
        for mode in dict.fromkeys(r["mode"] for r in table):
            pts = {}
            for r in table:
                if r["mode"] != mode or r["min_distance"] is None:
                    continue
                if r["factor"] == factor:
                    v = r["value"]
                elif r["factor"] == "default":
                    v = default_value(factor, base)
                else:
                    continue
                pts[v] = min(pts.get(v, math.inf), r["min_distance"])
            xs = sorted(pts)
            scale = {"gain": 100, "latency": 1, "noise": 1000}[factor]
            ax.plot(
                [x * scale for x in xs],
                [pts[x] for x in xs],
                "o-",
                color=MODE_COLOURS[mode],
                label=MODE_NAMES[mode],
            )
        ax.axhline(COLLISION, color="k", ls="--", lw=1)
        ax.set_xlabel(
            {
                "gain": "gain sigma (%)",
                "latency": "command latency (iterations)",
                "noise": "pose noise (mm)",
            }[factor]
        )
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("smallest collision-centre distance (m)")
    axes[0].legend(fontsize=8)
    fig.suptitle("too close below the dashed line (0.135 m)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/hardware-robustness")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--max-iterations", type=int, default=4000)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    names = [c.strip() for c in args.cases.split(",")]
    unknown = [c for c in names if c not in CASES]
    if unknown or args.seeds < 1 or args.max_iterations < 2 or args.jobs < 1:
        print(
            f"hardware_robustness: error: bad --cases {unknown} (expected {sorted(CASES)}), "
            "--seeds/--jobs >= 1 or --max-iterations >= 2",
            file=sys.stderr,
        )
        return 2
    modes = tuple(m.strip() for m in args.modes.split(","))
    seeds = list(range(args.seeds))
    rows = run_study([CASES[c] for c in names], seeds, args.max_iterations, args.jobs, modes)
    table = aggregate(rows)
    from rps_pivot.studies.sweep_records import write_record

    with staged_folder(args.out, args.force) as tmp:
        for r in rows:
            write_record(tmp, r["record"])
        (tmp / "table.md").write_text(markdown(table, seeds, args.max_iterations))
        with open(tmp / "table.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(table[0]))
            w.writeheader()
            w.writerows(table)
        figure(table, tmp / "robustness.png")
    print((Path(args.out) / "table.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
