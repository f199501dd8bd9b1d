"""Trim an inlined script to what its entry point reaches (read from source, never run).

Three passes over the script's source, each keeping comments and layout:

1. :func:`fold_branches`: an ``if`` whose test is known for this script is replaced by the
   branch it takes: comparisons of a scenario's variant (``.safety``, ``.spill``, ...) with one
   of its values (the script carries its own and refuses another), and ``kernel is None``
   tests (a script never has the local compiled kernels); statements after a ``return`` or
   ``raise`` in the same block go, and so do plain aliases (``cfg = config``) left unused.
2. :func:`trim_script`: of the module-level statements, those the roots reach are kept: the
   entry functions, statements that do something (calls, ``if``), definitions registered by a
   decorator call. A definition is reached when a kept statement names it (annotations
   included: conservative); a method of a kept class is kept when some kept code reads an
   attribute of that name (``x.name``, ``getattr(x, "name")``) other than on an imported
   module (``np.save`` keeps no ``save`` method), or when it is a dunder. Definitions named in
   ``excluded`` (a safety mode the script does not carry) are never reached: kept code that
   still names one finds it bound to None, as the inliner binds a version fallback's imports.
   Imports keep only the names kept code uses.
3. The docs of names stay in the package: a public docstring is cut to its first paragraph,
   a private helper's and the ``#:`` comments of constants and fields go, and so does text on
   the local compiled kernels. The code's own comments stay.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

#: text about the local compiled kernels (rps_pivot.accel), which scripts never carry
KERNEL_TEXT = re.compile(r"kernel|\baccel\b|numba", re.IGNORECASE)

_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef)


@dataclass(frozen=True)
class Trimmed:
    """The trimmed script and what was dropped.

    Attributes
    ----------
    text : the script's source, trimmed.
    dropped : module-level names dropped, in source order.
    dropped_methods : ``Class.method`` names dropped.
    absent : excluded names kept code still names (bound to None).
    """

    text: str
    dropped: tuple[str, ...]
    dropped_methods: tuple[str, ...]
    absent: tuple[str, ...]


# -------------------- 1. branches known for this script


def _known(test: ast.expr, facts: Mapping[str, tuple[str, tuple[str, ...]]]) -> bool | None:
    """The value of an ``if`` test in this script (None: not known).

    ``facts``: attribute name -> (its value in this script, the values it may take); a test
    ``x.name == "v"`` (``!=``, ``in``, ``not in`` a tuple) with ``v`` among those values is known.
    """
    if isinstance(test, ast.BoolOp):
        values = [_known(v, facts) for v in test.values]
        decisive = isinstance(test.op, ast.Or)  # or: one True decides; and: one False
        if decisive in values:
            return decisive
        return (not decisive) if all(v is not None for v in values) else None
    if isinstance(test, ast.UnaryOp) and isinstance(test.op, ast.Not):
        value = _known(test.operand, facts)
        return None if value is None else not value
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1):
        return None
    left, op, right = test.left, test.ops[0], test.comparators[0]
    name = left.attr if isinstance(left, ast.Attribute) else getattr(left, "id", None)
    if name is None:
        return None
    if isinstance(right, ast.Constant) and right.value is None and name.endswith("kernel"):
        return isinstance(op, ast.Is) if isinstance(op, (ast.Is, ast.IsNot)) else None
    if name not in facts:
        return None
    value, allowed = facts[name]
    if isinstance(op, (ast.Eq, ast.NotEq)) and isinstance(right, ast.Constant):
        options: list[object] = [right.value]
    elif isinstance(op, (ast.In, ast.NotIn)) and isinstance(right, (ast.Tuple, ast.Set)):
        options = [e.value if isinstance(e, ast.Constant) else None for e in right.elts]
    else:
        return None
    if not options or not all(isinstance(o, str) and o in allowed for o in options):
        return None
    return (value in options) == isinstance(op, (ast.Eq, ast.In))


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _dedented(lines: list[str], by: int) -> list[str]:
    return [ln[by:] if ln[:by].strip() == "" else ln for ln in lines]


def _fold_one(text: str, facts: Mapping[str, tuple[str, tuple[str, ...]]]) -> str | None:
    """``text`` with its first known ``if`` folded (None: there is none)."""
    tree = ast.parse(text)
    parent_body: dict[int, list[ast.stmt]] = {}
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            block = getattr(node, field, None)
            if isinstance(block, list):
                for stmt in block:
                    parent_body[id(stmt)] = block
    lines = text.splitlines()
    for block in {id(b): b for b in parent_body.values()}.values():
        ends = [i for i, s in enumerate(block) if isinstance(s, (ast.Return, ast.Raise))]
        if ends and ends[0] < len(block) - 1:  # what follows a return is never run
            first = _span(block[ends[0] + 1])[0]
            last = block[-1].end_lineno or block[-1].lineno
            return "\n".join([*lines[: first - 1], *lines[last:]]) + "\n"
    for fn in ast.walk(tree):
        if not isinstance(fn, _FUNCTIONS):
            continue
        mentions: dict[str, int] = {}
        for n in ast.walk(fn):
            for name in [n.id] if isinstance(n, ast.Name) else getattr(n, "names", []):
                if isinstance(name, str):  # (global / nonlocal names; not import aliases)
                    mentions[name] = mentions.get(name, 0) + 1
        for stmt in ast.walk(fn):
            if (
                isinstance(stmt, ast.Assign)
                and len(stmt.targets) == 1
                and isinstance(stmt.targets[0], ast.Name)
                and mentions.get(stmt.targets[0].id) == 1
                and isinstance(stmt.value, (ast.Name, ast.Constant))
            ):  # a plain alias that folding left unused
                alone = len(parent_body.get(id(stmt), [])) == 1
                new = [" " * stmt.col_offset + "pass"] if alone else []
                last = stmt.end_lineno or stmt.lineno
                return "\n".join([*lines[: stmt.lineno - 1], *new, *lines[last:]]) + "\n"
    for node in ast.walk(tree):
        if not isinstance(node, ast.If):
            continue
        value = _known(node.test, facts)
        head = node.test.end_lineno or node.lineno  # the test may span lines
        if value is None or node.body[0].lineno <= head:
            continue  # unknown, or a one-line ``if x: y``
        first, last = node.lineno, node.end_lineno or node.lineno
        col = _indent(lines[first - 1])
        body_end = node.body[-1].end_lineno or node.body[-1].lineno
        if value:
            body = lines[head:body_end]
            new = _dedented(body, _indent(lines[node.body[0].lineno - 1]) - col)
        elif not node.orelse:
            alone = len(parent_body.get(id(node), [])) == 1
            new = [" " * col + "pass"] if alone else []
        elif lines[node.orelse[0].lineno - 1].lstrip().startswith("elif"):
            at = node.orelse[0].lineno
            new = [lines[at - 1].replace("elif", "if", 1), *lines[at:last]]
        else:
            start = next(
                n
                for n in range(body_end + 1, node.orelse[0].lineno + 1)
                if lines[n - 1].strip().startswith("else")
            )
            if node.orelse[0].lineno <= start:
                continue  # ``else: y`` on one line
            body = lines[start:last]
            new = _dedented(body, _indent(lines[node.orelse[0].lineno - 1]) - col)
        return "\n".join([*lines[: first - 1], *new, *lines[last:]]) + "\n"
    return None


def fold_branches(text: str, facts: Mapping[str, tuple[str, tuple[str, ...]]]) -> str:
    """``text`` with every ``if`` whose test is known replaced by its branch (:func:`_known`)."""
    while True:
        folded = _fold_one(text, facts)
        if folded is None:
            return text
        text = folded


# -------------------- 2. what the entry reaches


def _span(stmt: ast.stmt) -> tuple[int, int]:
    first = min([stmt.lineno] + [d.lineno for d in getattr(stmt, "decorator_list", [])])
    return first, stmt.end_lineno or stmt.lineno


def _bound(stmt: ast.stmt) -> set[str]:
    """Names a module-level statement binds (empty: it is not a definition)."""
    if isinstance(stmt, (*_FUNCTIONS, ast.ClassDef)):
        return {stmt.name}
    if isinstance(stmt, (ast.Import, ast.ImportFrom)):
        return {(a.asname or a.name).partition(".")[0] for a in stmt.names}
    if isinstance(stmt, ast.If) and all(
        isinstance(s, (ast.Import, ast.ImportFrom, ast.Assign)) for s in stmt.body + stmt.orelse
    ):  # an import switch (sys.version_info)
        return set().union(*(_bound(s) for s in stmt.body + stmt.orelse))
    targets: list[ast.expr] = []
    if isinstance(stmt, ast.Assign):
        targets = list(stmt.targets)
    elif isinstance(stmt, ast.AnnAssign):
        targets = [stmt.target]
    return {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}


def _registered(stmt: ast.stmt) -> bool:
    """A definition with a decorator call (``@register("x")``): registration is its use."""
    return any(isinstance(d, ast.Call) for d in getattr(stmt, "decorator_list", []))


def _is_docstring(stmt: ast.stmt) -> bool:
    return (
        isinstance(stmt, ast.Expr)
        and isinstance(stmt.value, ast.Constant)
        and isinstance(stmt.value.value, str)
    )


class _Uses(ast.NodeVisitor):
    """Names loaded and attribute names read, in the code visited."""

    def __init__(self, modules: set[str]) -> None:
        self.names: set[str] = set()
        self.attrs: set[str] = set()
        self.modules = modules

    def visit_Name(self, node: ast.Name) -> None:
        self.names.add(node.id)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if not (isinstance(node.value, ast.Name) and node.value.id in self.modules):
            self.attrs.add(node.attr)
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        if isinstance(func, ast.Name) and func.id in ("getattr", "hasattr", "setattr"):
            if len(node.args) > 1 and isinstance(node.args[1], ast.Constant):
                self.attrs.add(str(node.args[1].value))
        self.generic_visit(node)


@dataclass
class _Reach:
    kept: set[int]  # ids of the kept module-level statements
    methods: set[int]  # ids of the kept methods
    names: set[str]  # names the kept code loads


def _reach(body: list[ast.stmt], roots: list[ast.stmt], excluded: set[str]) -> _Reach:
    modules = {
        (a.asname or a.name).partition(".")[0]
        for s in body
        if isinstance(s, ast.Import)
        for a in s.names
    }
    defines: dict[str, list[ast.stmt]] = {}
    for stmt in body:
        for name in _bound(stmt):
            defines.setdefault(name, []).append(stmt)
    out = _Reach({id(s) for s in roots}, set(), set())
    attrs: set[str] = set()
    pending: dict[str, list[ast.stmt]] = {}  # attribute -> methods waiting for it
    todo: list[ast.AST] = list(roots)
    while todo:
        node = todo.pop()
        uses = _Uses(modules)
        if isinstance(node, ast.ClassDef):
            for part in [*node.decorator_list, *node.bases, *node.keywords]:
                uses.visit(part)
            for item in node.body:
                if not isinstance(item, _FUNCTIONS):
                    uses.visit(item)
                elif (item.name.startswith("__") and item.name.endswith("__")) or (
                    item.name in attrs
                ):
                    out.methods.add(id(item))
                    todo.append(item)
                else:
                    pending.setdefault(item.name, []).append(item)
        else:
            uses.visit(node)
        for attr in uses.attrs - attrs:
            attrs.add(attr)
            for method in pending.pop(attr, []):
                out.methods.add(id(method))
                todo.append(method)
        out.names |= uses.names
        for name in uses.names - excluded:
            for stmt in defines.get(name, []):
                if id(stmt) not in out.kept:
                    out.kept.add(id(stmt))
                    todo.append(stmt)
    return out


def reached_names(text: str, names: Iterable[str]) -> set[str]:
    """The module-level names the definitions of ``names`` reach (themselves included)."""
    body = ast.parse(text).body
    names = set(names)
    roots = [s for s in body if _bound(s) & names]
    reach = _reach(body, roots, set())
    return set().union(*(_bound(s) for s in body if id(s) in reach.kept)) if roots else set()


def _used_import(stmt: ast.Import | ast.ImportFrom, used: set[str]) -> str | None:
    """The import with only the names in ``used`` (None: unchanged)."""
    keep = [a for a in stmt.names if (a.asname or a.name).partition(".")[0] in used]
    if len(keep) == len(stmt.names):
        return None
    if isinstance(stmt, ast.Import):
        return ast.unparse(ast.Import(names=keep))
    return ast.unparse(ast.ImportFrom(module=stmt.module, names=keep, level=stmt.level))


def trim_script(
    text: str,
    entry: Iterable[str] = ("main",),
    excluded: Iterable[str] = (),
    absent_note: str = "not in this script: never reached",
    absent_after: str | None = None,
) -> Trimmed:
    """``text`` with what ``entry`` does not reach dropped, docstrings cut (see the doc).

    ``absent_after``: the line after which the excluded names kept code still names are bound
    to None (``absent_note`` its comment); by default after the imports.
    """
    tree = ast.parse(text)
    lines = text.splitlines()
    excluded = set(excluded)
    body = list(tree.body)
    entry = set(entry)
    roots = [
        s
        for s in body
        if (isinstance(s, ast.ImportFrom) and s.module == "__future__")
        or not _bound(s)
        or _bound(s) & entry
        or (_registered(s) and not _bound(s) & excluded)
    ]
    reach = _reach(body, roots, excluded)

    dropped_lines: set[int] = set()
    replaced: dict[int, list[str]] = {}
    dropped: list[str] = []
    dropped_methods: list[str] = []

    def drop(stmt: ast.stmt) -> None:
        first, last = _span(stmt)
        while first > 1 and lines[first - 2].lstrip().startswith("#"):
            first -= 1  # the comment block written right above it
        dropped_lines.update(range(first, last + 1))

    for stmt in body:
        if id(stmt) not in reach.kept:
            drop(stmt)
            dropped.extend(sorted(_bound(stmt)))
        elif isinstance(stmt, ast.Import) or (
            isinstance(stmt, ast.ImportFrom) and stmt.module != "__future__"
        ):
            new = _used_import(stmt, reach.names)
            if new is not None:
                replaced[stmt.lineno] = [new]
                replaced.update({n: [] for n in range(stmt.lineno + 1, stmt.end_lineno + 1)})
        elif isinstance(stmt, ast.ClassDef):
            gone = [
                s for s in stmt.body if isinstance(s, _FUNCTIONS) and id(s) not in reach.methods
            ]
            if len(gone) < len(stmt.body):
                for method in gone:
                    drop(method)
                    dropped_methods.append(f"{stmt.name}.{method.name}")
    replaced.update(_short_docstrings(tree, lines, dropped_lines))

    absent = sorted(reach.names & excluded)
    imports = [
        s for s in body if isinstance(s, (ast.Import, ast.ImportFrom)) and id(s) in reach.kept
    ]
    after = max((s.end_lineno or s.lineno for s in imports), default=0)
    if absent_after is not None:
        after = next((n for n, ln in enumerate(lines, 1) if ln == absent_after), after)
    out: list[str] = []
    for n, line in enumerate(lines, start=1):
        if n == after + 1 and absent:
            out += ["", f"# {absent_note}", f"{' = '.join(absent)} = None", ""]
        if n in dropped_lines:
            continue
        if n in replaced:
            out.extend(replaced[n])
            continue
        stripped = line.lstrip()
        if stripped.startswith("#:") or (stripped.startswith("#") and KERNEL_TEXT.search(stripped)):
            continue  # the docs of names (and text on the kernels) stay in the package
        if "  # " in line and KERNEL_TEXT.search(line.partition("  # ")[2]):
            line = line.partition("  # ")[0]
        out.append(line)
    result = re.sub(r"\n{4,}", "\n\n\n", "\n".join(out).rstrip("\n") + "\n")
    ast.parse(result)
    return Trimmed(result, tuple(dropped), tuple(dropped_methods), tuple(absent))


# -------------------- 3. docstrings


def _short_docstrings(
    tree: ast.Module, lines: list[str], dropped: set[int]
) -> dict[int, list[str]]:
    """Line -> replacement lines (``[]``: drop): each public docstring cut to its first
    paragraph, without sentences on the local compiled kernels; private ones dropped."""
    out: dict[int, list[str]] = {}
    for node in ast.walk(tree):
        if not isinstance(node, (*_FUNCTIONS, ast.ClassDef)):
            continue
        if not node.body or not _is_docstring(node.body[0]):
            continue
        doc = node.body[0]
        first, last = doc.lineno, doc.end_lineno or doc.lineno
        if first in dropped:
            continue
        head = re.split(r"\n[ \t]*\n", "\n".join(lines[first - 1 : last]))[0]
        indent = " " * _indent(lines[first - 1])
        if node.name.startswith("_") and not node.name.endswith("__"):
            head = ""  # a private helper's docstring stays in the package
        elif KERNEL_TEXT.search(head):
            sentences = re.split(r"(?<=[.;])\s+", " ".join(head.split()).strip('"'))
            kept = [s for s in sentences if not KERNEL_TEXT.search(s)]
            head = indent + '"""' + " ".join(kept).rstrip(";") + '"""' if kept else ""
        elif not head.rstrip().endswith('"""'):
            one_line = "\n" not in head
            head = head.rstrip() + '"""' if one_line else head + "\n" + indent + '"""'
        new = head.split("\n") if head else []
        if not new and len(node.body) == 1:
            new = [indent + "pass"]
        if new != lines[first - 1 : last]:
            out[first] = new
            out.update({n: [] for n in range(first + 1, last + 1)})
    return out
