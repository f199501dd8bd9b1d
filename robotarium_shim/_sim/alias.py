"""Make ``import rps...`` resolve to ``robotarium_shim...`` (the very same module objects).

``install()`` puts a finder at the front of ``sys.meta_path``: ``rps`` maps to
``robotarium_shim`` and ``rps.X.Y`` to ``robotarium_shim.X.Y``. Installing twice is a no-op;
``uninstall()`` removes the finder and the ``rps`` entries of ``sys.modules``.

In strict (testbed) mode, read when a module is first imported through the alias, ``rps.X``
is instead a facade holding only the v2 names (:mod:`robotarium_shim._sim.surface`): v1 names and
the shim's own helpers are then ``ImportError`` / ``AttributeError``, as on the testbed.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys

__all__ = ["ALIAS", "TARGET", "install", "installed", "uninstall"]

ALIAS = "rps"
TARGET = "robotarium_shim"


def _target_name(fullname: str) -> str | None:
    if fullname == ALIAS:
        return TARGET
    if fullname.startswith(ALIAS + "."):
        return TARGET + fullname[len(ALIAS) :]
    return None


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, target: str) -> None:
        self.target = target
        self._original_spec = None

    def create_module(self, spec):
        from robotarium_shim._sim.settings import current_settings

        if current_settings().strict:
            from robotarium_shim._sim.surface import facade

            module = facade(self.target, spec.name)
            if module is not None:
                return module
        module = importlib.import_module(self.target)
        self._original_spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        # The import system stamps the alias spec on the module; keep the module's own spec so
        # reloads and pickling still see robotarium_shim.
        if self._original_spec is not None:
            module.__spec__ = self._original_spec


class _AliasFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        name = _target_name(fullname)
        if name is None:
            return None
        try:
            found = importlib.util.find_spec(name)
        except ModuleNotFoundError:
            return None
        if found is None:
            return None
        return importlib.machinery.ModuleSpec(
            fullname,
            _AliasLoader(name),
            is_package=found.submodule_search_locations is not None,
        )


def _finder() -> _AliasFinder | None:
    for f in sys.meta_path:
        if isinstance(f, _AliasFinder):
            return f
    return None


def installed() -> bool:
    """Whether the ``rps`` alias finder is installed."""
    return _finder() is not None


def install() -> None:
    """Install the ``rps`` -> ``robotarium_shim`` alias (idempotent)."""
    if _finder() is None:
        sys.meta_path.insert(0, _AliasFinder())


def uninstall() -> None:
    """Remove the alias finder and forget the ``rps`` modules (the shim modules stay)."""
    f = _finder()
    while f is not None:
        sys.meta_path.remove(f)
        f = _finder()
    for name in [m for m in sys.modules if m == ALIAS or m.startswith(ALIAS + ".")]:
        del sys.modules[name]
