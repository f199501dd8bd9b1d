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

The module reads in three parts: what a package import names and binds (read from source,
never run; :func:`allowed_module`: which packages a testbed script may import), the source
edits that inline one module (:class:`_Edits`, :func:`_plan_names`, :func:`_render_imports`),
and :func:`inline_modules`, which puts them together.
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


# -------------------- the source edits of one module


class _Edits(ast.NodeVisitor):
    """Collect source edits: package imports out, ``module.attr`` -> ``attr``, renames."""

    def __init__(
        self,
        module: str,
        module_aliases: dict[str, str],
        exports: dict[str, set[str]],
        global_name: dict[tuple[str, str], str],
        renames: dict[str, str],
        lines: list[str],
    ):
        self.module = module
        self.module_aliases = module_aliases  # local alias -> package module
        self.exports = exports
        self.global_name = global_name  # (module, name) -> name in the script
        self.renames = renames  # local name -> name in the script (where they differ)
        self.lines = lines
        self.spans: list[tuple[int, int, int, str]] = []  # (line, col0, col1, text), chars
        self.replaced: dict[int, tuple[int, str | None]] = {}  # first line -> (last, text)

    def _col(self, line: int, byte_col: int) -> int:
        return len(self.lines[line - 1].encode()[:byte_col].decode())

    def _span(self, node: ast.AST, text: str) -> None:
        if node.lineno != node.end_lineno:
            raise ValueError(f"{PACKAGE}.{self.module} line {node.lineno}: multi-line name")
        c0 = self._col(node.lineno, node.col_offset)
        c1 = self._col(node.lineno, node.end_col_offset)
        self.spans.append((node.lineno, c0, c1, text))

    def strip_import(self, node: ast.Import | ast.ImportFrom) -> list[str]:
        """The assignments replacing a package import (aliases only)."""
        out: list[str] = []
        if isinstance(node, ast.ImportFrom):
            target, whole = _package_target(node, self.module)
            if whole or target is None:
                return []  # module aliases; uses are rewritten
            for a in node.names:
                if a.name not in self.exports.get(target, set()):
                    raise ValueError(
                        f"{PACKAGE}.{self.module} imports {a.name!r} from {PACKAGE}.{target}, "
                        "which does not define it at module level"
                    )
                glob = self.global_name.get((target, a.name), a.name)
                local = a.asname or a.name
                if self.renames.get(local, local) != glob:
                    out.append(f"{self.renames.get(local, local)} = {glob}")
        return out

    def _body(self, stmts: list[ast.stmt]) -> None:
        for stmt in stmts:
            if _is_package_import(stmt, self.module):
                assigns = self.strip_import(stmt)  # type: ignore[arg-type]
                indent = " " * self._col(stmt.lineno, stmt.col_offset)
                if assigns:
                    text: str | None = "\n".join(indent + a for a in assigns)
                elif len(stmts) == 1:
                    text = indent + "pass  # its import is inlined above"
                else:
                    text = None
                self.replaced[stmt.lineno] = (stmt.end_lineno or stmt.lineno, text)
            else:
                self.visit(stmt)

    def generic_visit(self, node: ast.AST) -> None:
        for _field, value in ast.iter_fields(node):
            if isinstance(value, list) and value and isinstance(value[0], ast.stmt):
                self._body(value)
            elif isinstance(value, list):
                for item in value:
                    if isinstance(item, ast.AST):
                        self.visit(item)
            elif isinstance(value, ast.AST):
                self.visit(value)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if isinstance(node.value, ast.Name) and node.value.id in self.module_aliases:
            target = self.module_aliases[node.value.id]
            if node.attr not in self.exports.get(target, set()):
                raise ValueError(
                    f"{PACKAGE}.{self.module} uses {node.value.id}.{node.attr}, which "
                    f"{PACKAGE}.{target} does not define at module level"
                )
            self._span(node, self.global_name.get((target, node.attr), node.attr))
            return
        self.generic_visit(node)

    def _def(self, node) -> None:
        if node.name in self.renames:
            line = self.lines[node.lineno - 1]
            keyword = "class " if isinstance(node, ast.ClassDef) else "def "
            at = line.index(keyword + node.name) + len(keyword)
            self.spans.append((node.lineno, at, at + len(node.name), self.renames[node.name]))
        self.generic_visit(node)

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _def

    def visit_Name(self, node: ast.Name) -> None:
        if node.id in self.module_aliases:
            raise ValueError(
                f"{PACKAGE}.{self.module} line {node.lineno} uses the module "
                f"{self.module_aliases[node.id]!r} as a value; only module.attr can be inlined"
            )
        if node.id in self.renames:
            self._span(node, self.renames[node.id])

    def apply(self, drop: set[int]) -> str:
        """The module source with the edits applied and the ``drop`` lines removed."""
        lines = list(self.lines)
        for line, c0, c1, text in sorted(self.spans, reverse=True):
            lines[line - 1] = lines[line - 1][:c0] + text + lines[line - 1][c1:]
        out: list[str] = []
        n = 1
        while n <= len(lines):
            if n in self.replaced:
                last, text = self.replaced[n]
                if text is not None:
                    out.append(text)
                n = last + 1
                continue
            if n not in drop:
                out.append(lines[n - 1])
            n += 1
        return "\n".join(out).strip("\n")


def _module_aliases(mod: _Module) -> dict[str, str]:
    aliases: dict[str, str] = {}
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.ImportFrom):
            base, whole = _package_target(node, mod.name)
            if base is not None and whole:
                for a in node.names:
                    aliases[a.asname or a.name] = _submodule(base, a.name)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(PACKAGE + ".") and a.asname:
                    aliases[a.asname] = a.name[len(PACKAGE) + 1 :]
    return aliases


def _same_definition(a: ast.stmt, b: ast.stmt) -> bool:
    """Same statement, or the same literal bound to the same single name (``X: T = v``)."""
    if ast.dump(a) == ast.dump(b):
        return True
    values = []
    for stmt in (a, b):
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
            target, value = stmt.targets[0], stmt.value
        elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None:
            target, value = stmt.target, stmt.value
        else:
            return False
        if not isinstance(target, ast.Name):
            return False
        try:
            values.append((target.id, ast.literal_eval(value)))
        except ValueError:
            return False
    return values[0] == values[1]


def _locally_bound(tree: ast.Module, name: str) -> bool:
    """Whether ``name`` is a parameter or a local variable of some function of ``tree``."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            args = node.args
            every = args.posonlyargs + args.args + args.kwonlyargs
            every += [a for a in (args.vararg, args.kwarg) if a is not None]
            if any(a.arg == name for a in every):
                return True
            for sub in ast.walk(node):
                if isinstance(sub, ast.Name) and sub.id == name and isinstance(sub.ctx, ast.Store):
                    return True
    return False


def _plan_names(
    modules: list[_Module],
) -> tuple[dict[tuple[str, str], str], dict[tuple[str, str], bool]]:
    """The script-wide name of every module-level definition, and which ones are duplicates.

    A name defined by two modules keeps its name in the first; the later one becomes
    ``name_module`` (or shares the first one's when both are the same definition).
    """
    global_name: dict[tuple[str, str], str] = {}
    duplicate: dict[tuple[str, str], bool] = {}
    owner: dict[str, ast.stmt] = {}
    for mod in modules:
        for name, stmt in _top_level_names(mod.tree).items():
            if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                continue
            if name not in owner:
                owner[name] = stmt
                global_name[(mod.name, name)] = name
            elif _same_definition(owner[name], stmt):
                global_name[(mod.name, name)] = name
                duplicate[(mod.name, name)] = True
            else:
                if _locally_bound(mod.tree, name):
                    raise ValueError(
                        f"{PACKAGE}.{mod.name} redefines {name!r} (also defined by another "
                        "inlined module) and uses it as a local name too; rename one"
                    )
                new = f"{name}_{mod.name.rpartition('.')[2]}"
                while new in owner:
                    new += "_"
                owner[new] = stmt
                global_name[(mod.name, name)] = new
    return global_name, duplicate


def _renames(mod: _Module, global_name: dict[tuple[str, str], str]) -> dict[str, str]:
    """Local name -> script name, for the names of ``mod`` that change."""
    out: dict[str, str] = {}
    for (m, name), glob in global_name.items():
        if m == mod.name and glob != name:
            out[name] = glob
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.ImportFrom):
            sub, whole = _package_target(node, mod.name)
            if sub is None or whole:
                continue
            for a in node.names:
                glob = global_name.get((sub, a.name), a.name)
                local = a.asname or a.name
                if glob != local:
                    if _locally_bound(mod.tree, local):
                        raise ValueError(
                            f"{PACKAGE}.{mod.name} imports {local!r}, renamed {glob!r} in the "
                            "script, and also uses it as a local name; rename one"
                        )
                    out[local] = glob
    return out


def _import_key(node: ast.Import | ast.ImportFrom) -> str:
    return node.names[0].name if isinstance(node, ast.Import) else (node.module or "")


def _render_imports(plain: dict[tuple[str, str | None], None], froms: dict[str, dict]) -> str:
    """isort-style import block: stdlib, then third party; ``import`` lines before ``from``."""

    def section(mod: str) -> int:
        return 0 if mod.partition(".")[0] in sys.stdlib_module_names else 1

    def name_key(alias: tuple[str, str | None]) -> tuple[int, str]:
        n = alias[0]
        kind = 0 if n.isupper() and len(n) > 1 else (1 if n[:1].isupper() else 2)
        return (kind, n)

    blocks: list[str] = []
    for sec in (0, 1):
        lines: list[str] = []
        for name, asname in sorted(
            (k for k in plain if section(k[0]) == sec), key=lambda k: (k[0].lower(), k)
        ):
            lines.append(f"import {name}" + (f" as {asname}" if asname else ""))
        for mod in sorted((m for m in froms if section(m) == sec), key=str.lower):
            names = sorted(froms[mod], key=name_key)
            parts = ", ".join(n + (f" as {a}" if a else "") for n, a in names)
            lines.append(f"from {mod} import {parts}")
        if lines:
            blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


# -------------------- inlining


@dataclass(frozen=True)
class Inlined:
    """The inlined code and what went into it.

    Attributes
    ----------
    imports : the hoisted import block (sorted, isort style), source text.
    body : the inlined module bodies, in dependency order, source text.
    modules : the inlined module names, in that order.
    lazy_disallowed : ``(module.function, imported package)`` pairs the script must not reach.
    defines : module -> the names its definitions have in the script (duplicates left out).
    """

    imports: str
    body: str
    modules: tuple[str, ...]
    lazy_disallowed: tuple[tuple[str, str], ...]
    defines: dict[str, tuple[str, ...]] = field(default_factory=dict)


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
    defines = {
        m.name: tuple(
            global_name[(m.name, n)]
            for n, stmt in _top_level_names(m.tree).items()
            if not isinstance(stmt, (ast.Import, ast.ImportFrom))
            and not duplicate.get((m.name, n))
            and (m.name, n) in global_name
        )
        for m in modules
    }
    return Inlined(
        imports=imports,
        body="\n\n\n".join(chunks),
        modules=tuple(m.name for m in modules),
        lazy_disallowed=tuple(dict.fromkeys(lazy_bad)),
        defines=defines,
    )
