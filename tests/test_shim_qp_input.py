"""The shim's ``_solve_qp`` rejects bad input with a ValueError naming it (both solvers)."""

from __future__ import annotations

import numpy as np
import pytest

from robotarium_shim._sim.settings import use_settings
from robotarium_shim.utilities.barrier_certificates import _solve_qp


@pytest.mark.parametrize("solver", ["osqp", "testbed"])
def test_nan_in_the_nominal_velocities_is_named(solver):
    # a NaN vhat left the exact solver a least-distance problem without rows (5 x 0)
    if solver == "testbed":
        pytest.importorskip("cvxopt")
    with use_settings(solver=solver), pytest.raises(ValueError, match="vhat must be finite"):
        _solve_qp(2, np.full(4, np.nan), np.eye(4), np.ones(4))
    with use_settings(solver=solver), pytest.raises(ValueError, match="b must be finite"):
        _solve_qp(2, np.zeros(4), np.eye(4), np.array([1.0, np.nan, 1.0, 1.0]))
    with use_settings(solver=solver), pytest.raises(ValueError, match="A must be finite"):
        _solve_qp(2, np.zeros(4), np.full((4, 4), np.inf), np.ones(4))


@pytest.mark.parametrize("solver", ["osqp", "testbed"])
def test_rows_of_the_wrong_width_or_count_are_named(solver):
    if solver == "testbed":
        pytest.importorskip("cvxopt")
    with use_settings(solver=solver), pytest.raises(ValueError, match=r"expected \(rows, 2\*N\)"):
        _solve_qp(2, np.ones(4), np.eye(3), np.ones(3))
    with use_settings(solver=solver), pytest.raises(ValueError, match="4 rows but b has 3"):
        _solve_qp(2, np.ones(4), np.eye(4), np.ones(3))
    with use_settings(solver=solver):  # the same QP, well formed: the projection on v <= 1/2
        v = _solve_qp(2, np.ones(4), np.eye(4), np.full(4, 0.5))
    np.testing.assert_allclose(v, np.full((2, 2), 0.5), atol=1e-3 if solver == "testbed" else 1e-12)
