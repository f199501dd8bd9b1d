"""Sc. 3, 4 and 5 of the paper: coverage failure, abrupt obstacle, sequential coverage.

- ``--scenario sc3``: robot 4 loses its coverage ability at k = 500 and regains it at k = 1500;
  the same run without the fault is made for comparison (Figs. 9d-e).
- ``--scenario sc3-mobility``: a robot stops at k = 500 and stays as an obstacle.
- ``--scenario sc4``: a wall segment appears inside the packing at k = 1300, seen only by the
  distance sensors (Figs. 6c-d).
- ``--scenario sc5``: a spill larger than one packing, partitioned into circular packings on a
  hexagonal lattice and covered one after the other, the pivot herding the planets (Fig. 8).

Run it on the local simulator as a testbed script (the paper arena is 3 m x 3 m)::

    python -m robotarium_shim experiments/sc345_robustness.py --arena paper --fast \
        --no-figure -- --scenario sc4 --out runs/sc4
"""

import argparse
from pathlib import Path

import rps.robotarium as robotarium

from rps_pivot.mission.api import load_rps
from rps_pivot.mission.loop import CoverageMission
from rps_pivot.studies.plotting import fig6cd, fig8, fig9de, save_figure, save_run_figures
from rps_pivot.studies.scenarios import active_arena, add_experiment_arguments, scenario_config

parser = argparse.ArgumentParser(description="Sc. 3-5: faults, obstacle, sequential coverage")
parser.add_argument("--scenario", choices=("sc3", "sc3-mobility", "sc4", "sc5"), default="sc3")
add_experiment_arguments(parser, "runs/<scenario>", max_iterations=None)
args = parser.parse_args()

if active_arena(robotarium) != "paper":
    raise SystemExit("these presets are laid out for the paper arena: run with --arena paper")
api = load_rps()
overrides = {"seed": args.seed}
if args.max_iterations is not None:
    overrides["max_iterations"] = args.max_iterations


def run(**extra):
    """One mission on a fresh Robotarium; returns the result."""
    mission = CoverageMission(
        scenario_config(args.scenario, **overrides, **extra),
        api=api,
        show_figure=True,
        snapshot_every=100,
    )
    r = mission.make_robotarium(sim_in_real_time=True)
    result = mission.run(r)
    r.debug()
    return result


result = run()
out = Path(args.out or f"runs/{args.scenario}")
result.save(out)
save_run_figures(result, out)
if args.scenario == "sc3":
    nominal = run(faults=())
    nominal.save(out / "without-failure")
    save_figure(fig9de(result, nominal), out / "fig9de.png")
elif args.scenario == "sc4":
    save_figure(fig6cd(result), out / "fig6cd.png")
elif args.scenario == "sc5":
    save_figure(fig8(result), out / "fig8.png")
s = result.summary
print(
    f"{args.scenario}: completed={s['completed']} k_stop={s['k_stop']} "
    f"covered={s['covered_fraction']:.3f} too_close={s['too_close_steps']} saved to {out}"
)
