"""The statistics contract: the comparison's rules on synthetic runs, the reference file, the
command, and a quick comparison of real runs with the stored reference (wider bands)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rps_pivot.studies import statistics as st
from rps_pivot.studies import statistics_compare as sc

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "statistics.py"


def _rows(key=("sc2", "circle", 6, "paper"), k_stop=(1000, 1100, 1050, 980, 1020), **fields):
    """One group's rows: per-seed k_stop (None: not completed); other fields vary with the seed
    unless given (a list per seed or one value)."""
    n = len(k_stop)
    out = []
    for seed, k in enumerate(k_stop):
        row = dict(zip(st.KEY_FIELDS, key, strict=True))
        row.update(
            seed=seed,
            completed=k is not None,
            too_close_steps=0,
            k_stop=k,
            k_converge=None if k is None else 1300 + (37 * seed) % 100,
            distance_to_k_stop=None if k is None else 20 + 0.37 * ((3 * seed) % 5),
            covered_fraction=0.99 + 0.001 * seed,
        )
        for name, value in fields.items():
            row[name] = value[seed] if isinstance(value, (list, tuple)) else value
        out.append({**{f: None for f in st.ROW_FIELDS}, **row})
    assert len(out) == n
    return out


def test_identical_runs_pass_with_z_zero():
    ref = _rows() + _rows(("sc2", "circle", 6, "improved"))
    result = sc.compare(ref, [dict(r) for r in ref])
    assert result.passed and not result.flags
    assert [m.z for m in result.means] == [0.0] * 8
    assert all(c.status == "ok" for c in result.counts)
    assert result.table().endswith("PASSED")


def test_a_shifted_mean_is_flagged_and_a_large_shift_fails():
    ref = _rows()
    k = np.array([r["k_stop"] for r in ref], dtype=float)
    se = np.hypot(k.std(ddof=1) / np.sqrt(5), k.std(ddof=1) / np.sqrt(5))
    # 2.5 SE: flagged, listed for the author, but one flag in one group is what chance gives
    moved = sc.compare(ref, _rows(k_stop=tuple(k + 2.5 * se)))
    (flag,) = moved.flags
    assert flag.metric == "k_stop" and flag.z == pytest.approx(2.5)
    assert moved.passed, moved.failures()
    assert "PASSED with flags" in moved.table()
    # 12 SE: beyond the family-wise band, a failure on its own
    far = sc.compare(ref, _rows(k_stop=tuple(k + 12 * se)))
    assert not far.passed
    assert any("k_stop moved +12.0 SE" in f for f in far.failures())


def test_too_many_flagged_groups_fail_even_if_each_is_small():
    groups = [("sc2", "circle", n, p) for n in (2, 6, 11, 16) for p in ("paper", "improved")]
    ref = [r for g in groups for r in _rows(g)]
    k = np.array([r["k_stop"] for r in _rows()], dtype=float)
    se = np.hypot(*[k.std(ddof=1) / np.sqrt(5)] * 2)
    new = [r for g in groups for r in _rows(g, k_stop=tuple(k + 2.6 * se))]
    result = sc.compare(ref, new)
    assert not result.gross  # no single mean beyond the family-wise band
    observed, expected, p = result.flagged_groups()
    assert observed == 8 and expected < 3 and p < sc.ALPHA
    assert not result.passed


def test_fewer_completions_fail_where_the_reference_always_completed():
    ref = _rows()
    new = _rows(k_stop=(1000, 1100, None, 980, 1020))
    result = sc.compare(ref, new)
    completed = next(c for c in result.counts if c.what == "completed")
    assert (completed.ref_bad, completed.new_bad, completed.status) == (0, 1, "FAIL")
    assert not result.passed
    k_stop = next(m for m in result.means if m.metric == "k_stop")
    assert (k_stop.ref.n, k_stop.new.n) == (5, 4)  # the missing k_stop is left out of the mean
    # more completions than the reference is no failure
    assert sc.compare(new, ref).passed


def test_a_group_that_completes_by_chance_fails_only_when_fisher_rejects():
    ref = _rows(k_stop=(1000, None, 1050, None, 1020))  # 3 of 5
    one_less = sc.compare(ref, _rows(k_stop=(1000, None, None, None, 1020)))
    assert [c.status for c in one_less.counts if c.what == "completed"] == ["flag"]
    assert one_less.passed
    seeds = 10
    ref = _rows(k_stop=(1000,) * 8 + (None,) * 2)
    none = sc.compare(ref, _rows(k_stop=(None,) * seeds))
    (check,) = [c for c in none.counts if c.what == "completed"]
    assert check.p == pytest.approx(66 / 184756) and check.status == "FAIL"


def test_too_close_runs_must_not_increase():
    ref = _rows()
    new = _rows(too_close_steps=[0, 0, 3, 0, 0])
    result = sc.compare(ref, new)
    assert [c.status for c in result.counts if c.what == "too_close"] == ["FAIL"]
    assert any("too_close 0/5 -> 1/5" in f for f in result.failures())


def test_zero_variance_groups_and_too_few_runs():
    ref = _rows(covered_fraction=1.0)
    same = sc.compare(ref, _rows(covered_fraction=1.0))
    cover = next(m for m in same.means if m.metric == "covered_fraction")
    assert cover.z == 0.0 and cover.p == 1.0 and same.passed
    other = sc.compare(ref, _rows(covered_fraction=0.999))
    cover = next(m for m in other.means if m.metric == "covered_fraction")
    assert cover.z == -np.inf and not other.passed
    # one run per side: nothing to estimate a standard error from, so not tested
    single = sc.compare(_rows(k_stop=(1000,)), _rows(k_stop=(5000,)))
    assert all(m.z is None for m in single.means) and single.passed


def test_the_pass_rule_holds_its_false_alarm_rate_when_nothing_changed():
    """Twenty groups of five runs from one law on both sides, many times: the flagged groups
    average what the chance computation says, and the comparison fails about as often as its
    level (0.01), not more."""
    rng = np.random.default_rng(7)
    keys = [("sc2", "circle", n, "paper") for n in range(20)]

    def draw():
        return [
            r
            for key in keys
            for r in _rows(
                key,
                k_stop=tuple(rng.normal(1000, 60, 5)),
                k_converge=list(rng.normal(1300, 40, 5)),
                distance_to_k_stop=list(rng.normal(20, 1, 5)),
                covered_fraction=list(rng.normal(0.99, 0.002, 5)),
            )
        ]

    trials = 100
    results = [sc.compare(draw(), draw()) for _ in range(trials)]
    observed, expected, _ = np.mean([r.flagged_groups() for r in results], axis=0)
    assert observed == pytest.approx(expected, rel=0.2)
    assert expected > 3  # five runs a side and four metrics: a flag in a group is common
    assert sum(not r.passed for r in results) <= 4


def test_a_seed_missing_from_the_reference_is_an_error():
    with pytest.raises(ValueError, match=r"preset=sc2, shape=circle, n=6, profile=paper with seed"):
        sc.compare(_rows(k_stop=(1, 2)), _rows(k_stop=(1, 2, 3)))
    with pytest.raises(ValueError, match="band must be > 0"):
        sc.compare(_rows(), _rows(), band=0)


def test_sample_text_and_headline():
    assert sc.Sample.of([1000, 1100, None]).text() == "1050±50 (n=2)"
    assert sc.Sample.of([0.99, 0.99]).text() == "0.99±0 (n=2)"
    assert sc.Sample.of([0.99, 0.9904]).text() == "0.99020±0.00020 (n=2)"
    assert sc.Sample.of([None]).text() == "- (n=0)"
    table = sc.headline(_rows(end_reason="team", operator_action_count=0))
    assert "sc2/circle/6/paper | 5/5" in table and "team 5" in table


def test_reference_jobs_select_groups_seeds_and_profiles():
    jobs = st.reference_jobs()
    # Table I, sc1's four shapes, and the seven other presets (sc3-n4 among them)
    assert len(jobs) == 80 + 4 * 2 * 5 + 7 * 2 * 5
    keys = {st.job_key(p, j) for p, j in jobs}
    assert ("sc2", "circle", 16, "paper") in keys and ("sc1", "triangle", 8, "improved") in keys
    quick = st.reference_jobs(2, ["sc2", "sc4"], ["paper"])
    assert sorted({j.seed for _, j in quick}) == [0, 1]
    assert {p for p, _ in quick} == {"sc2", "sc4"} and len(quick) == (4 + 1) * 2
    assert all(j.scenario.arena == "paper" and j.scenario.safety == "cbf" for _, j in quick)
    with pytest.raises(ValueError, match="unknown preset 'sc9'"):
        st.reference_jobs(only=["sc9"])
    with pytest.raises(ValueError, match="unknown profile 'fast'"):
        st.reference_jobs(profiles=["fast"])


def test_reference_file_round_trips_and_bad_files_are_named(tmp_path):
    rows = _rows() + _rows(("sc1", "square", 8, "paper"))
    path = st.write_reference(tmp_path / "ref.json", rows, {"commit": "abc"})
    back, meta = st.read_reference(path)
    assert meta == {"commit": "abc"}
    assert sorted(back, key=st.key_of) == sorted(rows, key=st.key_of)
    assert [p.name for p in tmp_path.iterdir()] == ["ref.json"]  # no temporary left
    (tmp_path / "bad.json").write_text('{"format": 99, "runs": []}')
    with pytest.raises(ValueError, match=r"bad\.json' is not a format-1"):
        st.read_reference(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="cannot read the reference"):
        st.read_reference(tmp_path / "missing.json")
    (tmp_path / "short.json").write_text(json.dumps({"format": 1, "runs": [{"preset": "sc2"}]}))
    with pytest.raises(ValueError, match="run 0 lacks"):
        st.read_reference(tmp_path / "short.json")


def test_the_stored_reference_covers_every_run_of_the_contract():
    rows, meta = st.read_reference(st.REFERENCE)
    st.check_covered(rows, st.reference_jobs())
    assert len(rows) == len(st.reference_jobs())
    assert meta["commit"] and meta["numpy"] and meta["python"]


@pytest.fixture
def script(monkeypatch):
    spec = importlib.util.spec_from_file_location("statistics_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_record_replaces_only_the_selected_groups_and_compare_exits_on_failure(
    script, monkeypatch, tmp_path, capsys
):
    path = tmp_path / "ref.json"
    fake = {"rows": [], "failed": {}}
    monkeypatch.setattr(
        st, "run_rows", lambda jobs, n, progress=None: (fake["rows"], fake["failed"])
    )
    first = _rows(("sc3", "circle", 8, "paper")) + _rows(("sc4", "circle", 4, "paper"))
    fake["rows"] = first
    assert script.main(["record", "--reference", str(path), "--quiet"]) == 0
    again = _rows(("sc3", "circle", 8, "paper"), k_stop=(1, 2, 3, 4, 5))
    fake["rows"] = again
    args = ["--only", "sc3", "--profile", "paper", "--reference", str(path), "--quiet"]
    assert script.main(["record", *args]) == 0
    rows, meta = st.read_reference(path)
    assert sorted(r["k_stop"] for r in rows if r["preset"] == "sc3") == [1, 2, 3, 4, 5]
    assert [r["k_stop"] for r in rows if r["preset"] == "sc4"] == [r["k_stop"] for r in first[5:]]
    assert len(meta["history"]) == 2 and meta["history"][1]["only"] == ["sc3"]
    # compare: a failed run fails; so does a run with too-close steps; the same rows pass
    fake["failed"] = {"sc3_x": "RuntimeError: boom"}
    assert script.main(["compare", "--seeds", "5", *args]) == 1
    fake["failed"] = {}
    fake["rows"] = _rows(("sc3", "circle", 8, "paper"), k_stop=(1, 2, 3, 4, 5), too_close_steps=1)
    assert script.main(["compare", *args]) == 1
    fake["rows"] = again
    assert script.main(["compare", *args]) == 0
    out = capsys.readouterr().out
    assert "FAIL: run sc3_x raised: RuntimeError: boom" in out and out.rstrip().endswith("PASSED")
    # a failed run while recording leaves the file as it was
    before = path.read_bytes()
    fake["failed"] = {"sc3_x": "RuntimeError: boom"}
    assert script.main(["record", *args]) == 1
    assert path.read_bytes() == before


def test_bad_input_is_one_line_exit_2(script, tmp_path, capsys):
    assert script.main(["compare", "--only", "sc9", "--reference", str(tmp_path / "r.json")]) == 2
    assert script.main(["show", "--reference", str(tmp_path / "none.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("statistics: error: ") for line in err)


def test_quick_comparison_of_real_runs_with_the_reference():
    """The CI version: sc2 N = 6 in both profiles, 3 seeds, against the stored reference, with
    wider bands (3 SE, level 0.001): catches a change that breaks behaviour, not a drift."""
    reference, _ = st.read_reference(st.REFERENCE)
    jobs = [pj for pj in st.reference_jobs(3, ["sc2"]) if pj[1].scenario.n_robots == 6]
    rows, failed = st.run_rows(jobs, n_jobs=1)
    result = sc.compare(reference, rows, failed=failed, band=3.0, alpha=1e-3)
    assert len(result.counts) == 4 and len(result.tested) == 8
    assert result.passed, result.table()
