"""The report renders: figures are real PNGs, numbers in the text equal design.json /
comparison.json, the verdict states the certificate each engine used."""

import json
import re
import struct

import pytest

from dobsyn.cli import main


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--samples", "8"]) == 0
    return out


@pytest.mark.slow
def test_demo_writes_every_artifact(demo_dir):
    for f in ["design.json", "comparison.json", "comparison.md", "report.md", "report.html"]:
        assert (demo_dir / f).exists(), f
    names = ["frequency", "uncertainty", "robustness", "polezero", "recovery", "time",
             "tradeoff", "envelope"]
    for n in names:
        w, h = png_size((demo_dir / "figures" / f"{n}.png").read_bytes())
        assert 400 <= w <= 2000 and 300 <= h <= 2000, (n, w, h)
    # every tuned method has its front (the default's, the allpass form's, the PID's, the FSP's)
    fronts = json.loads((demo_dir / "comparison.json").read_text())["tradeoff"]
    assert {"dobsyn", "allpass_dob", "pid", "fsp"} <= set(fronts)
    assert all(len(pts) >= 2 for pts in fronts.values())


def md_table(md: str) -> dict[str, str]:
    """The report's quantity table: cells split on unescaped pipes, escapes removed."""
    out = {}
    for line in md.splitlines():
        if line.startswith("| ") and not line.startswith("| quantity"):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            if len(cells) == 2:
                out[cells[0]] = cells[1]
    return out


@pytest.mark.slow
def test_report_numbers_equal_the_json(demo_dir):
    d = json.loads((demo_dir / "design.json").read_text())
    md = (demo_dir / "report.md").read_text()
    c, t = d["certificates"], md_table(md)
    # engine "best" holds robust stability on the members; ||W_T Q|| is shown as information
    assert t["family worst |Delta Q'| (target 0.8)"] == f"{c['family_worst_rs']:.4g}"
    assert t["RS margin ||W_T Q|| (fitted W_T, information)"] == \
        f"{c['robust_stability_margin']:.4g}"
    assert t["noise gain ||Q Pn^-1|| (bound 20)"] == f"{c['noise_gain']:.4g}"
    assert t["disturbance bandwidth (rad/s)"] == f"{d['performance']['disturbance_bandwidth']:.4g}"
    assert t["family members checked"] == str(c["family_members_checked"])
    assert f"held: family worst |Delta_p Q'| over {c['family_members_checked']} members = " \
        f"{c['family_worst_rs']:.4g} (rs_target 0.8)" in md
    comp = json.loads((demo_dir / "comparison.json").read_text())
    hinf = next(m for m in comp["methods"] if m["name"] == "hinf_dob")
    assert re.search(rf"\| hinf_dob \| yes \| {hinf['robust_stability_margin']:.3f} \|", md)
    assert f"{hinf['worst_iae']:.4g}" in md
    base = [m for m in comp["methods"] if m["name"] in ("pid", "simc_pid", "fsp", "allpass_dob",
                                                        "conventional_dob") and m["worst_iae"]]
    best = min(base, key=lambda m: m["worst_iae"])
    ours = next(m for m in comp["methods"] if m["name"] == "dobsyn")["worst_iae"]
    pct = 100 * (1 - ours / best["worst_iae"])
    assert f"Worst-case IAE {abs(pct):.1f} % {'below' if pct > 0 else 'above'} the best " \
        f"baseline ({best['name']}, {best['worst_iae']:.4g})" in md


@pytest.mark.slow
def test_html_is_self_contained_with_captions(demo_dir):
    html = (demo_dir / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 8
    assert "src=\"figures/" not in html and "<figcaption>" in html
    assert "RHP zero of Pn is also a zero of" in html


def test_report_command_rebuilds_from_design_json(tmp_path, capsys):
    from dobsyn.examples import example_path
    out = tmp_path / "o"
    assert main(["design", str(example_path("process")), "--out", str(out)]) == 0
    assert main(["report", str(out), "--samples", "2"]) == 0
    assert (out / "report.html").exists() and (out / "figures" / "time.png").exists()
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "design.json not found" in capsys.readouterr().err


def test_report_flag_on_design_and_simulate(tmp_path):
    from dobsyn.examples import example_path
    cfg = tmp_path / "p.toml"
    cfg.write_text(example_path("process").read_text().replace("t_final = 30.0", "t_final = 12.0"))
    out = tmp_path / "o"
    assert main(["design", str(cfg), "--out", str(out), "--report"]) == 0
    assert (out / "report.html").exists() and not (out / "figures" / "time.png").exists()
    assert main(["simulate", str(cfg), "--out", str(out), "--samples", "2", "--report"]) == 0
    w, h = png_size((out / "figures" / "time.png").read_bytes())
    assert w > 400 and h > 300


def _verdict_items(html: str) -> list[str]:
    """The verdict section's heading and list items, as text."""
    sec = re.search(r'<section id="verdict"[^>]*>(.*?)</section>', html, re.S)
    assert sec, "no verdict element"
    return [re.sub("<[^>]+>", "", x) for x in re.findall(r"<h2>(.*?)</h2>|<li>(.*?)</li>",
                                                         sec.group(1)) for x in x if x]


@pytest.fixture(scope="module")
def process_members_doc():
    from conftest import process_members
    return process_members(n_random=20)


@pytest.mark.parametrize("engine", ["hinf", "convex", "fixed"])
def test_report_renders_for_each_engine(engine, tmp_path, process_members_doc):
    """Every engine that can win renders the whole report, and its verdict states the RS
    figure that engine is certified by, checked here on the members by the test's own
    frequency responses (tests/reference.py)."""
    import dataclasses

    import dobsyn
    from dobsyn.examples import example_path
    from dobsyn.report import write_report
    from reference import verify
    spec = dobsyn.load_config(example_path("process"))
    d = dobsyn.design(dataclasses.replace(spec, design=dataclasses.replace(spec.design,
                                                                            engine=engine)))
    assert d.engine == engine
    html = write_report(tmp_path, d).read_text()
    items = _verdict_items(html)
    assert items[0].startswith("Certified on the exact-delay loop") == d.passed
    figure = "||W_T Q||" if engine == "hinf" else "family worst |Delta_p Q'|"
    rs = next(x for x in items if "rs_target" in x)
    assert figure in html_unescape(rs) and "held" in rs
    assert html.count("data:image/png;base64,") == 5
    doc = d.to_dict()
    ref = verify(doc, process_members_doc, rs_target=0.8 * 1.01, noise_bound=20.0, n=20_000)
    shown = float(re.search(r"= ([0-9.e+-]+) \(rs_target", html_unescape(rs)).group(1))
    expect = (doc["certificates"]["robust_stability_margin"] if engine == "hinf"
              else ref["family_worst_rs"])
    assert shown <= 0.8 and abs(shown - expect) <= 0.03 * expect


def html_unescape(text: str) -> str:
    import html
    return html.unescape(text)


def test_a_design_past_its_limits_is_not_certified_in_the_verdict(process_best, tmp_path):
    """The same Q judged against a tighter RS target and ms must read NOT certified, naming
    both figures; it must also fail :meth:`Design.failures` (no flag, the figures)."""
    import dataclasses
    c = process_best.certificates
    tight = dataclasses.replace(process_best.spec.design, rs_target=0.9 * c.family_worst_rs,
                                ms=0.9 * c.sensitivity_peak)
    bad = dataclasses.replace(process_best, spec=dataclasses.replace(process_best.spec,
                                                                     design=tight))
    fails = bad.failures()
    assert any("family worst |Delta_p Q'|" in f for f in fails)
    assert any("sensitivity peak" in f for f in fails)
    v = bad.verdict()
    assert v[0].startswith("NOT certified")
    assert sum(x.startswith("EXCEEDED") for x in v) == 2
    assert 'id="verdict"' in bad._repr_html_() and "NOT certified" in bad._repr_html_()
    assert process_best.passed and process_best.verdict()[0].startswith("Certified")


def test_report_when_the_fsp_wins(tmp_path):
    """e^{-s}/(0.1 s + 1)^2 at defaults: the filtered Smith predictor wins the default design,
    and ``dobsyn design --report`` renders (it exited 1 on the H-infinity gamma)."""
    cfg = tmp_path / "p.toml"
    cfg.write_text("[plant]\nnum = [1.0]\nden = [0.01, 0.2, 1.0]\ndelay = 1.0\n")
    out = tmp_path / "o"
    assert main(["design", str(cfg), "--out", str(out), "--report"]) == 0
    doc = json.loads((out / "design.json").read_text())
    assert doc["synthesis"]["engine"] == "fsp"
    html = (out / "report.html").read_text()
    items = _verdict_items(html)
    assert items[0].startswith("Certified") and any("sensitivity peak" in x for x in items)
    assert "gamma/|W_S|" not in (out / "report.md").read_text()
