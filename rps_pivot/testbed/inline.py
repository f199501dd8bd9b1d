"""The rps_pivot modules a mission needs, inlined into one script for the testbed.

Inlining (:func:`inline_modules`) reads the sources of the package modules (never imports them),
starting from an entry module and following ``from .x import ...``, ``from . import x`` and
``from rps_pivot.x import ...`` edges, and emits them in dependency order, comments kept:

- intra-package imports are removed (at any depth, lazy ones inside functions too); ``a as b``
  aliases become ``b = a``;
- ``module.attr`` uses of package modules imported as ``from . import module`` become ``attr``;
- module-level imports of other packages are hoisted, merged and sorted; those outside the
  allowed set raise ``ValueError`` (imports of such packages in a ``sys.version_info`` fallback
  branch are left out and their names bound to ``None``: they only run on older Pythons);
- a name two modules define differently keeps its name in the first and becomes
  ``name_module`` in the second; identical definitions are kept once.

Lazy imports of disallowed packages inside functions are listed in
:attr:`Inlined.lazy_disallowed`: the script must never reach them (``rps-pivot verify`` runs it
with those packages blocked).

How imports are resolved is :mod:`rps_pivot.testbed.imports`'; the source edits
:mod:`rps_pivot.testbed.inline_edits`'.
"""

from __future__ import annotations

import ast
import importlib.util
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from .imports import (
    PACKAGE,
    _check_module_level_imports,
    _is_package_import,
    _mentions_version_info,
    _Module,
    _package_edges,
    _top_level_names,
    _version_block,
    _walk_with_depth,
    allowed_module,
)
from .inline_edits import _Edits, _module_aliases, _plan_names, _renames, _render_imports


@dataclass(frozen=True)
class Inlined:
    """The inlined code and what went into it.

    Attributes
    ----------
    imports : the hoisted import block (sorted, isort style), source text.
    body : the inlined module bodies, in dependency order, source text.
    modules : the inlined module names, in that order.
    lazy_disallowed : ``(module.function, imported package)`` pairs the script must not reach.
    """

    imports: str
    body: str
    modules: tuple[str, ...]
    lazy_disallowed: tuple[tuple[str, str], ...]


def _module_path(name: str) -> Path:
    spec = importlib.util.find_spec(f"{PACKAGE}.{name}")
    if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
        raise ValueError(f"{PACKAGE}.{name} is not a Python source module that can be inlined")
    return Path(spec.origin)


def collect_modules(entry: str) -> list[_Module]:
    """Parse ``entry`` and every package module it reaches, in dependency order."""
    found: dict[str, _Module] = {}
    todo = [entry]
    while todo:
        name = todo.pop()
        if name in found:
            continue
        path = _module_path(name)
        tree = ast.parse(path.read_text(), filename=str(path))
        eager, lazy = _package_edges(name, tree)
        found[name] = _Module(name, path, tree, eager, lazy)
        todo.extend(eager + lazy)

    order: list[str] = []
    state: dict[str, int] = {}

    def visit(name: str, chain: tuple[str, ...]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = " -> ".join((*chain, name))
            raise ValueError(f"import cycle between package modules at module level: {cycle}")
        state[name] = 1
        for dep in found[name].deps:
            visit(dep, (*chain, name))
        state[name] = 2
        order.append(name)

    visit(entry, ())
    for name in sorted(found):
        visit(name, ())
    return [found[n] for n in order]


def inline_modules(entry: str = "mission.loop", extra_allowed: Iterable[str] = ()) -> Inlined:
    """Inline ``rps_pivot.<entry>`` and the package modules it needs (see the module doc)."""
    extra = tuple(extra_allowed)
    modules = collect_modules(entry)
    exports = {m.name: set(_top_level_names(m.tree)) for m in modules}
    global_name, duplicate = _plan_names(modules)

    plain: dict[tuple[str, str | None], None] = {}
    froms: dict[str, dict[tuple[str, str | None], None]] = {}
    guarded: list[str] = []
    lazy_bad: list[tuple[str, str]] = []
    chunks: list[str] = []
    imported_as: dict[str, str] = {}  # bound name -> what it is bound to

    for mod in modules:
        where = f"{PACKAGE}.{mod.name}"
        for node, in_func, fname in _walk_with_depth(mod.tree):
            if in_func and isinstance(node, (ast.Import, ast.ImportFrom)):
                if _is_package_import(node, mod.name):
                    continue
                for a in node.names if isinstance(node, ast.Import) else [None]:
                    target = a.name if a is not None else (node.module or "")
                    if not allowed_module(target, extra):
                        lazy_bad.append((f"{where}.{fname}", target.partition(".")[0]))

        lines = mod.path.read_text().splitlines()
        edits = _Edits(
            mod.name, _module_aliases(mod), exports, global_name, _renames(mod, global_name), lines
        )
        drop: set[int] = set()

        def drop_stmt(stmt: ast.stmt, drop: set[int] = drop) -> None:
            first = min([stmt.lineno] + [d.lineno for d in getattr(stmt, "decorator_list", [])])
            drop.update(range(first, (stmt.end_lineno or stmt.lineno) + 1))

        stmts = list(mod.tree.body)
        if stmts and isinstance(stmts[0], ast.Expr) and isinstance(stmts[0].value, ast.Constant):
            drop_stmt(stmts[0])  # module docstring
            stmts = stmts[1:]
        for stmt in stmts:
            if isinstance(stmt, ast.ImportFrom) and stmt.module == "__future__":
                drop_stmt(stmt)
                continue
            if _is_package_import(stmt, mod.name):
                assigns = edits.strip_import(stmt)  # type: ignore[arg-type]
                edits.replaced[stmt.lineno] = (
                    stmt.end_lineno or stmt.lineno,
                    "\n".join(assigns) if assigns else None,
                )
                continue
            if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                if getattr(stmt, "level", 0):
                    raise ValueError(f"{where}: unexpected relative import on line {stmt.lineno}")
                for a in stmt.names:
                    target = a.name if isinstance(stmt, ast.Import) else (stmt.module or "")
                    if not allowed_module(target, extra):
                        raise ValueError(
                            f"{where} imports {target!r} at module level, which the testbed does "
                            f"not have (allowed: numpy, scipy, matplotlib, shapely, rps and the "
                            f"standard library); make that import lazy or drop it"
                        )
                    bound = (a.asname or a.name).partition(".")[0]
                    what = f"{target}:{a.name}:{a.asname}"
                    if isinstance(stmt, ast.Import):
                        what = f"{a.name}:{a.asname}"
                    if imported_as.get(bound, what) != what:
                        raise ValueError(
                            f"{where} binds {bound!r} to {what.replace(':', ' ')!r} but another "
                            f"inlined module binds it to {imported_as[bound].replace(':', ' ')!r}"
                        )
                    imported_as[bound] = what
                    if isinstance(stmt, ast.Import):
                        plain[(a.name, a.asname)] = None
                    else:
                        froms.setdefault(stmt.module or "", {})[(a.name, a.asname)] = None
                drop_stmt(stmt)
                continue
            if (
                isinstance(stmt, ast.If)
                and _mentions_version_info(stmt.test)
                and all(
                    isinstance(s, (ast.Import, ast.ImportFrom)) for s in stmt.body + stmt.orelse
                )
            ):
                guarded.append(_version_block(stmt, extra, where))
                drop_stmt(stmt)
                continue
            if (
                isinstance(stmt, ast.Assign)
                and len(stmt.targets) == 1
                and isinstance(stmt.targets[0], ast.Name)
                and stmt.targets[0].id == "__all__"
            ):
                drop_stmt(stmt)  # a script has no public API
                continue
            _check_module_level_imports(stmt, extra, where)
            names = _top_level_names(ast.Module(body=[stmt], type_ignores=[]))
            for name in names:
                if name in imported_as:
                    raise ValueError(f"{where} defines {name!r}, which another module imports")
            if names and all(duplicate.get((mod.name, n)) for n in names):
                drop_stmt(stmt)  # the same definition is already in the script
                continue
            edits.visit(stmt)
        source = edits.apply(drop)
        chunks.append(f"# {'-' * 20} inlined from {where} ({mod.path.name})\n\n{source}")

    imports = _render_imports(plain, froms)
    if guarded:
        imports += "\n\n" + "\n\n".join(dict.fromkeys(guarded))
    return Inlined(
        imports=imports,
        body="\n\n\n".join(chunks),
        modules=tuple(m.name for m in modules),
        lazy_disallowed=tuple(dict.fromkeys(lazy_bad)),
    )
