"""Comparing runs with the stored reference of :mod:`rps_pivot.studies.statistics`.

:func:`compare` holds new rows to the reference rows of the same groups and seeds, by the pass
rule of ``docs/DEVELOPING.md`` (*The statistics contract*):

- counts, per group: runs that did not complete, and runs with too-close steps, must not be more
  than the reference's. Where the reference had none, one more is a hard failure; where it had
  some (a group that completes by chance), more is a hard failure when a one-sided Fisher exact
  test rejects "no worse" at ``alpha``, and a flag otherwise;
- means, per group and metric of :data:`METRICS` (over the runs that have it: ``k_stop`` is None
  in a run that never reached 1%): z = (new - ref) / sqrt(se_ref^2 + se_new^2) is flagged beyond
  ``band`` (2) standard errors. Flags are listed for the change's author to state and justify;
  the comparison fails when one mean moved beyond the family-wise band (its Welch t-test's
  p-value below ``alpha`` / the number of means compared), or when more groups are flagged than
  chance explains (the chance that a group with no change shows a flag comes from Welch's t
  distribution; the count of flagged groups is tested against their Poisson-binomial law at
  ``alpha``: groups are independent runs, metrics within a group are not).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy import special, stats

from .statistics import KEY_FIELDS, key_of

#: The metrics whose means are compared.
METRICS = ("k_stop", "k_converge", "distance_to_k_stop", "covered_fraction")
#: A mean is flagged beyond this many standard errors of the difference.
BAND = 2.0
#: The level of the family-wise and flag-count tests, and of the count tests.
ALPHA = 0.01


@dataclass(frozen=True)
class Sample:
    """Count, mean and standard error of the mean of the values that are not None."""

    n: int
    mean: float | None
    se: float | None

    @classmethod
    def of(cls, values: Iterable[Any]) -> Sample:
        x = np.array([float(v) for v in values if v is not None], dtype=float)
        if x.size == 0:
            return cls(0, None, None)
        se = float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else None
        return cls(int(x.size), float(x.mean()), se)

    def text(self) -> str:
        if self.mean is None:
            return "- (n=0)"
        if self.se is None:
            return f"{self.mean:.6g} (n={self.n})"
        if self.se <= 1e-9 * abs(self.mean):  # a constant (up to float noise in its mean)
            return f"{self.mean:.6g}±0 (n={self.n})"
        digits = min(6, max(0, 1 - math.floor(math.log10(self.se))))
        return f"{self.mean:.{digits}f}±{self.se:.{digits}f} (n={self.n})"


@dataclass(frozen=True)
class MeanCheck:
    """One group's metric: the reference's and the new sample, z, and Welch's view of them.

    ``z`` is None when either side has fewer than two values (not tested). ``p`` is the
    two-sided Welch p-value of the difference; ``chance`` the probability that ``|z|`` exceeds
    the band with no change (Welch's t with its degrees of freedom).
    """

    key: tuple[Any, ...]
    metric: str
    ref: Sample
    new: Sample
    band: float

    @cached_property
    def _se(self) -> float | None:
        if self.ref.se is None or self.new.se is None:
            return None
        return math.hypot(self.ref.se, self.new.se)

    @cached_property
    def z(self) -> float | None:
        se = self._se
        if se is None:
            return None
        diff = self.new.mean - self.ref.mean
        if se == 0.0:
            return 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
        return diff / se

    @cached_property
    def _df(self) -> float:
        a, b = self.ref.se**2, self.new.se**2
        terms = [s**2 / (n - 1) for s, n in ((a, self.ref.n), (b, self.new.n)) if s > 0]
        return (a + b) ** 2 / sum(terms) if terms else math.inf

    @cached_property
    def p(self) -> float | None:
        z = self.z
        if z is None:
            return None
        if math.isinf(z):
            return 0.0
        return float(2 * special.stdtr(self._df, -abs(z))) if self._se else 1.0

    @cached_property
    def chance(self) -> float:
        if self.z is None or not self._se:
            return 0.0
        return float(2 * special.stdtr(self._df, -self.band))

    @property
    def flagged(self) -> bool:
        return self.z is not None and abs(self.z) > self.band


@dataclass(frozen=True)
class CountCheck:
    """Runs of a group that were ``bad`` (did not complete / had too-close steps), ref and new."""

    key: tuple[Any, ...]
    what: str
    ref_bad: int
    ref_n: int
    new_bad: int
    new_n: int
    alpha: float

    @property
    def worse(self) -> bool:
        return self.new_bad * self.ref_n > self.ref_bad * self.new_n

    @cached_property
    def p(self) -> float:
        """One-sided Fisher exact p-value of "the new runs are bad no more often"."""
        table = [
            [self.new_bad, self.new_n - self.new_bad],
            [self.ref_bad, self.ref_n - self.ref_bad],
        ]
        return float(stats.fisher_exact(table, alternative="greater").pvalue)

    @property
    def status(self) -> str:
        if not self.worse:
            return "ok"
        return "FAIL" if self.ref_bad == 0 or self.p < self.alpha else "flag"

    def text(self, bad: int, n: int) -> str:
        good = n - bad if self.what == "completed" else bad
        return f"{good}/{n}"


@dataclass(frozen=True)
class Comparison:
    """The outcome of :func:`compare`: every check, the verdict and its table."""

    counts: tuple[CountCheck, ...]
    means: tuple[MeanCheck, ...]
    failed_runs: Mapping[str, str] = field(default_factory=dict)
    band: float = BAND
    alpha: float = ALPHA

    @cached_property
    def tested(self) -> tuple[MeanCheck, ...]:
        return tuple(m for m in self.means if m.z is not None)

    @cached_property
    def flags(self) -> tuple[MeanCheck, ...]:
        return tuple(m for m in self.means if m.flagged)

    @cached_property
    def gross(self) -> tuple[MeanCheck, ...]:
        """Means beyond the family-wise band (Bonferroni over the means tested)."""
        limit = self.alpha / max(len(self.tested), 1)
        return tuple(m for m in self.tested if m.p < limit)

    def flagged_groups(self) -> tuple[int, float, float]:
        """Groups with a flag; how many chance alone would flag on average; and the probability
        of at least as many by chance (the Poisson-binomial tail over independent groups)."""
        groups: dict[tuple[Any, ...], list[MeanCheck]] = {}
        for m in self.tested:
            groups.setdefault(m.key, []).append(m)
        q = [1.0 - math.prod(1.0 - m.chance for m in ms) for ms in groups.values()]
        observed = sum(any(m.flagged for m in ms) for ms in groups.values())
        law = np.array([1.0])
        for qi in q:
            law = np.convolve(law, [1.0 - qi, qi])
        return observed, float(sum(q)), float(min(1.0, law[observed:].sum()))

    def failures(self) -> list[str]:
        """Why the comparison fails (empty: it passes)."""
        out = [f"run {jid} raised: {err}" for jid, err in self.failed_runs.items()]
        for c in self.counts:
            if c.status == "FAIL":
                out.append(
                    f"{_group(c.key)}: {c.what} {c.text(c.ref_bad, c.ref_n)} -> "
                    f"{c.text(c.new_bad, c.new_n)} (Fisher p={c.p:.3g})"
                )
        for m in self.gross:
            out.append(
                f"{_group(m.key)}: {m.metric} moved {m.z:+.1f} SE (p={m.p:.2g} < "
                f"{self.alpha}/{len(self.tested)})"
            )
        observed, expected, p = self.flagged_groups()
        if p < self.alpha:
            out.append(
                f"{observed} groups flagged, {expected:.1f} expected by chance (p={p:.2g} < "
                f"{self.alpha})"
            )
        return out

    @property
    def passed(self) -> bool:
        return not self.failures()

    def table(self) -> str:
        """The comparison as text: counts and means per group, then flags and the verdict."""
        head = ("group", "metric", "reference", "new", "z", "flag")
        lines = []
        for c in self.counts:
            ref, new = c.text(c.ref_bad, c.ref_n), c.text(c.new_bad, c.new_n)
            flag = "" if c.status == "ok" else c.status
            group = _group(c.key) if c.what == "completed" else ""
            lines.append((group, c.what, ref, new, "", flag))
            if c.what == "too_close":
                for m in (m for m in self.means if m.key == c.key):
                    z = "" if m.z is None else f"{m.z:+.2f}"
                    flag = "FAIL" if m in self.gross else "flag" if m.flagged else ""
                    lines.append(("", m.metric, m.ref.text(), m.new.text(), z, flag))
        text = _columns([head, *lines])
        observed, expected, p = self.flagged_groups()
        text.append("")
        text.append(
            f"means: {len(self.tested)} compared, {len(self.flags)} beyond {self.band:g} SE; "
            f"groups flagged: {observed} (chance: {expected:.1f}; P(>= {observed}) = {p:.2g})"
        )
        failures = self.failures()
        text += [f"FAIL: {f}" for f in failures]
        if not failures and self.flags:
            text.append("PASSED with flags: state and justify each flagged mean")
        elif not failures:
            text.append("PASSED")
        return "\n".join(text)


def _columns(rows: Sequence[Sequence[str]]) -> list[str]:
    """Rows of cells as aligned text lines, a rule under the first (the head)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    text = [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    return [text[0], "-+-".join("-" * w for w in widths), *text[1:]]


def _group(key: Sequence[Any]) -> str:
    return "/".join(str(k) for k in key)


def compare(
    reference: Sequence[Mapping[str, Any]],
    rows: Sequence[Mapping[str, Any]],
    *,
    failed: Mapping[str, str] | None = None,
    band: float = BAND,
    alpha: float = ALPHA,
    metrics: Sequence[str] = METRICS,
) -> Comparison:
    """Compare new ``rows`` with the ``reference`` rows of the same groups and seeds.

    ``failed`` maps runs that raised to their error (each one a failure). Raises ``ValueError``
    if a group or seed of ``rows`` has no run in the reference.
    """
    if band <= 0 or not 0 < alpha < 1:
        raise ValueError(f"band must be > 0 and alpha in (0, 1), got band={band}, alpha={alpha}")
    ref_by_key: dict[tuple[Any, ...], dict[int, Mapping[str, Any]]] = {}
    for row in reference:
        ref_by_key.setdefault(key_of(row), {})[row["seed"]] = row
    new_by_key: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        new_by_key.setdefault(key_of(row), []).append(row)
    counts, means = [], []
    for key, new in new_by_key.items():
        seeds = sorted(r["seed"] for r in new)
        missing = [s for s in seeds if s not in ref_by_key.get(key, {})]
        if missing:
            named = ", ".join(f"{f}={v}" for f, v in zip(KEY_FIELDS, key, strict=True))
            raise ValueError(f"the reference has no run of {named} with seed(s) {missing}")
        ref = [ref_by_key[key][s] for s in seeds]
        for what, bad in (
            ("completed", lambda r: not r["completed"]),
            ("too_close", lambda r: (r["too_close_steps"] or 0) > 0),
        ):
            counts.append(
                CountCheck(
                    key, what, sum(map(bad, ref)), len(ref), sum(map(bad, new)), len(new), alpha
                )
            )
        for metric in metrics:
            ref_sample = Sample.of(r[metric] for r in ref)
            means.append(
                MeanCheck(key, metric, ref_sample, Sample.of(r[metric] for r in new), band)
            )
    return Comparison(tuple(counts), tuple(means), dict(failed or {}), band, alpha)


def headline(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per group: runs completed, mean k_stop, k_converge and operator actions (a text table)."""
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(key_of(row), []).append(row)
    head = ("group", "completed", "k_stop", "k_converge", "operator actions", "end reasons")
    lines = [head]
    for key, rs in groups.items():
        ends: dict[str, int] = {}
        for r in rs:
            ends[str(r["end_reason"])] = ends.get(str(r["end_reason"]), 0) + 1
        lines.append(
            (
                _group(key),
                f"{sum(bool(r['completed']) for r in rs)}/{len(rs)}",
                Sample.of(r["k_stop"] for r in rs).text(),
                Sample.of(r["k_converge"] for r in rs).text(),
                Sample.of(r["operator_action_count"] for r in rs).text(),
                ", ".join(f"{k} {v}" for k, v in sorted(ends.items())),
            )
        )
    return "\n".join(_columns(lines))
