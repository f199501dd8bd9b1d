"""Local drop-in for the Robotarium's ``rps`` package (API v2 plus v1 names).

The top level has ``rps``'s files where ``rps`` has them: :mod:`robotarium_shim.robotarium`,
:mod:`robotarium_shim.robotarium_abc` and ``utilities/`` (``barrier_certificates``,
``controllers``, ``graph``, ``misc``, ``sensors``, ``transformations``). The simulator's own
machinery (arena profiles, settings, errors and verdicts, the sensor and hardware models, the
start-up drive, the figure, the ``rps`` alias and the runner) lives in the private subpackage
``robotarium_shim._sim``.

Run a testbed script unchanged with ``python -m robotarium_shim SCRIPT.py``, or call
``robotarium_shim._sim.alias.install()`` to make ``import rps...`` resolve here. Nothing is
imported eagerly: submodules load on first use.
"""

from __future__ import annotations

__all__ = ["robotarium", "robotarium_abc", "utilities"]
