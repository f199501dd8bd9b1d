"""Warn-once helper for the rps API v1 aliases."""

from __future__ import annotations

import threading
import warnings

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
    """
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
