"""Deployment (issue 23): single-precision sections and their certificates, the delta-operator
re-realization, bumpless manual/automatic transfer, the IEC 61131-3 Structured Text block
(parsed by blark, run by the tests' own interpreter) and PLCopen XML, the float C code."""

import json
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from blark import parse_source_code

from ccompile import compile_dob
from conftest import PROCESS_NOMINAL
from dobsyn.certificates import DC_TOL
from dobsyn.cli import main
from dobsyn.digital import DiscreteDOB, certify_sampled, discretize, zoh_sampler
from dobsyn.digital.realization import roundoff
from dobsyn.export import c_header, c_source, plcopen_xml, st_source
from dobsyn.loop import LoopFilters
from dobsyn.spec import verification_members
from reference import process_plant, zoh_delay_plant
from st_interpreter import FunctionBlock

TS, LIMIT, N = 0.01, 1.2, 10_000
SWITCH, STEP, PULSE, RESET = 2000, 3000, (5000, 6000), 8000


@pytest.fixture(scope="module")
def dobs(process_design):
    """The process design at 10 ms in each precision, certified (limits +-1.2)."""
    return {p: DiscreteDOB.from_design(process_design, TS, u_min=-LIMIT, u_max=LIMIT,
                                       precision=p) for p in ("double", "single")}


def _disturbance(k):
    return (1.0 if k >= STEP else 0.0) + (1.5 if PULSE[0] <= k < PULSE[1] else 0.0)


def _closed_loop(step, n=N, plant=None):
    """The tests' own sampled loop: the nominal process plant by ZOH (delay exact), an input
    disturbance, manual until SWITCH with the outer command tracking u_manual + d_hat, then
    automatic with the outer command held (a setpoint step at 4000), a reset at RESET.
    ``step(y, u_r, manual, u_manual, reset) -> (u, d_hat, status)``."""
    F, Ga, Gb, c, m = zoh_delay_plant(plant or process_plant(**PROCESS_NOMINAL), TS)
    x = np.zeros(F.shape[0])
    hist = np.zeros(n + m + 2)
    out = np.zeros((n, 5))   # y, u_r, u, d_hat, status
    d_hat, u_manual, held = 0.0, 0.3, 0.0
    for k in range(n):
        y = float(c @ x)
        manual = k < SWITCH
        if manual:
            u_r = held = u_manual + d_hat
        else:
            u_r = held + (0.2 if k >= 4000 else 0.0)
        u, d_hat, status = step(y, u_r, manual, u_manual, k == RESET)
        out[k] = y, u_r, u, d_hat, status
        hist[k + m + 1] = float(u) + _disturbance(k)
        x = F @ x + Ga * hist[k] + Gb * hist[k + 1]
    return out


def _python_step(dob):
    dob.reset()
    def step(y, u_r, manual, u_manual, reset):
        if reset:
            dob.reset()
        u = dob.step(y, u_r, manual, u_manual)
        return u, dob.d_hat, dob.status
    return step


def _st_step(text):
    fb = FunctionBlock(text)
    def step(y, u_r, manual, u_manual, reset):
        v = fb(y=y, u_r=u_r, manual=manual, u_manual=u_manual, reset=reset).vars
        return float(v["u"]), float(v["d_hat"]), v["status"]
    return step


# ------------------------------------------------------- precision, forms
def test_single_precision_direct_form_fails_and_is_re_realized_in_delta_form(dobs, process_design):
    """At 10 ms the process DOB's slowest poles sit at 1 - 6e-3; stored in float32 direct form
    its DC gains move by 8e-5 (the test's own rounding and evaluation), which the certificate
    flags; the delta form keeps them to 2e-7 and is taken, and says so."""
    single = dobs["single"]
    assert single.filters.form == "delta" and single.filters.precision == "single"
    assert "direct form II transposed in single precision fails" in single.realization_note
    doc = single.to_dict()
    # the test's own float32 rounding of the direct-form sections and their DC gains
    for path, want in (("q_path", 1.0), ("q_over_pn", None)):
        sos = np.asarray(doc[path]["sos"], dtype=np.float32).astype(float)
        dc = np.prod(sos[:, :3].sum(1) / sos[:, 3:].sum(1))
        exact = np.prod(np.asarray(doc[path]["sos"])[:, :3].sum(1)
                        / np.asarray(doc[path]["sos"])[:, 3:].sum(1))
        assert abs(dc / exact - 1) > 10 * DC_TOL          # float32 direct form: broken
        c0, c1, c2, d1, d2 = np.asarray(doc["realization"][
            "q_coefficients" if path == "q_path" else "qp_coefficients"]).T
        dc_delta = np.prod(c2 / d2)                        # H(z = 1): rho = 0
        assert abs(dc_delta / exact - 1) < 1e-6
        stored = np.asarray(doc["realization"]["q_coefficients"])
        assert np.array_equal(stored.astype(np.float32).astype(float), stored)   # float32 as stored
        if want is not None:
            assert abs(exact - want) < 1e-9
    # the same direct-form filter, certified as stored, is flagged by the analysis
    df = discretize(LoopFilters.from_design(process_design), TS).realized("df2t", "single")
    cert = certify_sampled(df, process_design.plant, verification_members(process_design.spec),
                           {"noise_gain": 20.0, "family_worst_rs": 0.8})
    assert any("DC gains" in f for f in cert.arithmetic_failures())
    c = single.certificates
    assert c.precision == "single" and c.realization == "delta" and not c.failures(0.8, 20.0)
    assert c.roundoff.settled and c.roundoff_per_unit < 1e-3
    # double precision needs no re-realization; in single, delta form has far less roundoff
    assert dobs["double"].filters.form == "df2t" and dobs["double"].realization_note == ""
    direct = roundoff(df.q_sections, df.q_delay, df.qp_sections,
                      zoh_sampler(process_design.plant, TS), TS)
    assert direct.bound(1, 1, 1) > 100 * c.roundoff_per_unit


@pytest.mark.parametrize("form", ["df2t", "delta"])
def test_each_form_steps_as_the_transfer_function_it_stores(dobs, form):
    """The step function of each form against scipy's sosfilt of the z-domain sections the
    stored coefficients implement (converted here from the stored rows): impulse responses."""
    import scipy.signal as sig
    df = dobs["single"].filters.realized(form, "single")
    for cascade in (df.q_sections, df.qp_sections):
        rows = cascade.coef
        if form == "delta":   # (c0 rho^2 + c1 rho + c2) / (rho^2 + d1 rho + d2), rho = z - 1
            c0, c1, c2, d1, d2 = rows.T
            rows = np.column_stack([c0, c1 - 2 * c0, c0 - c1 + c2, d1 - 2, 1 - d1 + d2])
        sos = np.column_stack([rows[:, :3], np.ones(len(rows)), rows[:, 3:]])
        x = np.zeros(400)
        x[0] = 1.0
        want = sig.sosfilt(sos, x)
        step, z = cascade.step_function(), np.zeros((len(rows), 2))
        got = np.array([step(z, v) for v in x])
        assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want))


def test_a_slow_mode_sampled_fast_is_caught_and_repaired(process_design):
    """The ill-conditioned case: the same design at 1 ms (poles at 1 - 6e-4).  The direct form
    in float32 puts a section's pole on or beyond the unit circle or loses the DC gain; the
    delta form passes with its roundoff bounded."""
    ts = 0.001
    df = discretize(LoopFilters.from_design(process_design), ts).realized("df2t", "single")
    sos = df.q_sos.astype(np.float32).astype(float)    # the test's own rounding
    radius = max(np.max(np.abs(np.roots([1.0, a1, a2]))) for a1, a2 in sos[:, 4:])
    dc = np.prod(sos[:, :3].sum(1) / sos[:, 3:].sum(1))
    assert radius >= 1 - 1e-7 or abs(dc - 1) > 1e-3
    dob = DiscreteDOB.from_design(process_design, ts, precision="single")
    assert dob.filters.form == "delta" and "fails" in dob.realization_note
    assert not dob.certificates.failures(0.8, 20.0)


# ------------------------------------------------------------- bumpless
def test_manual_to_automatic_is_bumpless_and_a_dob_that_does_not_track_kicks(dobs):
    dob = dobs["double"]
    run = _closed_loop(_python_step(dob), n=SWITCH + 200)
    u, d_hat, status = run[:, 2], run[:, 3], run[:, 4]
    assert np.all(status[:SWITCH] == 1) and np.all(u[:SWITCH] == 0.3)
    assert abs(u[SWITCH] - 0.3) <= abs(d_hat[SWITCH] - d_hat[SWITCH - 1]) + 1e-12
    bump = np.max(np.abs(u[SWITCH:] - 0.3))   # no disturbance yet: u should stay put
    assert bump < 1e-4
    # a DOB whose Q path was fed its own (unapplied) commands while in manual: its estimate
    # integrates the mismatch, and the command jumps once it takes over
    dob.reset()
    def untracked(y, u_r, manual, u_manual, reset):
        v = dob.step(y, 0.0 if manual else u_r)
        return (u_manual if manual else v), dob.d_hat, 1 if manual else dob.status
    bad = _closed_loop(untracked, n=SWITCH + 200)
    assert np.max(np.abs(bad[SWITCH:, 2] - 0.3)) > 100 * max(bump, 1e-6)


#: the untracked-manual run: a disturbance the plant sees from MANUAL_STEP, in manual
MANUAL_D, MANUAL_STEP, RAMP_FROM = 0.5, 300, 900


def _untracked_manual_loop(step, n=SWITCH + 600):
    """The tests' own sampled loop with an outer command that does NOT track while in
    manual (held at 0, then a ramp from RAMP_FROM), an input disturbance MANUAL_D from
    MANUAL_STEP, and the outer controller initialized at the switch to ``u_manual + d_hat``
    (as a PID sets its integrator on the switch), then held.  ``step(y, u_r, manual,
    u_manual, reset) -> (u, d_hat, status)``; returns rows ``y, u_r, u, d_hat, status``."""
    F, Ga, Gb, c, m = zoh_delay_plant(process_plant(**PROCESS_NOMINAL), TS)
    x = np.zeros(F.shape[0])
    hist = np.zeros(n + m + 2)
    out = np.zeros((n, 5))
    d_hat, u_manual, held = 0.0, 0.3, 0.0
    for k in range(n):
        y = float(c @ x)
        manual = k < SWITCH
        if manual:
            u_r = 0.0 if k < RAMP_FROM else 1e-3 * (k - RAMP_FROM)
        else:
            if k == SWITCH:
                held = u_manual + d_hat
            u_r = held
        u, d_hat, status = step(y, u_r, manual, u_manual, False)
        out[k] = y, u_r, u, d_hat, status
        hist[k + m + 1] = float(u) + (MANUAL_D if k >= MANUAL_STEP else 0.0)
        x = F @ x + Ga * hist[k] + Gb * hist[k + 1]
    return out


#: |u - u_manual| allowed over the 600 samples after the switch: d_hat has settled on the
#: disturbance by then, so u only moves by what is left of its transient (measured 2e-6)
SWITCH_BOUND = 1e-3


def _assert_bumpless_untracked(run):
    u, d_hat, status = run[:, 2], run[:, 3], run[:, 4]
    assert np.all(status[:SWITCH] == 1) and np.allclose(u[:SWITCH], 0.3, rtol=0, atol=1e-7)
    # in manual the estimate is the disturbance the plant sees, whatever the outer command
    assert abs(d_hat[SWITCH - 1] - MANUAL_D) < 1e-3
    assert np.max(np.abs(u[SWITCH:] - 0.3)) < SWITCH_BOUND


def test_manual_with_an_outer_command_that_does_not_track_keeps_the_estimate(dobs):
    """The Q path is fed the applied manual command, not the outer controller's: with the
    outer command at 0 then ramping in manual, d_hat is the plant's disturbance at the switch
    and the return to automatic does not kick.  A DOB that fed its Q path ``u_r - d_hat``
    in manual (a planted bug the tracking test missed) reaches d_hat far from it and kicks."""
    dob = dobs["double"]
    _assert_bumpless_untracked(_untracked_manual_loop(_python_step(dob)))
    dob.reset()

    def fed_outer_command(y, u_r, manual, u_manual, reset):
        head = dob.head
        u = dob.step(y, u_r, manual, u_manual)
        if manual:
            dob.u_line[head] = u_r - dob.d_hat
        return u, dob.d_hat, dob.status
    bad = _untracked_manual_loop(fed_outer_command)
    with pytest.raises(AssertionError):
        _assert_bumpless_untracked(bad)
    assert abs(bad[SWITCH - 1, 3] - MANUAL_D) > 0.1


@pytest.mark.parametrize("precision", ["double", "single"])
def test_the_structured_text_block_keeps_the_estimate_in_untracked_manual(dobs, precision):
    """The same run through the ST block (the tests' interpreter), and the same planted bug
    in its text (``u_line[head] := u_r - d_hat`` in manual) caught."""
    text = st_source(dobs[precision])
    _assert_bumpless_untracked(_untracked_manual_loop(_st_step(text)))
    planted = text.replace("u_line[head] := u;",
                           "IF manual THEN\n    u_line[head] := u_r - d_hat;\nELSE\n"
                           "    u_line[head] := u;\nEND_IF;")
    assert planted != text
    with pytest.raises(AssertionError):
        _assert_bumpless_untracked(_untracked_manual_loop(_st_step(planted)))


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
def test_the_c_code_keeps_the_estimate_in_untracked_manual(dobs, tmp_path):
    """The generated C in the same run (dob_manual in manual, dob_step after), fed the loop
    sample by sample through a pipe; and its planted twin (the delay line fed
    ``u_manual - d_hat`` in manual) caught."""
    dob = dobs["double"]
    driver = r"""
#include <stdio.h>
#include "dob.h"
static dob_state_t state;
int main(void) {
    double y, v, u;
    int manual;
    dob_init(&state);
    setvbuf(stdout, NULL, _IOLBF, 0);
    while (scanf("%lf %lf %d", &y, &v, &manual) == 3) {
        u = manual ? dob_manual(&state, y, v) : dob_step(&state, y, v);
        printf("%.17g %.17g %d\n", u, state.d_hat, state.status);
    }
    return 0;
}
"""

    def c_step(exe):
        proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                text=True)

        def step(y, u_r, manual, u_manual, reset):
            proc.stdin.write(f"{y!r} {u_manual if manual else u_r!r} {int(manual)}\n")
            proc.stdin.flush()
            u, d_hat, status = proc.stdout.readline().split()
            return float(u), float(d_hat), int(status)
        return proc, step

    proc, step = c_step(compile_dob(tmp_path / "good", dob, driver))
    try:
        _assert_bumpless_untracked(_untracked_manual_loop(step))
    finally:
        proc.stdin.close()
        proc.wait()
    source = c_source(dob)
    planted = source.replace("s->u_line[s->head] = u;",
                             "s->u_line[s->head] = manual ? v - s->d_hat : u;")
    assert planted != source
    proc, step = c_step(compile_dob(tmp_path / "bad", dob, driver, source=planted))
    try:
        with pytest.raises(AssertionError):
            _assert_bumpless_untracked(_untracked_manual_loop(step))
    finally:
        proc.stdin.close()
        proc.wait()


# -------------------------------------------------------- Structured Text
@pytest.mark.slow
@pytest.mark.parametrize("precision", ["double", "single"])
def test_structured_text_parses_and_runs_like_the_python_dob(dobs, precision):
    """10,000 samples with saturation, a manual -> automatic switch and a reset: the ST block
    run by the tests' interpreter against DiscreteDOB.step, LREAL to 1e-9, REAL within the
    roundoff bound the certificate states for the peaks of the run."""
    dob = dobs[precision]
    text = st_source(dob)
    parsed = parse_source_code(text)
    assert parsed.exception is None and "FUNCTION_BLOCK DOB" in text
    assert ("REAL;" in text) and (("LREAL" in text) == (precision == "double"))
    ref = _closed_loop(_python_step(dob))
    st = _closed_loop(_st_step(text))
    assert np.sum(np.abs(ref[:, 2]) == LIMIT) > 500            # saturation exercised
    assert set(np.unique(ref[:, 4])) == {0, 1, 2}              # every status seen
    err = np.max(np.abs(st[:, 2] - ref[:, 2]))
    if precision == "double":
        assert err <= 1e-9 and np.array_equal(st[:, 4], ref[:, 4])
    else:
        peaks = [np.max(np.abs(ref[:, j])) for j in (0, 2, 1)]   # y, u, u_r
        bound = dob.certificates.roundoff.bound(*peaks)
        assert 0 < err <= bound, (err, bound)


def test_plcopen_xml_carries_the_same_block(dobs):
    dob = dobs["single"]
    root = ET.fromstring(plcopen_xml(dob))
    ns = {"p": "http://www.plcopen.org/xml/tc6_0201"}
    pou = root.find(".//p:pou", ns)
    assert pou.get("pouType") == "functionBlock" and pou.get("name") == "DOB"
    names = {v.get("name") for v in pou.findall("./p:interface/p:inputVars/p:variable", ns)}
    assert names == {"y", "u_r", "manual", "u_manual", "u_min", "u_max", "reset"}
    outs = {v.get("name") for v in pou.findall("./p:interface/p:outputVars/p:variable", ns)}
    assert outs == {"u", "d_hat", "status"}
    body = "".join(pou.find("./p:body/p:ST", ns).itertext())
    text = st_source(dob)
    assert body.strip() in text
    consts = pou.findall("./p:interface/p:localVars[@constant='true']/p:variable", ns)
    q_c = [c for c in consts if c.get("name") == "Q_C"][0]
    values = [float(v.get("value")) for v in q_c.iter(f"{{{ns['p']}}}simpleValue")]
    stored = np.float32(dob.filters.q_sections.coef.ravel())
    np.testing.assert_array_equal(np.float32(values), stored)


# --------------------------------------------------------------- float C
def _float32_dob(doc):
    """The tests' own float32 evaluation of dob.json's stored sections (numpy binary32)."""
    f = np.float32
    rz = doc["realization"]
    q_c, qp_c = (np.asarray(rz[k], dtype=f) for k in ("q_coefficients", "qp_coefficients"))
    delta = rz["form"] == "delta"
    zq, zp = np.zeros((len(q_c), 2), f), np.zeros((len(qp_c), 2), f)
    line = np.zeros(doc["q_path"]["delay_samples"], f)
    lo, hi = f(doc["u_min"]), f(doc["u_max"])
    state = {"head": 0}

    def cascade(c, z, x):
        for i, (c0, c1, c2, d1, d2) in enumerate(c):
            y = c0 * x + z[i, 0]
            if delta:
                t = c1 * x - d1 * y + z[i, 1]
                z[i, 1] = z[i, 1] + (c2 * x - d2 * y)
                z[i, 0] = z[i, 0] + t
            else:
                z[i, 0] = c1 * x - d1 * y + z[i, 1]
                z[i, 1] = c2 * x - d2 * y
            x = y
        return x

    def step(y, v, manual):
        h = state["head"]
        q = cascade(q_c, zq, line[h])
        qp = cascade(qp_c, zp, f(y))
        u = f(v) if manual else f(v) - (qp - q)
        u = min(max(u, lo), hi)
        line[h] = u
        state["head"] = h + 1 if h + 1 < line.size else 0
        return u
    return step


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
def test_single_precision_c_matches_a_float32_evaluation_of_the_sections(dobs, tmp_path):
    dob = dobs["single"]
    assert "double" not in c_source(dob) and "typedef float dob_real_t;" in c_header(dob)
    exe = compile_dob(tmp_path, dob, r"""
#include <stdio.h>
#include "dob.h"
static dob_state_t state;
int main(void) {
    float y, v, u;
    int manual;
    dob_init(&state);
    while (scanf("%f %f %d", &y, &v, &manual) == 3) {
        u = manual ? dob_manual(&state, y, v) : dob_step(&state, y, v);
        printf("%.9g %d\n", (double)u, state.status);   /* after the call: C leaves the
                                                           order of arguments open */
    }
    return 0;
}
""")
    rng = np.random.default_rng(11)
    y = np.float32(0.5 * np.cumsum(rng.standard_normal(N)) / np.sqrt(N)
                   + 0.02 * rng.standard_normal(N))
    manual = (np.arange(N) < 1500).astype(int)
    v = np.float32(np.where(manual, 0.3, np.where(np.arange(N) % 3000 < 1500, 0.8, -0.9)))
    lines = "".join(f"{float(a)!r} {float(b)!r} {m}\n" for a, b, m in zip(y, v, manual,
                                                                        strict=True))
    out = subprocess.run([str(exe)], input=lines, capture_output=True, text=True, check=True)
    got = np.array([float(row.split()[0]) for row in out.stdout.splitlines()], np.float32)
    status = np.array([int(row.split()[1]) for row in out.stdout.splitlines()])
    ref_step = _float32_dob(dob.to_dict())
    ref = np.array([ref_step(a, b, m) for a, b, m in zip(y, v, manual, strict=True)], np.float32)
    assert got.size == N and np.any(np.abs(ref) == np.float32(LIMIT))
    assert set(np.unique(status)) == {0, 1, 2}
    assert np.max(np.abs(got - ref)) <= 1e-6 * np.max(np.abs(ref))   # measured: identical


# ------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def design_file(process_design_dir):
    return process_design_dir / "design.json"


@pytest.mark.parametrize("fmt, files", [("st", ["dob.json", "dob.st"]),
                                        ("plcopen", ["dob.json", "dob.xml"])])
def test_export_single_precision_plc_formats(design_file, tmp_path, capsys, fmt, files):
    out = tmp_path / "plc"
    assert main(["export", str(design_file), "--ts", "0.01", "--precision", "single",
                 "--format", fmt, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == files
    doc = json.loads((out / "dob.json").read_text())
    assert doc["precision"] == "single" and doc["realization"]["form"] == "delta"
    rd = doc["sampled_certificates"]["roundoff"]
    assert rd["precision"] == "single" and rd["settled"]
    printed = capsys.readouterr().out
    assert "single precision" in printed and "delta operator" in printed
    if fmt == "st":
        text = (out / "dob.st").read_text()
        assert parse_source_code(text).exception is None
        assert "once every 0.01 s" in text and "Certified at this Ts" in text


def test_export_refuses_an_unknown_precision(design_file, tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["export", str(design_file), "--ts", "0.01", "--precision", "half",
                 "--out", str(out)]) == 2
    assert "invalid choice" in capsys.readouterr().err and not out.exists()


def test_the_proposed_sample_time_is_the_one_written(design_file, tmp_path, capsys):
    """Without --ts, export proposes a sample time: the Ts it prints as its proposal, the Ts
    of the certificates it prints and the ts in the dob.json it writes are one number."""
    out = tmp_path / "fw"
    assert main(["export", str(design_file), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    proposed = float(re.search(r"^Ts = (\S+) s proposed", text, re.M).group(1))
    certified = float(re.search(r"^sampled    Ts = (\S+) s", text, re.M).group(1))
    written = json.loads((out / "dob.json").read_text())["ts"]
    assert proposed == certified == written
