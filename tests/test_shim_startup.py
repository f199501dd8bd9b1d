"""The start-up drive against the public simulator's recorded start-up times.

``tests/data/golden/startup.json`` (see ``PROVENANCE.md`` there): for fixed initial-condition sets,
the iteration at which the testbed's drive from the chargers first had every robot at its pose,
over five draws, capped at 6,000. The shim draws from its own generator, so the test compares
distributions: how many draws reach (within two) and whether the reached ranges overlap.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from robotarium_shim._sim.startup import startup_iterations

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden" / "startup.json").read_text())
CAP = 6000
SEEDS = range(5)


def _draws(name: str, seeds=SEEDS) -> list[int | None]:
    ic = np.array(GOLDEN[name]["initial_conditions"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return [startup_iterations(ic, seed, CAP) for seed in seeds]


def _compare(name: str) -> None:
    recorded = list(GOLDEN[name]["iterations_by_seed"].values())
    ours = _draws(name)
    reached = [k for k in ours if k is not None]
    theirs = [k for k in recorded if k is not None]
    assert abs(len(reached) - len(theirs)) <= 2, (ours, recorded)
    if reached and theirs:
        assert min(reached) <= max(theirs) and min(theirs) <= max(reached), (ours, recorded)


def test_sc1_bundle_goals_are_reached_near_the_recorded_range():
    # The fast CI check: two draws of the Sc. 1 set, each reached within twice the recorded
    # range (630-1,256 on the testbed); the full five-draw comparison is marked slow.
    recorded = [k for k in GOLDEN["sc1_bundle_8"]["iterations_by_seed"].values() if k]
    for k in _draws("sc1_bundle_8", seeds=(1, 2)):
        assert k is not None and min(recorded) / 2 <= k <= 2 * max(recorded)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        "sc1_bundle_8",
        "sc2_n16_bundle_16",
        "sc5_bundle_4",
        "ring16_r0.8",
        "pair_0.22_apart",
        "grid16_0.6x0.4",
    ],
)
def test_recorded_start_up_distribution(name):
    _compare(name)


def test_startup_iterations_is_reproducible_and_capped():
    ic = np.array([[-0.3, 0.3], [0.0, 0.0], [0.0, np.pi]])
    first = startup_iterations(ic, seed=3, limit=CAP)
    assert first is not None and first == startup_iterations(ic, seed=3, limit=CAP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        assert startup_iterations(ic, seed=3, limit=first - 1) is None
    with pytest.raises(ValueError, match="3xN"):
        startup_iterations(np.zeros((2, 2)))
