"""Local drop-in for ``rps.utilities`` (API v2 names plus warn-once v1 aliases).

Submodules: ``barrier_certificates`` (OSQP), ``transformations``, ``controllers``, ``misc``,
``graph``, ``sensors``. Nothing is imported until a submodule is first used.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["barrier_certificates", "controllers", "graph", "misc", "sensors", "transformations"]


def __getattr__(name: str) -> ModuleType:
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
