"""The per-step fast paths give the same floats as the plain formulas, bit for bit.

``limit_wheels`` scales from ``wheel_speeds``, which forms 2 v and base omega once, and the
si -> uni maps rotate with one shared helper: each is checked here against the formula it
replaces, on random commands with NaN, inf, signed zeros, huge values and commands placed on
the wheel cap.
"""

from __future__ import annotations

import warnings

import numpy as np

from robotarium_shim.utilities.transformations import (
    create_si_to_uni_dynamics,
    create_si_to_uni_dynamics_with_backwards_motion,
    create_si_to_uni_mapping,
)
from rps_pivot.mission.commands import WHEEL_MARGIN, limit_wheels

SPECIALS = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e308, -1e308, 5e-324, 0.2, -3.6])


def _commands(rng: np.random.Generator, n: int, specials: bool) -> np.ndarray:
    dxu = np.vstack([rng.uniform(-0.25, 0.25, n), rng.uniform(-4.0, 4.0, n)])
    if specials:
        hit = rng.random(dxu.shape) < 0.2
        dxu[hit] = rng.choice(SPECIALS, int(hit.sum()))
    return dxu


def _limit_wheels_reference(dxu, max_wheel, wheel_radius, base):
    v, w = dxu
    wheels = np.vstack(
        [
            (1 / (2 * wheel_radius)) * (2 * v - base * w),
            (1 / (2 * wheel_radius)) * (2 * v + base * w),
        ]
    )
    peak = np.abs(wheels).max(axis=0)
    cap = WHEEL_MARGIN * max_wheel
    return dxu * np.where(peak > cap, cap / np.maximum(peak, 1e-300), 1.0)[None, :]


def test_limit_wheels_matches_the_wheel_formula_bit_for_bit():
    rng = np.random.default_rng(12)
    limits = (12.5, 0.016, 0.11)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # inf - inf in the reference
        for k in range(3000):
            dxu = _commands(rng, int(rng.integers(1, 20)), specials=k % 2 == 0)
            if k % 3 == 0:  # a command on the cap, within an ulp or two
                j, cap = int(rng.integers(dxu.shape[1])), WHEEL_MARGIN * limits[0]
                step = rng.choice([0.0, 1e-16, -1e-16, 2e-16])
                dxu[1, j] = (2 * dxu[0, j] - cap * 2 * limits[1]) / limits[2] * (1 + step)
            got = limit_wheels(dxu, *limits)
            want = _limit_wheels_reference(dxu, *limits)
            assert got.tobytes() == want.tobytes(), dxu
            assert got is not dxu


def test_si_to_uni_maps_match_their_formulas_bit_for_bit():
    rng = np.random.default_rng(5)
    ell, k, limit = 0.03, 0.7, 2.0
    mapping, _ = create_si_to_uni_mapping(projection_distance=ell)
    forward_only = create_si_to_uni_dynamics(k, limit)
    backwards = create_si_to_uni_dynamics_with_backwards_motion(k, limit)
    for _ in range(500):
        n = int(rng.integers(1, 20))
        d = rng.normal(0.0, 0.2, (2, n))
        d[rng.random(d.shape) < 0.1] = -0.0
        x = rng.uniform(-3.5, 3.5, (3, n))
        c, s = np.cos(x[2]), np.sin(x[2])
        fwd, left = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        assert mapping(d, x).tobytes() == np.vstack([fwd, left / ell]).tobytes()
        turn = np.arctan2(left, fwd)
        want = np.vstack([k * fwd, limit * turn / (np.pi / 2.0)])
        assert forward_only(d, x).tobytes() == want.tobytes()
        rev = fwd < 0
        turn = np.arctan2(np.where(rev, -left, left), np.where(rev, -fwd, fwd))
        want = np.vstack([k * fwd, limit * turn / (np.pi / 2.0)])
        assert backwards(d, x).tobytes() == want.tobytes()
