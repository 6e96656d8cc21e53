"""Nothing exits 1 (issue 12): random stable plants of every class, at defaults (a config with
only [plant]), through the CLI; and the config reader fuzzed with values of the wrong type,
out of range, missing, huge or non-ASCII."""

import io
import json
import math
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, note, settings
from hypothesis import strategies as st

from dobsyn.cli import main
from plant_classes import CLASSES, nominal_toml, plants
from reference import verify

#: words an exit-3 message must contain one of: the limit that stopped the design
LIMITS = ("rs_target", "noise gain", "noise_gain", "max_order", "ms", "uncertainty",
          "RHP zero", "delay", "robust stability")


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _default_family(num, den, delay, seed=3):
    """+-10 % gain and delay (an unmodelled delay up to 0.1/max|p| without one), by hand,
    with the documented threshold of a delay-free plant (delay max|p| <= 1e-6)."""
    fast = float(np.max(np.abs(np.roots(den)))) if len(den) > 1 else 1.0
    lo, hi = (-0.1 * delay, 0.1 * delay) if delay * fast > 1e-6 else (0.0, 0.1 / fast)
    rng = np.random.default_rng(seed)
    pts = [(k, e) for k in (0.9, 1.1) for e in (lo, hi)]
    pts += [(rng.uniform(0.9, 1.1), rng.uniform(lo, hi)) for _ in range(8)]
    return [(k * np.asarray(num), den, delay + e) for k, e in pts]


@pytest.mark.slow
@pytest.mark.parametrize("kind", CLASSES)
@settings(max_examples=1, deadline=None, derandomize=True, database=None,
          phases=[Phase.generate],   # no shrinking: one example is a design plus a comparison
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_every_plant_class_designs_or_names_its_limit(kind, data, tmp_path_factory):
    num, den, delay = data.draw(plants(kind))
    note(f"num={list(num)} den={list(den)} delay={delay}")
    out = tmp_path_factory.mktemp(kind)
    cfg = out / "p.toml"
    cfg.write_text(nominal_toml(num, den, delay))
    rc, text, err = _run(["design", str(cfg), "--out", str(out / "o")])
    assert rc in (0, 3), err
    if rc == 3:
        assert len(err.strip().splitlines()) == 1 and any(w in err for w in LIMITS), err
        assert not (out / "o" / "design.json").exists()
        return
    doc = json.loads((out / "o" / "design.json").read_text())
    assert doc["uncertainty"]["assumed_default"]
    # the default noise bound is 20/|Pn(0)| (docs/configuration.md), from the coefficients here
    dc = abs(np.polyval(num, 0.0) / np.polyval(den, 0.0))
    verify(doc, _default_family(num, den, delay), rs_target=0.8, noise_bound=20.0 / dc,
           n=40_000)
    rc, text, err = _run(["compare", str(cfg), "--out", str(out / "o"), "--samples", "1",
                          "--no-tradeoff"])
    assert rc == 0, err
    rows = json.loads((out / "o" / "comparison.json").read_text())["methods"]
    assert {r["name"] for r in rows} >= {"hinf_dob", "allpass_dob", "no_dob", "pid"}
    # (the report of each engine that can win is rendered by tests/test_report.py)


# ------------------------------------------------------------ config fuzz
BASE = {"plant": {"model": "K*(-Tz*s + 1)/((T1*s + 1)*(T2*s + 1))", "delay": "tau",
                  "nominal": {"K": 1.0, "Tz": 0.5, "T1": 1.0, "T2": 2.0, "tau": 0.3},
                  "uncertain": {"K": [0.8, 1.2], "tau": [0.2, 0.4]}},
        "design": {"rs_target": 0.8, "noise_gain": 20.0}, "simulation": {"dt": 0.001}}

#: (section, key) -> values that must be refused: wrong type, out of range, huge, non-finite,
#: text; a value may come as (strategy, field) when the error rightly names another field
NUMBER = [st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2),
          st.just(math.nan), st.just(math.inf), st.just({"a": 1})]
ALL_PARAMS = "K*Tz*T1*T2*tau*"
FIELDS = {
    ("design", "rs_target"): NUMBER + [st.floats(1.0, 1e300), st.floats(-1e300, 0.0)],
    ("design", "noise_gain"): NUMBER + [st.floats(-1e300, 0.0)],
    ("design", "max_order"): [st.integers(61, 10 ** 18), st.integers(-10 ** 18, 1),
                              st.floats(2.5, 3.5), st.text(min_size=1, max_size=4).filter(
                                  lambda t: t != "auto")],
    ("design", "ms"): NUMBER + [st.floats(-1e300, 0.999)],
    ("design", "engine"): [st.text(max_size=8).filter(lambda t: t not in ("hinf", "convex")),
                           st.integers()],
    ("design", "bogus_key"): [st.integers()],
    ("plant", "model"): [st.integers(), st.just(ALL_PARAMS + "(s+1)**(1/2)/(s+2)"),
                         st.just(ALL_PARAMS + "1/(s+1)\u00e9"), st.just("__import__('os')"),
                         st.just(ALL_PARAMS + "1/(T1*s + 1"),
                         (st.just(ALL_PARAMS + "s**400/(s+1)"), "plant")],   # improper
    ("plant", "delay"): NUMBER[1:] + [st.floats(-1e300, -1e-9), st.just("tau - 1")],
    ("plant", "uncertain"): [st.just({"K": [1.2, 0.8]}), st.just({"K": [0.9]}),
                             st.just({"Q": [0.8, 1.2]}), st.just({"K": "wide"}),
                             st.just({"K": [2.0, 3.0]})],
    ("plant", "nominal"): [(st.just({"K": 1.0}), "plant.uncertain.tau"),   # tau has no nominal
                           st.just({"K": "one", "Tz": 0.5, "T1": 1.0, "T2": 2.0, "tau": 0.3})],
    ("uncertainty", "gain"): NUMBER + [st.floats(1.0, 1e300), st.floats(-1e300, -1e-9)],
    ("uncertainty", "strict"): [st.integers(), st.text(max_size=3)],
    ("simulation", "dt"): NUMBER + [st.floats(-1e300, 0.0), st.just(1e-300)],
    ("simulation", "samples"): [st.integers(1_000_001, 10 ** 30), st.integers(-10 ** 6, 0),
                                st.text(max_size=3)],
    ("simulation", "disturbance"): [st.just({"type": "pulse"}), st.just([{"type": "step",
                                    "time": -1.0, "value": 1.0}]), st.integers()],
}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                             "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)   # a TOML basic string (same escapes)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml(doc: dict) -> str:
    lines = []
    for sec, body in doc.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


@st.composite
def broken_configs(draw):
    (sec, key) = draw(st.sampled_from(sorted(FIELDS)))
    choice = draw(st.sampled_from(FIELDS[(sec, key)]))
    strategy, field = choice if isinstance(choice, tuple) else (choice, f"{sec}.{key}")
    value = draw(strategy)
    doc = json.loads(json.dumps(BASE))
    doc.setdefault(sec, {})[key] = value
    if draw(st.booleans()) and sec != "plant":   # sometimes drop a section too
        doc.pop(draw(st.sampled_from(["design", "simulation"])), None)
        doc.setdefault(sec, {})[key] = value
    return field, _toml(doc)


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=broken_configs())
def test_config_fuzz_exits_2_with_one_line_naming_the_field(case, tmp_path):
    field, text = case
    note(text)
    cfg = tmp_path / "c.toml"
    cfg.write_text(text, encoding="utf-8")
    rc, _, err = _run(["design", str(cfg), "--out", str(tmp_path / "o")])
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("dobsyn: "), err
    named = lines[0][len("dobsyn: "):].split(":")[0]
    assert named == field or named.startswith((field + ".", field + "[")), (field, named)
    assert not (tmp_path / "o").exists()


def test_missing_plant_and_missing_file_exit_2(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[design]\nrs_target = 0.5\n")
    assert _run(["design", str(cfg), "--out", str(tmp_path / "o")])[0] == 2
    assert _run(["design", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")])[0] == 2
    cfg.write_bytes(b"[plant]\nmodel = \"\xff\xfe\"\n")
    rc, _, err = _run(["design", str(cfg), "--out", str(tmp_path / "o")])
    assert rc == 2 and len(err.strip().splitlines()) == 1
