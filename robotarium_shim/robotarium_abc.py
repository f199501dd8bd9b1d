"""``rps.robotarium_abc``: the abstract Robotarium with the testbed's constants (API v2)."""

from __future__ import annotations

from robotarium_shim.robotarium import ARobotarium

__all__ = ["ARobotarium"]
