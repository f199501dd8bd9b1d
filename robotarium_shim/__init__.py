"""Local drop-in for the Robotarium's ``rps`` package (API v2 plus v1 names).

Import ``robotarium_shim.alias`` and call ``install()`` to make ``import rps...`` resolve here,
or run a testbed script unchanged with ``python -m robotarium_shim SCRIPT.py``. Nothing is
imported eagerly: submodules load on first use.
"""

from __future__ import annotations

__all__ = [
    "alias",
    "arena",
    "errors",
    "figure",
    "robotarium",
    "robotarium_abc",
    "sensors",
    "settings",
    "startup",
    "startup_drive",
    "utilities",
    "verdict",
]
