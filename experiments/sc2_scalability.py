"""Sc. 2 of the paper: scalability with the team size (Fig. 7, Fig. 9a-c, Table I).

A team of N robots (N = 2, 6, 11 or 16 in the paper; the pivot "1" at the centroid) covers the
circular packing in Situation I. Run it on the local simulator as a testbed script:

    python -m robotarium_shim experiments/sc2_scalability.py --arena paper --fast --no-figure \
        -- --n 11 --out runs/sc2-n11

It writes ``summary.json``, ``series.npz``, ``trajectories.png``, ``area.png`` and ``fig9abc.png``
into the output folder and prints k_stop and the distance traveled next to Table I.
"""

import argparse
from pathlib import Path

import rps.robotarium as robotarium

from rps_pivot.mission.api import load_rps
from rps_pivot.mission.loop import CoverageMission
from rps_pivot.model.config import SAFETY_MODES
from rps_pivot.studies.plotting import fig9abc, save_figure, save_run_figures
from rps_pivot.studies.scenarios import (
    TABLE_I,
    active_arena,
    add_experiment_arguments,
    default_packing_radius,
    scenario_config,
)

parser = argparse.ArgumentParser(description="Sc. 2: coverage of the circular packing by N robots")
parser.add_argument("--n", type=int, default=6, help="robots, pivot included")
parser.add_argument("--safety", choices=SAFETY_MODES, default="cbf")
parser.add_argument(
    "--radius", type=float, help="packing circumradius, m (default: fits the arena)"
)
add_experiment_arguments(parser, "runs/sc2-n<N>", max_iterations=12000)
args = parser.parse_args()

arena = active_arena(robotarium)
radius = args.radius if args.radius is not None else default_packing_radius(arena)

config = scenario_config(
    "sc2",
    n_robots=args.n,
    safety=args.safety,
    seed=args.seed,
    max_iterations=args.max_iterations,
    arena=arena,
    packing_radius=radius,
)
api = load_rps()
mission = CoverageMission(config, api=api, show_figure=True)
r = mission.make_robotarium(sim_in_real_time=True)
result = mission.run(r)
r.debug()

out = Path(args.out or f"runs/sc2-n{args.n}")
result.save(out)
save_run_figures(result, out)
save_figure(fig9abc({args.n: result}), out / "fig9abc.png")
s = result.summary
paper = TABLE_I.get(args.n)
print(
    f"Sc. 2 N={args.n}: k_stop={s['k_stop']} distance to k_stop={s['distance_to_k_stop']} m"
    + (f" (Table I: k_stop={paper['k_stop']} distance={paper['distance']} m)" if paper else "")
)
