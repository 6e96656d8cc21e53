"""design.json round trip: ``dobsyn.load_design`` rebuilds the design without the synthesis."""

import importlib
import json

import numpy as np
import pytest

import dobsyn
from dobsyn.design_result import Design
from reference import tf_eval


def test_load_design_rebuilds_the_design_without_synthesis(process_best, tmp_path, monkeypatch):
    path = tmp_path / "design.json"
    path.write_text(json.dumps(process_best.to_dict()), encoding="utf-8")
    dd = importlib.import_module("dobsyn.design")   # the module (dobsyn.design is the function)

    def no_synthesis(*a, **k):
        raise AssertionError("load_design ran a synthesis")
    choice = importlib.import_module("dobsyn.synthesis.choice")
    for module, name in ((dd, "hinf_dob"), (dd, "best_candidate"), (dd, "best_fixed_form"),
                         (dd, "convex_candidate"), (choice, "hinf_dob"),
                         (choice, "convex_dob")):
        monkeypatch.setattr(module, name, no_synthesis)
    d = dobsyn.load_design(path)
    assert isinstance(d, Design) and d.engine == process_best.engine
    # the same Q, Q Pn^-1 and prefilter, evaluated here from the two documents' coefficients
    a, b = process_best.to_dict(), d.to_dict()
    s = 1j * np.geomspace(1e-3, 1e3, 400)
    for key in ("q", "q_over_pn", "prefilter", "uncertainty_weight", "performance_weight"):
        x = tf_eval(a[key]["num"], a[key]["den"], s)
        y = tf_eval(b[key]["num"], b[key]["den"], s)
        assert np.max(np.abs(x - y)) <= 1e-9 * np.max(np.abs(x)), key
    # the certificates are recomputed from the stored Q and agree with the original ones
    for k in ("robust_stability_margin", "noise_gain", "family_worst_rs", "sensitivity_peak"):
        assert b["certificates"][k] == pytest.approx(a["certificates"][k], rel=1e-6), k
    assert b["synthesis"]["selection"] == a["synthesis"]["selection"]
    assert b["synthesis"]["limits"] == a["synthesis"]["limits"]
    assert d.passed and len(d.members) == len(process_best.members)


def test_load_design_names_a_malformed_document(process_best, tmp_path):
    doc = process_best.to_dict()
    del doc["q_factors"]["r"]
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(dobsyn.InputError, match="design.json"):
        dobsyn.load_design(path)


def test_every_engine_result_is_a_synthesis_result(process_best, process_design, tmp_path):
    """One synthesis-result protocol: what each engine returns and what load_design reads
    back carry the same fields (an object without gamma is not one)."""
    from dataclasses import dataclass

    from dobsyn.synthesis import SynthesisResult
    path = tmp_path / "design.json"
    path.write_text(json.dumps(process_best.to_dict()), encoding="utf-8")
    from dobsyn.synthesis.fixed import fixed_form
    from dobsyn.synthesis.fsp import fsp_filter
    plant = process_design.plant
    results = [process_best.synthesis, process_design.synthesis,      # convex, hinf
               dobsyn.load_design(path).synthesis, fixed_form(plant, 1.0, [plant]),
               fsp_filter(plant, 1.0, 0.5)]
    for r in results:
        assert isinstance(r, SynthesisResult), type(r).__name__
        assert r.rolloff.den[0][0][-1] != 0 and r.full_order >= 0

    @dataclass
    class NoGamma:
        rolloff: object = None
        wb: float = 1.0
        pade_order: int = 0
        pade_error: float = 0.0
        full_order: int = 0
    assert not isinstance(NoGamma(), SynthesisResult)
