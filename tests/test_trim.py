"""testbed/trim.py: known branches folded, unreached code dropped, docs cut (on small scripts)."""

from __future__ import annotations

import ast
import textwrap

from rps_pivot.testbed.trim import fold_branches, reached_names, trim_script

FACTS = {"safety": ("cbf", ("apf", "cbf", "cbf-local")), "spill": ("packing", ("packing", "blob"))}


def _run(text: str, name: str, *args):
    namespace: dict = {}
    exec(compile(text, "<script>", "exec"), namespace)
    return namespace[name](*args)


def test_fold_branches_takes_the_known_branch_and_keeps_the_unknown():
    src = textwrap.dedent(
        """
        def f(cfg, kernel=None, x=1):
            if cfg.safety == "cbf":
                # the certificate
                out = "cbf"
            elif cfg.safety == "cbf-local":
                out = "local"
            else:
                out = "apf"
            if cfg.spill in ("blob",):
                out += "-blob"
            if kernel is not None and x:
                return "kernel"
            if x > 0:  # unknown: kept
                out += "+"
            if cfg.safety != "apf":
                return out
            return "unreached"
        """
    )
    folded = fold_branches(src, FACTS)
    assert "cbf-local" not in folded and "blob" not in folded and 'kernel"' not in folded
    assert "# the certificate" in folded and "if x > 0:" in folded
    assert "unreached" not in folded  # after a return in the same block

    class Cfg:
        safety, spill = "cbf", "packing"

    assert _run(folded, "f", Cfg()) == _run(src, "f", Cfg()) == "cbf+"


def test_fold_branches_leaves_pass_in_an_emptied_block_and_drops_unused_aliases():
    src = textwrap.dedent(
        """
        def f(cfg):
            cfg2 = cfg
            for _ in range(2):
                if cfg2.safety == "apf":
                    raise ValueError
            return 1
        """
    )
    folded = fold_branches(src, FACTS)
    ast.parse(folded)
    assert "pass" in folded and "ValueError" not in folded and "cfg2 = cfg" not in folded


def test_trim_keeps_what_main_reaches_and_the_methods_it_reads(tmp_path, monkeypatch):
    src = textwrap.dedent(
        '''
        """Script."""
        import json
        import numpy as np
        from typing import Any, NamedTuple

        LIMIT = 3
        UNUSED = 4


        class Result:
            """A result.

            Its long description.
            """

            def __init__(self, v):
                self.v = v

            def total(self) -> int:
                return helper(self.v)

            def save(self, path):
                """Write it (never called)."""
                return json.dumps(self.v)


        def helper(v: Any) -> int:
            """Sum, capped."""
            return min(sum(v), LIMIT)


        def _private(v):
            """A helper's docs stay in the package."""
            return v


        def unused():
            return np.zeros(2)


        def main():
            np.save("x", [1])  # a module's attribute keeps no method of that name
            return Result(_private([1, 2])).total()


        if __name__ == "__main__":
            main()
        '''
    )
    trimmed = trim_script(src)
    text = trimmed.text
    assert set(trimmed.dropped) == {"UNUSED", "unused", "json"}
    assert trimmed.dropped_methods == ("Result.save",)
    assert "Its long description" not in text and '"""A result."""' in text
    assert "A helper's docs" not in text and '"""Sum, capped."""' in text
    assert "from typing import Any\n" in text  # NamedTuple, unused, left out
    monkeypatch.chdir(tmp_path)  # main() saves x.npy where it runs
    assert _run(text, "main") == 3


def test_excluded_names_are_bound_to_none_where_kept_code_still_names_them():
    src = textwrap.dedent(
        """
        import math

        # ---- the marker


        class LocalFilter:
            pass


        def local_helper():
            return LocalFilter()


        def run(mode):
            if mode == "local":
                return local_helper()
            return math.pi


        def main():
            return run("cbf")
        """
    )
    assert reached_names(src, {"local_helper"}) == {"local_helper", "LocalFilter"}
    trimmed = trim_script(
        src, excluded={"local_helper", "LocalFilter"}, absent_after="# ---- the marker"
    )
    assert "class LocalFilter" not in trimmed.text and trimmed.absent == ("local_helper",)
    lines = trimmed.text.splitlines()
    at = lines.index("local_helper = None")
    assert lines[at - 3] == "# ---- the marker" and lines[at - 1].startswith("# not in this")
    assert _run(trimmed.text, "main") == _run(src, "main")
