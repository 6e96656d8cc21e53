"""The public API is documented (issue 13 item 3): every name in ``dobsyn.__all__`` and in
each public module's ``__all__`` has a docstring; every public function's has numpydoc
``Parameters`` naming each of its parameters and a ``Returns`` section.  Checked here by
parsing the sections (as python-control's docstrings_test does), with a deliberately bad
docstring that must fail."""

import importlib
import inspect
import re

import pytest

import dobsyn


def _sections(doc: str) -> dict[str, list[str]]:
    """numpydoc sections: a title line followed by a line of dashes."""
    lines = doc.splitlines()
    out, name = {}, None
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()) and line.strip():
            name = line.strip()
            out[name] = []
        elif name and not re.fullmatch(r"-{3,}", line.strip()):
            out[name].append(line)
    return out


def _documented_parameters(lines: list[str]) -> set[str]:
    names = set()
    for line in lines:
        if line and not line.startswith(" "):           # "a, b : type" or "**kwargs"
            for part in line.split(":")[0].split(","):
                names.add(part.strip().lstrip("*"))
    return names


def problems(obj) -> list[str]:
    doc = inspect.getdoc(obj) or ""
    if not doc:
        return ["no docstring"]
    if inspect.isclass(obj) or not callable(obj):
        return []
    sec = _sections(doc)
    sig = inspect.signature(obj)
    params = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")]
    out = []
    if params:
        if "Parameters" not in sec:
            out.append("no Parameters section")
        else:
            missing = set(params) - _documented_parameters(sec["Parameters"])
            if missing:
                out.append(f"parameters not documented: {sorted(missing)}")
    if sig.return_annotation not in (None, "None", inspect.Signature.empty) \
            and "Returns" not in sec:
        out.append("no Returns section")
    return out


@pytest.mark.parametrize("name", [n for n in dobsyn.__all__ if n != "__version__"])
def test_every_public_name_is_documented(name):
    assert problems(getattr(dobsyn, name)) == []


#: public modules whose own ``__all__`` is held to the same standard
MODULES = ["errors", "files", "examples", "progress", "lti", "expr", "search", "options", "plant",
           "models", "weights", "family", "loop", "scenario", "config", "designfile",
           "synthesis.hinf", "synthesis.convex", "synthesis.fixed", "synthesis.fsp", "prefilter",
           "certificates", "digital", "simulation", "simulation.kernel", "simulation.assemble",
           "simulation.metrics", "simulation.accuracy", "simulation.runs",
           "simulation.montecarlo", "design", "baselines", "compare", "report",
           "export", "batch", "identification.data", "identification.response",
           "identification.structures", "identification.fit", "identification.diagnostics",
           "identification.uncertainty", "identification.identify"]


def _module_names():
    for mod_name in MODULES:
        mod = importlib.import_module(f"dobsyn.{mod_name}")
        for name in mod.__all__:
            obj = getattr(mod, name)
            # functions and classes defined there (constants and re-exports are checked
            # where they live)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == mod.__name__:
                yield f"{mod_name}.{name}"


@pytest.mark.parametrize("qualified", list(_module_names()))
def test_every_public_module_name_is_documented(qualified):
    mod_name, name = qualified.rsplit(".", 1)
    assert problems(getattr(importlib.import_module(f"dobsyn.{mod_name}"), name)) == []


def test_the_check_flags_an_undocumented_parameter():
    def bad(a: int, b: float) -> float:
        """Add.

        Parameters
        ----------
        a : int
            First.
        """
        return a + b
    assert problems(bad) == ["parameters not documented: ['b']", "no Returns section"]
