"""The numpydoc Examples of the public API, run as doctests (tiny runs: a few seconds)."""

from __future__ import annotations

import doctest
import importlib

import pytest

#: module -> the names whose docstrings hold Examples
EXAMPLES = {
    "rps_pivot.studies.scenarios": ("scenario_config", "run_local"),
    "rps_pivot.model.metrics": ("RunResult",),
    "robotarium_shim.robotarium": ("Robotarium",),
    "rps_pivot.studies.compare": ("compare_safety",),
    "rps_pivot.studies.sweep": ("run_sweep",),
}


@pytest.mark.parametrize("module", sorted(EXAMPLES))
def test_the_examples_run(module):
    mod = importlib.import_module(module)
    finder = doctest.DocTestFinder(recurse=False)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    runner = doctest.DocTestRunner(optionflags=flags)
    for name in EXAMPLES[module]:
        tests = [t for t in finder.find(getattr(mod, name), f"{module}.{name}") if t.examples]
        assert tests, f"{module}.{name} has no Examples"
        for test in tests:
            runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"
