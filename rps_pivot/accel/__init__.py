"""Optional compiled kernels for local runs: the same results as the numpy code they replace.

With numba installed (``pip install "rps-pivot[fast]"``), :func:`sweep_kernel` gives a compiled
body of :meth:`SpillWorld.sweep <rps_pivot.model.world.SpillWorld.sweep>` (the coverage model,
the largest share of a step), which :func:`rps_pivot.studies.scenarios.run_local` puts on the
mission's world. It reproduces the numpy arithmetic operation for operation, so a run gives the
same floats with or without it (``tests/test_accel.py``). Testbed bundles never use it (the
testbed has no numba): they run the numpy code. ``RPS_PIVOT_ACCEL=0`` turns it off.
"""

from __future__ import annotations

import functools
import os

from rps_pivot.model.world import SweepKernel

__all__ = ["ENV_VAR", "sweep_kernel"]

#: environment variable: 0/false/no/off turns the kernels off, 1/true/yes/on (default) on
ENV_VAR = "RPS_PIVOT_ACCEL"
_ON, _OFF = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def sweep_kernel() -> SweepKernel | None:
    """The compiled sweep kernel, or None when numba is missing or ``RPS_PIVOT_ACCEL`` is off.

    Raises
    ------
    ValueError
        ``RPS_PIVOT_ACCEL`` is set to something other than a boolean word.
    """
    raw = os.environ.get(ENV_VAR, "1").strip().lower()
    if raw not in _ON + _OFF:
        raise ValueError(f"{ENV_VAR}={raw!r} is not a boolean; expected one of {_ON + _OFF}")
    return _compiled_sweep() if raw in _ON else None


@functools.cache
def _compiled_sweep() -> SweepKernel | None:
    try:
        import numba
    except ImportError:
        return None
    from .sweep import _core, kernel_of

    # compiled on the first call; cache=True keeps the machine code next to the module
    return kernel_of(numba.njit(cache=True, nogil=True)(_core))
