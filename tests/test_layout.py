"""The shape of the tree, read from the sources (ast; nothing is imported but in a subprocess).

Every module of ``rps_pivot/`` and ``robotarium_shim/``: no import cycle between modules (lazy
imports inside functions count), the layers of ``rps_pivot`` importing only downwards
(docs/DEVELOPING.md draws them), and no function over 80 lines in the mission loop.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("rps_pivot", "robotarium_shim")
MAX_MISSION_FUNCTION = 80

#: layer of rps_pivot -> the layers it may import (its own included); cli.py sits on top
LAYERS = {
    "model": {"model"},
    "accel": {"model", "accel"},
    "mission": {"model", "mission"},
    "studies": {"model", "accel", "mission", "studies"},
    "testbed": {"model", "accel", "mission", "studies", "testbed"},
}


def _sources(folders: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file, for every module below ``folders`` (the two packages)."""
    out = {}
    for package in folders:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


SOURCES = _sources()


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute module a ``from`` import names, relative imports resolved."""
    if not node.level:
        return node.module or ""
    is_package = SOURCES[module].name == "__init__.py"
    parts = module.split(".") if is_package else module.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join([*parts, node.module] if node.module else parts)


def _imports(module: str) -> set[str]:
    """The modules of the two packages that ``module`` imports (anywhere in it)."""
    tree = ast.parse(SOURCES[module].read_text())
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, node)
            names = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in SOURCES else base for a in node.names
            ]
        else:
            continue
        for name in names:
            while name and name not in SOURCES:  # `import a.b.c` binds a; the file is the deepest
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


GRAPH = {m: _imports(m) for m in SOURCES}


def _cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(component)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _path_through(component: set[str]) -> str:
    """One cycle inside ``component``, as ``a -> b -> a``."""
    start = min(component)
    path, seen = [start], {start}
    while True:
        nxt = sorted(GRAPH[path[-1]] & component)
        back = [n for n in nxt if n in seen]
        if back:
            return " -> ".join([*path[path.index(back[0]) :], back[0]])
        path.append(nxt[0])
        seen.add(nxt[0])


def test_the_graph_sees_the_imports():
    # a known edge of each kind: absolute, relative, lazy (inside a function), subpackage import
    assert "rps_pivot.model.geometry" in GRAPH["rps_pivot.mission.loop"]
    assert "rps_pivot.mission.rounds" in GRAPH["rps_pivot.mission.loop"]
    assert "rps_pivot.mission.display" in GRAPH["rps_pivot.mission.loop"]
    assert "rps_pivot.model.tiling" in GRAPH["rps_pivot.mission.start"]
    assert "robotarium_shim._sim.alias" in GRAPH["rps_pivot.studies.scenarios"]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]


def test_the_developers_layout_block_names_every_module():
    block = (ROOT / "docs" / "DEVELOPING.md").read_text().split("```")[1]
    named = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", block))
    missing = [
        str(path.relative_to(ROOT))
        for path in SOURCES.values()
        if path.name != "__init__.py" and path.stem not in named
    ]
    assert not missing, f"docs/DEVELOPING.md's layout block does not name {missing}"


def test_no_import_cycle():
    cycles = _cycles(GRAPH)
    assert not cycles, "import cycles: " + "; ".join(_path_through(c) for c in cycles)


def test_layers_import_only_downwards():
    wrong = []
    for module, deps in GRAPH.items():
        parts = module.split(".")
        if parts[0] != "rps_pivot" or len(parts) < 3:
            continue  # rps_pivot itself and cli.py (on top) import anything
        allowed = LAYERS[parts[1]]
        for dep in sorted(deps):
            dparts = dep.split(".")
            # a layer's package itself (its __init__) counts as the layer
            if dparts[0] == "rps_pivot" and (len(dparts) < 2 or dparts[1] not in allowed):
                wrong.append(f"{module} -> {dep}")
            if dparts[0] == "robotarium_shim" and parts[1] in ("model", "mission"):
                wrong.append(f"{module} -> {dep} (the model and the mission use the rps API)")
    assert not wrong, "imports against the layers: " + ", ".join(wrong)


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def test_no_function_over_80_lines_in_the_mission_loop():
    long = []
    for name, path in SOURCES.items():
        if not name.startswith("rps_pivot.mission."):
            continue
        for fn in _functions(ast.parse(path.read_text())):
            first = min([fn.lineno] + [d.lineno for d in fn.decorator_list])
            lines = fn.end_lineno - first + 1
            if lines > MAX_MISSION_FUNCTION:
                long.append(f"{path.relative_to(ROOT)}:{fn.lineno} {fn.name} ({lines} lines)")
    assert not long, f"functions over {MAX_MISSION_FUNCTION} lines: {long}"


def test_the_run_loop_is_a_sequence_of_named_phases():
    tree = ast.parse(SOURCES["rps_pivot.mission.loop"].read_text())
    run = next(f for f in _functions(tree) if f.name == "run")
    calls = [n for n in ast.walk(run) if isinstance(n, ast.Call)]
    called = [
        n.func.attr
        for n in sorted(calls, key=lambda n: (n.lineno, n.col_offset))
        if isinstance(n.func, ast.Attribute)
    ]
    phases = ["record", "operator", "sense", "decide", "certify", "actuate"]
    assert [c for c in called if c in phases] == phases
    assert run.end_lineno - run.lineno + 1 <= 25


def test_public_names_are_re_exported_lazily():
    code = (
        "import sys, rps_pivot\n"
        "before = sorted(m for m in sys.modules if m.startswith('rps_pivot'))\n"
        "missing = [n for n in rps_pivot.EXPORTS if getattr(rps_pivot, n) is None]\n"
        "print(before, missing, rps_pivot.run_local.__module__)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.split()
    assert out == ["['rps_pivot']", "[]", "rps_pivot.studies.scenarios"]


# -------------------- private names stay private

#: folders whose modules the privacy rules cover (tests may test a module's own helpers)
PRIVACY_FOLDERS = ("rps_pivot", "robotarium_shim", "benchmarks", "experiments")

#: underscore names of the testbed's rps API v2 (docs/shim.md): scripts use them, so may we
RPS_API = frozenset(
    {
        "_solve_qp",
        "_fig",
        "_axes_handle",
        "_threshold",
        "_uni_to_diff",
        "_diff_to_uni",
        "_validate",
        "_initialize_visualization",
        "_draw_robots",
        "_calculate_endpoints",
        "_draw_distance_rays",
        "_draw_distance_endpoints",
    }
)

_SHIM = (
    "the shim's machinery and the Robotarium it simulates are one component: a Robotarium "
    "shows scripts only rps's names, so the counts, generator and hooks the shim's own modules "
    "use on it carry an underscore (the verifier reads them through harness())"
)

#: (module, private name it imports or reads from another object) -> why it is allowed
PRIVATE_EXCEPTIONS: dict[tuple[str, str], str] = {
    ("robotarium_shim._sim.errors", "_record_qp_failure"): _SHIM,
    ("robotarium_shim._sim.startup", "_startup_iterations"): _SHIM,
    ("robotarium_shim._sim.startup_drive", "_advance"): _SHIM,
    ("robotarium_shim._sim.startup_drive", "_iterations"): _SHIM,
    ("robotarium_shim.utilities.sensors", "_rng"): _SHIM,
    ("robotarium_shim.robotarium", "_errors"): _SHIM,
    ("robotarium_shim.robotarium", "_last_step_errors"): _SHIM,
    ("robotarium_shim.robotarium", "_iterations"): _SHIM,
    ("robotarium_shim.robotarium", "_startup_iterations"): _SHIM,
    ("robotarium_shim.robotarium", "_startup_error"): _SHIM,
    ("robotarium_shim.robotarium", "_min_pair_distance"): _SHIM,
    ("robotarium_shim.robotarium", "_min_wall_margin"): _SHIM,
    ("robotarium_shim.robotarium", "_compute_times"): _SHIM,
    ("robotarium_shim.robotarium", "_hardware"): _SHIM,
    ("robotarium_shim.robotarium", "_assess"): _SHIM,
    ("robotarium_shim._sim.certificates", "_solve"): (
        "the unicycle certificate wraps an si certificate of the same module and calls its "
        "solver; the certificates are callables whose only public face is rps's call"
    ),
    ("robotarium_shim._sim.runner", "_getframe"): (
        "sys._getframe: the import blocker needs the importing frame (no public equivalent)"
    ),
}


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_uses(tree: ast.AST) -> list[tuple[int, str, str]]:
    """(line, private name, what) for each import of another module's underscore name and each
    read of an underscore attribute of anything but ``self``, ``cls`` or ``super()``."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            for a in node.names:
                if _private(a.name):
                    found.append((node.lineno, a.name, f"from {node.module} import {a.name}"))
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            value = node.value
            own = isinstance(value, ast.Name) and value.id in ("self", "cls")
            own = own or (
                isinstance(value, ast.Call)
                and isinstance(value.func, ast.Name)
                and value.func.id == "super"
            )
            if not own:
                found.append((node.lineno, node.attr, ast.unparse(node)))
    return found


def test_the_privacy_check_sees_private_uses():
    code = (
        "from m import _a, b\nimport x\nclass C:\n    def f(self, o):\n"
        "        return self._own, super()._base, o._theirs, x._y, o.__len__, o._replace\n"
    )
    assert {name for _, name, _ in _private_uses(ast.parse(code))} == {
        "_a",
        "_theirs",
        "_y",
        "_replace",
    }


def test_no_module_uses_another_modules_or_objects_private_names():
    """No module imports another module's underscore names or reads another object's
    underscore attributes, but for the rps API's own and :data:`PRIVATE_EXCEPTIONS`."""
    found, used = [], set()
    for module, path in _sources(PRIVACY_FOLDERS).items():
        for line, name, what in _private_uses(ast.parse(path.read_text())):
            if name in RPS_API or name in {"_replace", "_asdict", "_fields"}:
                continue  # the rps API's names, namedtuple's public methods
            if (module, name) in PRIVATE_EXCEPTIONS:
                used.add((module, name))
                continue
            found.append(f"{path.relative_to(ROOT)}:{line} {what}")
    assert not found, "private names used from outside: " + ", ".join(found)
    stale = sorted(set(PRIVATE_EXCEPTIONS) - used)
    assert not stale, f"exceptions no longer needed (remove them): {stale}"
