"""The safety filters by name: ``apf``, ``cbf`` and ``cbf-local``, and any a user registers.

>>> from rps_pivot.model.filter_registry import filter_names
>>> filter_names()[:3]
('apf', 'cbf', 'cbf-local')
"""

from __future__ import annotations

from collections.abc import Callable

from .filters import FilterSetup, NoFilter, SafetyFilter
from .local_certifier import LocalFilter
from .safety import CentralFilter

#: the built-in filters: mode -> factory of the filter from its :class:`FilterSetup`
BUILT_IN: dict[str, Callable[[FilterSetup], SafetyFilter]] = {
    "apf": NoFilter,
    "cbf": CentralFilter,
    "cbf-local": LocalFilter,
}
#: filters registered with :func:`register_filter`
REGISTERED: dict[str, Callable[[FilterSetup], SafetyFilter]] = {}


def register_filter(name: str, factory: Callable[[FilterSetup], SafetyFilter]) -> None:
    """Make ``factory`` the filter of safety mode ``name`` (a new name; ``ValueError`` for a
    built-in one or a factory that is not callable)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a filter's name must be a non-empty string, got {name!r}")
    if name in BUILT_IN:
        raise ValueError(f"{name!r} is a built-in safety filter; register another name")
    if not callable(factory):
        raise ValueError(f"the filter factory of {name!r} must be callable, got {factory!r}")
    REGISTERED[name] = factory


def filter_names() -> tuple[str, ...]:
    """Every safety mode a scenario may name: the built-in ones, then the registered ones."""
    return (*BUILT_IN, *REGISTERED)


def make_filter(name: str, setup: FilterSetup) -> SafetyFilter:
    """The filter of safety mode ``name``, built from ``setup``."""
    factory = BUILT_IN.get(name) or REGISTERED.get(name)
    if factory is None:
        raise ValueError(f"unknown safety mode {name!r}; expected one of {filter_names()}")
    return factory(setup)
