"""The rps API v2 surface: the names each ``rps`` module has on the testbed.

In strict (testbed) mode ``import rps.X`` gives a facade module holding only these names (taken
from the shim's own module), so a script that uses a v1 name or a shim-only helper fails with
``ImportError`` / ``AttributeError`` as it would on the testbed. The shim's own code keeps using
its full modules.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

__all__ = ["V2_NAMES", "facade"]

#: shim module -> the names its rps counterpart has in API v2.
V2_NAMES: dict[str, tuple[str, ...]] = {
    # Packages: their submodules come in through the alias as facades too.
    "robotarium_shim": (),
    "robotarium_shim.utilities": (),
    "robotarium_shim.robotarium_abc": ("ARobotarium",),
    "robotarium_shim.robotarium": ("Robotarium",),
    "robotarium_shim.utilities.barrier_certificates": (
        "_solve_qp",
        "create_si_barrier_certificate",
        "create_si_barrier_certificate_with_boundary",
        "create_uni_barrier_certificate",
        "create_uni_barrier_certificate_with_boundary",
    ),
    "robotarium_shim.utilities.controllers": (
        "create_pose_controller_clf",
        "create_pose_controller_hybrid",
        "create_pose_parking_controller_clf",
        "create_pose_parking_controller_hybrid",
        "create_si_position_controller",
        "create_uni_position_controller",
    ),
    "robotarium_shim.utilities.transformations": (
        "create_si_to_uni_dynamics",
        "create_si_to_uni_dynamics_with_backwards_motion",
        "create_si_to_uni_mapping",
        "create_uni_to_si_mapping",
    ),
    "robotarium_shim.utilities.graph": (
        "completeGL",
        "cycleGL",
        "delta_disk_neighbors",
        "lineGL",
        "randomGL",
        "random_connectedGL",
        "topological_neighbors",
    ),
    "robotarium_shim.utilities.misc": (
        "create_at_pose",
        "create_at_position",
        "determine_font_size",
        "generate_initial_poses",
        "generate_random_poses",
        "generate_random_positions",
        "rotation_matrix",
        "unique_filename",
    ),
    "robotarium_shim.utilities.sensors": (
        "simulate_distance_sensors",
        "simulate_distance_sensors_without_robots",
    ),
}

#: Modules the v2 package's modules import at top level (scripts reach them as attributes).
_MODULE_GLOBALS = ("np", "math", "time")


def facade(target: str, alias: str) -> ModuleType | None:
    """A module named ``alias`` with only the v2 names of shim module ``target`` (None: no list).

    Parameters
    ----------
    target : str
        The shim module (e.g. ``robotarium_shim.utilities.misc``).
    alias : str
        The name the script imports (e.g. ``rps.utilities.misc``).
    """
    names = V2_NAMES.get(target)
    if names is None:
        return None
    real = importlib.import_module(target)
    mod = ModuleType(alias, real.__doc__)
    mod.__file__ = getattr(real, "__file__", None)
    for name in names:
        setattr(mod, name, getattr(real, name))
    for name in _MODULE_GLOBALS:
        if name in sys.modules:
            setattr(mod, name, sys.modules[name])
    mod.__all__ = [n for n in names if not n.startswith("_")]
    if hasattr(real, "__path__"):
        # A package facade: submodules are found by the alias finder (which ignores paths).
        mod.__path__ = []
    return mod
