"""Run-wide shim settings: arena profile, fast mode, figure override, seed, strictness.

Settings are resolved at call time from environment variables, then overridden by any
active :func:`use_settings` context. Nothing is read or stored at import time.

Environment variables
---------------------
``RPS_SHIM_ARENA``      arena profile name (``testbed`` or ``paper``)
``RPS_SHIM_FAST``       boolean; when true, ``sim_in_real_time`` never sleeps
``RPS_SHIM_NO_FIGURE``  boolean; when true, figures are forced off
``RPS_SHIM_SEED``       integer seed of the per-Robotarium random generator
``RPS_SHIM_STRICT``     boolean; testbed mode: v1 names are absent (errors are still only counted)
``RPS_SHIM_FAIL_FAST``  boolean; when true, the first too-close or out-of-bounds step raises
``RPS_SHIM_REPORT``     path; ``debug()`` also writes its report there as JSON
``RPS_SHIM_SOLVER``     barrier QP solver: ``osqp`` (default, fast) or ``testbed`` (cvxopt, the
                        testbed's settings)
``RPS_SHIM_STARTUP_LIMIT``  integer; the start-up drive gives up after this many iterations
                        (unset: no cap, as on the testbed)
``RPS_SHIM_HARDWARE``   hardware model: ``gternal`` (:mod:`robotarium_shim._sim.hardware`) or
                        ``off`` (default: the exact simulator)
``RPS_SHIM_HARDWARE_DRAW``  integer; which draw of the hardware model's per-robot errors
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

__all__ = [
    "ENV_VARS",
    "SOLVERS",
    "ShimSettings",
    "current_settings",
    "current_solver",
    "use_settings",
]

ENV_VARS = {
    "arena": "RPS_SHIM_ARENA",
    "fast": "RPS_SHIM_FAST",
    "show_figure": "RPS_SHIM_NO_FIGURE",
    "seed": "RPS_SHIM_SEED",
    "strict": "RPS_SHIM_STRICT",
    "fail_fast": "RPS_SHIM_FAIL_FAST",
    "report_path": "RPS_SHIM_REPORT",
    "solver": "RPS_SHIM_SOLVER",
    "startup_limit": "RPS_SHIM_STARTUP_LIMIT",
    "hardware": "RPS_SHIM_HARDWARE",
    "hardware_draw": "RPS_SHIM_HARDWARE_DRAW",
}

#: Barrier QP solvers: OSQP (set up once, updated in place) or the testbed's cvxopt settings.
SOLVERS = ("osqp", "testbed")

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off", ""}


@dataclass(frozen=True)
class ShimSettings:
    """Settings of the local Robotarium simulator.

    Parameters
    ----------
    arena : str
        Arena profile name (see :func:`robotarium_shim._sim.arena.get_profile`).
    fast : bool
        Never sleep to keep real time, whatever the script's ``sim_in_real_time``.
    show_figure : bool or None
        ``None`` uses the script's ``show_figure`` kwarg; ``True``/``False`` force it.
    seed : int
        Seed of the single random generator each Robotarium owns.
    strict : bool
        Testbed mode: the rps API v1 names (``call_at_scripts_end``, ``figure``, ``axes``,
        ``boundaries``, ``time_step``, the v1 utility functions) are absent and
        ``number_of_robots`` must be given. Errors are counted to the end, as the testbed does.
    fail_fast : bool
        Raise ``RuntimeError`` on the first too-close or out-of-bounds step.
    report_path : str or None
        Where ``debug()`` also writes its :class:`~robotarium_shim.robotarium.DebugReport` as
        JSON (``None``: nowhere).
    solver : str
        Barrier QP solver: ``"osqp"`` (default) or ``"testbed"`` (cvxopt with the testbed's
        reltol = feastol = 1e-2, maxiters = 50; needs the ``testbed`` extra).
    startup_limit : int or None
        Iterations after which the start-up drive gives up and the Robotarium records the hard
        error "never reaches its initial conditions" (``None``: no cap, as on the testbed).
    hardware : GTernalModel or None
        The hardware model (:mod:`robotarium_shim._sim.hardware`); a name (``"gternal"``) or
        ``"off"`` given here is resolved on creation. ``None``: the exact simulator.
    hardware_draw : int
        Which draw of the hardware's random errors (with ``seed``, seeds the model's own
        generator, so the charger draw does not change with it).
    """

    arena: str = "testbed"
    fast: bool = False
    show_figure: bool | None = None
    seed: int = 0
    strict: bool = False
    fail_fast: bool = False
    report_path: str | None = None
    solver: str = "osqp"
    startup_limit: int | None = None
    hardware: object = None
    hardware_draw: int = 0

    def __post_init__(self) -> None:
        from robotarium_shim._sim.hardware import resolve_hardware

        object.__setattr__(self, "hardware", resolve_hardware(self.hardware))
        if (
            isinstance(self.hardware_draw, bool)
            or not isinstance(self.hardware_draw, int)
            or self.hardware_draw < 0
        ):
            raise ValueError(f"hardware_draw={self.hardware_draw!r} must be a non-negative int")
        if self.solver not in SOLVERS:
            raise ValueError(
                f"solver={self.solver!r} is not a barrier solver; expected one of {SOLVERS}"
            )
        if self.startup_limit is not None and (
            isinstance(self.startup_limit, bool)
            or not isinstance(self.startup_limit, int)
            or self.startup_limit < 1
        ):
            raise ValueError(f"startup_limit={self.startup_limit!r} must be a positive int or None")
        from robotarium_shim._sim.arena import PROFILES

        if not isinstance(self.arena, str) or self.arena not in PROFILES:
            raise ValueError(
                f"arena={self.arena!r} is not a known arena profile; expected one of "
                f"{sorted(PROFILES)}"
            )
        for name in ("fast", "strict", "fail_fast"):
            value = getattr(self, name)
            if not isinstance(value, bool):
                raise TypeError(f"{name}={value!r} must be a bool")
        if self.show_figure is not None and not isinstance(self.show_figure, bool):
            raise TypeError(f"show_figure={self.show_figure!r} must be a bool or None")
        if self.report_path is not None and (
            not isinstance(self.report_path, str) or not self.report_path
        ):
            raise TypeError(f"report_path={self.report_path!r} must be a non-empty str or None")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise TypeError(f"seed={self.seed!r} must be an int")
        if self.seed < 0:
            raise ValueError(f"seed={self.seed!r} must be a non-negative int")


_overrides: contextvars.ContextVar[Mapping[str, object] | None] = contextvars.ContextVar(
    "robotarium_shim_settings_overrides", default=None
)


def _parse_bool(var: str, raw: str) -> bool:
    value = raw.strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise ValueError(
        f"{var}={raw!r} is not a boolean; expected one of 1/0/true/false/yes/no/on/off"
    )


def _parse_solver(raw: str) -> str:
    name = raw.strip().lower()
    if name not in SOLVERS:
        raise ValueError(
            f"{ENV_VARS['solver']}={raw!r} is not a barrier solver; expected one of {SOLVERS}"
        )
    return name


def _from_env(environ: Mapping[str, str]) -> dict[str, object]:
    values: dict[str, object] = {}
    if (raw := environ.get(ENV_VARS["arena"])) is not None and raw.strip():
        from robotarium_shim._sim.arena import PROFILES

        name = raw.strip().lower()
        if name not in PROFILES:
            raise ValueError(
                f"{ENV_VARS['arena']}={raw!r} is not a known arena profile; expected one of "
                f"{sorted(PROFILES)}"
            )
        values["arena"] = name
    if (raw := environ.get(ENV_VARS["fast"])) is not None:
        values["fast"] = _parse_bool(ENV_VARS["fast"], raw)
    if (raw := environ.get(ENV_VARS["show_figure"])) is not None:
        if _parse_bool(ENV_VARS["show_figure"], raw):
            values["show_figure"] = False
    if (raw := environ.get(ENV_VARS["seed"])) is not None and raw.strip():
        try:
            seed = int(raw.strip())
        except ValueError:
            raise ValueError(
                f"{ENV_VARS['seed']}={raw!r} is not an integer; expected a non-negative int"
            ) from None
        if seed < 0:
            raise ValueError(f"{ENV_VARS['seed']}={raw!r} must be a non-negative int")
        values["seed"] = seed
    if (raw := environ.get(ENV_VARS["strict"])) is not None:
        values["strict"] = _parse_bool(ENV_VARS["strict"], raw)
    if (raw := environ.get(ENV_VARS["fail_fast"])) is not None:
        values["fail_fast"] = _parse_bool(ENV_VARS["fail_fast"], raw)
    if (raw := environ.get(ENV_VARS["report_path"])) is not None and raw.strip():
        values["report_path"] = raw.strip()
    if (raw := environ.get(ENV_VARS["solver"])) is not None and raw.strip():
        values["solver"] = _parse_solver(raw)
    if (raw := environ.get(ENV_VARS["startup_limit"])) is not None and raw.strip():
        try:
            limit = int(raw.strip())
        except ValueError:
            raise ValueError(
                f"{ENV_VARS['startup_limit']}={raw!r} is not an integer; expected a positive int"
            ) from None
        if limit < 1:
            raise ValueError(f"{ENV_VARS['startup_limit']}={raw!r} must be a positive int")
        values["startup_limit"] = limit
    if (raw := environ.get(ENV_VARS["hardware"])) is not None and raw.strip():
        from robotarium_shim._sim.hardware import resolve_hardware

        try:
            values["hardware"] = resolve_hardware(raw)
        except ValueError:
            raise ValueError(
                f"{ENV_VARS['hardware']}={raw!r} is not a hardware model; expected gternal or off"
            ) from None
    if (raw := environ.get(ENV_VARS["hardware_draw"])) is not None and raw.strip():
        try:
            draw = int(raw.strip())
        except ValueError:
            raise ValueError(
                f"{ENV_VARS['hardware_draw']}={raw!r} is not an integer; expected a "
                "non-negative int"
            ) from None
        if draw < 0:
            raise ValueError(f"{ENV_VARS['hardware_draw']}={raw!r} must be a non-negative int")
        values["hardware_draw"] = draw
    return values


def current_settings(environ: Mapping[str, str] | None = None) -> ShimSettings:
    """Resolve the settings now: environment variables, then active overrides.

    Parameters
    ----------
    environ : mapping, optional
        Environment to read instead of ``os.environ``.

    Returns
    -------
    ShimSettings
    """
    env = os.environ if environ is None else environ
    raw = tuple(env.get(var) for var in ENV_VARS.values())
    overrides = _overrides.get() or {}
    try:
        return _resolved(raw, tuple(sorted(overrides.items())))
    except TypeError:  # an unhashable override value: resolve it uncached
        return _resolve(raw, overrides)


def current_solver(environ: Mapping[str, str] | None = None) -> str:
    """``current_settings().solver``, resolved alone (the barrier QP reads it on every call).

    Parameters
    ----------
    environ : mapping, optional
        Environment to read instead of ``os.environ``.
    """
    overrides = _overrides.get() or {}
    if "solver" in overrides:  # validated by use_settings
        return str(overrides["solver"])
    raw = (os.environ if environ is None else environ).get(ENV_VARS["solver"])
    return _parse_solver(raw) if raw is not None and raw.strip() else ShimSettings.solver


def _resolve(raw: tuple[str | None, ...], overrides: Mapping[str, object]) -> ShimSettings:
    env = {k: v for k, v in zip(ENV_VARS.values(), raw, strict=True) if v is not None}
    values = _from_env(env)
    values.update(overrides)
    return ShimSettings(**values)


@functools.lru_cache(maxsize=64)
def _resolved(raw: tuple[str | None, ...], overrides: tuple) -> ShimSettings:
    # Settings are read on hot paths (every _solve_qp call): the same environment and overrides
    # give the same frozen settings, so they are parsed and validated once.
    return _resolve(raw, dict(overrides))


@contextlib.contextmanager
def use_settings(**overrides: object) -> Iterator[ShimSettings]:
    """Override settings within a ``with`` block (nests; context-local).

    Parameters
    ----------
    **overrides
        Any :class:`ShimSettings` field.

    Yields
    ------
    ShimSettings
        The settings in effect inside the block.
    """
    fields = {f.name for f in dataclasses.fields(ShimSettings)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise TypeError(f"unknown setting(s) {unknown}; expected some of {sorted(fields)}")
    merged = {**(_overrides.get() or {}), **overrides}
    # Validate before activating so a bad override never leaks into the context.
    ShimSettings(**merged)
    token = _overrides.set(merged)
    try:
        yield current_settings()
    finally:
        _overrides.reset(token)
