"""How far from the best possible (issue 24 item 3): the dead-time floor against its
hand-derived value, the ordering floor < best achievable <= design, a deliberately slow
design flagged by its ratio, and the figures in design.json and the verdict."""

import dataclasses
import io
import json
import math
from contextlib import redirect_stdout

import pytest

import dobsyn
from dobsyn.cli import main
from dobsyn.design import load_design
from dobsyn.optimality import assess, dead_time_floor
from plant_classes import nominal_toml

K, T, TAU = 2.0, 1.5, 0.8
STEP_AT_1 = "[simulation]\ndisturbance = [{type = \"step\", time = 1.0, value = 1.0}]\n"


@pytest.fixture(scope="module")
def assessed(tmp_path_factory):
    """``dobsyn design --optimality`` of K/(T s + 1) e^{-tau s} with a unit step at t = 1."""
    out = tmp_path_factory.mktemp("opt")
    cfg = out / "p.toml"
    cfg.write_text(nominal_toml([K], [T, 1.0], TAU, extra=STEP_AT_1))
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["design", str(cfg), "--out", str(out), "--optimality"]) == 0
    return out / "design.json", buf.getvalue()


@pytest.mark.slow
def test_the_dead_time_floor_is_the_open_loop_response_until_a_correction_can_return(assessed):
    """y = K (1 - e^{-(t - t1 - tau)/T}) on [t1 + tau, t1 + 2 tau] whatever the controller:
    the floor is K (tau - T (1 - e^{-tau/T}))."""
    want = K * (TAU - T * (1 - math.exp(-TAU / T)))
    d = load_design(assessed[0])
    assert dead_time_floor(d) == pytest.approx(want, rel=1e-6)
    doc = json.loads(assessed[0].read_text())
    assert doc["performance"]["optimality"]["dead_time_floor_iae"] == pytest.approx(want, rel=1e-6)


@pytest.mark.slow
def test_floor_below_best_achievable_below_the_design_and_the_verdict_says_so(assessed):
    path, printed = assessed
    o = json.loads(path.read_text())["performance"]["optimality"]
    # grown until it settles, or said why not (here the 96-function program fails to solve)
    assert o["basis_sizes"][0] == 24 and (o["converged"] or o["note"])
    assert o["dead_time_floor_iae"] < o["best_achievable_iae"] <= o["design_nominal_iae"]
    assert o["ratio"] == pytest.approx(o["design_nominal_iae"] / o["best_achievable_iae"])
    assert 1.0 <= o["ratio"] < 1.5     # the default design is near the best it can be
    assert "best achievable" in printed
    verdict = load_design(path).verdict()   # read back, not recomputed; the report's first lines
    assert any("best achievable" in v and "dead-time floor" in v for v in verdict)
    # a deliberately slow H-infinity design (its bandwidth fixed a decade low) is flagged
    spec = dobsyn.loads_config(nominal_toml([K], [T, 1.0], TAU, extra=STEP_AT_1))
    slow = dobsyn.design(dataclasses.replace(spec, design=dataclasses.replace(
        spec.design, engine="hinf", bandwidth=0.05)))
    bad = assess(slow, sizes=(24,))
    assert bad.ratio > 2.0 and bad.best_achievable_iae == pytest.approx(
        o["basis_iae"][0], rel=0.02)
