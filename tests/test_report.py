"""The report renders: figures are real PNGs, numbers in the text equal design.json /
comparison.json, the verdict states the certificate each engine used."""

import json
import os
import re
import shutil
import struct
from pathlib import Path

import numpy as np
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
    assert t["noise gain ||Q Pn^-1|| (bound 20/|Pn(0)| = 20)"] == f"{c['noise_gain']:.4g}"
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


def test_report_command_rebuilds_from_design_json(tmp_path, capsys, process_design_dir):
    out = tmp_path / "o"
    shutil.copytree(process_design_dir, out)
    assert main(["report", str(out), "--samples", "2"]) == 0
    assert (out / "report.html").exists() and (out / "figures" / "time.png").exists()
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "design.json not found" in capsys.readouterr().err


@pytest.mark.slow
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


@pytest.mark.parametrize("engine", ["hinf", pytest.param("convex", marks=pytest.mark.slow),
                                    pytest.param("fixed", marks=pytest.mark.slow)])
def test_report_renders_for_each_engine(engine, tmp_path, process_members_doc, process_design):
    """Every engine that can win renders the whole report, and its verdict states the RS
    figure that engine is certified by, checked here on the members by the test's own
    frequency responses (tests/reference.py)."""
    import dataclasses

    import dobsyn
    from dobsyn.examples import example_path
    from dobsyn.report import write_report
    from reference import verify
    spec = dobsyn.load_config(example_path("process"))
    d = process_design if engine == "hinf" else dobsyn.design(   # (the same design)
        dataclasses.replace(spec, design=dataclasses.replace(spec.design, engine=engine)))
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


@pytest.mark.slow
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


def test_the_verdict_names_a_sample_time_that_passes_and_the_next_larger_fails(
        tmp_path, process_design_dir):
    """The verdict's next command exports (exit 0) at its Ts; the next larger value of the
    1-2-5 series is refused (it is the largest that keeps the sampled certificates)."""
    out = tmp_path / "o"
    shutil.copytree(process_design_dir, out)
    assert main(["report", str(out), "--samples", "2"]) == 0
    md = (out / "report.md").read_text()
    ts = float(re.search(r"Next: dobsyn export \S+ --ts (\S+) --out firmware", md).group(1))
    assert main(["export", str(out), "--ts", repr(ts), "--out", str(tmp_path / "fw")]) == 0
    mant, exp = f"{ts:e}".split("e")
    up = {1: 2, 2: 5, 5: 10}[round(float(mant))] * 10.0 ** int(exp)
    assert main(["export", str(out), "--ts", repr(up), "--out", str(tmp_path / "fw2")]) in (2, 3)


# ------------------------------------------------------------ in a real browser
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--allow-file-access-from-files"]

PROBE = """<html><body style="margin:0"><script>
const out = {};
function check(width) {
  return new Promise(res => {
    const f = document.createElement('iframe');
    f.style.width = width + 'px'; f.style.height = '900px'; f.style.border = '0';
    f.src = %s;
    f.onload = () => {
      const d = f.contentDocument, v = d.getElementById('verdict');
      out[width] = {sw: d.documentElement.scrollWidth, cw: d.documentElement.clientWidth,
        items: v ? [...v.querySelectorAll('h2, li')].map(e => e.innerText) : null,
        imgs: [...d.images].map(i => i.complete && i.naturalWidth > 100)};
      res();
    };
    document.body.appendChild(f);
  });
}
Promise.all([check(1280), check(390)]).then(() => { document.title = JSON.stringify(out); });
</script></body></html>"""


def rendered(page, tmp_path) -> dict:
    """Width, scroll width, verdict items and decoded images of ``page`` in headless Chromium
    at 1280 and 390 px (the page in an iframe of that width; read back through the DOM)."""
    import subprocess
    probe = tmp_path / "probe.html"
    probe.write_text(PROBE % json.dumps(page.resolve().as_uri()))
    dom = subprocess.run([CHROMIUM, *CHROME_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          "--window-size=1400,1000", "--virtual-time-budget=20000",
                          "--dump-dom", probe.as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    title = re.search(r"<title>(.*)</title>", dom, re.S)
    assert title, dom[-500:]
    return json.loads(html_unescape(title.group(1)))


needs_browser = pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                                   reason="no chromium here (.ci/run installs it)")


@pytest.mark.slow
@needs_browser
def test_the_report_in_a_real_browser(demo_dir, tmp_path):
    """Headless Chromium: the verdict is there and complete, every figure decodes, nothing
    overflows horizontally at laptop and phone widths; a screenshot is kept in .artifacts/."""
    import subprocess
    got = rendered(demo_dir / "report.html", tmp_path)
    for width in ("1280", "390"):
        r = got[width]
        assert r["sw"] <= r["cw"], (width, r["sw"], r["cw"])
        items = r["items"]
        assert items[0].startswith("Certified on the exact-delay loop")
        for word in ("rs_target", "noise_gain", "ms", "More bandwidth would", "best baseline",
                     "best achievable", "Next: dobsyn export"):
            assert any(word in x for x in items), (width, word, items)
        assert len(r["imgs"]) == 8 and all(r["imgs"]), r["imgs"]
    art = Path(__file__).resolve().parents[1] / ".artifacts"
    art.mkdir(exist_ok=True)
    for w in (1280, 390):
        subprocess.run([CHROMIUM, *CHROME_FLAGS, f"--user-data-dir={tmp_path / f'p{w}'}",
                        f"--window-size={w},2000", f"--screenshot={art / f'report-{w}.png'}",
                        (demo_dir / "report.html").as_uri()], capture_output=True, timeout=120)
        assert png_size((art / f"report-{w}.png").read_bytes())[0] == w


@needs_browser
def test_the_browser_check_flags_a_page_that_overflows(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><div id="verdict"><h2>x</h2></div>'
                   '<div style="width:2000px">wide</div><img src="missing.png"></body></html>')
    r = rendered(bad, tmp_path)["390"]
    assert r["sw"] > r["cw"] and r["imgs"] == [False]


def test_limit_reasons_name_the_members_and_frequency_the_test_computes(process_best):
    """The RS sentence of the verdict: how many members are within 5 % of the target, which
    member is worst and where, recomputed here from the stored Q and the members'
    coefficients by numpy's polyval (exact delays)."""
    d = process_best
    reason = next(r for r in d.limit_reasons() if "RS target on" in r)
    near, total, peak, member, freq = re.search(
        r"on (\d+) of (\d+) members: \|Delta_p Q'\| reaches ([\d.]+) of [\d.]+ \(member (\d+), "
        r"at ([\d.]+) rad/s\)", reason).groups()
    w = np.geomspace(1e-3, 1e3, 20_000)
    pn = d.plant
    q = np.polyval(d.q.num[0][0], 1j * w) / np.polyval(d.q.den[0][0], 1j * w)
    qp = q * np.exp(-1j * w * pn.delay)
    def resp(p):
        return np.polyval(p.num, 1j * w) / np.polyval(p.den, 1j * w) * np.exp(-1j * w * p.delay)
    peaks = np.array([np.max(np.abs((resp(m) / resp(pn) - 1) * qp)) for m in d.members])
    assert int(total) == len(d.members)
    assert int(near) == int(np.sum(peaks >= 0.95 * d.spec.design.rs_target))
    assert int(member) == int(np.argmax(peaks))
    assert float(peak) == pytest.approx(peaks.max(), rel=5e-3)
    k = int(member)
    at = w[np.argmax(np.abs((resp(d.members[k]) / resp(pn) - 1) * qp))]
    assert float(freq) == pytest.approx(at, rel=0.02)
