"""Data as plants record it (issue 40): one bump test saved the ways historians, spreadsheets
and analyzers save it identifies as the plain CSV does; what historians do to data (gaps,
repeated and backward timestamps, time zones, serial dates, irregular sampling) is handled
and said; bad data is one line and exit 2 with nothing written.

The record is simulated by tests/records.py (scipy, not dobsyn); each file is written here
with the standard library, pandas or openpyxl, as the other program would save it.
"""

from __future__ import annotations

import datetime as dt
import io
import json
from contextlib import redirect_stderr, redirect_stdout

import control
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import dobsyn
from dobsyn.cli import main
from dobsyn.errors import InputError
from dobsyn.identification import identify, read_frd, read_record
from dobsyn.identification.tables import read_table_file
from records import noisy, simulate_record

#: the issue's plant: K 1.5, tau 7.3, an inverse response (Tz -3), time in seconds
K, TAU, T = 1.5, 7.3, 10.0
START = dt.datetime(2026, 11, 3, 14, 5, 0)


@pytest.fixture(scope="module")
def record():
    t = np.arange(0.0, 240.0, 1.0)
    u = 40.0 + np.where(t >= 20.0, 5.0, 0.0)
    y = noisy(simulate_record([K * -3.0, K], [T, 1.0], TAU, t, u, fine=10), 0.01, 3, 20.0)
    return t, u, np.array([float(f"{v:.10g}") for v in y])   # the digits every file holds


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _nominal(rc_out) -> str:
    rc, out, err = rc_out
    assert rc == 0, err
    line = next(ln for ln in out.splitlines() if ln.startswith("nominal"))
    return line.split(" (times in")[0]   # timestamps say their unit, plain numbers do not


def _stamps(t, fmt="%Y-%m-%d %H:%M:%S"):
    return [(START + dt.timedelta(seconds=float(x))).strftime(fmt) for x in t]


def _plain(path, t, u, y):
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header="t,u,y", comments="",
               fmt="%.10g")
    return str(path)


def _exports(tmp_path, t, u, y):
    """The four exports of the issue, an .xlsx and a Parquet copy, each with its columns."""
    cells = [(s, f"{a:.10g}", f"{b:.10g}") for s, a, b in zip(_stamps(t), u, y, strict=True)]
    hist = tmp_path / "historian.csv"
    hist.write_text("Timestamp,FIC101.OUT,TI101.PV\n" + "\n".join(",".join(c) for c in cells))
    euro = tmp_path / "export_de.csv"
    euro.write_text("Zeit;Ventil [%];Temperatur [°C]\n" + "\n".join(
        ";".join(f"{v:.10g}".replace(".", ",") for v in row) for row in zip(t, u, y,
                                                                         strict=True)),
        encoding="cp1252")
    dotted = tmp_path / "export_de_zeit.csv"
    dotted.write_text("Zeitstempel;Ventil [%];Temperatur [°C]\n" + "\n".join(
        f"{s};" + ";".join(f"{v:.10g}".replace(".", ",") for v in row)
        for s, row in zip(_stamps(t, "%d.%m.%Y %H:%M:%S"), zip(u, y, strict=True),
                          strict=True)), encoding="cp1252")
    units = tmp_path / "with_units.csv"
    units.write_text("# exported by PI DataLink, 2026-11-03\n\"Time\",\"Valve\",\"Temp\"\n"
                     "s,%,degC\n" + "\n".join(f"{a:.10g},{b:.10g},{c:.10g}" for a, b, c in
                                            zip(t, u, y, strict=True)))
    us = tmp_path / "export_us.csv"   # PI DataLink in a US locale: month first, 12-hour
    us.write_text("Timestamp,FIC101.OUT,TI101.PV\n" + "\n".join(
        f"{s},{a:.10g},{b:.10g}" for s, a, b in zip(_stamps(t, "%m/%d/%Y %I:%M:%S %p"), u, y,
                                                     strict=True)))
    frame = pd.DataFrame({"Timestamp": pd.to_datetime(_stamps(t)), "FIC101.OUT": u,
                          "TI101.PV": y})
    xlsx = tmp_path / "bump.xlsx"
    with pd.ExcelWriter(xlsx, engine="openpyxl") as w:
        pd.DataFrame({"note": ["another sheet"]}).to_excel(w, sheet_name="About", index=False)
        frame.to_excel(w, sheet_name="Data", index=False)
    parquet = tmp_path / "bump.parquet"
    frame.to_parquet(parquet)
    tags = "Timestamp,FIC101.OUT,TI101.PV"
    return {"historian": ([str(hist), "--columns", tags]),
            "european": ([str(euro), "--columns", "Zeit,Ventil,Temperatur"]),
            "european stamps": ([str(dotted), "--columns", "1,2,3"]),
            "units row": ([str(units), "--columns", "Time,Valve,Temp"]),
            "us stamps": ([str(us), "--columns", tags]),
            "xlsx": ([str(xlsx), "--sheet", "Data", "--columns", tags]),
            "parquet": ([str(parquet), "--columns", "1,2,3"])}


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_every_export_gives_the_plain_csvs_model(record, tmp_path):
    t, u, y = record
    ref = _nominal(_run(["identify", _plain(tmp_path / "plain.csv", t, u, y), "--structure",
                         "p2dz", "--out", str(tmp_path / "o_plain")]))
    assert abs(float(ref.split("K = ")[1].split()[0]) - K) < 0.01, ref
    for name, argv in _exports(tmp_path, t, u, y).items():
        got = _nominal(_run(["identify", *argv, "--structure", "p2dz",
                             "--out", str(tmp_path / f"o_{name}")]))
        assert got == ref, name


def test_a_dataframe_and_a_time_response_give_the_arrays_model(record):
    t, u, y = record
    ref = identify((t, u, y), structure="p1d").nominal.params
    frame = pd.DataFrame({"FIC101.OUT": u, "TI101.PV": y},
                         index=pd.DatetimeIndex(_stamps(t), name="Timestamp"))
    got = identify(read_record(frame), structure="p1d").nominal.params
    resp = control.TimeResponseData(t, y, inputs=u)
    assert identify(read_record(resp), structure="p1d").nominal.params == ref
    assert got == ref


def test_a_historian_gap_is_filled_and_said(record, tmp_path):
    t, u, y = record
    yg = y.copy()
    yg[100:103] = np.nan
    lines = [f"{a:g},{b:g}," + ("" if np.isnan(c) else f"{c:.10g}")
             for a, b, c in zip(t, u, yg, strict=True)]
    f = tmp_path / "gap.csv"
    f.write_text("t,u,y\n" + "\n".join(lines))
    rc, out, err = _run(["identify", str(f), "--structure", "p1d", "--out", str(tmp_path / "o")])
    assert rc == 0, err
    assert "3 missing sample(s) in short gaps filled" in out
    doc = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert any("3 missing" in n for n in doc["records"][0]["data"])
    e, = read_record(f)
    assert np.isclose(e.y[101], 0.5 * (y[99] + y[103]), rtol=0, atol=1e-12)
    # a filled sample is not the lost one, so the model moves a little: its response stays
    # within 0.5 % of the step's from the plain CSV's (T and zeta of this p2dz trade off)
    gap, ref = (identify(r, structure="p2dz").nominal for r in ([e], (t, u, y)))
    assert np.max(np.abs(gap.yhat[0] - ref.yhat[0])) < 0.005 * np.ptp(ref.yhat[0])
    assert np.array_equal(e.y[:100], y[:100])


def test_a_long_gap_splits_the_record_into_experiments(tmp_path):
    """Two bump tests with an hour of lost data between them: two experiments, rows named."""
    t = np.arange(0.0, 400.0, 1.0)
    u = 40.0 + 5.0 * ((t >= 20) & (t < 100)) + 4.0 * (t >= 300)   # at rest again by 150
    y = noisy(simulate_record([K], [T, 1.0], 3.0, t, u, fine=10), 0.01, 5, 20.0)
    y[150:200] = np.nan
    u[150:200] = np.nan
    frame = pd.DataFrame({"t": t, "u": u, "y": y})
    exps = read_record(frame)
    assert len(exps) == 2
    assert exps[0].name.endswith("[rows 1-150]") and exps[1].name.endswith("[rows 201-400]")
    assert "1 long gap(s)" in " ".join(exps[0].notes)
    r = identify(exps, structure="p1d")
    assert abs(r.nominal.params["K"] - K) < 0.05


def test_timestamps_repeated_backward_zoned_and_serial(tmp_path):
    base = [START + dt.timedelta(seconds=k) for k in range(60)]
    # local time, no zone, with the clock set back an hour after row 30 (DST ends)
    local = [s - dt.timedelta(hours=1) if k >= 30 else s for k, s in enumerate(base)]
    rows = [f"{s:%Y-%m-%d %H:%M:%S},{k},{k}" for k, s in enumerate(local)]
    rows.insert(10, rows[10].split(",")[0] + ",99,99")   # a repeated instant: the last kept
    f = tmp_path / "dst.csv"
    f.write_text("time,u,y\n" + "\n".join(rows))
    table = read_table_file(f)
    t, info = dobsyn.identification.recording.record_time(table, "time", None)
    assert info["kind"] == "timestamps" and not info["zoned"]
    from dobsyn.identification.recording import _order_in_time
    notes: list[str] = []
    tt, keep = _order_in_time(t, info, table.rows, "f", notes)
    assert np.allclose(tt, np.arange(60.0)) and int(np.sum(~keep)) == 1
    assert "daylight-saving" in notes[0] and "1 repeated" in notes[1]
    # zoned: offsets change at the switch, the instants do not
    zoned = [(s.replace(tzinfo=dt.timezone(dt.timedelta(hours=2 if k < 30 else 1)))
              - dt.timedelta(hours=0 if k < 30 else 1)).isoformat() for k, s in enumerate(base)]
    z = read_table_file(_lines(tmp_path / "z.csv", "time,u,y", [f"{s},0,0" for s in zoned]))
    tz, info = dobsyn.identification.recording.record_time(z, "time", "min")
    assert info["zoned"] and np.allclose(tz, np.arange(60.0) / 60.0)
    # spreadsheet serial days in a Date column: 2026-11-03 14:05:00 is 46329.5868...
    serial = [46329.0 + (14 * 3600 + 5 * 60 + k) / 86400.0 for k in range(60)]
    sd = read_table_file(_lines(tmp_path / "s.csv", "Date,u,y", [f"{v!r},0,0" for v in serial]))
    ts, info = dobsyn.identification.recording.record_time(sd, "Date", None)
    assert info["kind"] == "serial days" and info["origin"].startswith("2026-11-03T14:05:00")
    assert np.allclose(ts, np.arange(60.0), atol=1e-4)


@pytest.mark.parametrize("fmt, first, order", [
    ("%d/%m/%Y %H:%M:%S", "2026-11-12T23:59:50", "day/month/year (a first field above 12)"),
    ("%m/%d/%Y %I:%M:%S %p", "2026-11-12T23:59:50", "month/day/year (a second field"),
    ("%m/%d/%Y %H:%M", "2026-11-12T23:50:00", "month/day/year, the US order"),
])
def test_slashed_dates_are_read_in_the_order_their_fields_show(fmt, first, order, tmp_path):
    """Across midnight into the 13th the order shows; within the 12th it does not, and the
    US order taken is said."""
    start = dt.datetime(2026, 11, 12, 23, 59, 50) if "%S" in fmt \
        else dt.datetime(2026, 11, 12, 23, 50)
    stamps = [(start + dt.timedelta(seconds=k)).strftime(fmt) for k in range(0, 20, 2)]
    if "%S" not in fmt:   # a day that never reaches the 13th
        stamps = [(start + dt.timedelta(minutes=k)).strftime(fmt) for k in range(5)]
    table = read_table_file(_lines(tmp_path / "d.csv", "time,u,y", [f"{s},0,0" for s in stamps]))
    t, info = dobsyn.identification.recording.record_time(table, "time", None)
    assert info["origin"] == first and order in info["notes"][0], info
    step = 2.0 if "%S" in fmt else 60.0
    assert np.allclose(t, step * np.arange(len(stamps)))


def _lines(path, header, rows):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_a_window_by_timestamps_or_elapsed_time(record, tmp_path):
    t, u, y = record
    argv = _exports(tmp_path, t, u, y)["historian"]
    e, = read_record(argv[0], argv[2].split(","), start="2026-11-03 14:05:10",
                     end="2026-11-03 14:08:00")
    assert (float(e.t[0]), float(e.t[-1])) == (10.0, 180.0)
    e2, = read_record(argv[0], argv[2].split(","), start=10, end=180)
    assert np.array_equal(e.y, e2.y)
    e3, = read_record(argv[0], argv[2].split(","), time_unit="min")
    assert e3.time_unit == "min" and np.isclose(e3.t[-1], t[-1] / 60.0)


def test_an_analyzer_export_reads_as_the_renamed_file(tmp_path):
    f = np.geomspace(1.0, 1000.0, 60)
    s = 2j * np.pi * f
    h = 2.0 * (3000.0 - s) / (3000.0 + s) / (s / 400.0 + 1) * np.exp(-s * 3e-4)
    coh = np.linspace(0.99, 0.9, f.size)
    mag, ph = 20 * np.log10(abs(h)), np.rad2deg(np.unwrap(np.angle(h)))
    raw = tmp_path / "analyzer.txt"
    raw.write_text("Frequency (Hz)\tMagnitude (dB)\tPhase (deg)\tCoherence\n" + "\n".join(
        f"{a:.8g}\t{b:.8g}\t{c:.8g}\t{d:.6g}" for a, b, c, d in zip(f, mag, ph, coh,
                                                                    strict=True)))
    renamed = _lines(tmp_path / "renamed.csv", "f,mag_db,phase_deg,coh", [
        f"{a:.8g},{b:.8g},{c:.8g},{d:.6g}" for a, b, c, d in zip(f, mag, ph, coh, strict=True)])
    m1, m2 = read_frd(raw), read_frd(renamed)
    assert np.array_equal(m1.w, m2.w) and np.array_equal(m1.h, m2.h)
    assert np.array_equal(m1.coherence, m2.coherence)
    assert np.allclose(m1.h, h, rtol=1e-6)
    rc, out, err = _run(["identify", str(raw), "--out", str(tmp_path / "o")])
    assert rc == 0, err


def _bad(tmp_path):
    t = np.arange(0.0, 60.0, 1.0)
    ok = [f"{a:g},{40 + 5 * (a >= 10):g},{20 + 0.01 * a:g}" for a in t]
    stamps = _stamps(t)
    cases = {
        "timestamp": (["time,u,y"] + [f"{s},1,2" for s in stamps[:5]] + ["2026-13-45 99:00,1,2"]
                      + [f"{s},1,2" for s in stamps[6:]], "row 7: '2026-13-45 99:00' is not "
                      "a time"),
        "zones": (["time,u,y", f"{stamps[0]}+01:00,1,2"] + [f"{s},1,2" for s in stamps[1:]],
                  "mixes time zones"),
        "text": (["t,u,y"] + ok[:30] + ["30,open,20.3"] + ok[31:], "row 32: 'open' is not "
                 "a number"),
        "column": (["t,u,y"] + ok, "has no output column 'pv' (columns: t, u, y"),
        "back": (["t,u,y"] + ok[:20] + ok[10:], "time goes back at row 22"),
    }
    out = {}
    for name, (rows, words) in cases.items():
        p = _lines(tmp_path / f"{name}.csv", rows[0], rows[1:])
        out[name] = (str(p), words)
    return out


def test_bad_data_is_one_line_naming_file_row_and_column(tmp_path):
    for name, (path, words) in _bad(tmp_path).items():
        cols = ["--columns", "t,u,pv"] if name == "column" else []
        out = tmp_path / f"o_{name}"
        rc, _, err = _run(["identify", path, *cols, "--out", str(out)])
        assert rc == 2, (name, err)
        assert len(err.strip().splitlines()) == 1 and words in err and path in err, (name, err)
        assert not out.exists(), name


def test_a_sheet_that_is_not_there_names_those_that_are(record, tmp_path):
    t, u, y = record
    argv = _exports(tmp_path, t, u, y)["xlsx"]
    rc, _, err = _run(["identify", argv[0], "--sheet", "Daten", "--out", str(tmp_path / "o")])
    assert rc == 2 and "no sheet 'Daten' (sheets: About, Data)" in err


_CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["", "NaN", "-", "1,5", "2026-11-03 14:05:00", "abc", '"',
                                    "1e400", "+", "#", ";"]),
                   st.text(max_size=6))


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(header=st.lists(st.text(max_size=8), min_size=0, max_size=4),
       rows=st.lists(st.lists(_CELLS, min_size=0, max_size=5), max_size=30),
       sep=st.sampled_from([",", ";", "\t", " ", "|"]))
def test_fuzzed_tables_are_read_or_refused_never_crash(header, rows, sep, tmp_path):
    text = sep.join(header) + "\n" + "\n".join(sep.join(r) for r in rows)
    p = tmp_path / "fuzz.csv"
    p.write_bytes(text.encode("utf-8", "replace"))
    for call in (lambda: read_record(p), lambda: read_frd(p)):
        try:
            call()
        except InputError as e:
            assert e.field and e.problem and "\n" not in str(e)


def _day(tmp_path):
    """A day sampled every 10 s: two bump tests (valve +5 % at 03:00, -5 % at 15:00) of
    ``1.5 e^{-120 s}/(600 s + 1)`` among noise and a slow drift, ISO timestamps."""
    t = np.arange(0.0, 86400.0, 10.0)
    u = 40.0 + 5.0 * ((t >= 3 * 3600) & (t < 15 * 3600))
    y = simulate_record([K], [600.0, 1.0], 120.0, t, u, fine=2)
    y = noisy(y, 0.005, 8, 60.0) + 0.05 * np.sin(2 * np.pi * t / 86400.0)
    f = tmp_path / "day.csv"
    f.write_text("Timestamp,FIC101.OUT [%],TI101.PV [degC]\n" + "\n".join(
        f"{s},{a:g},{b:.6f}" for s, a, b in zip(_stamps(t), u, y, strict=True)))
    return f


def test_steps_auto_cuts_a_day_into_its_two_bump_tests(tmp_path):
    f = _day(tmp_path)
    exps = read_record(f, steps="auto")
    assert len(exps) == 2
    for e, at in zip(exps, (3 * 3600.0, 15 * 3600.0), strict=True):
        assert e.t[0] < at - 600 and e.t[-1] > at + 4 * 600 + 120, (e.t[0], e.t[-1])
        assert np.ptp(e.u) == 5.0 and "step" in e.name
    r = identify(exps, structure="p1d", drift=True)
    assert abs(r.nominal.params["K"] - K) < 0.05 and abs(r.nominal.params["tau"] - 120) < 20
    named = read_record(f, steps=[("2026-11-03 16:00:00", "2026-11-03 19:00:00"),
                                  (50000, 60000)])
    assert [float(e.t[0]) for e in named] == [6900.0, 50000.0]   # 16:00 is 1 h 55 min in
    rc, out, err = _run(["identify", str(f), "--steps", "auto", "--structure", "p1d",
                         "--drift", "--out", str(tmp_path / "o")])
    assert rc == 0, err
    assert "2 bump test(s) found" in out and (tmp_path / "o" / "figures" / "steps_0.png").exists()


@pytest.fixture
def opc_server(record, tmp_path):
    """The record served by tests/opcua_server.py on a free loopback port."""
    import socket
    import subprocess
    import sys
    from pathlib import Path
    t, u, y = record
    csv = _plain(tmp_path / "served.csv", t, u, y)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, str(Path(__file__).parent / "opcua_server.py"),
                             str(port), csv], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        yield f"opc.tcp://127.0.0.1:{port}/dobsyn/", csv
    finally:
        proc.kill()
        proc.wait()


def test_history_read_from_an_opc_ua_server(opc_server, tmp_path, monkeypatch):
    """The same model as the plain CSV, the input compressed on the server, and nothing
    written to it (every asyncua service that writes, calls or subscribes is made to fail);
    a node that is not there and a server that is not there are one line each, exit 2."""
    import asyncua
    from asyncua.common.node import Node

    def refuse(*args, **kwargs):
        raise AssertionError("dobsyn must only read from the server")
    for name in ("write_value", "write_attribute", "set_value", "call_method",
                 "add_variable", "delete"):
        monkeypatch.setattr(Node, name, refuse)
    monkeypatch.setattr(asyncua.Client, "create_subscription", refuse)
    url, csv = opc_server
    ref = _nominal(_run(["identify", csv, "--structure", "p2dz", "--out",
                         str(tmp_path / "o_csv")]))
    nodes = ["--node", "u=ns=2;s=FIC101.OUT", "--node", "y=ns=2;s=TI101.PV"]
    got = _run(["identify", url, *nodes, "--start", "2026-11-03T14:05:00Z",
                "--end", "2026-11-03 18:00", "--structure", "p2dz", "--out",
                str(tmp_path / "o_opc")])
    assert _nominal(got) == ref
    assert "OPC UA history of ns=2;s=FIC101.OUT" in got[1]
    rc, _, err = _run(["identify", url, "--node", "u=ns=2;s=FIC999", "--node",
                       "y=ns=2;s=TI101.PV", "--out", str(tmp_path / "o_bad")])
    assert rc == 2 and "--node u" in err and len(err.strip().splitlines()) == 1, err
    rc, _, err = _run(["identify", "opc.tcp://127.0.0.1:1/none", *nodes, "--out",
                       str(tmp_path / "o_none")])
    assert rc == 2 and "cannot read the server's history" in err, err
    assert not (tmp_path / "o_bad").exists() and not (tmp_path / "o_none").exists()


@pytest.mark.slow
def test_the_signals_names_and_units_reach_the_design_report_and_export(tmp_path):
    """A historian's tags and units (``FIC101.OUT [%]``, ``TI101.PV [degC]``) and its time in
    s go from the record to identified.toml, the design and the exported comments."""
    f = _day(tmp_path)
    out = tmp_path / "o"
    rc, text, err = _run(["identify", str(f), "--steps", "auto", "--structure", "p1d",
                          "--drift", "--design", "--out", str(out)])
    assert rc == 0, err
    toml = (out / "identified.toml").read_text()
    assert 'input = "FIC101.OUT [%]"' in toml and 'output = "TI101.PV [degC]"' in toml
    assert 'time_unit = "s"' in toml
    d = dobsyn.load_design(out / "design.json")
    assert d.spec.signals == ("FIC101.OUT [%]", "TI101.PV [degC]")
    assert _run(["export", str(out), "--format", "st", "--out", str(out / "st")])[0] == 0
    st_text = (out / "st" / "dob.st").read_text()
    assert "TI101.PV [degC]" in st_text and "FIC101.OUT [%]" in st_text
    dob = json.loads((out / "st" / "dob.json").read_text())
    assert dob["signals"] == {"input": "FIC101.OUT [%]", "output": "TI101.PV [degC]"}


_COLUMN = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=False, width=32), min_size=3, max_size=25),
    st.lists(st.sampled_from(["", "1,5", "abc", "2026-11-03 14:05:00", "7"]), min_size=3,
             max_size=25),
    st.lists(st.datetimes(min_value=dt.datetime(2000, 1, 1), max_value=dt.datetime(2100, 1, 1)),
             min_size=3, max_size=25))


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(cols=st.lists(_COLUMN, min_size=1, max_size=4), names=st.lists(
    st.text(min_size=1, max_size=6), min_size=4, max_size=4, unique=True))
@example(cols=[[0.0, 0.0, 0.0]] * 3, names=["0", ":", "0\n0", "00"])   # found by a random run:
@example(cols=[["0\n0", "1", "2"]] * 3, names=["t", "u", "y", "z"])    # line breaks in cells
def test_fuzzed_spreadsheets_and_parquet_are_read_or_refused(cols, names, tmp_path):
    n = min(len(c) for c in cols)
    frame = pd.DataFrame({names[i]: c[:n] for i, c in enumerate(cols)})
    files = [tmp_path / "fuzz.xlsx", tmp_path / "fuzz.parquet"]
    try:
        frame.to_excel(files[0], index=False)
    except Exception:   # a cell openpyxl will not write is not ours to read
        files = files[1:]
    frame.astype({c: str for c in frame.columns if frame[c].dtype == object}).to_parquet(
        files[-1])
    for f in files:
        for call in (read_record, read_frd):
            try:
                call(f)
            except InputError as e:
                assert e.field and e.problem and "\n" not in str(e)


def _frd_lines(path, header, w, h):
    return _lines(path, header, [f"{a:.10g},{b.real:.10g},{b.imag:.10g}"
                                 for a, b in zip(w, h, strict=True)])


def test_a_frequency_response_in_another_time_unit(tmp_path):
    """Issue 40 item 4 for frequency responses: ``Frequency (Hz)`` is per second, so with
    ``--time-unit min`` the model is in minutes (its response at w rad/min is the plant's at
    w/60 rad/s), and a ``rad/min`` header is read in minutes as it is."""
    def plant(s):   # 2 e^{-0.3 s}/(5 s + 1), s in rad/s
        return 2.0 * np.exp(-0.3 * s) / (5.0 * s + 1.0)
    f = np.geomspace(1e-3, 2.0, 50)
    hz = _frd_lines(tmp_path / "hz.csv", "Frequency (Hz),re,im", f, plant(2j * np.pi * f))
    rc, out, err = _run(["identify", str(hz), "--time-unit", "min", "--out",
                         str(tmp_path / "o")])
    assert rc == 0, err
    assert "delay 0.005 min" in out and "rad/min" in out, out
    doc = json.loads((tmp_path / "o" / "identification.json").read_text())
    assert doc["time_unit"] == "min"
    num, den = (np.array(doc["nominal"][k]) for k in ("num", "den"))
    w = np.geomspace(0.5, 500.0, 7)   # rad/min
    model = np.polyval(num, 1j * w) / np.polyval(den, 1j * w) \
        * np.exp(-1j * w * doc["nominal"]["delay"])
    assert np.allclose(model, plant(1j * w / 60.0), rtol=1e-4, atol=1e-6)
    assert 'time_unit = "min"' in (tmp_path / "o" / "identified.toml").read_text()
    per_min = _frd_lines(tmp_path / "rpm.csv", "w [rad/min],re,im", 60 * 2 * np.pi * f,
                         plant(2j * np.pi * f))
    m = read_frd(per_min)
    assert m.time_unit == "min" and np.allclose(m.w, 120 * np.pi * f)
    assert np.allclose(read_frd(hz, "min").w, m.w) and read_frd(hz).time_unit == "s"
    spec = dobsyn.Spec.from_frd([m, read_frd(hz, "min")])
    assert spec.time_unit == "min"
    with pytest.raises(InputError, match="rad/s, those of .* in rad/min"):
        dobsyn.Spec.from_frd([m, read_frd(hz)])
    assert dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
                               time_unit="min").time_unit == "min"
    with pytest.raises(InputError, match="time_unit: must be one of"):
        dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5, time_unit="sec")


def test_the_envelope_figure_names_the_output():
    """Issue 40 item 5: the comparison's response figure labels the output by its name."""
    from types import SimpleNamespace

    from dobsyn.report import envelope_figure, plt
    t = np.linspace(0.0, 1.0, 5)
    run = SimpleNamespace(t=t, y=np.zeros((2, 5)), y_target=np.zeros(5),
                          metrics={"stable": np.array([True, True])})
    fig = envelope_figure(SimpleNamespace(results={"dobsyn": run}), "min", "TI101.PV [degC]")
    assert fig.axes[0].get_ylabel() == "TI101.PV [degC] - target"
    assert fig.axes[0].get_xlabel() == "time (min)"
    plt.close(fig)
