"""The tables ``rps-pivot verify`` prints (:class:`~rps_pivot.testbed.verify.Verification`).

:func:`exact_lines` for a verification on the exact simulator (one row per start),
:func:`hardware_lines` for ``--hardware`` (one row per start and draw, with the ideal run).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: the testbed's too-close distance between collision centres, m, and its iteration, s
COLLISION_DIAMETER = 0.135
LOOP_SECONDS = 0.033
#: the script's computation per iteration (99th percentile) above which verify warns, s
COMPUTE_WARNING = 0.020
DURATION_RATIO = 1.5
MAX_ROBOTS = 20
MAX_DURATION = 900.0
MAX_ITERATIONS = 27_000
NEVER_REACHES = "never reaches its initial conditions"


def report_lines(v: Any) -> list[str]:
    """The report ``rps-pivot verify`` prints."""
    return hardware_lines(v) if v.hardware != "off" else exact_lines(v)


def exact_lines(v: Any) -> list[str]:
    """The report of a verification on the exact simulator (one row per start)."""
    out = [
        f"rps-pivot verify {Path(v.script).name}: {len(v.starts)} start(s) from seed "
        f"{v.seed}, solver {v.solver} (strict testbed mode: testbed arena, testbed "
        "imports only, rps API v1 and shim-only names absent, start-up drive from the "
        f"chargers given up at {MAX_ITERATIONS} iterations, not in real time)"
    ]
    robots = "not declared" if v.declared_robots is None else v.declared_robots
    dur = (
        "not declared"
        if v.declared_duration is None
        else f"{v.declared_duration:g} s (limit x {DURATION_RATIO} = "
        f"{DURATION_RATIO * v.declared_duration:g} s)"
    )
    out.append(
        f"declared: {robots} robots, {dur}; testbed limits {MAX_ROBOTS} robots, {MAX_DURATION:g} s"
    )
    header = (
        "start  seed        start-up  run s   too-close  out-of-bounds  actuator  "
        "qp-fail  coverage  verdict"
    )
    out.append(header)
    for s in v.starts:
        rep = s.report or {}
        startup = rep.get("startup_iterations")
        if any(NEVER_REACHES in r for r in s.reasons):
            startup_text = "never"
        else:
            startup_text = "-" if startup is None else str(startup)
        seconds = rep.get("estimated_seconds")
        qp = s.summary.get("qp_failures")
        out.append(
            f"{s.start:>5}  {s.seed:<10}  {startup_text:>8}  "
            f"{'-' if seconds is None else f'{seconds:.1f}':>6}  "
            f"{_dash(s.count('too_close')):>9}  {_dash(s.count('out_of_bounds')):>13}  "
            f"{_dash(s.count('actuator')):>8}  {_dash(qp):>7}  "
            f"{'-' if s.coverage is None else f'{100 * s.coverage:.2f}%':>8}  {s.verdict}"
        )
    for s in v.starts:
        out.extend(_problems(f"start {s.start}", s))
    out.extend(_problems("", v))
    covs = [s.coverage for s in v.starts if s.coverage is not None]
    if covs:
        out.append(f"coverage: min {100 * min(covs):.2f}%, max {100 * max(covs):.2f}%")
    else:
        out.append("coverage: n/a (the script saved no metrics with a 'coverage' entry)")
    bad = sum(not s.accepted for s in v.starts)
    out.append(
        f"verdict: {'accepted' if v.accepted else 'REJECTED'} (worst over "
        f"{len(v.starts)} start(s): {v.worst}; {bad} rejected)"
    )
    return out


def hardware_lines(v: Any) -> list[str]:
    """The report of ``verify --hardware``: one row per start and draw, ideal runs first."""
    out = [
        f"rps-pivot verify {Path(v.script).name} --hardware {v.hardware}: "
        f"{len(v.ideal)} start(s) x {v.draws} draw(s) from seed {v.seed}, solver "
        f"{v.solver} (strict testbed mode; each start also run on the exact simulator: "
        "'ideal')",
        "start  draw   verdict    too-close  out-of-b  min-dist  margin   wall-m  "
        "coverage  k_stop (d)     k_conv (d)     compute ms med/p99",
    ]
    ideal = {s.start: s for s in v.ideal}
    for s in sorted(v.ideal + v.starts, key=lambda r: (r.start, r.draw is not None, r.draw or 0)):
        ref = ideal.get(s.start)
        md, wall = s.value("min_pair_distance"), s.value("min_wall_margin")
        margin = None if md is None else md - COLLISION_DIAMETER
        cov = "-" if s.coverage is None else f"{100 * s.coverage:.2f}%"
        draw = "ideal" if s.draw is None else s.draw
        compute = f"{_num(s.compute_ms('median'), '.1f')}/{_num(s.compute_ms('p99'), '.1f')}"
        out.append(
            f"{s.start:>5}  {draw:>5}  {s.verdict:<9}  "
            f"{_dash(s.count('too_close')):>9}  {_dash(s.count('out_of_bounds')):>8}  "
            f"{_num(md, '.3f'):>8}  {_num(margin, '+.3f'):>6}  {_num(wall, '.3f'):>7}  "
            f"{cov:>8}  {_against(s, ref, 'k_stop'):<13}  "
            f"{_against(s, ref, 'k_converge'):<13}  {compute}"
        )
    for s in v.ideal + v.starts:
        out.extend(
            _problems(f"start {s.start} {'ideal' if s.draw is None else f'draw {s.draw}'}", s)
        )
    out.extend(_problems("", v))
    hw = v.starts
    mds = [s.value("min_pair_distance") for s in hw if s.value("min_pair_distance") is not None]
    walls = [s.value("min_wall_margin") for s in hw if s.value("min_wall_margin") is not None]
    covs = [s.coverage for s in hw if s.coverage is not None]
    p99 = [s.compute_ms("p99") for s in hw if s.compute_ms("p99") is not None]
    if mds:
        out.append(
            f"hardware runs: smallest collision-centre distance {min(mds):.3f} m (margin "
            f"{min(mds) - COLLISION_DIAMETER:+.3f} m to {COLLISION_DIAMETER} m)"
            + (f", smallest wall margin {min(walls):.3f} m" if walls else "")
        )
    out.append(
        f"hardware runs: coverage min {100 * min(covs):.2f}%, max {100 * max(covs):.2f}%"
        if covs
        else "hardware runs: coverage n/a (no metrics with a 'coverage' entry)"
    )
    if p99:
        out.append(
            f"script computation per iteration: p99 up to {max(p99):.1f} ms (the testbed "
            f"stretches an iteration beyond {1e3 * LOOP_SECONDS:.0f} ms)"
        )
    bad = sum(not s.accepted for s in hw)
    out.append(
        f"verdict: {'accepted' if v.accepted else 'REJECTED'} on the hardware model "
        f"({bad} of {len(hw)} hardware run(s) rejected; ideal runs: "
        f"{sum(not s.accepted for s in v.ideal)} rejected)"
    )
    return out


def _num(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def _against(run: Any, ideal: Any, key: str) -> str:
    """``k (+d)``: the run's ``key`` and its change from the ideal run's."""
    k = run.summary.get(key)
    if k is None:
        return "never"
    ref = None if ideal is None or run is ideal else ideal.summary.get(key)
    return f"{k}" if ref is None else f"{k} ({int(k) - int(ref):+d})"


def _dash(value: Any) -> str:
    return "-" if value is None else str(value)


def _problems(where: str, item: Any) -> list[str]:
    """``item``'s reasons (``REJECTED: ...``) then warnings, each line prefixed ``where: ``."""
    prefix = f"{where}: " if where else ""
    return [f"{prefix}REJECTED: {r}" for r in item.reasons] + [
        f"{prefix}warning: {w}" for w in item.warnings
    ]
