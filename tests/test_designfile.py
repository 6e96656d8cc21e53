"""The design-file reader (issue 20 item 2): a design.json passed between people is checked
before anything is built from it. NaN, infinities, wrong types, absurd orders and a stored
Q that does not equal its factors are exit status 2 naming the field; fuzzed as the
configuration reader is."""

from __future__ import annotations

import copy
import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dobsyn.cli import main
from dobsyn.designfile import (
    MAX_COEFFICIENTS,
    TRANSFER_FUNCTIONS,
    load_design_document,
    validate_document,
)
from dobsyn.errors import InputError
from dobsyn.loop import LoopFilters


@pytest.fixture(scope="module")
def document(process_design):
    return json.loads(json.dumps(process_design.to_dict()))


def _at(doc, path):
    node = doc
    for k in path.split("."):
        node = node[k]
    return node


def test_a_design_file_as_written_is_accepted(document, tmp_path):
    validate_document(copy.deepcopy(document))
    f = tmp_path / "design.json"
    f.write_text(json.dumps(document))
    doc, spec = load_design_document(f)
    assert doc["q"] == document["q"] and spec.nominal == document["plant"]["nominal_parameters"]


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d["q_factors"]["r"]["num"].__setitem__(1, float("nan")),
     "q_factors.r.num[1]", "finite number"),
    (lambda d: d["q_factors"]["r"].update(den=[1.0] * 3001),
     "q_factors.r.den", "3001 coefficients"),
    (lambda d: d["q"]["num"].__setitem__(0, d["q"]["num"][0] * 1.001),
     "design.json q", "does not equal what its factors give"),
    (lambda d: d["q_over_pn"]["den"].__setitem__(-1, d["q_over_pn"]["den"][-1] * 1.001),
     "design.json q_over_pn", "does not equal what its factors give"),
    (lambda d: d["plant"].update(delay=-1.0), "plant.delay", ">= 0"),
    (lambda d: d["prefilter"].update(num="1"), "prefilter.num", "list of numbers"),
    (lambda d: d["q_factors"]["rolloff"].update(den=[0.0, 1.0]), "rolloff.den", "leading"),
    (lambda d: d.pop("uncertainty_weight"), "uncertainty_weight", "missing"),
])
def test_each_kind_of_broken_file_is_named(document, edit, field, words):
    doc = copy.deepcopy(document)
    edit(doc)
    with pytest.raises(InputError) as e:
        validate_document(doc)
    assert field in str(e.value) and words in str(e.value)


@pytest.mark.parametrize("edit", [
    lambda d: d["q_factors"]["r"]["num"].__setitem__(0, float("nan")),
    lambda d: d["q_factors"]["r"].update(num=[1e-3] * 3000, den=[1.0] * 3001),
    lambda d: d["q"]["den"].__setitem__(1, d["q"]["den"][1] * 1.01),
])
def test_export_refuses_them_with_exit_2(document, tmp_path, capsys, edit):
    """The cases met as a new user: export exited 1 (LinAlgError; 212 s then a ValueError
    for an order-3000 R) or silently trusted a q that was not its factors."""
    doc = copy.deepcopy(document)
    edit(doc)
    f = tmp_path / "design.json"
    f.write_text(json.dumps(doc))
    out = tmp_path / "fw"
    assert main(["export", str(f), "--ts", "0.01", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "design.json" in err
    assert not out.exists()


JUNK = st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.just(float("nan")),
                 st.just(float("inf")), st.just(-1e308), st.integers(-3, 3), st.just([]),
                 st.just({}), st.lists(st.floats(allow_nan=True), max_size=4))


def _paths(node, prefix=()):
    """Every path into the JSON tree (dict keys and list indices)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list) and len(node) < 50:
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_files_are_refused_or_read_never_crash(document, data):
    """Any value anywhere in the coefficient sections replaced by junk: the reader and the
    filter builder either accept the file or raise InputError, nothing else."""
    doc = copy.deepcopy(document)
    paths = [p for p in _paths({k: doc[k] for k in ("plant", "q", "q_over_pn", "q_factors",
                                                     "prefilter")}) if p]
    path = data.draw(st.sampled_from(paths))
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = data.draw(JUNK)
    try:
        validate_document(doc)
        LoopFilters.from_json(doc)
    except InputError:
        pass


def test_the_bounds_are_the_documented_ones(document):
    assert set(TRANSFER_FUNCTIONS) <= {"plant", "q", "q_over_pn", "prefilter",
                                       "uncertainty_weight", "performance_weight"} | {
        f"q_factors.{k}" for k in _at(document, "q_factors")}
    doc = copy.deepcopy(document)
    doc["q_factors"]["rolloff"]["num"] = [0.0] * (MAX_COEFFICIENTS - 1) + doc["q_factors"][
        "rolloff"]["num"][-1:]
    validate_document(doc)   # leading zeros up to the bound are still a valid polynomial
    doc["q_factors"]["rolloff"]["num"].insert(0, 0.0)
    with pytest.raises(InputError, match="at most"):
        validate_document(doc)
