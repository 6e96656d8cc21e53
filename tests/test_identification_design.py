"""From step tests to a design that holds on the true plant (issue 21): the configuration
``dobsyn identify`` writes is designed by ``dobsyn design`` unchanged, and the design is
checked on the true plants by the independent verifier (tests/reference.py: exact-delay
Nyquist on a fine grid, numpy only), including a true plant of higher order than the
structure fitted and records at operating points whose gains and delays differ."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from dobsyn.cli import main
from records import noisy, simulate_record
from reference import verify


def _write(path, t, u, y):
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="")
    return str(path)


def _design_and_verify(tmp_path, files, truths, extra=()):
    out = tmp_path / "id"
    assert main(["identify", *files, "--out", str(out), "--design", *extra]) == 0
    doc = json.loads((out / "design.json").read_text())
    # stable on every true plant; its |Delta Q'| is what it is (the truth is not a member)
    figures = verify(doc, [tuple(tr) for tr in truths], rs_target=np.inf)
    return out, doc, figures


@pytest.mark.slow
@pytest.mark.parametrize("structure", ["auto", "p1d"])
def test_a_high_order_plant_gives_a_design_stable_on_the_truth(tmp_path, structure):
    """A seventh-order plant with an inverse response: fitted as auto chooses (p2d, white
    residuals) or forced to a first order that does not fit (flagged; the better fits join
    the family, and the design respects them)."""
    num = np.polymul([-0.3, 1.0], [0.08, 1.0])
    den = np.polymul(np.polymul(np.polymul([2.0, 1.0], [1.0, 1.0]),
                                np.polymul([0.4, 1.0], [0.2, 1.0])),
                     np.polymul(np.polymul([0.05, 1.0], [0.05, 1.0]), [0.05, 1.0]))
    t = np.arange(0.0, 30.0, 0.05)
    u = 3.0 + np.where(t >= 1.0, 0.5, 0.0)
    y = noisy(simulate_record(num, den, 0.5, t, u), 0.01, 7, y0=20.0)
    f = _write(tmp_path / "step.csv", t, u, y)
    if structure == "p1d":
        # the joined family holds members with delays of thousands of seconds (fitted to a
        # 30 s record), so the only Q within its limits is so slow that the loop has not
        # settled after 32 horizons: the settling certificate (docs/method.md Eq. 25) refuses
        # the design instead of writing one that does nothing for a thousand seconds
        out = tmp_path / "id"
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            assert main(["identify", f, "--out", str(out), "--design", "--structure",
                         "p1d"]) == 3
        assert "not settled" in err.getvalue() and not (out / "design.json").exists()
        ident = json.loads((out / "identification.json").read_text())
        assert ident["records"][0]["residual_tests"]["white"] is False   # the mismatch flagged
        return
    out, doc, fig = _design_and_verify(tmp_path, [f], [(num, den, 0.5)],
                                       ["--structure", structure])
    ident = json.loads((out / "identification.json").read_text())
    assert ident["records"][0]["residual_tests"]["white"]
    assert fig["unstable_members"] == []
    # a design that does something, and holds on the truth
    assert doc["certificates"]["disturbance_bandwidth"] > 0.2
    assert fig["family_worst_rs"] < 0.8


@pytest.mark.slow
def test_records_at_several_operating_points_give_a_design_stable_on_each(tmp_path):
    """Gain and delay change with the load (+-25 %, 0.3 to 0.6): one member per record."""
    t = np.arange(0.0, 30.0, 0.05)
    truths, files = [], []
    for i, (k, tau) in enumerate([(1.0, 0.3), (1.25, 0.45), (0.8, 0.6)]):
        num, den = [-0.5 * k, k], [2.0, 3.0, 1.0]          # RHP zero at 2 rad/s
        u = 50.0 + 10.0 * i + np.where(t >= 1.0, 2.0, 0.0)
        y = noisy(simulate_record(num, den, tau, t, u), 0.01, i, y0=100.0 + 5 * i)
        files.append(_write(tmp_path / f"load{i}.csv", t, u, y))
        truths.append((num, den, tau))
    out, doc, fig = _design_and_verify(tmp_path, files, truths)
    ident = json.loads((out / "identification.json").read_text())
    assert ident["structure"] == "p2dz" and len(ident["records"]) == 3
    assert fig["unstable_members"] == []
    # the truths are close to members: the design's own margin holds on them too
    assert fig["family_worst_rs"] <= doc["synthesis"]["rs_target"] * 1.05
