"""Warn-once helper for the rps API v1 aliases, and hiding them in strict (testbed) mode."""

from __future__ import annotations

import contextlib
import importlib
import threading
import warnings
from collections.abc import Iterator

#: utilities submodule -> the rps API v1 names it defines (absent on the API v2 testbed)
V1_NAMES: dict[str, tuple[str, ...]] = {
    "barrier_certificates": (
        "create_single_integrator_barrier_certificate",
        "create_single_integrator_barrier_certificate_with_boundary",
        "create_unicycle_barrier_certificate",
        "create_unicycle_barrier_certificate_with_boundary",
    ),
    "controllers": (
        "create_clf_unicycle_position_controller",
        "create_clf_unicycle_pose_controller",
        "create_hybrid_unicycle_pose_controller",
    ),
    "graph": ("cycle_GL",),
    "misc": ("generate_initial_conditions", "at_pose", "at_position"),
}

_warned: set[str] = set()
_lock = threading.Lock()


def warn_once(old: str, new: str, *, stacklevel: int = 3) -> None:
    """Emit one ``DeprecationWarning`` per process for the v1 name ``old``.

    Parameters
    ----------
    old
        The deprecated v1 name.
    new
        What to use instead (shown in the message).
    stacklevel
        Passed to :func:`warnings.warn`; the default points at the caller of the alias.

    Raises
    ------
    AttributeError
        In strict (testbed) mode, where the v1 names do not exist.
    """
    from robotarium_shim._sim.settings import current_settings

    if current_settings().strict:
        raise AttributeError(
            f"{old} is an rps API v1 name and does not exist on the testbed (API v2); use {new}"
        )
    with _lock:
        if old in _warned:
            return
        _warned.add(old)
    warnings.warn(
        f"{old} is an rps API v1 name (accepted by the testbed only until 2026-04-26); use {new}",
        DeprecationWarning,
        stacklevel=stacklevel,
    )


def reset_warned() -> None:
    """Forget which names already warned (for tests)."""
    with _lock:
        _warned.clear()


@contextlib.contextmanager
def hidden_v1_names() -> Iterator[None]:
    """Remove the v1 names from the utilities modules inside the block (restored after).

    ``from rps.utilities.misc import at_pose`` then fails with ``ImportError`` and
    ``misc.at_pose`` with ``AttributeError``, as on the API v2 testbed.
    """
    removed: list[tuple[object, str, object]] = []
    try:
        for sub, names in V1_NAMES.items():
            module = importlib.import_module(f"robotarium_shim.utilities.{sub}")
            for name in names:
                if hasattr(module, name):
                    removed.append((module, name, getattr(module, name)))
                    delattr(module, name)
        yield
    finally:
        for module, name, value in removed:
            setattr(module, name, value)
