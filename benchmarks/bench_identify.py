"""Identification from step tests: speed and accuracy against what a Python user does today.

The baseline is the usual recipe: ``scipy.optimize.curve_fit`` of the closed-form FOPDT
step response ``y0 + K du (1 - exp(-(t - t_step - theta) / T))`` with the delay rounded to
a sample (searched over whole samples).  Both see the same records, simulated here with
scipy (state space, a grid 20 times finer, the delay exact).  Prints:

* time of ``dobsyn.identify`` on 10,000 samples of a second-order plant with a zero
  (``p2dz``, auto structure and the structure given; target 2 s), against curve_fit;
* accuracy on a FOPDT with a fractional delay: parameter errors of both;
* accuracy on an inverse-response plant: fit %, and the worst relative error of the
  model's frequency response ``|P_fit / P_true - 1|`` up to the plant's bandwidth.

Usage: ``python benchmarks/bench_identify.py`` (about 30 s).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.optimize
import scipy.signal

import dobsyn
from dobsyn.identification.diagnostics import fit_percent


def record(num, den, tau, t, u, noise, seed, fine=20):
    dt = t[1] - t[0]
    h = dt / fine
    d = round(tau / h)
    k = np.arange((t.size - 1) * fine + 1)
    v = np.concatenate([np.zeros(d), (u - u[0])[np.minimum(k // fine, t.size - 1)]])[:k.size]
    sysd = scipy.signal.cont2discrete(scipy.signal.tf2ss(num, den), h, method="zoh")
    y = np.ravel(scipy.signal.dlsim(sysd, v)[1])[::fine]
    return 5.0 + y + noise * np.ptp(y) * np.random.default_rng(seed).standard_normal(t.size)


def curve_fit_fopdt(t, u, y, max_delay=None):
    """The baseline: closed-form FOPDT, delay in whole samples, best of every delay up to
    ``max_delay`` (a quarter of the record by default)."""
    dt = t[1] - t[0]
    k0 = np.flatnonzero(np.diff(u))[0] + 1
    du = u[k0] - u[0]
    best = None
    top = t.size // 4 if max_delay is None else int(max_delay / dt)
    for m in range(0, top):
        def f(tt, y0, K, T, m=m):
            s = np.clip(tt - t[k0] - m * dt, 0, None)
            return y0 + K * du * (1 - np.exp(-s / max(T, 1e-9)))
        try:
            p, _ = scipy.optimize.curve_fit(f, t, y, p0=[y[0], (y[-1] - y[0]) / du, 1.0])
        except RuntimeError:
            continue
        cost = np.sum((y - f(t, *p)) ** 2)
        if best is None or cost < best[0]:
            best = (cost, p, m * dt, f(t, *p))
    _, (y0, K, T), theta, yhat = best
    return {"K": K, "T": T, "tau": theta}, yhat


def fr_error(num, den, tau, true, w):
    s = 1j * w
    pt = np.polyval(true[0], s) / np.polyval(true[1], s) * np.exp(-s * true[2])
    pf = np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * tau)
    return float(np.max(np.abs(pf / pt - 1)))


def main():
    warnings.simplefilter("ignore", scipy.optimize.OptimizeWarning)
    # speed: 10,000 samples, p2dz with an RHP zero
    num, den, tau = [-1.05, 1.5], [1.44, 1.92, 1.0], 0.83
    t = np.arange(10_000) * 0.005
    u = np.where(t >= 1.0, 1.0, 0.0) + np.where(t >= 30.0, -0.5, 0.0)
    y = record(num, den, tau, t, u, 0.01, 0)
    dobsyn.identify((t[:500], u[:500], y[:500]), structure="p1d")   # compile once
    t0 = time.perf_counter()
    r = dobsyn.identify((t, u, y), structure="p2dz")
    t_given = time.perf_counter() - t0
    t0 = time.perf_counter()
    ra = dobsyn.identify((t, u, y))
    t_auto = time.perf_counter() - t0
    t0 = time.perf_counter()
    curve_fit_fopdt(t, u, y, max_delay=2.5)   # delays up to 2.5 s: 500 curve_fits
    t_base = time.perf_counter() - t0
    print("speed, 10,000 samples of a second-order plant with an RHP zero and dead time")
    print(f"  dobsyn.identify structure=p2dz  {t_given:6.2f} s (target 2 s): "
          f"{ {k: round(v, 4) for k, v in r.nominal.params.items()} }")
    print(f"  dobsyn.identify structure=auto  {t_auto:6.2f} s -> {ra.structure.name}")
    print(f"  curve_fit FOPDT (delays <= 2.5)  {t_base:6.2f} s  (dobsyn p2dz / curve_fit "
          f"{t_given / t_base:.2f}x)")

    # accuracy 1: FOPDT with a fractional delay, 2 % noise, 10 seeds
    true = {"K": 2.0, "T": 3.0, "tau": 0.45}
    t = np.arange(0.0, 30.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    errs = {"dobsyn": [], "curve_fit": []}
    for seed in range(10):
        y = record([2.0], [3.0, 1.0], 0.45, t, u, 0.02, seed)
        p = dobsyn.identify((t, u, y), structure="p1d").nominal.params
        q, _ = curve_fit_fopdt(t, u, y)
        for name, est in (("dobsyn", p), ("curve_fit", q)):
            errs[name].append([abs(est[k] - v) / v for k, v in true.items()])
    print("accuracy, FOPDT 2 e^{-0.45 s}/(3 s + 1) sampled at 0.1, 2 % noise, 10 records: "
          "mean relative error of K, T, tau")
    for name, e in errs.items():
        m = np.mean(e, axis=0)
        print(f"  {name:10s} K {m[0]:.4f}  T {m[1]:.4f}  tau {m[2]:.4f}")
    ratio = np.mean(errs["curve_fit"], axis=0) / np.mean(errs["dobsyn"], axis=0)
    print(f"  curve_fit / dobsyn error: K {ratio[0]:.1f}x  T {ratio[1]:.1f}x  tau {ratio[2]:.1f}x")

    # accuracy 2: inverse response, the structure a Python user would fit vs auto
    truth = (num, den, tau)
    t = np.arange(0.0, 25.0, 0.05)
    u = np.where(t >= 1.0, 1.0, 0.0)
    y = record(num, den, tau, t, u, 0.01, 3)
    ra = dobsyn.identify((t, u, y))
    q, yq = curve_fit_fopdt(t, u, y)
    w = np.geomspace(1e-3, 1.0, 400)
    e_d = fr_error(*ra.nominal.polynomials(), ra.nominal.params["tau"], truth, w)
    e_b = fr_error([q["K"]], [q["T"], 1.0], q["tau"], truth, w)
    print("accuracy, inverse response 1.5 (1 - 0.7 s) e^{-0.83 s}/(1.44 s^2 + 1.92 s + 1), "
          "1 % noise")
    print(f"  dobsyn auto ({ra.structure.name})  fit {ra.fit_percents()[0]:.1f} %, "
          f"max |P/P_true - 1| up to 1 rad/s {e_d:.4f}")
    print(f"  curve_fit FOPDT      fit {fit_percent(y, yq):.1f} %, "
          f"max |P/P_true - 1| up to 1 rad/s {e_b:.4f} ({e_b / e_d:.0f}x)")


if __name__ == "__main__":
    main()
