"""Every name of the rps API v2 surface exists in the shim, spelled, shaped and valued the same.

``tests/data/golden/robotarium-v2-surface.md`` lists the v2 package's modules, classes, class
constants (values), methods and functions (parameter names and defaults). The test walks it:
each module is imported through the ``rps`` alias, each constant compared to 1e-6, each callable's
parameters compared by name, kind and default. The shim may add trailing parameters that have
defaults (``SHIM_EXTRAS``, e.g. an optional ``rng``), nothing else.
"""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

SURFACE = Path(__file__).parent / "data" / "golden" / "robotarium-v2-surface.md"
SHIM_EXTRAS = {"rng"}

_MODULE = re.compile(r"^## `(?P<name>[\w.]+)`")
_CLASS = re.compile(r"^- class `(?P<name>\w+)\((?P<bases>[\w, ]*)\)`")
_CONST = re.compile(r"^  - `(?P<name>[A-Z_][A-Z0-9_]*) = (?P<value>.+)`$")
_CALL = re.compile(r"^(?P<indent>  )?- `(?P<name>\w+)\((?P<params>.*)\)(?: -> [^`]+)?`")


def _split_params(text: str) -> list[str]:
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur.strip())
    return out


def _param(text: str) -> tuple[str, bool, object]:
    """(name, has_default, default) of ``name[: type][ = default]`` (``**kwargs`` kept as is)."""
    name, default = text, None
    has_default = False
    if "=" in text:
        name, default_text = (t.strip() for t in text.split("=", 1))
        has_default = True
        default = eval(default_text, {"np": np})  # literals from the surface listing
    name = name.split(":", 1)[0].strip()
    return name, has_default, default


def _entries():
    module = cls = None
    for line in SURFACE.read_text().splitlines():
        if m := _MODULE.match(line):
            module, cls = m["name"], None
        elif m := _CLASS.match(line):
            cls = m["name"]
            yield ("class", module, None, cls, m["bases"])
        elif m := _CONST.match(line):
            yield ("const", module, cls, m["name"], m["value"])
        elif m := _CALL.match(line):
            owner = cls if m["indent"] else None
            if not m["indent"]:
                cls = None
            params = [_param(p) for p in _split_params(m["params"])]
            yield ("call", module, owner, m["name"], params)


ENTRIES = list(_entries())


def _ids(entry) -> str:
    _kind, module, owner, name, _ = entry
    return f"{module}.{owner + '.' if owner else ''}{name}"


def test_the_listing_is_walked_whole():
    kinds = [e[0] for e in ENTRIES]
    assert kinds.count("class") == 2
    assert kinds.count("const") == 26
    assert kinds.count("call") == 65


@pytest.fixture(scope="module")
def rps():
    from robotarium_shim._sim import alias

    alias.install()
    yield
    alias.uninstall()


def _resolve(module: str, owner: str | None, name: str):
    mod = importlib.import_module(module)
    target = getattr(mod, owner) if owner else mod
    return getattr(target, name)


@pytest.mark.parametrize("entry", ENTRIES, ids=_ids)
def test_surface_entry(rps, entry):
    kind, module, owner, name, detail = entry
    obj = _resolve(module, owner, name)
    if kind == "class":
        assert inspect.isclass(obj)
        if "ABC" in detail:
            assert inspect.isabstract(obj)
        return
    if kind == "const":
        expected = eval(detail, {"np": np})
        if isinstance(expected, np.ndarray):
            assert isinstance(obj, np.ndarray), f"{name} must be an np.array"
        np.testing.assert_allclose(np.asarray(obj, dtype=float), expected, rtol=0, atol=1e-6)
        if isinstance(expected, int):
            assert obj == expected
        return
    assert callable(obj)
    sig = inspect.signature(obj)
    got = list(sig.parameters.values())
    if owner is not None and not isinstance(
        inspect.getattr_static(_resolve(module, None, owner), name), (staticmethod, classmethod)
    ):
        assert got and got[0].name == "self"
    expected = [p for p in detail if p[0] != "self"]
    if got and got[0].name == "self":
        got = got[1:]
    names = [p.name if p.kind != p.VAR_KEYWORD else f"**{p.name}" for p in got]
    assert names[: len(expected)] == [p[0] for p in expected], f"{name}{sig}"
    for extra in got[len(expected) :]:
        assert extra.name in SHIM_EXTRAS and extra.default is not inspect.Parameter.empty
    for p, (pname, has_default, default) in zip(got, expected, strict=False):
        if pname.startswith("**"):
            assert p.kind == p.VAR_KEYWORD
            continue
        if has_default:
            assert p.default is not inspect.Parameter.empty, f"{name}: {pname} needs a default"
            if default is None:
                assert p.default is None
            else:
                assert p.default == pytest.approx(default, abs=1e-12), f"{name}: {pname}"
        else:
            assert p.default is inspect.Parameter.empty, f"{name}: {pname} has no default in v2"


def test_rps_robotarium_abc_is_importable_and_is_the_base(rps):
    from rps.robotarium import Robotarium
    from rps.robotarium_abc import ARobotarium

    assert issubclass(Robotarium, ARobotarium)
    with pytest.raises(TypeError):
        ARobotarium()


def test_v2_public_example_imports(rps):
    from rps.utilities.barrier_certificates import _solve_qp  # noqa: F401
    from rps.utilities.sensors import (  # noqa: F401
        simulate_distance_sensors,
        simulate_distance_sensors_without_robots,
    )


def test_module_distance_sensor_functions():
    from robotarium_shim.robotarium import ARobotarium as A
    from robotarium_shim.utilities.sensors import (
        simulate_distance_sensors,
        simulate_distance_sensors_without_robots,
    )

    poses = np.array([[0.0, 0.5], [0.0, 0.0], [0.0, np.pi]])
    wall = np.array([[[1.0, -1.0], [1.0, 1.0]]])  # x = 1 from y = -1 to 1
    common = (A.DISTANCE_SENSOR_RANGE, 0.0, 0.0, 0.0)
    d = simulate_distance_sensors(
        poses, wall, A.DISTANCE_SENSORS_ORIENTATION, A.ROBOT_DIAMETER, A.CENTER_OFFSET, *common
    )
    assert d.shape == (7, 2)
    # Robot 0's front sensor starts 0.05 + 0.01 ahead; robot 1's disc (radius 0.055) is centred
    # 0.01 ahead of its pose (it faces -x), at x = 0.49.
    assert d[3, 0] == pytest.approx(0.49 - 0.055 - 0.06, abs=1e-9)
    d_free = simulate_distance_sensors_without_robots(
        poses, wall, A.DISTANCE_SENSORS_ORIENTATION, *common
    )
    assert d_free[3, 0] == pytest.approx(1.0 - 0.05, abs=1e-9)  # the wall, through robot 1


def test_facades_list_exactly_the_surface_functions():
    from robotarium_shim._sim.surface import V2_NAMES

    listed: dict[str, set[str]] = {}
    for _kind, module, owner, name, _ in ENTRIES:
        if owner is None:
            target = "robotarium_shim" + module[len("rps") :]
            listed.setdefault(target, set()).add(name)
    modules = {k: set(v) for k, v in V2_NAMES.items() if v}
    assert modules == listed


def test_strict_mode_imports_only_the_v2_surface():
    import sys

    from robotarium_shim._sim import alias
    from robotarium_shim._sim.settings import use_settings

    alias.uninstall()
    alias.install()
    try:
        with use_settings(strict=True):
            from rps.robotarium import Robotarium
            from rps.utilities import barrier_certificates, misc

            assert callable(barrier_certificates.create_uni_barrier_certificate_with_boundary)
            assert callable(barrier_certificates._solve_qp)
            for module, name in (
                (misc, "at_pose"),
                (misc, "as_matrix"),
                (barrier_certificates, "create_unicycle_barrier_certificate"),
                (barrier_certificates, "testbed_rows"),
                (sys.modules["rps.robotarium"], "harness"),
            ):
                assert not hasattr(module, name)
            with pytest.raises(ImportError):
                from rps.utilities.misc import generate_initial_conditions  # noqa: F401
            r = Robotarium(
                number_of_robots=1,
                initial_conditions=np.zeros((3, 1)),
                skip_initialization=True,
                sim_in_real_time=False,
            )
            with pytest.raises(AttributeError):
                r.report()
    finally:
        alias.uninstall()
    # Outside strict mode the full modules come back, v1 aliases included.
    alias.install()
    try:
        from rps.utilities import misc as full

        assert hasattr(full, "at_pose")
    finally:
        alias.uninstall()
