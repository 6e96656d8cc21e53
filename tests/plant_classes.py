"""Random stable SISO plants of the classes a user meets (issue 12), as (num, den, delay).

Written for the tests with numpy alone: delay only (FOPDT, SOPDT, high-order lag), NMP without
delay, real and complex RHP zeros with delay, plants of order up to 8 written as a closed
inner loop, delays up to 10x the dominant lag, lightly damped modes (damping 0.05: a peak of
10; at 0.02 the 10-response-time horizon of 500 time units made this one class 85 s of the
suite).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

CLASSES = ("fopdt", "sopdt", "lag", "nmp", "real_rhp", "complex_rhp", "inner_loop", "damped")


def _poly(roots) -> np.ndarray:
    return np.real(np.poly(roots)) if len(roots) else np.array([1.0])


def _unit_dc(num, den, k=1.0):
    return np.asarray(num, float) * k * den[-1] / num[-1], np.asarray(den, float)


@st.composite
def plants(draw, kind: str):
    def f(lo, hi):
        return draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))
    k = f(0.5, 3.0) * draw(st.sampled_from([1.0, -1.0]))
    if kind == "fopdt":
        t = f(0.2, 5.0)
        return _unit_dc([1.0], [t, 1.0], k) + (f(0.1, 10.0) * t,)
    if kind == "sopdt":
        t1, t2 = f(0.5, 5.0), f(0.05, 1.0)
        return _unit_dc([1.0], np.polymul([t1, 1], [t2, 1]), k) + (f(0.1, 10.0) * t1,)
    if kind == "lag":
        n = draw(st.integers(3, 8))
        return _unit_dc([1.0], _poly([-1.0] * n), k) + (f(0.0, 2.0),)
    if kind == "nmp":
        z = f(0.3, 5.0)
        den = np.polymul([f(0.5, 3.0), 1], [f(0.1, 1.0), 1])
        return _unit_dc(np.array([-1 / z, 1.0]), den, k) + (0.0,)
    if kind == "real_rhp":
        zs = [f(0.5, 10.0) for _ in range(draw(st.integers(1, 2)))]
        den = _poly([-f(0.2, 3.0) for _ in range(len(zs) + 1)])
        return _unit_dc(_poly(zs), den, k) + (f(0.0, 1.0),)
    if kind == "complex_rhp":
        wn, z = f(1.0, 10.0), f(0.2, 0.8)
        zs = [complex(z * wn, wn * np.sqrt(1 - z * z)), complex(z * wn, -wn * np.sqrt(1 - z * z))]
        den = _poly([-f(0.3, 3.0) for _ in range(3)])
        return _unit_dc(_poly(zs), den, k) + (f(0.0, 0.5),)
    if kind == "inner_loop":
        # G = r0/s^2 + sum_i r_i/(s^2 + 2 z w_i s + w_i^2) under a PD loop:
        # P = Kp G/(1 + (Kp + Kd s) G)
        n_modes = draw(st.integers(1, 3))
        ws = sorted(f(2.0, 40.0) for _ in range(n_modes))
        z = 0.02
        res = [f(-2.0, 2.0) * w * w for w in ws]
        num, den = np.array([1.0]), np.array([1.0, 0.0, 0.0])  # 1/s^2 term
        for w, r in zip(ws, res, strict=False):
            mode = np.array([1.0, 2 * z * w, w * w])
            num = np.polyadd(np.polymul(num, mode), r * den)
            den = np.polymul(den, mode)
        kp, kd = 1.0, f(0.3, 1.0)
        cl_num = kp * num
        cl_den = np.polyadd(den, np.polymul([kd, kp], num))
        if np.any(np.roots(cl_den).real >= -1e-6) or abs(cl_num[-1]) < 1e-9:
            cl_num, cl_den = np.array([1.0]), np.polymul([1.0, 1.0], [1.0, 2.0])
        return _unit_dc(cl_num, cl_den, k) + (f(0.0, 0.1),)
    if kind == "damped":
        w = f(1.0, 20.0)
        den = np.polymul([f(0.2, 2.0), 1], [1.0, 2 * 0.05 * w, w * w])
        return _unit_dc([w * w], den, k) + (f(0.0, 1.0),)
    raise ValueError(kind)


def nominal_toml(num, den, delay, extra: str = "") -> str:
    """A configuration with only [plant]: what a new user writes first."""
    def fmt(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    return f"[plant]\nnum = {fmt(num)}\nden = {fmt(den)}\ndelay = {float(delay)!r}\n" + extra
