"""Optional compiled kernels for local runs: the same results as the numpy code they replace.

With numba installed (``pip install "rps-pivot[fast]"``), compiled bodies replace the largest
shares of a step; :func:`rps_pivot.studies.scenarios.run_local` hands them to
:meth:`CoverageMission.use_kernels <rps_pivot.mission.loop.CoverageMission.use_kernels>`
(:func:`kernels` gives them all):

* :func:`sweep_kernel`: :meth:`SpillWorld.sweep <rps_pivot.model.world.SpillWorld.sweep>`, the
  coverage model;
* :func:`observation_kernel`: the per-planet arithmetic of
  :meth:`ObservationBuilder.build <rps_pivot.model.sensing.ObservationBuilder.build>` (vision
  samples, robots in sight, the pivot's estimate);
* :func:`perception_kernel`: :func:`~rps_pivot.model.perception.perceive`'s vision passes,
  spacing speeds and repulsion sums;
* :func:`certificate_kernel`: the mission's certificate QP (:func:`~rps_pivot.model.safety.qp_rows`
  and the shim's exact ``solve_qp``), solved group by group of robots linked by constraints.

Each reproduces the numpy arithmetic operation for operation, so a run gives the same floats
with or without them (``tests/test_accel*.py``). Testbed bundles never use them (the testbed has
no numba): they run the numpy code. ``RPS_PIVOT_ACCEL=0`` turns them off.
"""

from __future__ import annotations

import functools
import os

from rps_pivot.model.world import SweepKernel

__all__ = [
    "ENV_VAR",
    "certificate_kernel",
    "kernels",
    "observation_kernel",
    "perception_kernel",
    "sweep_kernel",
]

#: environment variable: 0/false/no/off turns the kernels off, 1/true/yes/on (default) on
ENV_VAR = "RPS_PIVOT_ACCEL"
_ON, _OFF = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _enabled() -> bool:
    raw = os.environ.get(ENV_VAR, "1").strip().lower()
    if raw not in _ON + _OFF:
        raise ValueError(f"{ENV_VAR}={raw!r} is not a boolean; expected one of {_ON + _OFF}")
    return raw in _ON


def sweep_kernel() -> SweepKernel | None:
    """The compiled sweep kernel, or None when numba is missing or ``RPS_PIVOT_ACCEL`` is off.

    Raises
    ------
    ValueError
        ``RPS_PIVOT_ACCEL`` is set to something other than a boolean word.
    """
    return _compiled("sweep") if _enabled() else None


def observation_kernel():
    """The compiled per-planet arithmetic of ``ObservationBuilder.build`` (None as for
    :func:`sweep_kernel`)."""
    return _compiled("vision") if _enabled() else None


def perception_kernel():
    """The compiled vision passes, spacing speeds and repulsion sums of ``perceive`` (None as for
    :func:`sweep_kernel`)."""
    return _compiled("perception") if _enabled() else None


def certificate_kernel():
    """The compiled exact solve of the mission's certificate QP (None as for
    :func:`sweep_kernel`)."""
    return _compiled("certificate") if _enabled() else None


def kernels() -> dict:
    """Every kernel, by the names of ``CoverageMission.use_kernels``' arguments."""
    return {
        "sweep": sweep_kernel(),
        "observation": observation_kernel(),
        "perception": perception_kernel(),
        "certificate": certificate_kernel(),
    }


@functools.cache
def _compiled(module: str):
    try:
        import numba
    except ImportError:
        return None
    import importlib

    mod = importlib.import_module(f"{__name__}.{module}")
    # compiled on the first call; cache=True keeps the machine code next to the module. A
    # module's compiled functions are its _core, or those that its _COMPILED names; each
    # replaces its Python body in the module, so that the others call it compiled.
    jit = numba.njit(cache=True, nogil=True)
    names = getattr(mod, "_COMPILED", ("_core",))
    for name in names:
        if not isinstance(getattr(mod, name), numba.core.registry.CPUDispatcher):
            setattr(mod, name, jit(getattr(mod, name)))
    return mod.kernel_of(*(getattr(mod, name) for name in names))
