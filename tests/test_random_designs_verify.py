"""Property-based: every design returned for a random stable NMP plant with dead time passes
the independent exact-delay verification of tests/reference.py."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

import dobsyn
from dobsyn.family import PlantModel
from dobsyn.options import DesignSpec
from dobsyn.spec import Spec
from reference import verify


@st.composite
def nmp_plants(draw):
    poles = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            poles.append(-draw(st.floats(0.2, 5.0)))
        else:
            wn, z = draw(st.floats(0.3, 5.0)), draw(st.floats(0.2, 0.9))
            wd = wn * np.sqrt(1 - z * z)
            poles += [complex(-z * wn, wd), complex(-z * wn, -wd)]
    if draw(st.booleans()):
        rhp = [draw(st.floats(0.5, 10.0)) for _ in range(draw(st.integers(1, 2)))]
    else:
        wn, z = draw(st.floats(1.0, 10.0)), draw(st.floats(0.3, 0.9))
        rhp = [complex(z * wn, wn * np.sqrt(1 - z * z)), complex(z * wn, -wn * np.sqrt(1 - z * z))]
    if len(rhp) >= len(poles):  # keep the plant strictly proper
        poles += [-draw(st.floats(0.5, 5.0))] * (len(rhp) - len(poles) + 1)
    den = np.real(np.poly(poles))
    num = np.real(np.poly(rhp))
    num = num / num[-1] * den[-1] * draw(st.sampled_from([1.0, -1.0])) * draw(st.floats(0.5, 2.0))
    delay = draw(st.floats(0.0, 0.5))
    return num, den, delay


def build(num, den):
    return lambda p: dobsyn.DelayPlant.from_coefficients(p["K"] * num, den, p["tau"])


@pytest.mark.slow
@settings(max_examples=7, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(nmp_plants())
def test_every_returned_design_verifies(plant):
    num, den, delay = plant
    note(f"num={num.tolist()} den={den.tolist()} delay={delay}")
    k0 = 1.0
    tau_box = (0.8 * delay, 1.2 * delay)
    spec = Spec(model=PlantModel(builder=build(num, den)), nominal={"K": k0, "tau": delay},
                uncertain={"K": (0.85, 1.15), "tau": tau_box}, samples=8,
                design=DesignSpec(max_order=10, engine="hinf"))
    try:
        d = dobsyn.design(spec)
    except dobsyn.InfeasibleError as e:
        note(f"infeasible: {e}")
        return
    assert d.passed, d.failures()
    rng = np.random.default_rng(0)
    members = [(k * num, den, t) for k in (0.85, 1.15) for t in tau_box]
    members += [(rng.uniform(0.85, 1.15) * num, den, rng.uniform(*tau_box)) for _ in range(12)]
    verify(d.to_dict(), members, rs_target=0.8, noise_bound=20.0, n=60_000)


def test_designs_are_returned_for_a_spread_of_plants():
    """Guard against a vacuous property test: these plants must design and verify."""
    cases = [([-1.0, 1.0], np.polymul([1, 1], [0.5, 1]), 0.2),        # RHP zero at 1
             (np.real(np.poly([1 + 2j, 1 - 2j])) / 5, np.real(np.poly([-1, -2, -3])) / 6, 0.1),
             (np.polymul([-1, 3], [-1, 3]) / 9, np.real(np.poly([-1, -1.5, -2])) / 3, 0.05)]
    for num, den, delay in cases:
        spec = Spec(model=PlantModel(builder=build(np.asarray(num), den)),
                    nominal={"K": 1.0, "tau": delay},
                    uncertain={"K": (0.85, 1.15), "tau": (0.8 * delay, 1.2 * delay)}, samples=8,
                    design=DesignSpec(max_order=10, engine="hinf"))
        d = dobsyn.design(spec)
        members = [(k * np.asarray(num), den, t) for k in (0.85, 1.15)
                   for t in (0.8 * delay, 1.2 * delay)]
        verify(d.to_dict(), members, rs_target=0.8, noise_bound=20.0, n=60_000)
