"""Independent verification of a design, written for the tests.

Imports nothing from dobsyn: it reads the coefficient lists of design.json and plant
members given as (num, den, delay) and recomputes every claim with numpy alone, by
methods other than the code under test (uniform fine grids, np.unwrap Nyquist,
direct polynomial roots).
"""

from __future__ import annotations

import numpy as np


def tf_eval(num, den, s):
    return np.polyval(num, s) / np.polyval(den, s)


def hurwitz(den) -> bool:
    den = np.trim_zeros(np.asarray(den, float), "f")
    return den.size == 1 or bool(np.all(np.roots(den).real < 0))


def _grid(w_lo, w_hi, n):
    return np.unique(np.concatenate([np.linspace(0.0, w_hi, n), np.geomspace(w_lo, w_hi, n)]))


def nyquist_encirclements(m_values: np.ndarray) -> int:
    """Encirclements of 0 by M over [0, W] (doubled by symmetry), by np.unwrap of the phase."""
    ph = np.unwrap(np.angle(m_values))
    return int(round(2 * (ph[-1] - ph[0]) / (2 * np.pi)))


def verify(design: dict, members: list[tuple], rs_target: float = 1.0,
           noise_bound: float = np.inf, n: int = 200_000) -> dict:
    """Check design.json against its plant and the given family members.

    members: list of (num, den, delay) for real plants; the nominal is design['plant'].
    Returns the recomputed figures; raises AssertionError on any failed claim.
    """
    p = design["plant"]
    q, qp = design["q"], design["q_over_pn"]
    taun = p["delay"]
    out = {}
    # R1: stability of Q and Q Pn^-1, Q vanishing at each RHP zero
    assert hurwitz(q["den"]), "Q unstable"
    assert hurwitz(qp["den"]), "Q Pn^-1 unstable"
    assert len(qp["num"]) <= len(qp["den"]), "Q Pn^-1 improper"
    assert len(q["num"]) < len(q["den"]), "Q not strictly proper"
    scale = np.max(np.abs(q["num"]))
    for re, im in p["rhp_zeros"]:
        xi = complex(re, im)
        assert abs(np.polyval(q["num"], xi)) <= 1e-6 * scale * max(1, abs(xi)) ** len(q["num"]), \
            f"Q does not vanish at RHP zero {xi}"
    # Q(0) = 1
    out["dc_gain"] = float(np.real(tf_eval(q["num"], q["den"], 0.0)))
    assert abs(out["dc_gain"] - 1) < 1e-6, f"Q(0) = {out['dc_gain']}"

    # frequency band: from all roots involved, wide
    roots = np.concatenate([np.roots(q["den"]), np.roots(qp["den"]), np.roots(p["den"])])
    mags = np.abs(roots[np.abs(roots) > 0])
    delays = [taun] + [m[2] for m in members]
    w_hi = 1e3 * max(mags.max(), 1 / max(min(d for d in delays if d > 0), 1e-3)
                     if any(d > 0 for d in delays) else mags.max())
    w_lo = 1e-3 * mags.min()
    w = _grid(w_lo, w_hi, n)
    if p["den"][-1] == 0:   # an integrating plant: Pn(0) is infinite, M(0) its limit at w_lo
        w = w[w > 0]
    s = 1j * w
    Q = tf_eval(q["num"], q["den"], s)
    QP = tf_eval(qp["num"], qp["den"], s)
    Pn = tf_eval(p["num"], p["den"], s)
    # Q Pn^-1 really is Q divided by Pn (built from factors, must agree)
    rel = np.abs(QP * Pn - Q) / np.maximum(np.abs(Q), 1e-12)
    assert np.max(rel[np.abs(Q) > 1e-8]) < 1e-6, "Q Pn^-1 * Pn != Q"
    out["noise_gain"] = float(np.max(np.abs(QP)))
    assert out["noise_gain"] <= noise_bound * (1 + 1e-3), f"noise gain {out['noise_gain']}"
    Qd = Q * np.exp(-s * taun)
    S = 1 - Qd
    above = np.flatnonzero(np.abs(S) >= 1 / np.sqrt(2))
    out["bandwidth"] = float(w[above[0]]) if above.size else None
    if "uncertainty_weight" in design:
        wt = design["uncertainty_weight"]
        out["rs_margin"] = float(np.max(np.abs(tf_eval(wt["num"], wt["den"], s) * Q)))
    worst, unstable = 0.0, []
    for i, (num, den, tau) in enumerate(members):
        delta = tf_eval(num, den, s) * np.exp(-s * tau) / (Pn * np.exp(-s * taun)) - 1
        L = Qd * delta
        worst = max(worst, float(np.max(np.abs(L))))
        M = 1 + L
        if nyquist_encirclements(M) != 0 or np.min(np.abs(M)) < 1e-9:
            unstable.append(i)
    out["family_worst_rs"] = worst
    out["unstable_members"] = unstable
    assert not unstable, f"exact-delay Nyquist fails for members {unstable}"
    assert worst < 1 or not unstable
    # the RS requirement the design claims: ||W_T Q|| for an H-infinity design, the members'
    # own |Delta_p Q'| for the other engines (engine "best" included)
    if design.get("synthesis", {}).get("requested_engine", "hinf") != "hinf":
        assert worst <= rs_target * (1 + 1e-3), f"family worst |Delta Q'| {worst}"
    elif "rs_margin" in out:
        assert out["rs_margin"] <= rs_target * (1 + 1e-3), f"RS margin {out['rs_margin']}"
    return out


def process_plant(K, Tz, T1, T2, tau):
    """docs/method.md section 7 process plant, written out by hand."""
    return ([-K * Tz, K], np.polymul([T1, 1.0], [T2, 1.0]), tau)


def _canon(num, den):
    """Controllable canonical realization (written here, not taken from dobsyn)."""
    den = np.asarray(den, float)
    num = np.concatenate([np.zeros(len(den) - len(num)), np.asarray(num, float)]) / den[0]
    den = den / den[0]
    n = len(den) - 1
    d = num[0]
    a = np.zeros((n, n))
    if n:
        a[0, :] = -den[1:]
        a[1:, :-1] = np.eye(n - 1)
    b = np.zeros(n)
    if n:
        b[0] = 1.0
    c = num[1:] - d * den[1:]
    return a, b, c, d


def rk4_dob(plant, q, qpn, d_of_t, ur_of_t, t_final, h):
    """Fixed-step RK4 of the DOB loop with the delay history linearly interpolated.

    plant = (num, den, tau); q = (num, den) of the delay-free Q with nominal delay taun;
    qpn = (num, den) of Q Pn^-1, given as ((num, den), taun) for q.  d_of_t and ur_of_t are
    the input disturbance and the prefilter output as functions of time.  Events (steps,
    delays) must lie on the h grid.  Returns t, y, u on that grid.
    """
    (pnum, pden, tau), ((qnum, qden), taun), (rnum, rden) = plant, q, qpn
    Ap, Bp, Cp, Dp = _canon(pnum, pden)
    Aq, Bq, Cq, Dq = _canon(qnum, qden)
    Ar, Br, Cr, Dr = _canon(rnum, rden)
    assert Dp == 0 and Dq == 0
    n = int(round(t_final / h))
    t = np.arange(n + 1) * h
    u_hist = np.zeros(n + 1)
    np_, nq = len(Bp), len(Bq)

    def u_at(time, k_known):
        """u at an earlier time from the stored grid values (0 before t = 0)."""
        if time < 0:
            return 0.0
        x = time / h
        i = int(np.floor(x + 1e-9))
        f = x - i
        if f < 1e-9:
            return u_hist[i]
        return (1 - f) * u_hist[i] + f * u_hist[i + 1]

    def split(x):
        return x[:np_], x[np_:np_ + nq], x[np_ + nq:]

    def u_of_state(x, time):
        xp, xq, xr = split(x)
        y = Cp @ xp
        dhat = (Cr @ xr + Dr * y) - Cq @ xq
        return ur_of_t(time) - dhat

    def deriv(x, time, k, side=0.0):
        """side = +1 / -1: exogenous inputs just after / before ``time`` (steps on the grid)."""
        xp, xq, xr = split(x)
        y = Cp @ xp
        vp = u_at(time - tau, k) + d_of_t(time - tau + side * 1e-9 * h)
        vq = u_at(time - taun, k)
        return np.concatenate([Ap @ xp + Bp * vp, Aq @ xq + Bq * vq, Ar @ xr + Br * y])

    x = np.zeros(np_ + nq + len(Br))
    y = np.zeros(n + 1)
    u_hist[0] = u_of_state(x, 0.0)
    for k in range(n):
        tk = t[k]
        k1 = deriv(x, tk, k, +1.0)
        k2 = deriv(x + 0.5 * h * k1, tk + 0.5 * h, k)
        k3 = deriv(x + 0.5 * h * k2, tk + 0.5 * h, k)
        k4 = deriv(x + h * k3, tk + h, k, -1.0)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y[k + 1] = Cp @ x[:np_]
        u_hist[k + 1] = u_of_state(x, t[k + 1])
    return t, y, u_hist


# ------------------------------------------------------------ sampled loops
def zoh_delay_plant(plant, ts):
    """ZOH sampling of (num, den, tau), tau = (m + f) ts: x+ = F x + Ga u[k-m-1] + Gb u[k-m],
    y = c x (strictly proper plant).  Integrals by one block exponential each (numpy/scipy)."""
    from scipy.linalg import expm
    num, den, tau = plant
    a, b, c, d = _canon(num, den)
    assert d == 0, "the sampled-loop reference takes strictly proper plants"
    n = a.shape[0]
    m = int(np.floor(tau / ts + 1e-9))
    f = tau / ts - m
    f = 0.0 if f < 1e-9 else f

    def integral(h):  # (e^{ah}, int_0^h e^{a s} ds b)
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n] = a * h, b * h
        e = expm(big)
        return e[:n, :n], e[:n, n]

    e_late, g_late = integral((1 - f) * ts)   # the new input acts for (1 - f) ts at the end
    e_early, g_early = integral(f * ts)       # the old input for f ts at the start
    return e_late @ e_early, e_late @ g_early, g_late, c, m


def sos_ss(sos):
    """State space (A, B, C, D) of a cascade of DF-II-transposed sections (written here)."""
    blocks = []
    for b0, b1, b2, _, a1, a2 in np.asarray(sos, float):
        # z1+ = b1 x - a1 y + z2, z2+ = b2 x - a2 y, y = b0 x + z1
        A = np.array([[-a1, 1.0], [-a2, 0.0]])
        B = np.array([b1 - a1 * b0, b2 - a2 * b0])
        C = np.array([1.0, 0.0])
        blocks.append((A, B, C, b0))
    A, B, C, D = blocks[0]
    for A2, B2, C2, D2 in blocks[1:]:
        n1, n2 = A.shape[0], A2.shape[0]
        big = np.zeros((n1 + n2, n1 + n2))
        big[:n1, :n1], big[n1:, n1:], big[n1:, :n1] = A, A2, np.outer(B2, C)
        B, C, D, A = np.concatenate([B, B2 * D]), np.concatenate([D2 * C, C2]), D2 * D, big
    return A, B, C, D


def sampled_loop_poles(q_sos, q_delay, qp_sos, plant, ts, fir=()):
    """Eigenvalues of the whole sampled DOB loop (no saturation, u_r = 0), state
    [plant x, u delay line (m + 1), Q sections, ua delay line, Q Pn^-1 sections]; ``fir``
    the weights of a stable realisation's FIR on ua[k-1-i] (docs/method.md Eq. 32)."""
    F, Ga, Gb, cp, m = zoh_delay_plant(plant, ts)
    Aq, Bq, Cq, Dq = sos_ss(q_sos)
    Ar, Br, Cr, Dr = sos_ss(qp_sos)
    L = max(q_delay, len(fir))          # slot i of the ua line holds ua[k-1-i]
    n_p, n_q, n_r, n_u = F.shape[0], Aq.shape[0], Ar.shape[0], m + 1
    o_u, o_q = n_p, n_p + n_u
    o_l, o_r = o_q + n_q, o_q + n_q + L
    N = o_r + n_r
    K = np.zeros(N)                     # u[k] = K X[k]
    K[o_q:o_l] += Cq
    K[o_l + q_delay - 1] += Dq          # ua[k - q_delay]
    for i, w in enumerate(fir):
        K[o_l + i] += w
    K[o_r:] -= Cr
    K[:n_p] -= Dr * cp                  # y[k] = cp x_p[k]
    A = np.zeros((N, N))
    # u line: slot i holds u[k-1-i]; u[k-m] is slot m-1 (or u[k] itself when m = 0)
    def u_at(j):
        return K if j == 0 else np.eye(N)[o_u + j - 1]
    A[:n_p, :n_p] = F
    A[:n_p] += np.outer(Ga, u_at(m + 1)) + np.outer(Gb, u_at(m))
    A[o_u] = K
    for i in range(1, n_u):
        A[o_u + i, o_u + i - 1] = 1.0
    A[o_q:o_l, o_q:o_l] = Aq
    A[o_q:o_l, o_l + q_delay - 1] += Bq
    A[o_l] = K
    for i in range(1, L):
        A[o_l + i, o_l + i - 1] = 1.0
    A[o_r:, o_r:] = Ar
    A[o_r:, :n_p] += np.outer(Br, cp)
    return np.linalg.eigvals(A)
