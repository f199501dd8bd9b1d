"""Sc. 1 of the paper: adaptiveness to packing shapes (Fig. 4, Fig. 5).

An eight-robot team (pivot "1" at the centroid, seven planets starting at random) covers one
packing of the given shape in Situation I (the spill fills the packing). Run it on the local
simulator as a testbed script:

    python -m robotarium_shim experiments/sc1_shapes.py --arena paper --fast --no-figure \
        -- --shape square --n 8 --out runs/sc1-square

It writes ``summary.json``, ``series.npz``, ``trajectories.png`` (one panel of Fig. 4),
``area.png`` and ``snapshots.png`` (Fig. 5) into the output folder.
"""

import argparse
from pathlib import Path

import numpy as np
import rps.robotarium as robotarium

from rps_pivot.mission.api import load_rps
from rps_pivot.mission.loop import CoverageMission
from rps_pivot.model.config import SAFETY_MODES, SHAPES
from rps_pivot.studies.plotting import fig5_snapshots, save_figure, save_run_figures
from rps_pivot.studies.scenarios import (
    active_arena,
    add_experiment_arguments,
    default_packing_radius,
    scenario_config,
)

parser = argparse.ArgumentParser(description="Sc. 1: coverage of one packing shape")
parser.add_argument("--shape", choices=SHAPES, default="circle")
parser.add_argument("--n", type=int, default=8, help="robots, pivot included")
parser.add_argument("--safety", choices=SAFETY_MODES, default="cbf")
parser.add_argument(
    "--radius", type=float, help="packing circumradius, m (default: fits the arena)"
)
parser.add_argument("--snapshot-every", type=int, default=250)
add_experiment_arguments(parser, "runs/sc1-<shape>-n<N>", max_iterations=12000)
args = parser.parse_args()

arena = active_arena(robotarium)
radius = args.radius if args.radius is not None else default_packing_radius(arena)

config = scenario_config(
    "sc1",
    n_robots=args.n,
    shape=args.shape,
    safety=args.safety,
    seed=args.seed,
    max_iterations=args.max_iterations,
    arena=arena,
    packing_radius=radius,
    # the square's sides axis-aligned, as drawn in Fig. 4
    packing_heading=np.pi / 4 if args.shape == "square" else 0.0,
)
api = load_rps()
mission = CoverageMission(config, api=api, show_figure=True, snapshot_every=args.snapshot_every)
r = mission.make_robotarium(sim_in_real_time=True)
result = mission.run(r)
r.debug()

out = Path(args.out or f"runs/sc1-{args.shape}-n{args.n}")
result.save(out)
save_run_figures(result, out)
if result.snapshots:
    last = result.summary["k_stop"] or result.summary["iterations"] - 1
    save_figure(fig5_snapshots(result, np.linspace(0, last, 4).astype(int)), out / "snapshots.png")
print(f"Sc. 1 {args.shape}: k_stop={result.summary['k_stop']} saved to {out}")
