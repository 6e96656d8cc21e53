"""Every engine that can win a design is read back through the CLI from its design.json (an
FSP-won design was refused by export, report and load_design: the reader kept its own list
of engines): ``design``, then ``dobsyn.load_design``, ``export`` in C (double and single) and
Structured Text, ``report DIR`` and ``compare``; and every shipped example runs end to end."""

import json
import shutil
from pathlib import Path

import pytest

import dobsyn
from dobsyn.cli import main
from dobsyn.engines import ENGINES
from dobsyn.examples import example_names

SUITE = Path(__file__).resolve().parents[1] / "benchmarks" / "suite"

#: one configuration per winner: (engine written, lead-lag or not, the TOML)
WINNERS = {
    "fsp": ("fsp", None, "[plant]\nnum = [1.0]\nden = [0.01, 0.2, 1.0]\ndelay = 1.0\n"),
    "hinf": ("hinf", None, "[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 0.5\n"
                           "[design]\nengine = \"hinf\"\n"),
    "convex": ("convex", None, (SUITE / "ah_g2_n3.toml").read_text()),
    "fixed_lead": ("fixed", True, (SUITE / "ah_g6_T0p1.toml").read_text()),
    "fixed_plain": ("fixed", False, "[plant]\nnum = [-0.5, 1.0]\nden = [1.0, 1.0]\n"
                                    "delay = 0.5\n[design]\nengine = \"fixed\"\n"),
}


def test_the_winners_cover_every_engine():
    assert {engine for engine, _, _ in WINNERS.values()} == set(ENGINES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(WINNERS))
def test_a_design_of_each_engine_is_read_back_by_every_command(name, tmp_path):
    engine, lead, toml = WINNERS[name]
    cfg = tmp_path / "p.toml"
    cfg.write_text(toml)
    out = tmp_path / "o"
    assert main(["design", str(cfg), "--out", str(out)]) == 0
    doc = json.loads((out / "design.json").read_text())
    assert doc["synthesis"]["engine"] == engine
    if lead is not None:
        assert (doc["synthesis"]["lead"] is not None) == lead
    d = dobsyn.load_design(out / "design.json")
    assert d.engine == engine and d.passed
    for extra in ([], ["--precision", "single"], ["--format", "st"]):
        fw = tmp_path / f"fw{len(extra)}{extra[-1] if extra else ''}"
        assert main(["export", str(out / "design.json"), "--out", str(fw), *extra]) == 0
        assert (fw / "dob.json").is_file()
    shutil.copy(cfg, out / "p.toml")
    assert main(["report", str(out), "--samples", "2"]) == 0
    assert (out / "report.html").is_file()
    assert main(["compare", str(cfg), "--out", str(out), "--no-tradeoff", "--samples", "2"]) == 0
    rows = json.loads((out / "comparison.json").read_text())["methods"]
    assert any(r["name"] == "dobsyn" and r["worst_iae"] is not None for r in rows)


@pytest.mark.slow
@pytest.mark.parametrize("name", example_names())
def test_every_shipped_example_designs_exports_and_reports(name, tmp_path):
    out = tmp_path / name
    assert main(["design", "--example", name, "--out", str(out), "--report"]) == 0
    assert main(["export", str(out / "design.json"), "--out", str(out / "fw")]) == 0
    assert (out / "report.html").is_file() and (out / "fw" / "dob.c").is_file()


@pytest.mark.slow
def test_the_readme_walk_through_from_a_step_test_exports(tmp_path):
    """README "From data to a design": identify the shipped Wood-Berry step test, design from
    identified.toml with its report, then export the design (the step that failed when the
    FSP won: docs/identify.md)."""
    out = tmp_path / "id"
    assert main(["identify", "--example", "wood_berry_step", "--drift", "--out", str(out)]) == 0
    assert main(["design", str(out / "identified.toml"), "--out", str(out), "--report"]) == 0
    assert main(["export", str(out), "--out", str(out / "c")]) == 0
    assert (out / "c" / "dob.c").is_file() and (out / "report.html").is_file()
