"""How the deployed DOB computes: its second-order sections in a form and a precision, the
coefficients exactly as the target stores them, and the roundoff its arithmetic adds.

Two forms of one section ``H = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``:

* ``df2t``, direct form II transposed (the form of ``scipy.signal.sosfilt``)::

      y = b0 x + z0;   z0 <- b1 x - a1 y + z1;   z1 <- b2 x - a2 y

* ``delta``, the same recursion in the delta operator ``rho = z - 1`` (Middleton and Goodwin,
  *Digital Control and Estimation: A Unified Approach*, 1990, chapter 2): two accumulators
  ``s <- s + increment`` and ``H = (c0 rho^2 + c1 rho + c2) / (rho^2 + d1 rho + d2)``::

      y = c0 x + s1;   t = c1 x - d1 y + s2;   s2 <- s2 + (c2 x - d2 y);   s1 <- s1 + t

  with ``c0 = b0, c1 = 2 b0 + b1, c2 = b0 + b1 + b2, d1 = 2 + a1, d2 = 1 + a1 + a2``.
  A pole ``p = 1 - r`` close to 1 (a slow mode sampled fast) is stored in direct form as
  ``a2 = p^2``, whose float32 rounding (6e-8) may exceed ``r^2`` and move the pole onto the
  unit circle; in delta form ``d2 = r^2`` keeps its relative precision.

Roundoff (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed. 2002, section
3.1, the bound ``|fl(sum) - sum| <= gamma_n sum |terms|`` with ``gamma_n = n u / (1 - n u)``):
each section's arithmetic adds per sample errors ``e0`` to its output and ``e1, e2`` to its
state updates, which reach the section output as ``(e0 + z^-1 e1 + z^-2 e2) / A(z)`` (df2t)
or ``(rho^2 e0 + rho e1 + e2) / (rho^2 + d1 rho + d2)`` (delta), then the later sections, the
command ``u = u_r - (qp - q)`` and the DOB's loop with the nominal plant, ``1 / M_d``.  The
bound on ``|u_float - u_exact|`` is the sum over sources of the l1 norm of that transfer
times the bound on the error, itself linear in the peaks of ``y``, ``u`` and ``u_r``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

from ..lti import removable_at_zero

__all__ = ["FORMS", "PRECISIONS", "Sections", "Roundoff", "roundoff", "round_to",
           "section_pole_radius", "describe"]

FORMS = ("df2t", "delta")
#: unit roundoff of each precision (IEEE 754 binary64 and binary32, round to nearest)
PRECISIONS = {"double": 2.0 ** -53, "single": 2.0 ** -24}
#: the impulse responses of the roundoff analysis run until their tail holds less than this
#: fraction of their l1 norm (up to :data:`ROUNDOFF_MAX_SAMPLES`)
ROUNDOFF_TAIL = 1e-4
ROUNDOFF_MIN_SAMPLES = 2 ** 12
ROUNDOFF_MAX_SAMPLES = 2 ** 18


def round_to(x: ArrayLike, precision: str) -> np.ndarray:
    """``x`` rounded to the precision the target stores (float64 values either way).

    Parameters
    ----------
    x : array_like
        Coefficients.
    precision : str
        ``"double"`` or ``"single"`` (:data:`PRECISIONS`).

    Returns
    -------
    numpy.ndarray
        The rounded coefficients, float64.
    """
    x = np.asarray(x, dtype=float)
    return x.astype(np.float32).astype(float) if precision == "single" else x.copy()


def _gamma(n: int, u: float) -> float:
    return n * u / (1 - n * u)


@dataclass(frozen=True, eq=False)
class Sections:
    """A cascade of second-order sections as the target computes it.

    Attributes
    ----------
    form : str
        ``"df2t"`` or ``"delta"`` (module docstring).
    coef : numpy.ndarray
        ``(n, 5)`` coefficients as stored, rounded to ``precision``: ``[b0, b1, b2, a1, a2]``
        (df2t) or ``[c0, c1, c2, d1, d2]`` (delta), one row per section.
    precision : str
        ``"double"`` or ``"single"``.
    """

    form: str
    coef: np.ndarray
    precision: str

    @classmethod
    def from_sos(cls, sos: np.ndarray, form: str = "df2t", precision: str = "double"
                 ) -> Sections:
        """The sections of a scipy ``sos`` array (rows ``[b0, b1, b2, 1, a1, a2]``) in ``form``,
        rounded to ``precision``.

        Examples
        --------
        >>> s = Sections.from_sos([[0.5, 0.0, 0.0, 1.0, -0.5, 0.0]], "delta")
        >>> s.coef.tolist()   # c0 = b0, c1 = 2 b0 + b1, c2 = b0 + b1 + b2, d1, d2
        [[0.5, 1.0, 0.5, 1.5, 0.5]]
        >>> float(abs(s.freqresp([0.0])[0]))   # H(1) = 0.5 / (1 - 0.5)
        1.0
        """
        sos = np.atleast_2d(np.asarray(sos, dtype=float))
        b0, b1, b2, a1, a2 = (sos[:, j] for j in (0, 1, 2, 4, 5))
        if form == "df2t":
            coef = np.column_stack([b0, b1, b2, a1, a2])
        elif form == "delta":
            coef = np.column_stack([b0, 2 * b0 + b1, b0 + b1 + b2, 2 + a1, 1 + a1 + a2])
        else:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        return cls(form, round_to(coef, precision), precision)

    @property
    def unit_roundoff(self) -> float:
        """The unit roundoff of the stored precision."""
        return PRECISIONS[self.precision]

    def z_sos(self) -> np.ndarray:
        """The scipy ``sos`` array of the transfer function the stored coefficients implement."""
        c = self.coef
        if self.form == "df2t":
            b0, b1, b2, a1, a2 = c.T
        else:
            c0, c1, c2, d1, d2 = c.T
            b0, b1, b2, a1, a2 = c0, c1 - 2 * c0, c0 - c1 + c2, d1 - 2, 1 - d1 + d2
        return np.column_stack([b0, b1, b2, np.ones_like(b0), a1, a2])

    def freqresp(self, theta: ArrayLike) -> np.ndarray:
        """The cascade's response at ``z = e^{j theta}``, evaluated in the stored form (in delta
        form ``rho = e^{j theta} - 1 = 2j sin(theta/2) e^{j theta/2}``, without cancellation)."""
        theta = np.asarray(theta, dtype=float)
        c0, c1, c2, d1, d2 = (col[:, None] for col in self.coef.T)   # sections x points
        if self.form == "df2t":
            w = np.exp(-1j * theta)   # z^-1
            return np.prod(((c2 * w + c1) * w + c0) / ((d2 * w + d1) * w + 1), axis=0)
        rho = 2j * np.sin(theta / 2) * np.exp(0.5j * theta)
        return np.prod(((c0 * rho + c1) * rho + c2) / ((rho + d1) * rho + d2), axis=0)

    def poles(self) -> np.ndarray:
        """Every section's poles, from the stored coefficients (in delta form ``1 + roots``)."""
        if self.form == "df2t":
            return np.concatenate([np.roots([1.0, a1, a2]) for a1, a2 in self.coef[:, 3:]])
        return np.concatenate([1 + np.roots([1.0, d1, d2]) for d1, d2 in self.coef[:, 3:]])

    def step_function(self) -> Callable[[np.ndarray, float], float]:
        """``(state, x) -> y``: one sample through the cascade in this form, in Python floats
        (the order of operations the C and Structured Text code use); ``state`` is ``(n, 2)``."""
        rows = tuple(map(tuple, self.coef.tolist()))
        if self.form == "df2t":
            def step(z: np.ndarray, x: float) -> float:
                for i, (b0, b1, b2, a1, a2) in enumerate(rows):
                    y = b0 * x + z[i, 0]
                    z[i, 0] = b1 * x - a1 * y + z[i, 1]
                    z[i, 1] = b2 * x - a2 * y
                    x = y
                return x
        else:
            def step(z: np.ndarray, x: float) -> float:
                for i, (c0, c1, c2, d1, d2) in enumerate(rows):
                    y = c0 * x + z[i, 0]
                    t = c1 * x - d1 * y + z[i, 1]
                    z[i, 1] = z[i, 1] + (c2 * x - d2 * y)
                    z[i, 0] = z[i, 0] + t
                    x = y
                return x
        return step

    # ------------------------------------------------------------- roundoff
    def _nodes(self, x: np.ndarray) -> list[tuple[np.ndarray, list[float]]]:
        """Per section: its output, and the bounds of its error sources e0, e1, e2 (module
        docstring) per unit peak of the chain input, for that input's impulse response ``x``."""
        u = self.unit_roundoff
        out = []
        for row, sos in zip(self.coef, self.z_sos(), strict=True):
            y = scipy.signal.sosfilt(sos[None, :], x)
            if self.form == "df2t":
                b0, b1, b2, a1, a2 = row
                z0 = y - b0 * x
                z1 = np.concatenate([[0.0], (b2 * x - a2 * y)[:-1]])
                # fl(fl(b0 x) + z0); fl(fl(fl(b1 x) - fl(a1 y)) + z1); fl(fl(b2 x) - fl(a2 y))
                terms = ([(2, b0 * x), (1, z0)], [(3, b1 * x), (3, a1 * y), (1, z1)],
                         [(2, b2 * x), (2, a2 * y)])
            else:
                c0, c1, c2, d1, d2 = row
                s1 = y - c0 * x
                s2 = np.diff(s1, append=s1[-1]) - c1 * x + d1 * y
                # fl(fl(c0 x) + s1); fl(s1 + fl(fl(fl(c1 x) - fl(d1 y)) + s2));
                # fl(s2 + fl(fl(c2 x) - fl(d2 y)))
                terms = ([(2, c0 * x), (1, s1)], [(4, c1 * x), (4, d1 * y), (2, s2), (1, s1)],
                         [(3, c2 * x), (3, d2 * y), (1, s2)])
            # per error source, the bound per unit peak of the chain input: sum gamma_k |term|
            out.append((y, [sum(_gamma(k, u) * _l1(t) for k, t in src) for src in terms]))
            x = y
        return out

    def _error_transfers(self, theta: np.ndarray) -> list[list[np.ndarray]]:
        """Per section, the responses from e0, e1, e2 to the cascade's output."""
        rho = 2j * np.sin(theta / 2) * np.exp(0.5j * theta)
        zi = np.exp(-1j * theta)
        per = [Sections(self.form, r[None, :], "double").freqresp(theta) for r in self.coef]
        after = np.ones(theta.shape, complex)
        res = []
        for i in range(len(self.coef) - 1, -1, -1):
            _, _, _, a1, a2 = self.coef[i]
            if self.form == "df2t":
                den = 1 + a1 * zi + a2 * zi ** 2
                res.append([after / den, after * zi / den, after * zi ** 2 / den])
            else:
                den = (rho + a1) * rho + a2
                res.append([after * rho ** 2 / den, after * rho / den, after / den])
            after = after * per[i]
        return res[::-1]


@dataclass(frozen=True)
class Roundoff:
    """Bound on ``|u_target - u_exact|`` from the target's arithmetic, in the DOB's loop with
    the nominal plant (module docstring): ``per_y * max|y| + per_u * max|u| + per_ur *
    max|u_r|`` for signals within those peaks.

    Attributes
    ----------
    precision : str
        ``"double"`` or ``"single"``.
    unit_roundoff : float
        ``2^-53`` or ``2^-24``.
    per_y, per_u, per_ur : float
        The bound per unit peak of the measurement, the command and the outer command.
    q_gains, qp_gains : tuple of float
        Per section of the Q path and of Q Pn^{-1}: the l1 gain from its arithmetic errors
        (the largest of e0, e1, e2) to ``u``, the roundoff noise gain of that section.
    samples : int
        Length of the impulse responses the l1 norms were summed over.
    settled : bool
        Whether every response decayed within ``samples`` (to :data:`ROUNDOFF_TAIL`); when
        not, the figures are estimates, not bounds.
    """

    precision: str
    unit_roundoff: float
    per_y: float
    per_u: float
    per_ur: float
    q_gains: tuple
    qp_gains: tuple
    samples: int
    settled: bool = True

    def bound(self, y_peak: float, u_peak: float, ur_peak: float) -> float:
        """The bound for signals whose peaks are these."""
        return self.per_y * y_peak + self.per_u * u_peak + self.per_ur * ur_peak

    def to_dict(self) -> dict:
        """dob.json's ``roundoff`` object."""
        return {"precision": self.precision, "unit_roundoff": self.unit_roundoff,
                "bound_per_unit_peak": {"y": self.per_y, "u": self.per_u, "u_r": self.per_ur},
                "q_section_gains": list(self.q_gains), "qp_section_gains": list(self.qp_gains),
                "impulse_samples": self.samples, "settled": self.settled}


def _l1(h: np.ndarray) -> float:
    return float(np.sum(np.abs(h)))


def _settled(h: np.ndarray) -> bool:
    tail = np.sum(np.abs(h[-max(h.size // 10, 1):]))
    return tail <= ROUNDOFF_TAIL * max(np.sum(np.abs(h)), 1e-300)


def roundoff(q: Sections, q_delay: int, qp: Sections, plant_freqresp: Callable,
             ts: float, fir: np.ndarray | None = None) -> Roundoff:
    """The roundoff bound of the DOB ``u = u_r - (qp - q)``, ``q = z^-L q_sections(ua)``,
    ``qp = qp_sections(y)`` (plus the FIR ``sum_i w_i ua[k-1-i]`` of a stable realisation),
    in its loop with the nominal plant (module docstring).

    Parameters
    ----------
    q : Sections
        The Q path's cascade as the target stores it (its precision sets the unit roundoff).
    q_delay : int
        The Q path's delay line, samples.
    qp : Sections
        The ``Q Pn^-1`` cascade as stored.
    plant_freqresp : callable
        ``w -> Pd(e^{jw Ts})``, the nominal ZOH-sampled plant.
    ts : float
        Sample time.
    fir : numpy.ndarray, optional
        The FIR's weights as stored (none by default).

    Returns
    -------
    Roundoff
        The bound per unit signal peak and each section's roundoff gain.
    """
    u = q.unit_roundoff
    fir = np.zeros(0) if fir is None else np.asarray(fir, float)
    n = ROUNDOFF_MIN_SAMPLES
    # Hqp Pd, its limit at theta = 0 where an integrating plant's pole meets the zero of Hqp
    loop = removable_at_zero(lambda th: qp.freqresp(th) * plant_freqresp(th / ts), 1e-5)
    while True:   # until every impulse response has decayed within n samples (no wrap-around)
        theta = 2 * np.pi * np.arange(n // 2 + 1) / n
        hq = q.freqresp(theta) * np.exp(-1j * theta * q_delay)
        if fir.size:   # the FIR is part of the command's feedback
            hq = hq + np.exp(-1j * np.outer(theta, np.arange(1, fir.size + 1))) @ fir
        hqp = qp.freqresp(theta)
        s = 1 / (1 - hq + loop(theta))   # error at u -> u
        imp = [np.fft.irfft(g, n) for g in (s, hqp * s)]
        eq = [[np.fft.irfft(t * s, n) for t in ts3] for ts3 in q._error_transfers(theta)]
        eqp = [[np.fft.irfft(-t * s, n) for t in ts3] for ts3 in qp._error_transfers(theta)]
        delta = np.zeros(n)
        delta[0] = 1.0
        nodes_q, nodes_qp = q._nodes(delta), qp._nodes(delta)
        resp = imp + [h for sec in eq + eqp for h in sec] + [y for y, _ in nodes_q + nodes_qp]
        settled = all(_settled(h) for h in resp)
        if settled or n >= ROUNDOFF_MAX_SAMPLES:
            break
        n *= 4
    # chain inputs: the Q path sees ua (peak u), Q Pn^-1 sees y (peak y)
    per = {"y": 0.0, "u": 0.0, "ur": 0.0}
    gains = []
    for nodes, errs, key in ((nodes_q, eq, "u"), (nodes_qp, eqp, "y")):
        g_path = []
        for (_, terms), e in zip(nodes, errs, strict=True):
            gs = [_l1(h) for h in e]
            g_path.append(max(gs))
            per[key] += sum(g * m for g, m in zip(gs, terms, strict=True))
        gains.append(tuple(g_path))
    # the command fl(u_r - fl(qp - q)) at u
    s_l1 = _l1(imp[0])
    qp_out, q_out = _l1(nodes_qp[-1][0]), _l1(nodes_q[-1][0])
    per["ur"] += s_l1 * u
    per["y"] += s_l1 * _gamma(2, u) * qp_out
    per["u"] += s_l1 * _gamma(2, u) * q_out
    # the FIR's sum of M products, over the applied commands (peak u)
    per["u"] += s_l1 * _gamma(fir.size, u) * float(np.sum(np.abs(fir)))
    # the measurement rounded to the target's precision on entry, through Q Pn^-1
    per["y"] += _l1(imp[1]) * (u if q.precision == "single" else 0.0)
    return Roundoff(q.precision, u, per["y"], per["u"], per["ur"], gains[0], gains[1], n,
                    settled)


def section_pole_radius(*cascades: Sections) -> float:
    """The largest pole magnitude of the stored sections (below 1: each section stable).

    Parameters
    ----------
    *cascades : Sections
        The cascades as stored.

    Returns
    -------
    float
        ``max |pole|`` over every section of every cascade.
    """
    return float(max(np.max(np.abs(c.poles())) for c in cascades))


def describe(form: str) -> str:
    """A realization form in words, for summaries and dob.json.

    Parameters
    ----------
    form : str
        One of :data:`FORMS`.

    Returns
    -------
    str
        e.g. ``"direct form II transposed"``.
    """
    return {"df2t": "direct form II transposed",
            "delta": "delta operator (rho = z - 1), transposed"}[form]

