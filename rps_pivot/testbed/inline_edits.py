"""The source edits that inline one module: package imports out, names planned script-wide.

:class:`_Edits` removes package imports (``a as b`` becomes ``b = a``), rewrites
``module.attr`` to ``attr`` and renames clashing definitions; :func:`_plan_names` gives every
module-level definition its name in the script; :func:`_render_imports` writes the hoisted
import block.
"""

from __future__ import annotations

import ast
import sys

from .imports import (
    PACKAGE,
    _is_package_import,
    _Module,
    _package_target,
    _submodule,
    _top_level_names,
)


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
