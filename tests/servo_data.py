"""Measured frequency responses of a servo, made here with numpy alone (no dobsyn): the true
plants, the measurement grid and complex noise, for the frequency-response tests and the
shipped example (src/dobsyn/examples/servo_*.csv).

The servo is a motor with a load on a compliant shaft, a non-collocated sensor (an RHP zero)
and the drive's sample-and-compute delay:

    P_i(s) = K (1 - s/z) e^{-tau s} / (T s + 1) * wr_i^2 / (s^2 + 2 zeta_i wr_i s + wr_i^2)

with the resonance wr_i moving by 10-20 % between positions and its damping 0.02-0.04.
"""

from __future__ import annotations

import numpy as np

#: (wr, zeta) of the three positions, rad/s: 500 rad/s (80 Hz) moving -10 % and +12 %
POSITIONS = ((450.0, 0.03), (500.0, 0.02), (560.0, 0.04))
K, Z, TAU, T = 1.0, 2000.0, 2e-4, 0.01


def servo(w, wr, zeta):
    """P_i(jw) of the module docstring, the delay exact."""
    s = 1j * np.asarray(w, float)
    return K * (1 - s / Z) * np.exp(-TAU * s) / (T * s + 1) * wr ** 2 / (
        s ** 2 + 2 * zeta * wr * s + wr ** 2)


def servo_tf(wr, zeta):
    """(num, den, delay) of P_i, for the independent verifier."""
    num = K * np.array([-1 / Z, 1.0]) * wr ** 2
    den = np.polymul([T, 1.0], [1.0, 2 * zeta * wr, wr ** 2])
    return num, den, TAU


def grid(points_per_decade=20, center=500.0, lo=10.0, hi=10_000.0):
    """A log grid through [lo, hi] with ``center`` exactly between two points."""
    r = 10 ** (1 / points_per_decade)
    k = np.arange(np.floor(np.log(lo / center) / np.log(r)), np.ceil(np.log(hi / center)
                                                                      / np.log(r)))
    return center * r ** (k + 0.5)


def measure(w, noise=0.02, seed=0, positions=POSITIONS):
    """One noisy measurement per position: ``P_i (1 + n)``, n complex normal of rms ``noise``."""
    rng = np.random.default_rng(seed)
    out = []
    for wr, zeta in positions:
        n = (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)) / np.sqrt(2)
        out.append(servo(w, wr, zeta) * (1 + noise * n))
    return out


def example_csv(k: int, seed: int = 2026) -> str:
    """The shipped example src/dobsyn/examples/servo_<k+1>.csv: position k measured by a
    stepped sine from 1.6 Hz to 1.6 kHz, 20 points per decade, as a servo analyzer writes it
    (f in Hz, mag_db, phase_deg, coh): coherence 0.99 (2 % noise) up to 3000 rad/s, 0.9 above
    (the drive's current loop noise; 6.6 % noise)."""
    w = grid()
    coh = np.where(w <= 3000.0, 0.99, 0.9)
    rng = np.random.default_rng(seed + k)
    sigma = 0.02 * np.sqrt((1 - coh) / coh / (0.01 / 0.99))
    n = (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)) / np.sqrt(2)
    h = servo(w, *POSITIONS[k]) * (1 + sigma * n)
    rows = ["f,mag_db,phase_deg,coh"]
    rows += [f"{float(a) / (2 * np.pi):.6g},{20 * float(np.log10(abs(b))):.5f},"
             f"{float(np.degrees(np.angle(b))):.4f},{float(c):.2f}"
             for a, b, c in zip(w, h, coh, strict=True)]
    return "\n".join(rows) + "\n"
