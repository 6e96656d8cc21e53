"""Step-test records for the identification tests, simulated independently of dobsyn.

scipy only: the model in state space (``tf2ss``) discretized exactly (``cont2discrete``, ZOH
or FOH) on a grid ``fine`` times finer than the record, the delay a whole number of fine
steps, run by ``dlsim`` (a transfer-function ``lfilter`` loses a seventh-order plant's gain
to roundoff at such steps), then sampled.  A ZOH input is constant on every fine step and an
FOH input linear on it, so the record is exact; nothing here uses dobsyn's grid merging or its
matrix exponentials.
"""

from __future__ import annotations

import numpy as np
import scipy.signal


def simulate_record(num, den, tau, t, u, hold="zoh", fine=20):
    """Response at the (uniform) sample times ``t`` to the input deviation ``u - u[0]``."""
    dt = t[1] - t[0]
    h = dt / fine
    d = round(tau / h)
    assert abs(d * h - tau) < 1e-9 * max(1.0, tau), "the delay must be a whole fine step"
    k = np.arange((t.size - 1) * fine + 1)
    v = np.asarray(u, float) - u[0]
    vf = v[np.minimum(k // fine, t.size - 1)] if hold == "zoh" else np.interp(t[0] + k * h, t, v)
    vf = np.concatenate([np.zeros(d), vf])[:k.size]
    a, b, c, d_ = scipy.signal.tf2ss(num, den)
    sysd = scipy.signal.cont2discrete((a, b, c, d_), h, method=hold)
    _, y, _ = scipy.signal.dlsim(sysd, vf)
    return np.ravel(y)[::fine]


def noisy(y, noise, seed, y0=0.0, drift=0.0, t=None):
    """``y0 + y + drift t`` plus white noise of ``noise`` times the response's range."""
    rng = np.random.default_rng(seed)
    out = y0 + y + noise * np.ptp(y) * rng.standard_normal(y.size)
    return out + (0.0 if t is None else drift * (t - t[0]))


def tf_of(structure, p):
    """(num, den) of a structure at true parameters, written out here (not dobsyn's)."""
    K, T = p["K"], p["T"]
    if structure == "p1d":
        return [K], [T, 1.0]
    den = [T * T, 2 * p["zeta"] * T, 1.0]
    if structure == "p2d":
        return [K], den
    num = [K * p["Tz"], K]
    if structure == "p3dz":
        den = np.polymul([p["T3"], 1.0], den)
    return num, list(den)
