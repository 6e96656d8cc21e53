"""The shipped step test (src/dobsyn/examples/wood_berry_step.csv) is what docs/identify.md
says it is: Wood and Berry's distillation column, reflux to top composition,
``12.8 e^{-s} / (16.7 s + 1)`` (time in minutes; R. K. Wood and M. W. Berry, Chem. Eng. Sci.
28, 1973), a reflux step of 0.1 lb/min at 10 min from 1.95 lb/min, the composition at
96 mol %, sampled every 0.2 min with 0.04 mol % noise and a drift of 0.001 mol %/min.
Regenerated here with scipy and compared; then identified as a user would."""

from __future__ import annotations

import numpy as np

from dobsyn.examples import data_path
from dobsyn.identification import identify, read_csv
from records import simulate_record


def make_record():
    t = np.round(np.arange(0.0, 120.0, 0.2), 10)
    u = 1.95 + np.where(t >= 10.0, 0.1, 0.0)
    y = simulate_record([12.8], [16.7, 1.0], 1.0, t, u)
    rng = np.random.default_rng(1973)
    return t, u, 96.0 + y + 0.001 * t + 0.04 * rng.standard_normal(t.size)


def test_the_shipped_record_is_the_published_model():
    t, u, y = make_record()
    e = read_csv(data_path("wood_berry_step"))
    assert np.allclose(e.t, t) and np.allclose(e.u, u) and np.allclose(e.y, y, atol=1e-6)


def test_identify_recovers_the_published_model_from_it():
    r = identify(read_csv(data_path("wood_berry_step")), drift=True)
    p, (lo_k, hi_k), (lo_t, hi_t) = (r.nominal.params, r.intervals()["K"],
                                     r.intervals()["tau"])
    assert r.structure.name == "p1d", r.reason
    assert lo_k <= 12.8 <= hi_k and lo_t <= 1.0 <= hi_t
    assert abs(p["T"] - 16.7) / 16.7 < 0.1
    assert abs(r.nominal.drifts[0] - 0.001) < 0.0005
    assert r.tests[0].passed



def test_a_drift_left_out_is_not_taken_for_a_slow_mode():
    """Without --drift the richer structures explain the drift by a mode slower than the
    record (K 288, T 664); the data does not show it settle, so they are dropped."""
    r = identify(read_csv(data_path("wood_berry_step")))
    assert "dropped" in r.reason
    assert r.nominal.slowest < 120.0 and abs(r.nominal.params["K"] - 12.8) < 1.5


if __name__ == "__main__":   # writes the shipped file
    import sys
    t, u, y = make_record()
    np.savetxt(sys.argv[1], np.column_stack([t, u, y]), delimiter=",",
               header="t [min],u [lb/min],y [mol %]",
               comments="", fmt=["%.1f", "%.2f", "%.6f"])
