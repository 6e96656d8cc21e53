"""The shipped servo measurements (src/dobsyn/examples/servo_*.csv) are what docs/frequency.md
says they are (regenerated here by tests/servo_data.py and compared), and the walk-through of
docs/frequency.md works as a user runs it: identify -> design -> export, the design checked on
the true plants by the independent verifier."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

from dobsyn.cli import main
from dobsyn.examples import data_group
from reference import verify
from servo_data import POSITIONS, example_csv, servo_tf


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def test_the_shipped_measurements_are_the_documented_servo():
    files = data_group("servo")
    assert [p.name for p in files] == ["servo_1.csv", "servo_2.csv", "servo_3.csv"]
    for k, p in enumerate(files):
        assert p.read_text() == example_csv(k)


@pytest.mark.slow
def test_the_walk_through_identifies_designs_and_exports(tmp_path):
    out = tmp_path / "servo"
    rc, text, err = _run(["identify", "--example", "servo", "--out", str(out), "--design"])
    assert rc == 0, err
    assert "3 measurement(s)" in text and "measured member(s)" in text
    doc = json.loads((out / "design.json").read_text())
    assert doc["certificates"]["passed"]
    figures = verify(doc, [servo_tf(*p) for p in POSITIONS], rs_target=0.8, noise_bound=20.0)
    assert figures["family_worst_rs"] <= 0.8
    measured = doc["uncertainty"]["measured"]
    assert measured["between"] == "model" and len(measured["members"]) == 3
    assert all(m["rs_beyond_data"]["above"] < 0.8 for m in measured["members"])
    rc, text, err = _run(["export", str(out), "--ts", "1e-4", "--out", str(out / "c")])
    assert rc == 0, err
    dob = json.loads((out / "c" / "dob.json").read_text())
    assert dob["sampled_certificates"]["family_all_stable"]
    assert np.isclose(dob["ts"], 1e-4) and (out / "c" / "dob.c").exists()
    # float32 cannot hold this order-15 Q within the 0.1 % roundoff limit at any sample time
    # of the search: refused in one line (it was an internal error: NaN in a winding count)
    rc, text, err = _run(["export", str(out), "--precision", "single", "--out",
                          str(out / "f")])
    assert rc == 3 and len(err.strip().splitlines()) == 1, err
    assert not (out / "f").exists()
