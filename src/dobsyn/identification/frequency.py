"""Frequency-response measurements: reading them, and a stable rational model with a dead time
fitted to them.

A measurement is ``h_k = P(j w_k) e^{-j w_k tau}`` at increasing frequencies (a sine sweep or
noise excitation, as a servo analyzer writes it), optionally with the coherence ``gamma_k^2``
of each point.  The model

    F(s) e^{-tau s},   F(s) = sum_i r_i / (s - a_i)        (strictly proper, Re a_i < 0)

is fitted by vector fitting (Gustavsen & Semlyen, IEEE Trans. Power Delivery 14(3), 1999):
the poles relocated as the zeros of ``sigma(s) = 1 + sum_i c_i / (s - a_i)`` from the linear
problem ``sigma h e^{j w tau} ~ F``, unstable ones reflected, then the residues by linear
least squares.  The zeros of F are free: right-half-plane zeros are kept as found (they are
what the DOB must respect).  The delay is searched (the fit residual over ``tau``), the order
chosen by BIC.  The least-squares weights are relative (``1 / |h_k|``), times
``sqrt(gamma^2 / (1 - gamma^2))`` (the inverse standard deviation of a spectral FRF estimate,
Bendat & Piersol, *Random Data*, 4th ed., 2010, Eq. 9.52) when the coherence is given.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal
from numpy.typing import ArrayLike

from ..errors import InputError
from ..units import TIME_UNITS, checked_time_unit
from .tables import Table, number_values, read_table_file, split_unit

__all__ = ["Measurement", "FrequencyFit", "measurement", "read_frd", "is_frequency_file",
           "vector_fit", "fit_frequency_model", "fit_percent", "MIN_POINTS", "MAX_ORDER",
           "ZERO_LIMIT"]

#: Fewer points than this do not determine a model with a delay.
MIN_POINTS = 8
#: Highest model order tried by the automatic choice.
MAX_ORDER = 8
#: A zero above the highest measured frequency is not determined by the data (a strictly proper
#: fit of a plant of relative degree above one has such zeros; a right-half-plane one there is a
#: lag the delay explains as well): it is dropped, the DC gain kept.  A pole beyond this multiple
#: of the highest measured frequency, or below the lowest over it, is not resolved either
#: (above: a lag; below: a pole-zero pair that cancels): an order whose fit needs one is not taken.
ZERO_LIMIT = 2.0
#: A pole damped less than this is a pole-zero pair fitted to the noise (vector fitting's
#: spurious poles sit on the axis; lightly damped servo modes have damping 0.005 and more).
MIN_DAMPING = 1e-3
#: Vector-fitting pole relocations per fit, and per delay of the delay search.
ITERATIONS, SEARCH_ITERATIONS = 12, 6
#: Fits of the delay search polished by nonlinear least squares, and the most evaluations each.
POLISHED, POLISH_EVALUATIONS = 2, 400
#: A higher order is taken only when it lowers the BIC by more than this ("very strong"
#: evidence, Kass & Raftery, JASA 90(430), 1995): a delay is otherwise traded for a
#: Pade-like pair of right-half-plane zeros at the top of the band.
BIC_EVIDENCE = 10.0
#: The automatic order choice stops after this many orders without a lower BIC.
PATIENCE = 2
#: Delays tried on the first pass of the delay search (then refined around the best).
DELAY_GRID = 12
#: Coherence above this is taken as this (a point of coherence 1 would get an infinite weight).
MAX_COHERENCE = 0.999


@dataclass(frozen=True)
class Measurement:
    """One measured frequency response.

    Attributes
    ----------
    name : str
        The file it came from, or ``measurement N``: named in every message about it.
    w : numpy.ndarray
        Frequencies, rad per time unit, positive and increasing.
    h : numpy.ndarray
        The complex response at ``w``.
    coherence : numpy.ndarray or None
        ``gamma^2`` per point, in (0, 1], when measured.
    time_unit : str
        The time unit of ``w`` (rad per ``time_unit``): the model's.
    """

    name: str
    w: np.ndarray
    h: np.ndarray
    coherence: np.ndarray | None = None
    time_unit: str = "s"

    @property
    def weights(self) -> np.ndarray:
        """Least-squares weights: ``1/|h|`` (relative error), times ``sqrt(g / (1 - g))`` of the
        coherence ``g`` when given, normalized to mean 1."""
        wt = 1.0 / np.abs(self.h)
        if self.coherence is not None:
            g = np.minimum(self.coherence, MAX_COHERENCE)
            wt = wt * np.sqrt(g / (1.0 - g))
        return wt / np.mean(wt)


def measurement(w: ArrayLike, h: ArrayLike, *, name: str = "measurement 1",
                coherence: ArrayLike | None = None, time_unit: str = "s") -> Measurement:
    """A checked :class:`Measurement`.

    Parameters
    ----------
    w : array_like
        Frequencies in rad per time unit.
    h : array_like
        Complex response.
    name : str, optional
        Named in the messages.
    coherence : array_like, optional
        ``gamma^2`` per point.
    time_unit : {"ms", "s", "min", "h"}, optional
        The time unit of ``w``.

    Returns
    -------
    Measurement
        The same numbers as arrays.

    Raises
    ------
    InputError
        Not finite, fewer than :data:`MIN_POINTS` points, frequencies not positive or not
        increasing, a zero response, coherence outside (0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(-1, 1, 20)
    >>> m = measurement(w, 1 / (1j * w + 1), name="sweep")
    >>> m.w.size, m.name
    (20, 'sweep')
    """
    w = np.asarray(w, dtype=float).ravel()
    h = np.asarray(h, dtype=complex).ravel()
    if w.size != h.size:
        raise InputError(name, f"has {w.size} frequencies and {h.size} responses")
    if w.size < MIN_POINTS:
        raise InputError(name, f"has {w.size} points; at least {MIN_POINTS} are needed")
    for label, v in (("frequency", w), ("response", h)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(name, f"point {bad[0] + 1}: the {label} is not finite")
    if w[0] <= 0:
        raise InputError(name, f"frequencies must be positive (the first is {w[0]:g})")
    back = np.flatnonzero(np.diff(w) <= 0)
    if back.size:
        raise InputError(name, f"point {back[0] + 2}: frequencies must increase "
                         f"({w[back[0] + 1]:g} after {w[back[0]]:g})")
    zero = np.flatnonzero(h == 0)
    if zero.size:
        raise InputError(name, f"point {zero[0] + 1}: the response is zero")
    coh = None
    if coherence is not None:
        coh = np.asarray(coherence, dtype=float).ravel()
        if coh.size != w.size or not np.all(np.isfinite(coh)) or np.any(coh <= 0) \
                or np.any(coh > 1):
            raise InputError(name, "coherence must be one number in (0, 1] per point")
    return Measurement(name, w, h, coh, checked_time_unit(time_unit, "time_unit"))


#: Header names (without a unit, case ignored) of each quantity of a frequency response.
_QUANTITY = {
    "frequency": ("w", "omega", "f", "freq", "frequency", "frequenz"),
    "magnitude": ("mag", "mag_db", "magnitude", "gain", "amplitude", "abs", "betrag"),
    "phase": ("phase", "phase_deg", "phase_rad", "phi", "phase angle", "phase_angle"),
    "re": ("re", "real", "real part"),
    "im": ("im", "imag", "imaginary", "imaginary part"),
    "coherence": ("coh", "coherence", "gamma2", "kohärenz"),
}
_TIME_NAMES = ("t", "time", "zeit", "timestamp", "date", "datetime")


def _roles(table: Table) -> dict[str, tuple[str, str]]:
    """Each quantity's column and its unit, from the header (``Frequency (Hz)``,
    ``Magnitude (dB)``, ``Phase (deg)``, ``Coherence``; or ``w``, ``f``, ``mag_db``,
    ``phase_deg``, ``re``, ``im``, ``coh``)."""
    found: dict[str, tuple[str, str]] = {}
    for col in table.columns:
        base, bracket = split_unit(col)
        key = base.casefold()
        unit = (table.units.get(col) or bracket or "").casefold().replace(" ", "")
        for role, names in _QUANTITY.items():
            if key in names and role not in found:
                found[role] = (col, _unit(role, key, unit))
    return found


def _unit(role: str, key: str, unit: str) -> str:
    """The unit of a recognized column: hz, khz, or rad/<time unit> (rad/s, rad/min...),
    "rad" or "cycles" when no time unit is given; db or linear; deg or rad."""
    if role == "frequency":
        if unit in ("hz", "khz"):
            return unit
        per = unit.partition("/")[2]
        radians = "rad" in unit or key in ("w", "omega")
        if per in TIME_UNITS:
            return f"{'rad' if radians else 'cycles'}/{per}"
        return "rad" if radians else "cycles"
    if role == "magnitude":
        return "db" if unit == "db" or key.endswith("_db") else "linear"
    if role == "phase":
        return "rad" if unit.startswith("rad") or key.endswith("_rad") else "deg"
    return ""


def is_frequency_file(path: str | Path, **options: Any) -> bool:
    """True when the table's header names a frequency column and no time column.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    **options
        ``sheet``, ``delimiter``, ``decimal`` as :func:`~.tables.read_table_file` takes them.

    Returns
    -------
    bool
        Whether :func:`read_frd` (not a step-test reader) reads it.
    """
    table = read_table_file(path, **options)
    times = [c for c in table.columns if split_unit(c)[0].casefold() in _TIME_NAMES]
    return "frequency" in _roles(table) and not times


#: (radians per cycle, the data's time unit) of each frequency unit :func:`_unit` gives; a
#: unit without a time (``w``, ``f``) is taken in the model's time unit
_FREQUENCY_UNITS = {"hz": (2 * np.pi, "s"), "khz": (2e3 * np.pi, "s"), "rad": (1.0, None),
                    "cycles": (2 * np.pi, None),
                    **{f"rad/{u}": (1.0, u) for u in TIME_UNITS},
                    **{f"cycles/{u}": (2 * np.pi, u) for u in TIME_UNITS}}


def read_frd(path: str | Path, time_unit: str | None = None, **options: Any) -> Measurement:
    """Read a frequency response from a table: CSV/TSV as analyzers export it, ``.xlsx`` or
    Parquet.

    Columns are recognized by quantity and unit: the frequency (``f``, ``Frequency (Hz)``
    or ``(kHz)``: cycles per time unit; ``w``, ``Frequency (rad/s)``: rad per time unit),
    the response as real and imaginary parts (``re``, ``im``) or as magnitude (``mag``,
    ``Magnitude``: linear; ``mag_db``, ``Magnitude (dB)``) and phase (``phase_deg``,
    ``Phase (deg)``; ``Phase (rad)``), and an optional coherence ``gamma^2`` (``coh``,
    ``Coherence``).  A frequency unit with a time (``Hz``: per second, ``rad/min``) gives
    the data's time unit; the frequencies are converted to ``time_unit`` when it is another.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    time_unit : {"ms", "s", "min", "h"}, optional
        The model's time unit (default: the header's, else seconds).
    **options
        ``sheet``, ``delimiter``, ``decimal`` as :func:`~.tables.read_table_file` takes them.

    Returns
    -------
    Measurement
        Checked as :func:`measurement` checks, ``w`` in rad per ``time_unit``.

    Raises
    ------
    InputError
        A missing file or column, a value that is not a number, or data that cannot be a
        frequency response (named: file, column, row; the message lists the columns there).
    """
    table = read_table_file(path, **options)
    roles = _roles(table)
    have = ", ".join(table.columns)

    def col(role: str) -> np.ndarray:
        return number_values(table, roles[role][0])

    if "frequency" not in roles:
        raise InputError(table.source, f"has no frequency column ('w', 'Frequency (rad/s)', 'f' or "
                         f"'Frequency (Hz)') (columns: {have})")
    radians, data_unit = _FREQUENCY_UNITS[roles["frequency"][1]]
    model_unit = checked_time_unit(time_unit or data_unit or "s", "time_unit")
    # rad per data unit -> rad per model unit: times the model unit in data units
    w = radians * col("frequency") * TIME_UNITS[model_unit] / TIME_UNITS[data_unit or model_unit]
    if "re" in roles and "im" in roles:
        h = col("re") + 1j * col("im")
    elif "magnitude" in roles and "phase" in roles:
        name, unit = roles["magnitude"]
        mag = col("magnitude")
        if unit == "db":
            mag = 10.0 ** (mag / 20.0)
        elif np.any(mag <= 0):
            k = int(np.flatnonzero(mag <= 0)[0])
            raise InputError(f"{table.source}, column {name}",
                             f"row {table.rows[k]}: a magnitude must be > 0")
        ph = col("phase")
        h = mag * np.exp(1j * (np.deg2rad(ph) if roles["phase"][1] == "deg" else ph))
    else:
        raise InputError(table.source, "needs columns re and im, or a magnitude (mag, mag_db, "
                         f"'Magnitude (dB)') and a phase (phase_deg, 'Phase (deg)') "
                         f"(columns: {have})")
    coh = col("coherence") if "coherence" in roles else None
    return measurement(w, h, name=table.source, coherence=coh, time_unit=model_unit)


# --------------------------------------------------------------------- vector fitting
def _basis(s: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Real-coefficient partial fractions: ``1/(s - a)`` for a real pole, and for a pair
    ``1/(s - a) + 1/(s - a*)``, ``j/(s - a) - j/(s - a*)`` (Gustavsen & Semlyen, Eq. A.3)."""
    p = 1.0 / (s[:, None] - poles[None, :])
    cols = []
    for i, a in enumerate(poles):
        if a.imag == 0:
            cols.append(p[:, i])
        else:
            q = 1.0 / (s - np.conj(a))
            cols += [p[:, i] + q, 1j * (p[:, i] - q)]
    return np.stack(cols, axis=1)


def _lstsq(a: np.ndarray, b: np.ndarray, wt: np.ndarray,
           extra: tuple[np.ndarray, float] | None = None) -> np.ndarray:
    """Real x minimizing ``||wt (a x - b)||`` for complex a, b (real and imaginary rows
    stacked, columns scaled to unit norm), with one more real row ``extra = (row, value)``."""
    aw, bw = a * wt[:, None], b * wt
    ar = np.concatenate([aw.real, aw.imag])
    br = np.concatenate([bw.real, bw.imag])
    if extra is not None:
        ar, br = np.vstack([ar, extra[0]]), np.append(br, extra[1])
    scale = np.linalg.norm(ar, axis=0)
    scale[scale == 0] = 1.0
    return np.linalg.lstsq(ar / scale, br, rcond=None)[0] / scale


def _relocate(poles: np.ndarray, c: np.ndarray, d: float) -> np.ndarray:
    """Zeros of ``sigma = d + sum c_i phi_i``: eigenvalues of ``A - b c^T / d`` in the real
    block form, unstable ones reflected into the left half-plane."""
    n = c.size
    a, b = np.zeros((n, n)), np.zeros(n)
    k = 0
    for p in poles:
        if p.imag == 0:
            a[k, k], b[k] = p.real, 1.0
            k += 1
        else:
            a[k:k + 2, k:k + 2] = [[p.real, p.imag], [-p.imag, p.real]]
            b[k] = 2.0
            k += 2
    z = np.linalg.eigvals(a - np.outer(b, c) / d)
    return _tidy(-np.abs(z.real) + 1j * z.imag)


def _tidy(z: np.ndarray) -> np.ndarray:
    """Poles as real numbers (imaginary part exactly 0) or one of each conjugate pair with
    positive imaginary part, the pair's other member left out (what :func:`_basis` takes)."""
    real = np.abs(z.imag) <= 1e-9 * np.abs(z)
    out = list(z[real].real.astype(complex)) + list(z[~real & (z.imag > 0)])
    return np.array(out, dtype=complex)


def _start_poles(w: np.ndarray, n: int) -> np.ndarray:
    """Complex pairs of damping 0.01 spread log-uniformly over the band, one real pole when
    ``n`` is odd (Gustavsen & Semlyen, section 4)."""
    lo, hi = np.log10(w.min()), np.log10(w.max())
    beta = np.logspace(lo, hi, max(n // 2, 1)) if n >= 2 else np.array([])
    out = [complex(-b / 100, b) for b in beta[: n // 2]]
    if n % 2:
        out.insert(0, complex(-10 ** ((lo + hi) / 2), 0.0))
    return np.array(out, dtype=complex)


def vector_fit(w: np.ndarray, h: np.ndarray, order: int, weights: np.ndarray | None = None,
               iterations: int = ITERATIONS) -> tuple[np.ndarray, np.ndarray]:
    """A stable strictly proper ``F = num/den`` of ``order`` poles with ``F(j w) ~ h``.

    Parameters
    ----------
    w : numpy.ndarray
        Frequencies, rad per time unit (any order; repeated points allowed).
    h : numpy.ndarray
        Complex response at ``w``.
    order : int
        Number of poles.
    weights : numpy.ndarray, optional
        Least-squares weight of each point (default 1).
    iterations : int, optional
        Pole relocations.

    Returns
    -------
    num, den : numpy.ndarray
        Real coefficients, descending powers of s, ``den`` monic with every root in the open
        left half-plane.

    References
    ----------
    B. Gustavsen and A. Semlyen, "Rational approximation of frequency domain responses by
    vector fitting", IEEE Trans. Power Delivery 14(3), 1052-1061, 1999.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.logspace(-2, 2, 60)
    >>> num, den = vector_fit(w, (1 - 1j * w) / ((1j * w + 1) * (0.1j * w + 1)), 2)
    >>> np.round(num / den[-1], 6).tolist(), np.round(den / den[-1], 6).tolist()
    ([-1.0, 1.0], [0.1, 1.1, 1.0])
    """
    s = 1j * np.asarray(w, float)
    h = np.asarray(h, complex)
    wt = np.ones(s.size) if weights is None else np.asarray(weights, float)
    poles = _start_poles(np.abs(w), order)
    for _ in range(iterations):
        poles = _relocation_step(s, h, wt, poles)
    phi = _basis(s, poles)
    res = _lstsq(phi, h, wt)
    return _to_tf(poles, res)


def _relocation_step(s: np.ndarray, h: np.ndarray, wt: np.ndarray, poles: np.ndarray
                     ) -> np.ndarray:
    """One relaxed pole relocation: ``sigma = d + sum c_i phi_i`` with
    ``sum_k Re(wt_k sigma(s_k)) = K`` fixing its scale (Gustavsen, IEEE Trans. Power
    Delivery 21(3), 2006), the new poles the zeros of sigma."""
    phi = _basis(s, poles)
    sig = np.hstack([np.ones((s.size, 1)), phi])
    norm = np.concatenate([np.zeros(phi.shape[1]), np.sum((wt[:, None] * sig).real, 0)])
    x = _lstsq(np.hstack([phi, -h[:, None] * sig]), np.zeros(s.size, complex), wt,
               (norm * np.sqrt(np.sum(wt ** 2)) / s.size, np.sqrt(np.sum(wt ** 2))))
    d = x[phi.shape[1]]
    return _relocate(poles, x[phi.shape[1] + 1:], d if abs(d) >= 1e-8 else 1e-8)


def _to_tf(poles: np.ndarray, res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """num/den of ``sum_i phi_i res_i`` (the real basis of :func:`_basis`)."""
    full = np.concatenate([[p] if p.imag == 0 else [p, np.conj(p)] for p in poles])
    den = np.real(np.poly(full))
    num = np.zeros(full.size)
    k = 0
    for p in poles:
        if p.imag == 0:
            terms = [(res[k], [p])]
            k += 1
        else:   # (r' + j r'')/(s - a) + (r' - j r'')/(s - a*)
            r = complex(res[k], res[k + 1])
            terms = [(r, [p]), (np.conj(r), [np.conj(p)])]
            k += 2
        for r, own in terms:
            rest = list(full)
            rest.remove(own[0])
            num = num + np.real(r * np.poly(rest)) if rest else num + np.real(r)
    return np.trim_zeros(num, "f") if np.any(num) else np.array([0.0]), den


def _resolved(den: np.ndarray, band: tuple[float, float]) -> bool:
    """Every pole within ``[w_min, w_max]`` widened by ``ZERO_LIMIT`` at each end, and damped
    by at least :data:`MIN_DAMPING`."""
    p = np.roots(den)
    r = np.abs(p)
    return bool(np.all((r <= ZERO_LIMIT * band[1]) & (r >= band[0] / ZERO_LIMIT)
                       & (-p.real >= MIN_DAMPING * r)))


def _drop_far_zeros(num: np.ndarray, w_max: float) -> np.ndarray:
    """The numerator without zeros above ``w_max``, its DC gain kept."""
    if num.size < 2:
        return num
    z = np.roots(num)
    keep = z[np.abs(z) <= w_max]
    if keep.size == z.size:
        return num
    out = np.real(np.poly(keep)) if keep.size else np.array([1.0])
    return out * num[-1] / out[-1]


# --------------------------------------------------------------------- model with a delay
@dataclass(frozen=True)
class FrequencyFit:
    """A rational model with a dead time fitted to one or more measurements.

    Attributes
    ----------
    num, den : numpy.ndarray
        ``F(s)``, descending powers of s, strictly proper, its poles stable but for
        ``integrators`` at the origin.
    delay : float
        ``tau``, in the data's time unit.
    order : int
        Number of poles (the integrators included).
    fit_percent : tuple of float
        Per measurement, ``100 (1 - ||wt (h - F e^{-j w tau})|| / ||wt h||)``.
    bic : float
        Bayesian information criterion of the pooled weighted residual.
    integrators : int
        Poles at the origin (an integrating plant: a position, a level).
    """

    num: np.ndarray
    den: np.ndarray
    delay: float
    order: int
    fit_percent: tuple[float, ...]
    bic: float
    integrators: int = 0

    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """``F(j w) e^{-j w tau}``."""
        s = 1j * np.asarray(w, float)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay)


def _pooled(measurements: Sequence[Measurement]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = np.concatenate([m.w for m in measurements])
    h = np.concatenate([m.h for m in measurements])
    wt = np.concatenate([m.weights for m in measurements])
    return w, h, wt


def _vf_at(w: np.ndarray, h: np.ndarray, wt: np.ndarray, order: int, tau: float,
           iterations: int = ITERATIONS) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`vector_fit` of ``h e^{j w tau}``: (num, den, weighted rss of that fit)."""
    g = h * np.exp(1j * w * tau)
    num, den = vector_fit(w, g, order, wt, iterations)
    f = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    return num, den, float(np.sum((wt * np.abs(g - f)) ** 2))


class _Zpk:
    """``k prod(s - z) / prod(s - p) e^{-tau s}`` in the real parameters the polish moves:
    a stable pole as ``log(-Re p)`` (and ``log(Im p)`` for a pair), a real zero as its value
    (either half-plane), a zero pair as ``Re z`` and ``log(Im z)``, the gain, the delay."""

    def __init__(self, zeros: np.ndarray, poles: np.ndarray):
        self.zkinds = [bool(z.imag) for z in _tidy(zeros)] if zeros.size else []
        self.pkinds = [bool(p.imag) for p in _tidy(poles)]

    @staticmethod
    def _roots(x: np.ndarray, kinds: Sequence[bool], k: int, pole: bool
               ) -> tuple[np.ndarray, int]:
        out = []
        for pair in kinds:
            re = -np.exp(x[k]) if pole else x[k]
            if pair:
                im = np.exp(x[k + 1])
                out += [complex(re, im), complex(re, -im)]
                k += 2
            else:
                out.append(complex(re, 0.0))
                k += 1
        return np.array(out, dtype=complex), k

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        z, k = self._roots(x, self.zkinds, 0, False)
        p, k = self._roots(x, self.pkinds, k, True)
        return z, p, x[k], x[k + 1]

    @staticmethod
    def pack(zeros: np.ndarray, poles: np.ndarray, gain: float, tau: float) -> np.ndarray:
        x = []
        for z in _tidy(zeros) if zeros.size else []:
            x += [z.real] + ([np.log(z.imag)] if z.imag else [])
        for p in _tidy(poles):
            x += [np.log(-p.real)] + ([np.log(p.imag)] if p.imag else [])
        return np.array(x + [gain, tau], dtype=float)

    def bounds(self, w_min: float, w_max: float, tau_max: float
               ) -> tuple[np.ndarray, np.ndarray]:
        """Zeros within the measured band's top, pole rates within the band widened 1e3x."""
        lo, hi = [], []
        for pair in self.zkinds:
            lo += [-w_max] + ([np.log(w_min * 1e-3)] if pair else [])
            hi += [w_max] + ([np.log(w_max)] if pair else [])
        for pair in self.pkinds:
            lo += [np.log(w_min * 1e-3)] * (2 if pair else 1)
            hi += [np.log(w_max * 1e3)] * (2 if pair else 1)
        return np.array(lo + [-np.inf, 0.0]), np.array(hi + [np.inf, max(tau_max, 1e-12)])


def _polish(w: np.ndarray, h: np.ndarray, wt: np.ndarray, num: np.ndarray, den: np.ndarray,
            tau: float, tau_max: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Zeros, poles, gain and delay together by nonlinear least squares (trust region) from a
    vector fit whose zeros above the band are dropped: the delay's cost is smooth only when
    the poles move with it, and the dropped zeros' lag is taken up by the others."""
    num = _drop_far_zeros(num, float(np.max(w)))
    zeros = np.roots(num) if num.size > 1 else np.zeros(0, complex)
    poles = np.roots(den)
    model = _Zpk(zeros, poles)
    s = 1j * w

    def resid(x: np.ndarray) -> np.ndarray:
        z, p, k, t = model.unpack(x)
        f = k * np.prod(s[:, None] - z[None, :], axis=1) / np.prod(s[:, None] - p[None, :],
                                                                     axis=1)
        e = wt * (h - f * np.exp(-s * t))
        return np.concatenate([e.real, e.imag])

    x0 = _Zpk.pack(zeros, poles, num[0] / den[0], tau)
    lo, hi = model.bounds(float(np.min(w)), float(np.max(w)), tau_max)
    x0 = np.clip(x0, lo, hi)
    out = scipy.optimize.least_squares(resid, x0, bounds=(lo, hi), method="trf", x_scale="jac",
                                       max_nfev=POLISH_EVALUATIONS)
    z, p, k, t = model.unpack(out.x)
    return (np.real(k * np.poly(z)) if z.size else np.array([k])), np.real(np.poly(p)), \
        float(t), float(np.sum(out.fun ** 2))


def _delay_bound(measurements: Sequence[Measurement]) -> float:
    """An upper bound of the delay: 1.5 times the largest ``-unwrapped phase / w`` at the top
    of a measurement (where the rational part's lag is a small share of the phase)."""
    out = 0.0
    for m in measurements:
        ph = np.unwrap(np.angle(m.h))
        ph = ph - 2 * np.pi * np.round(ph[0] / (2 * np.pi))   # start within (-pi, pi]
        out = max(out, float(np.max(-ph[-3:] / m.w[-3:])))
    return 1.5 * out


def _fit_order(measurements: Sequence[Measurement], order: int
               ) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Best delay for ``order`` poles: vector fits on a grid of delays over [0, the phase
    bound], the best :data:`POLISHED` polished (zeros, poles, gain and delay together)."""
    w, h, wt = _pooled(measurements)
    hi = _delay_bound(measurements)
    grid = np.linspace(0.0, hi, DELAY_GRID) if hi > 0 else np.array([0.0])
    starts = sorted((_vf_at(w, h, wt, order, t, SEARCH_ITERATIONS) + (t,) for t in grid),
                    key=lambda f: f[2])[:POLISHED]
    return min((_polish(w, h, wt, num, den, t, hi) for num, den, _, t in starts),
               key=lambda f: f[3])


def fit_frequency_model(measurements: Sequence[Measurement], order: int | str = "auto",
                        max_order: int = MAX_ORDER, integrators: int = 0) -> FrequencyFit:
    """The model of one plant from its measurements: delay searched, order chosen by BIC.

    Parameters
    ----------
    measurements : sequence of Measurement
        Measurements of the plant (pooled in one least-squares problem).
    order : int or "auto", optional
        Number of poles besides the integrators; ``"auto"``: the lowest order whose BIC
        (``N log(RSS / N) + k log N``, N the real residuals, k = 2 order + 1 the parameters)
        is within :data:`BIC_EVIDENCE` of the least over 1 .. ``max_order``.
    max_order : int, optional
        The highest order tried by ``"auto"``.
    integrators : int, optional
        Poles at the origin the model has (no measurement within a band tells an integrator
        from a lag whose corner lies below it; the user says which): the rest is fitted to
        ``h (j w)^integrators``, whose weights (relative, :attr:`Measurement.weights`) make
        its residual the same relative residual of ``h`` (docs/frequency.md).

    Returns
    -------
    FrequencyFit
        The model and its fit per measurement.
    """
    if integrators:
        rest = fit_frequency_model([dataclasses.replace(m, h=m.h * (1j * m.w) ** integrators)
                                    for m in measurements], order, max_order)
        return dataclasses.replace(rest, den=np.concatenate([rest.den, np.zeros(integrators)]),
                                   order=rest.order + integrators, integrators=integrators)
    n_res = 2 * sum(m.w.size for m in measurements)
    band = (min(float(m.w.min()) for m in measurements),
            max(float(m.w.max()) for m in measurements))
    orders = range(1, max_order + 1) if order == "auto" else [int(order)]
    fits: list[tuple[np.ndarray, np.ndarray, float, int, float]] = []
    since = 0
    for n in orders:
        if 2 * n + 1 >= n_res or since >= PATIENCE:
            break
        num, den, tau, rss = _fit_order(measurements, n)
        since += 1
        if n > 1 and order == "auto" and not _resolved(den, band):
            continue
        bic = n_res * np.log(max(rss, 1e-300) / n_res) + (2 * n + 1) * np.log(n_res)
        if not fits or bic < min(f[-1] for f in fits):
            since = 0
        fits.append((num, den, tau, n, bic))
    if not fits:
        raise InputError(measurements[0].name, "too few points for a model of this order")
    least = min(f[-1] for f in fits)
    num, den, tau, n, bic = next(f for f in fits if f[-1] <= least + BIC_EVIDENCE)
    lead = den[0]
    return FrequencyFit(num / lead, den / lead, tau, n,
                        tuple(fit_percent(m, num, den, tau) for m in measurements), float(bic))


def fit_percent(m: Measurement, num: np.ndarray, den: np.ndarray, delay: float) -> float:
    """``100 (1 - ||wt (h - F e^{-j w tau})|| / ||wt h||)`` of a model on a measurement.

    Parameters
    ----------
    m : Measurement
        The data (and its weights).
    num, den : numpy.ndarray
        The model ``F``.
    delay : float
        Its delay.

    Returns
    -------
    float
        100 for a perfect fit.
    """
    f = np.polyval(num, 1j * m.w) / np.polyval(den, 1j * m.w) * np.exp(-1j * m.w * delay)
    wt = m.weights
    return float(100 * (1 - np.linalg.norm(wt * (m.h - f)) / np.linalg.norm(wt * m.h)))
