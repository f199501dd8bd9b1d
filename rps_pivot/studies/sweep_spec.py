"""The spec of a parameter sweep: a TOML grid of configurations x seeds, read and checked.

:func:`load_spec` reads a spec file (or a packaged example by name) into a :class:`SweepSpec`,
whose :meth:`~SweepSpec.jobs` are the independent (grid cell, seed) runs. A job's id is a
readable prefix plus a hash of its full canonical config (:func:`job_id`), so a changed default
never reuses a stale result. The format is ``docs/sweeps.md``'s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rps_pivot.model.config import (
    ControllerParams,
    ScenarioConfig,
    scenario_from_mapping,
    to_mapping,
)
from rps_pivot.model.metrics import jsonable

#: Version of the run-record format; part of every job id.
RECORD_VERSION = 1


_SPEC_KEYS = {"sweep", "grid"}
#: most runs (seeds x grid cells) of one spec: each is a record on disk and a job in memory
MAX_RUNS = 100_000


_SWEEP_KEYS = {"scenario", "seeds", "base"}


#: the ScenarioConfig fields a sweep axis or a record's config may name
CONFIG_FIELDS = {f.name for f in dataclasses.fields(ScenarioConfig)}


_CONTROLLER_FIELDS = {f.name for f in dataclasses.fields(ControllerParams)}


#: a grid key "a+b" sets every named field to each of its values (linked axes)
LINK = "+"


_RESERVED = {"seed": "seeds are set by [sweep] seeds", "controller": "use controller.<field>"}


@dataclass(frozen=True)
class Job:
    """One run of a sweep: a grid cell and a seed, with its full config mapping."""

    id: str
    cell: tuple[tuple[str, Any], ...]
    seed: int
    config: dict[str, Any]
    scenario: ScenarioConfig = dataclasses.field(repr=False, compare=False)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: scenario preset, seeds, base overrides and grid.

    Build it with :func:`parse_spec` or :func:`load_spec`; :meth:`jobs` lists every run.
    """

    scenario: str
    seeds: tuple[int, ...]
    base: dict[str, Any]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    name: str = "sweep"

    @property
    def grid_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    def cells(self) -> list[tuple[tuple[str, Any], ...]]:
        """The grid cells in row-major order of the spec's keys."""
        values = [v for _, v in self.grid]
        return [
            tuple(zip(self.grid_keys, combo, strict=True)) for combo in itertools.product(*values)
        ]

    def cell_mapping(self, cell: Sequence[tuple[str, Any]], seed: int) -> dict[str, Any]:
        """The ScenarioConfig mapping of one cell and seed (preset, base, cell values, seed)."""
        from .scenarios import PRESETS

        mapping: dict[str, Any] = _deepcopy(PRESETS[self.scenario])
        base = _deepcopy(self.base)
        if isinstance(mapping.get("controller"), Mapping) and isinstance(
            base.get("controller"), Mapping
        ):
            base["controller"] = {**mapping["controller"], **base["controller"]}
        mapping.update(base)
        for linked, value in cell:
            for key in linked.split(LINK):  # "a+b" sets both fields to the value
                if key.startswith("controller."):
                    controller = mapping.setdefault("controller", {})
                    if not isinstance(controller, Mapping):
                        raise ValueError(
                            f"[sweep] base controller must be a table, got {controller!r}"
                        )
                    controller[key.split(".", 1)[1]] = value
                else:
                    mapping[key] = value
        mapping["seed"] = seed
        return mapping

    def jobs(self) -> list[Job]:
        """Every (cell, seed) job; builds each config, so a bad value raises ``ValueError``."""
        jobs = []
        for cell in self.cells():
            for seed in self.seeds:
                config = build_config(self.cell_mapping(cell, seed), _describe(cell))
                mapping = jsonable(to_mapping(config))
                jid = job_id(self.scenario, cell, seed, mapping)
                jobs.append(Job(jid, cell, seed, mapping, config))
        return jobs


def _deepcopy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {k: _deepcopy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deepcopy(v) for v in data]
    return data


def _describe(cell: Sequence[tuple[str, Any]]) -> str:
    return "grid cell " + (", ".join(f"{k}={v!r}" for k, v in cell) or "(base)")


def build_config(mapping: Mapping[str, Any], where: str) -> ScenarioConfig:
    """Build a ScenarioConfig from ``mapping``; any failure is a ``ValueError`` naming ``where``."""
    try:
        return scenario_from_mapping(mapping, where=where)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def job_id(scenario: str, cell: Sequence[tuple[str, Any]], seed: int, mapping: Mapping) -> str:
    """Readable prefix (scenario, cell values, seed) plus a hash of the canonical config."""
    canonical = json.dumps(
        {"v": RECORD_VERSION, "config": mapping}, sort_keys=True, separators=(",", ":")
    )
    digest = hashlib.sha256(canonical.encode()).hexdigest()[:12]
    names = ["+".join(p.split(".")[-1] for p in k.split(LINK)) for k, _ in cell]
    parts = [scenario] + [f"{k}={v}" for k, (_, v) in zip(names, cell, strict=True)] + [f"s{seed}"]
    prefix = re.sub(r"[^A-Za-z0-9.=+-]+", "_", "_".join(parts))[:80]
    return f"{prefix}_{digest}"


def parse_spec(data: Mapping[str, Any], name: str = "sweep") -> SweepSpec:
    """Validate a spec mapping (parsed TOML) into a :class:`SweepSpec`.

    Raises ``ValueError`` naming the key or value for unknown keys, a missing or unknown scenario,
    bad seeds, empty grid lists, grid keys that are not config fields, or a grid cell whose
    ScenarioConfig does not validate (every cell is built here, before any run).
    """
    from .scenarios import PRESETS

    _no_unknown(data, _SPEC_KEYS, "the spec")
    if "sweep" not in data:
        raise ValueError("the spec needs a [sweep] table with at least scenario = ...")
    sweep = data["sweep"]
    if not isinstance(sweep, Mapping):
        raise ValueError(f"[sweep] must be a table, got {sweep!r}")
    _no_unknown(sweep, _SWEEP_KEYS, "[sweep]")
    scenario = sweep.get("scenario")
    if scenario not in PRESETS:
        raise ValueError(f"[sweep] scenario must be one of {sorted(PRESETS)}, got {scenario!r}")
    seeds = _parse_seeds(sweep.get("seeds", 1))
    base = sweep.get("base", {})
    if not isinstance(base, Mapping):
        raise ValueError(f"[sweep] base must be a table of ScenarioConfig overrides, got {base!r}")
    if "seed" in base:
        raise ValueError("[sweep] base must not set seed; seeds are set by [sweep] seeds")
    grid_table = data.get("grid", {})
    if not isinstance(grid_table, Mapping):
        raise ValueError(f"[grid] must be a table of key = [values], got {grid_table!r}")
    grid = []
    for key, values in grid_table.items():
        _check_grid_key(key)
        if not isinstance(values, list):
            raise ValueError(f"[grid] {key} must be a list of values, got {values!r}")
        if not values:
            raise ValueError(f"[grid] {key} is an empty list; give at least one value")
        if len(set(map(canonical, values))) != len(values):
            raise ValueError(f"[grid] {key} has repeated values: {values!r}")
        grid.append((key, tuple(values)))
    runs = len(seeds) * math.prod(len(v) for _, v in grid)
    if runs > MAX_RUNS:
        raise ValueError(
            f"the sweep has {runs} runs ({len(seeds)} seeds x {runs // len(seeds)} grid cells); "
            f"at most {MAX_RUNS} are allowed in one spec"
        )
    spec = SweepSpec(scenario, seeds, _deepcopy(base), tuple(grid), name)
    build_config(spec.cell_mapping((), seeds[0]), "[sweep] base")
    spec.jobs()
    return spec


def canonical(value: Any) -> str:
    """``value`` as a canonical JSON string (sorted keys): equal cells give equal keys."""
    return json.dumps(value, sort_keys=True)


def _no_unknown(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {where}; expected some of {sorted(allowed)}")


def _check_grid_key(linked: str) -> None:
    keys = linked.split(LINK)
    if len(set(keys)) != len(keys):
        raise ValueError(f"[grid] key {linked!r} names a field twice")
    for key in keys:
        _check_one_grid_key(key)


def _check_one_grid_key(key: str) -> None:
    if key in _RESERVED:
        raise ValueError(f"[grid] key {key!r} cannot be swept: {_RESERVED[key]}")
    if key.startswith("controller."):
        sub = key.split(".", 1)[1]
        if sub not in _CONTROLLER_FIELDS:
            raise ValueError(
                f"[grid] key {key!r}: {sub!r} is not a ControllerParams field; expected one of "
                f"{sorted(_CONTROLLER_FIELDS)}"
            )
    elif key not in CONFIG_FIELDS:
        raise ValueError(
            f"[grid] key {key!r} is not a ScenarioConfig field; expected one of "
            f"{sorted(CONFIG_FIELDS - set(_RESERVED))} or controller.<field>"
        )


def _parse_seeds(seeds: Any) -> tuple[int, ...]:
    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if is_int(seeds):
        if not 1 <= seeds <= MAX_RUNS:
            raise ValueError(
                f"[sweep] seeds must be a count in 1..{MAX_RUNS} or a list, got {seeds!r}"
            )
        return tuple(range(seeds))
    if isinstance(seeds, list) and seeds and all(is_int(s) and s >= 0 for s in seeds):
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"[sweep] seeds has repeated values: {seeds!r}")
        return tuple(seeds)
    raise ValueError(
        f"[sweep] seeds must be a count in 1..{MAX_RUNS} or a non-empty list of integers >= 0, "
        f"got {seeds!r}"
    )


def resolve_spec_path(spec: str | Path) -> Path:
    """``spec`` as a path; a bare name like ``table1_sweep`` also finds the packaged example."""
    path = Path(spec)
    if path.exists():
        return path
    packaged = Path(__file__).parent.parent / "configs" / f"{path.stem}.toml"
    if path.suffix in ("", ".toml") and path.parent == Path(".") and packaged.exists():
        return packaged
    raise ValueError(f"sweep spec {str(spec)!r} does not exist")


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec from a TOML file (see :func:`parse_spec`)."""
    from rps_pivot.model.config import read_toml

    path = resolve_spec_path(path)
    data = read_toml(path, "sweep spec")
    try:
        return parse_spec(data, name=path.stem)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
