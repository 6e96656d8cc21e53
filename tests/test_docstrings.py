"""The public API is documented: every function and class in ``dobsyn.__all__`` and in each
public module's ``__all__``, checked by numpydoc's own validator (``numpydoc.validate``, as
python-control's docstrings_test does) for the errors in :data:`FUNCTION_CHECKS`; every
class has a docstring of its own (not the one ``dataclasses`` generates) and documents each
of its fields under ``Attributes`` or ``Parameters``.  Deliberately bad docstrings must
fail."""

import dataclasses
import functools
import importlib
import inspect
import re

import pytest
from numpydoc.validate import validate

#: numpydoc error codes held on every public function: a docstring (GL08), a summary (SS01),
#: every parameter documented (PR01), none unknown (PR02), in order (PR03), a Returns
#: section where a value is returned (RT01), its first line a type (RT02)
FUNCTION_CHECKS = {"GL08", "SS01", "PR01", "PR02", "PR03", "RT01", "RT02"}
#: held on every public class (its fields are checked by :func:`field_problems`)
CLASS_CHECKS = {"GL08", "SS01"}

#: public modules whose own ``__all__`` is held to the same standard
MODULES = ["errors", "files", "outputs", "examples", "progress", "threads", "units", "lti", "lsim",
           "expr",
           "search",
           "options", "plant", "reduction", "models", "weights", "family", "loop", "scenario",
           "spec", "config", "designfile",
           "synthesis.hinf", "synthesis.convex", "synthesis.fixed", "synthesis.fsp", "prefilter",
           "certificates", "digital", "digital.discretization", "digital.realization",
           "digital.sampled", "digital.runtime", "digital.sample_time", "simulation",
           "simulation.kernel", "simulation.assemble",
           "simulation.metrics", "simulation.accuracy", "simulation.runs",
           "simulation.montecarlo", "objective", "synthesis.choice", "design_result", "design",
           "baselines", "compare", "report",
           "export", "batch", "identification.data", "identification.response",
           "identification.structures", "identification.fit", "identification.diagnostics",
           "identification.uncertainty", "identification.identify", "identification.tables",
           "identification.recording", "identification.steps",
           "identification.opcua"]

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


def _documented(lines: list[str]) -> set[str]:
    names = set()
    for line in lines:
        if line and not line.startswith(" "):           # "a, b : type" or "**kwargs"
            for part in line.split(":")[0].split(","):
                names.add(part.strip().lstrip("*"))
    return names


def fields(cls) -> list[str]:
    """The public fields of a dataclass or NamedTuple (init=False ones included: they are
    attributes a user reads); a field a dataclass base declares is checked on the base."""
    if dataclasses.is_dataclass(cls):
        inherited = {f.name for base in cls.__mro__[1:] if dataclasses.is_dataclass(base)
                     for f in dataclasses.fields(base)}
        return [f.name for f in dataclasses.fields(cls)
                if not f.name.startswith("_") and f.name not in inherited]
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):
        return list(cls._fields)
    return []


def field_problems(cls) -> list[str]:
    """A class's own docstring (dataclasses generate ``Name(field: type, ...)`` when there is
    none) and every field under Attributes or Parameters."""
    doc = cls.__doc__ or ""
    if doc.startswith(f"{cls.__name__}("):
        return ["the docstring dataclasses generate"]
    sec = _sections(inspect.cleandoc(doc))
    missing = set(fields(cls)) - _documented(sec.get("Attributes", []) + sec.get("Parameters", []))
    return [f"fields not documented: {sorted(missing)}"] if missing else []


def problems(obj) -> list[str]:
    """numpydoc's errors of :data:`FUNCTION_CHECKS` (functions) or :data:`CLASS_CHECKS` plus
    :func:`field_problems` (classes)."""
    qualified = f"{obj.__module__}.{obj.__qualname__}"
    checks = CLASS_CHECKS if inspect.isclass(obj) else FUNCTION_CHECKS
    out = [f"{code} {msg}" for code, msg in validate(qualified)["errors"] if code in checks]
    if inspect.isclass(obj):
        out += field_problems(obj)
    return out


def _names():
    seen = set()
    for mod_name in ["", *MODULES]:
        mod = importlib.import_module(f"dobsyn{'.' if mod_name else ''}{mod_name}")
        for name in mod.__all__:
            obj = getattr(mod, name)
            # functions and classes, each checked once, where it is defined
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and id(obj) not in seen:
                seen.add(id(obj))
                yield f"{obj.__module__}:{obj.__qualname__}"


@pytest.mark.parametrize("qualified", list(_names()))
def test_every_public_name_is_documented(qualified):
    mod_name, name = qualified.split(":")
    assert problems(getattr(importlib.import_module(mod_name), name)) == []


def method_problems(cls) -> list[str]:
    """A docstring (numpydoc's GL08) on each public method, classmethod, staticmethod,
    property and cached property the class defines itself (inherited ones are checked where
    they are defined; the ones ``dataclasses`` generates have no source and are skipped)."""
    out = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        func = (member.fget if isinstance(member, property) else
                member.func if isinstance(member, functools.cached_property) else
                member.__func__ if isinstance(member, (classmethod, staticmethod)) else
                member if inspect.isfunction(member) else None)
        if func is None:
            continue
        if not (inspect.getdoc(func) or "").strip():
            out.append(f"{cls.__name__}.{name}: GL08 no docstring")
    return out


def _classes():
    for qualified in _names():
        mod_name, name = qualified.split(":")
        if inspect.isclass(getattr(importlib.import_module(mod_name), name)):
            yield qualified


@pytest.mark.parametrize("qualified", list(_classes()))
def test_every_public_method_and_property_is_documented(qualified):
    mod_name, name = qualified.split(":")
    assert method_problems(getattr(importlib.import_module(mod_name), name)) == []


def bad(a: int, b: float) -> float:
    """Add.

    Parameters
    ----------
    a : int
        First.
    """
    return a + b


@dataclasses.dataclass(frozen=True)
class Undocumented:
    x: float


class UndocumentedMethods:
    """A class whose members say nothing."""

    def run(self):
        return 1

    @property
    def level(self):
        return 2

    @functools.cached_property
    def cached(self):
        return 3

    @classmethod
    def make(cls):
        """Made."""
        return cls()

    def _private(self):
        return 4


@dataclasses.dataclass(frozen=True)
class HalfDocumented:
    """Two numbers.

    Attributes
    ----------
    x : float
        The first.
    """

    x: float
    y: float


def test_the_check_flags_bad_docstrings():
    assert [p.split()[0] for p in problems(bad)] == ["PR01", "RT01"]
    assert field_problems(Undocumented) == ["the docstring dataclasses generate"]
    assert field_problems(HalfDocumented) == ["fields not documented: ['y']"]
    assert method_problems(UndocumentedMethods) == [
        f"UndocumentedMethods.{n}: GL08 no docstring" for n in ("run", "level", "cached")]
