"""Every ``>>>`` Example in dobsyn's docstrings runs and gives what it shows (issue 20 item
4), as python-control runs its own: found by reading the sources, so a new Example is
tested without being listed."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "dobsyn"
WITH_EXAMPLES = sorted(
    ".".join(p.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in SRC.rglob("*.py") if ">>> " in p.read_text(encoding="utf-8"))


def test_the_entry_points_have_examples():
    assert {"dobsyn.lti", "dobsyn.plant", "dobsyn.identification.identify",
            "dobsyn.identification.response", "dobsyn.design", "dobsyn.simulation.runs",
            "dobsyn.compare", "dobsyn.config", "dobsyn.spec", "dobsyn.digital.runtime",
            "dobsyn.lsim"} \
        <= set(WITH_EXAMPLES), WITH_EXAMPLES


#: Examples that run a whole comparison (9 s): in CI, out of the quick loop
SLOW_EXAMPLES = {"dobsyn.compare"}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow)
                                  if n in SLOW_EXAMPLES else n for n in WITH_EXAMPLES])
def test_examples_run(name):
    res = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0, name


def test_every_top_level_name_has_an_example():
    import inspect

    import dobsyn
    missing = {n for n in dobsyn.__all__ if n != "__version__" and "Examples\n--------"
               not in (inspect.getdoc(getattr(dobsyn, n)) or "")}
    assert not missing, missing   # issue 38 item 5: every public name shows its use
