"""The design file (issue 20 item 2): one writer and one reader, a schema with an upgrade
path, and a reader that checks a design.json passed between people before anything is built
from it. NaN, infinities, wrong types, absurd orders, a stored Q that does not equal its
factors and a plant that is not the configuration's nominal are exit status 2 naming the
field; fuzzed as the configuration reader is."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dobsyn.cli import main
from dobsyn.designfile import (
    MAX_COEFFICIENTS,
    SCHEMA,
    TRANSFER_FUNCTIONS,
    read_design,
    validate_document,
)
from dobsyn.errors import InputError


@pytest.fixture(scope="module")
def document(process_design):
    return json.loads(json.dumps(process_design.to_dict()))


def _at(doc, path):
    node = doc
    for k in path.split("."):
        node = node[k]
    return node


def _written(doc, tmp_path):
    f = tmp_path / "design.json"
    f.write_text(json.dumps(doc))
    return f


def test_a_design_file_as_written_is_read_back_as_the_same_filters(document, process_design,
                                                                     tmp_path):
    stored = read_design(_written(document, tmp_path))
    assert document["schema"] == SCHEMA
    assert stored.spec.nominal == document["plant"]["nominal_parameters"]
    w = np.geomspace(1e-2, 1e3, 50)
    for made, read in ((process_design.qfilter, stored.qfilter),):
        assert np.allclose(read.q_resp(w), made.q_resp(w), rtol=1e-9, atol=0)
        assert np.allclose(read.q_over_pn_resp(w), made.q_over_pn_resp(w), rtol=1e-9, atol=0)
    s = 1j * w
    f = process_design.prefilter.f
    assert np.allclose(stored.filters.prefilter(s), f(s), rtol=1e-9)
    assert stored.continuous["noise_gain"] == process_design.certificates.noise_gain
    assert stored.synthesis.engine == process_design.engine


def test_a_schema_1_file_is_upgraded_and_a_newer_schema_refused(document, tmp_path):
    old = {k: v for k, v in document.items() if k != "schema"}   # dobsyn 0.1.0 before the key
    assert read_design(_written(old, tmp_path)).document["schema"] == SCHEMA
    for bad, words in ((SCHEMA + 1, "upgrade dobsyn"), ("2", "positive integer"),
                       (0, "positive integer"), (True, "positive integer")):
        with pytest.raises(InputError, match=words) as e:
            read_design(_written({**document, "schema": bad}, tmp_path))
        assert "design.json schema" in str(e.value)


def test_a_plant_that_is_not_the_configurations_nominal_is_refused(document, tmp_path):
    """Plant and q_over_pn edited together (so they still agree with each other): the stored
    loop would not be the loop of the configuration it claims."""
    doc = copy.deepcopy(document)
    doc["plant"]["num"] = [c * 1.01 for c in doc["plant"]["num"]]
    doc["q_over_pn"]["num"] = [c / 1.01 for c in doc["q_over_pn"]["num"]]
    validate_document(doc)   # consistent in itself
    with pytest.raises(InputError, match="design.json plant: does not equal"):
        read_design(_written(doc, tmp_path))
    doc = copy.deepcopy(document)
    doc["plant"]["delay"] *= 1.5
    with pytest.raises(InputError, match="design.json plant.delay"):
        read_design(_written(doc, tmp_path))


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
    (lambda d: d["synthesis"].update(engine="magic"), "synthesis.engine", "one of"),
    (lambda d: d["synthesis"].update(r_full_order=2.5), "r_full_order", "integer"),
    (lambda d: d["synthesis"].update(gamma=float("nan")), "synthesis.gamma", "finite"),
    (lambda d: d["prefilter"].update({"lambda": -1.0}), "prefilter.lambda", "positive"),
    (lambda d: d["uncertainty_weight"].update(fitted="yes"), "fitted", "true or false"),
    (lambda d: d["certificates"].update(noise_gain=None), "certificates.noise_gain", "finite"),
    (lambda d: d["time_grid"].update(dt=-1.0), "time_grid.dt", "a step below"),
    (lambda d: d["performance"].update(optimality=3), "optimality", "statement"),
    (lambda d: d.update(elapsed_s="1"), "design.json elapsed_s", "finite"),
])
def test_each_kind_of_broken_file_is_named(document, tmp_path, edit, field, words):
    doc = copy.deepcopy(document)
    edit(doc)
    with pytest.raises(InputError) as e:
        read_design(_written(doc, tmp_path))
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


ENGINE = ("control", "scipy.signal", "numba", "matplotlib")


def test_export_refuses_them_before_loading_the_engine(document, tmp_path):
    """A fresh interpreter running ``dobsyn export`` on each broken file exits 2 without
    importing python-control, scipy.signal, numba or matplotlib (about 2 s together, most of
    what a refusal took), so the refusal is immediate; reading a good file loads them."""
    import subprocess
    import sys
    files = []
    for i, edit in enumerate((lambda d: d["q_factors"]["r"]["num"].__setitem__(0, float("nan")),
                              lambda d: d["q_factors"]["r"].update(den=[1.0] * 3001),
                              lambda d: d["q"]["den"].__setitem__(1, d["q"]["den"][1] * 1.01),
                              lambda d: None)):
        doc = copy.deepcopy(document)
        edit(doc)
        files.append(tmp_path / f"design_{i}.json")
        files[-1].write_text(json.dumps(doc))
    probe = ("import sys; from dobsyn.cli import main; "
             "rc = main(['export', sys.argv[1], '--ts', '0', '--out', sys.argv[2]]); "
             f"print(rc, *[m for m in {ENGINE!r} if m in sys.modules])")
    for i, f in enumerate(files):
        out = subprocess.run([sys.executable, "-c", probe, str(f), str(tmp_path / "fw")],
                             capture_output=True, text=True, check=True).stdout.split()
        if i < 3:
            assert out == ["2"], (f.name, out)
        else:   # the premise: a good file is read with python-control, then --ts 0 refused
            assert out[0] == "2" and "control" in out[1:], out


FUZZED = ("schema", "plant", "q", "q_over_pn", "q_factors", "prefilter", "uncertainty_weight",
          "performance_weight", "synthesis", "certificates", "time_grid", "performance")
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
def test_fuzzed_files_are_refused_or_read_never_crash(document, process_spec, tmp_path, data):
    """Any value anywhere in the sections the reader builds objects from replaced by junk:
    the reader either returns the design or raises InputError, nothing else."""
    doc = copy.deepcopy(document)
    paths = [p for p in _paths({k: doc[k] for k in FUZZED}) if p]
    path = data.draw(st.sampled_from(paths))
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = data.draw(JUNK)
    try:
        read_design(_written(doc, tmp_path), process_spec)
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
