"""The imports of the package's modules as the inliner sees them (read from source, never run).

What a package import names (:func:`_package_target`: relative imports resolved against the
importing module, subpackage imports such as ``from rps_pivot.model import world`` naming
submodules), the package edges of a module (:func:`_package_edges`, lazy ones apart), the names
it binds at module level, and which third-party packages a testbed script may import
(:func:`allowed_module`).
"""

from __future__ import annotations

import ast
import importlib.util
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

PACKAGE = "rps_pivot"


#: third-party top-level packages a testbed script may import (besides the standard library)
TESTBED_PACKAGES = frozenset({"numpy", "scipy", "matplotlib", "shapely", "rps"})


def allowed_module(name: str, extra: Iterable[str] = ()) -> bool:
    """Whether a script on the testbed can import top-level package ``name``."""
    top = name.partition(".")[0]
    return top in TESTBED_PACKAGES or top in sys.stdlib_module_names or top in set(extra)


@dataclass
class _Module:
    name: str
    path: Path
    tree: ast.Module
    deps: list[str] = field(default_factory=list)  # module-level package edges
    lazy_deps: list[str] = field(default_factory=list)  # edges inside functions only


def _is_subpackage(name: str) -> bool:
    """Whether ``name`` (dotted, below the package; ``""`` the package itself) is a package."""
    if not name:
        return True
    spec = importlib.util.find_spec(f"{PACKAGE}.{name}")
    return spec is not None and spec.submodule_search_locations is not None


def _package_target(node: ast.ImportFrom, module: str) -> tuple[str | None, bool]:
    """For a ``from`` import in ``module``: (what it names below the package, or None; whether
    that is a package, so that the imported names are its submodules).

    Relative imports are resolved against ``module``'s own package (``from .x``, ``from ..x``);
    absolute ones count when they name the package (``from rps_pivot.model import world``).
    """
    if node.level:
        parts = module.split(".")[:-1]
        if node.level - 1 > len(parts):
            raise ValueError(
                f"{PACKAGE}.{module} line {node.lineno}: relative import beyond the package"
            )
        parts = parts[: len(parts) - (node.level - 1)]
        base = ".".join([*parts, node.module] if node.module else parts)
    elif node.module == PACKAGE:
        base = ""
    elif (node.module or "").startswith(PACKAGE + "."):
        base = (node.module or "")[len(PACKAGE) + 1 :]
    else:
        return None, False
    return base, _is_subpackage(base)


def _submodule(package: str, name: str) -> str:
    return f"{package}.{name}" if package else name


def _is_package_import(node: ast.stmt, module: str) -> bool:
    if isinstance(node, ast.ImportFrom):
        return _package_target(node, module)[0] is not None
    if isinstance(node, ast.Import):
        return any(a.name == PACKAGE or a.name.startswith(PACKAGE + ".") for a in node.names)
    return False


def _walk_with_depth(tree: ast.AST):
    """Yield (node, inside_function, enclosing function name) for every node."""
    func = isinstance(tree, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
    stack: list[tuple[ast.AST, bool, str]] = [
        (tree, func, getattr(tree, "name", "") if func else "")
    ]
    while stack:
        node, in_func, fname = stack.pop()
        yield node, in_func, fname
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                name = getattr(child, "name", "<lambda>")
                stack.append((child, True, fname or name))
            else:
                stack.append((child, in_func, fname))


def _package_edges(module: str, tree: ast.Module) -> tuple[list[str], list[str]]:
    eager: list[str] = []
    lazy: list[str] = []
    for node, in_func, _ in _walk_with_depth(tree):
        targets: list[str] = []
        if isinstance(node, ast.ImportFrom):
            base, whole = _package_target(node, module)
            if any(a.name == "*" for a in node.names) and base is not None:
                raise ValueError(f"{PACKAGE}.{module}: star imports cannot be inlined")
            if base is not None and whole:
                targets = [_submodule(base, a.name) for a in node.names]
            elif base is not None:
                targets = [base]
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name == PACKAGE:
                    raise ValueError(
                        f"{PACKAGE}.{module}: 'import {PACKAGE}' cannot be inlined; import the "
                        "names or modules it uses"
                    )
                if a.name.startswith(PACKAGE + "."):
                    if a.asname is None:
                        raise ValueError(
                            f"{PACKAGE}.{module}: 'import {a.name}' without 'as' cannot be "
                            f"inlined; use 'from ... import {a.name.rpartition('.')[2]}'"
                        )
                    targets.append(a.name[len(PACKAGE) + 1 :])
        for t in targets:
            (lazy if in_func else eager).append(t)
    dedupe = lambda xs: list(dict.fromkeys(xs))  # noqa: E731
    eager = dedupe(eager)
    return eager, [m for m in dedupe(lazy) if m not in eager]


def _top_level_names(tree: ast.Module) -> dict[str, ast.stmt]:
    """Names bound at module level (outside functions), with the statement binding each."""
    names: dict[str, ast.stmt] = {}

    def bind(target: ast.AST, stmt: ast.stmt) -> None:
        for node in ast.walk(target):
            if isinstance(node, ast.Name):
                names.setdefault(node.id, stmt)

    def scan(body: list[ast.stmt]) -> None:
        for stmt in body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.setdefault(stmt.name, stmt)
            elif isinstance(stmt, ast.Assign):
                for t in stmt.targets:
                    bind(t, stmt)
            elif isinstance(stmt, (ast.AnnAssign, ast.AugAssign)):
                bind(stmt.target, stmt)
            elif isinstance(stmt, (ast.Import, ast.ImportFrom)):
                for a in stmt.names:
                    names.setdefault((a.asname or a.name).partition(".")[0], stmt)
            elif isinstance(stmt, (ast.If, ast.Try, ast.With, ast.For, ast.While)):
                for attr in ("body", "orelse", "finalbody"):
                    scan(getattr(stmt, attr, []) or [])
                for h in getattr(stmt, "handlers", []) or []:
                    scan(h.body)

    scan(tree.body)
    return names


def _mentions_version_info(test: ast.AST) -> bool:
    return any(isinstance(n, ast.Attribute) and n.attr == "version_info" for n in ast.walk(test))


def _check_module_level_imports(stmt: ast.stmt, extra: tuple[str, ...], where: str) -> None:
    """Imports nested in module-level blocks (if/try/with/class) run at import time too."""
    for node, in_func, _ in _walk_with_depth(stmt):
        if in_func or not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if getattr(node, "level", 0) or _is_package_import(node, where[len(PACKAGE) + 1 :]):
            continue
        for a in node.names:
            target = a.name if isinstance(node, ast.Import) else (node.module or "")
            if not allowed_module(target, extra):
                raise ValueError(
                    f"{where} imports {target!r} at module level (line {node.lineno}), which "
                    "the testbed does not have; make that import lazy or drop it"
                )


def _version_block(stmt: ast.If, extra: tuple[str, ...], where: str) -> str:
    """A ``sys.version_info`` import switch, with its disallowed fallback imports left out.

    Such a fallback (e.g. ``tomli`` for ``tomllib``) only runs on older Pythons, and the testbed
    lacks it: the bundle binds its names to ``None`` instead (the script never loads TOML), so it
    imports nothing the testbed lacks, reached or not.
    """

    def fix(stmts: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for s in stmts:
            names = [
                a.name if isinstance(s, ast.Import) else (s.module or "")  # type: ignore[union-attr]
                for a in s.names  # type: ignore[union-attr]
            ]
            if all(allowed_module(n, extra) for n in names):
                out.append(s)
                continue
            bound = [(a.asname or a.name).partition(".")[0] for a in s.names]  # type: ignore[union-attr]
            out.append(
                ast.Assign(
                    targets=[ast.Name(b, ast.Store()) for b in bound],
                    value=ast.Constant(None),
                    lineno=s.lineno,
                )
            )
        return out

    new = ast.If(test=stmt.test, body=fix(stmt.body), orelse=fix(stmt.orelse))
    ast.fix_missing_locations(new)
    return ast.unparse(new)
