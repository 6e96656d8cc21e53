"""The measured family against the fitted-interval family on the same servo (issue 22).

The shipped servo measurements (src/dobsyn/examples/servo_*.csv: three positions, the
resonance at 450, 500 and 560 rad/s, damping 0.02-0.04, an RHP zero at 2000 rad/s, a 0.2 ms
delay) designed two ways, at defaults (engine "best") and for the largest bandwidth the limits allow
(engine "convex", objective "bandwidth"):

* measured: the three measurements are the family (``dobsyn identify`` of the files);
* fitted interval: what is done without measured members today (MATLAB ``ucover`` on a
  parametric model; the step-test identification's interval box): the structure of the
  members' fits, ``K (1 - s/z) / (T s + 1) wr^2 / (s^2 + 2 zeta wr s + wr^2) e^{-tau s}``,
  its nominal at the members' medians and an interval per parameter spanning the three fits.

Both designs are then judged on the TRUE plants (tests/servo_data.py's, written out here):
the largest ``|Delta Q'|`` and the exact-delay Nyquist of every true plant, the disturbance
bandwidth, and the worst-case IAE of a unit input-step disturbance over the true plants.
Prints the table and writes it into docs/frequency.md between its ``bench_frd`` markers.

Usage: ``python benchmarks/bench_frd.py`` (about a minute).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from doc_markers import write_between

import dobsyn
from dobsyn.certificates import certify
from dobsyn.config import loads_config
from dobsyn.examples import data_group
from dobsyn.identification import identify_frd, read_frd
from dobsyn.objective import objective_scenario
from dobsyn.plant import DelayPlant
from dobsyn.simulation import worst_iae

DOCS = Path(__file__).resolve().parents[1] / "docs" / "frequency.md"
#: the true plants of the shipped data (tests/servo_data.py)
POSITIONS = ((450.0, 0.03), (500.0, 0.02), (560.0, 0.04))
K, Z, TAU, T = 1.0, 2000.0, 2e-4, 0.01


def truth() -> list[DelayPlant]:
    return [DelayPlant.from_coefficients(K * np.array([-1 / Z, 1.0]) * wr ** 2,
                                         np.polymul([T, 1.0], [1.0, 2 * z * wr, wr ** 2]), TAU)
            for wr, z in POSITIONS]


def parameters(p: DelayPlant) -> dict[str, float]:
    """K, z, T, wr, zeta, tau of an order-3 fit with one real pole, a pair and an RHP zero."""
    poles, zeros = p.poles, p.zeros
    pair = poles[np.argmax(np.abs(poles.imag))]
    real = poles[np.argmin(np.abs(poles.imag))].real
    return {"K": p.dc_gain, "z": float(zeros[np.argmax(zeros.real)].real), "T": float(-1 / real),
            "wr": float(abs(pair)), "zeta": float(-pair.real / abs(pair)), "tau": p.delay}


def interval_toml(members: list[DelayPlant]) -> str:
    ps = [parameters(m) for m in members]
    names = list(ps[0])
    nominal = {k: float(np.median([p[k] for p in ps])) for k in names}
    lines = ["[plant]", 'model = "K*(1 - s/z)/(T*s + 1)*wr**2/(s**2 + 2*zeta*wr*s + wr**2)"',
             'delay = "tau"', "[plant.nominal]"]
    lines += [f"{k} = {v!r}" for k, v in nominal.items()]
    lines += ["[plant.uncertain]"]
    lines += [f"{k} = [{float(min(p[k] for p in ps))!r}, {float(max(p[k] for p in ps))!r}]"
              for k in names]
    return "\n".join(lines) + "\n"


def judged(d, plants) -> dict:
    c = certify(d.qfilter, d.spec.family(), members=plants)   # the true plants' |Delta Q'|
    return {"bandwidth": d.certificates.disturbance_bandwidth,
            "rs_truth": c.family_worst_rs, "stable": c.family_all_stable,
            "iae_truth": worst_iae(d.qfilter, d.plant, plants, objective_scenario(d.spec)),
            "wt": d.certificates.robust_stability_margin, "engine": d.engine,
            "rs_claimed": d.certificates.family_worst_rs}


#: (label, engine, objective) of the two settings compared: the defaults, and the largest
#: bandwidth the limits allow (the motion engineer's question)
SETTINGS = (("defaults (engine best)", "best", "iae"),
            ("largest bandwidth (engine convex, objective bandwidth)", "convex", "bandwidth"))


def main() -> int:
    t0 = time.perf_counter()
    ms = [read_frd(p) for p in data_group("servo")]
    ident = identify_frd(ms)
    families = (("measured members", ident.to_toml()),
                ("fitted interval family", interval_toml(list(ident.members))))
    plants = truth()
    table = ["| setting | family | engine | bandwidth (rad/s) | worst-case IAE, true plants | "
             "max abs(Delta Q'), true plants | claimed | fitted W_T: norm(W_T Q) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, engine, objective in SETTINGS:
        for name, toml in families:
            s = loads_config(toml)
            s = dataclasses.replace(s, design=dataclasses.replace(s.design, engine=engine,
                                                                  objective=objective))
            r = judged(dobsyn.design(s), plants)
            table.append(f"| {label} | {name} | {r['engine']} | {r['bandwidth']:.4g} | "
                         f"{r['iae_truth']:.4g} | {r['rs_truth']:.3f}"
                         f"{'' if r['stable'] else ' (UNSTABLE)'} | {r['rs_claimed']:.3f} | "
                         f"{r['wt']:.3g} |")
    elapsed = time.perf_counter() - t0
    text = "\n".join(table) + f"\n\n({elapsed:.0f} s on the 2-core CI machine.)"
    print(text)
    write_between(DOCS, "bench_frd", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
