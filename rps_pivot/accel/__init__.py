"""Optional compiled kernels for local runs, held to the numpy code they replace.

With numba installed (``pip install "rps-pivot[fast]"``), compiled bodies replace the largest
shares of a step; :func:`rps_pivot.studies.scenarios.run_local` hands them to
:meth:`CoverageMission.use_kernels <rps_pivot.mission.loop.CoverageMission.use_kernels>`
(:func:`kernels` gives them all): the world's sweep (``sweep``), the observations' per-planet
arithmetic (``observation``), perception's passes (``perception``) and the certificate's QP
(``certificate``).

numpy is the specification: each kernel is held to its numpy code by ``tests/test_accel*.py``
at stated tolerances, not to its float order, so a run with them is the same run as without
within rounding (and, the runs being chaotic, the same statistics). Testbed bundles never use
them (the testbed has no numba). ``RPS_PIVOT_ACCEL=0`` turns them off.
"""

from __future__ import annotations

import functools
import os

__all__ = ["ENV_VAR", "NAMES", "kernel", "kernels"]

#: environment variable: 0/false/no/off turns the kernels off, 1/true/yes/on (default) on
ENV_VAR = "RPS_PIVOT_ACCEL"
_ON, _OFF = ("1", "true", "yes", "on"), ("0", "false", "no", "off")
#: the kernels, by the names of ``CoverageMission.use_kernels``' arguments (their modules')
NAMES = ("sweep", "observation", "perception", "certificate")


def kernel(name: str):
    """The compiled kernel ``name`` (one of :data:`NAMES`), or None when numba is missing or
    ``RPS_PIVOT_ACCEL`` is off.

    Raises
    ------
    ValueError
        ``RPS_PIVOT_ACCEL`` is set to something other than a boolean word, or an unknown name.
    """
    if name not in NAMES:
        raise ValueError(f"no kernel {name!r}; expected one of {NAMES}")
    raw = os.environ.get(ENV_VAR, "1").strip().lower()
    if raw not in _ON + _OFF:
        raise ValueError(f"{ENV_VAR}={raw!r} is not a boolean; expected one of {_ON + _OFF}")
    return _compiled(name) if raw in _ON else None


def kernels() -> dict:
    """Every kernel (:func:`kernel`), by the names of ``CoverageMission.use_kernels``' arguments."""
    return {name: kernel(name) for name in NAMES}


@functools.cache
def _compiled(module: str):
    try:
        import numba
    except ImportError:
        return None
    import importlib

    mod = importlib.import_module(f"{__name__}.{module}")
    # compiled on first use (cache=True: once per install); each of a module's _COMPILED (or
    # its _core) replaces its Python body there, so that the others call it compiled
    jit = numba.njit(cache=True, nogil=True)
    names = getattr(mod, "_COMPILED", ("_core",))
    for name in names:
        if not isinstance(getattr(mod, name), numba.core.registry.CPUDispatcher):
            setattr(mod, name, jit(getattr(mod, name)))
    return mod.kernel_of(*(getattr(mod, name) for name in names))
