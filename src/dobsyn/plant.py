"""Rational plant with an exact dead time, and its factorization.

docs/method.md section 1:  ``Pn(s) = N(s)/D(s) * prod_i (-s + xi_i)``, ``Re xi_i > 0``,
the delay ``e^{-tau s}`` carried separately and exactly.

docs/method.md section 2 (R1): the allpass that holds every RHP zero,
``A(s) = prod_i (-s + xi_i)/(s + conj(xi_i))``, ``A(0) = 1``, and the
minimum-phase rest ``PM = Pn / A = N prod_i (s + conj xi_i) / D``, built from
factors (never by polynomial division).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import control
import numpy as np
from numpy.typing import ArrayLike

from .errors import InfeasibleError, InputError
from .lti import polyval

__all__ = ["DelayPlant", "UnstablePlantError", "sensitivity_floor", "infeasible", "allpass",
           "poly_from_roots", "conjugate_closed", "modes", "REAL_ROOT"]

#: Roots with |Re| below this (relative to 1 + |root|) count as on the imaginary axis.
AXIS_TOL = 1e-9
#: Poles at the origin dobsyn designs for (docs/method.md section 15): a level, a position
MAX_INTEGRATORS = 2
#: A delay below this fraction of the fastest time constant counts as none.
DELAY_FREE = 1e-6
#: The stable realisation moves each pole at the origin to ``-1/(ORIGIN_SLOWDOWN T)``, ``T``
#: the plant's rest time (:attr:`DelayPlant.origin_rate`)
ORIGIN_SLOWDOWN = 4.0
#: A root with |Im| below this fraction of |root| is real: a real root of multiplicity k comes
#: out of the root finder split by about eps^(1/k) (6e-6 for k = 3, 0.011 for k = 8); a true
#: pair this close to the axis has damping above 0.9987 and acts as two real poles
REAL_ROOT = 0.05


def modes(roots: np.ndarray) -> np.ndarray:
    """The real roots (near pairs of a repeated real root counted as real, by their real
    parts) and one root of each complex pair: a plant's modes, from its poles.

    Parameters
    ----------
    roots : numpy.ndarray
        Roots closed under conjugation.

    Returns
    -------
    numpy.ndarray
        Real roots as real numbers, complex ones with positive imaginary part.

    Examples
    --------
    >>> import numpy as np
    >>> np.round(modes(np.roots([1.0, 3.0, 3.0, 1.0])), 4).tolist()   # (s + 1)^3
    [(-1+0j), (-1+0j), (-1+0j)]
    """
    roots = np.asarray(roots, complex)
    real = np.abs(roots.imag) <= REAL_ROOT * np.abs(roots)
    return np.concatenate([np.sort(roots[real].real).astype(complex),
                           roots[~real & (roots.imag > 0)]])


def poly_from_roots(roots: np.ndarray) -> np.ndarray:
    """Real monic polynomial with the given (conjugate-closed) roots.

    Parameters
    ----------
    roots : numpy.ndarray
        Roots, complex ones in conjugate pairs (:func:`conjugate_closed`).

    Returns
    -------
    numpy.ndarray
        Coefficients, descending powers; ``[1.0]`` for no roots.
    """
    if len(roots) == 0:
        return np.array([1.0])
    return np.real(np.poly(roots))


def conjugate_closed(r: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Snap near-real roots (``|Im| <= tol (1 + |z|)``) to the real axis and make complex
    pairs exact conjugates (each pair rebuilt from its upper member).

    Parameters
    ----------
    r : numpy.ndarray
        Computed roots of a real polynomial.
    tol : float, optional
        Relative imaginary part below which a root is real.

    Returns
    -------
    numpy.ndarray
        Complex roots, pairs exactly conjugate.
    """
    out = []
    for z in np.atleast_1d(r).astype(complex):
        if abs(z.imag) <= tol * (1 + abs(z)):
            out.append(complex(z.real, 0.0))
        elif z.imag > 0:
            out.extend([z, np.conj(z)])
    return np.array(out, dtype=complex)


def sensitivity_floor(plant: DelayPlant) -> float:
    """``max_p e^{Re(p) tau} / |A(p)| - 1`` over the plant's unstable poles ``p``, ``A`` the
    allpass of its RHP zeros (:func:`allpass`): internal stability needs ``Q(p) = e^{p tau}``
    and ``Q = A Q0``, so by the maximum modulus principle ``max_w |Q| >= e^{Re(p) tau}/|A(p)|``
    and ``max_w |1 - Q e^{-jw tau}|`` is at least this (docs/method.md Eq. 29); 0 without
    unstable poles.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    float
        The floor on the sensitivity peak.
    """
    xi = plant.rhp_zeros
    floors = [np.exp(p.real * plant.delay)
              / float(np.prod(np.abs((xi - p) / (np.conj(xi) + p)))) for p in plant.unstable_poles]
    return max(floors, default=1.0) - 1.0


def infeasible(plant: DelayPlant, ms: float) -> InfeasibleError | None:
    """The refusal (exit 3) naming the bound of Eq. 29 when no design of ``plant`` could meet
    the sensitivity peak ``ms``, else None.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    ms : float
        ``[design] ms``.

    Returns
    -------
    InfeasibleError or None
        What to raise.
    """
    floor = sensitivity_floor(plant)
    if floor <= ms:
        return None
    pole = max(plant.unstable_poles, key=lambda p: np.exp(p.real * plant.delay))
    zeros = (" and the RHP zero(s) at " + ", ".join(map(_number, plant.rhp_zeros))
             if plant.rhp_zeros.size else "")
    return InfeasibleError(
        f"design.ms: no design meets ms = {ms:g}: the unstable pole at {_number(pole)} "
        f"with the dead time {plant.delay:.4g}{zeros} forces max |1 - Q e^(-jw tau)| >= "
        f"{floor:.4g} (maximum modulus: Q(p) = e^(p tau), docs/method.md Eq. 29), whatever "
        "the design")


class UnstablePlantError(InputError):
    """A plant with a pole on the imaginary axis other than the origin, or with more than
    :data:`MAX_INTEGRATORS` at the origin (exit 2: dobsyn designs for stable, integrating and
    open-loop unstable plants).

    Attributes
    ----------
    pole : complex
        The pole named (the first on the axis other than the origin; 0 when the integrators
        are too many).
    """

    def __init__(self, plant: DelayPlant) -> None:
        rest = plant.stable_poles
        on_axis = rest[np.abs(rest.real) <= AXIS_TOL * (1 + np.abs(rest))]
        self.pole = complex(0.0, float(np.max(on_axis.imag))) if on_axis.size else 0j
        if on_axis.size:
            what = (f"pole on the imaginary axis at {_number(self.pole)} (an undamped mode: "
                    "dobsyn designs for poles at the origin and off the axis)")
        else:
            what = (f"integrating plant: pole at 0 of multiplicity {plant.integrators} (dobsyn "
                    f"designs for at most {MAX_INTEGRATORS} integrators)")
        super().__init__(plant.field, what)


def _number(z: complex) -> str:
    """A root as text: a real one without its zero imaginary part."""
    return f"{z.real:.4g}" if z.imag == 0 else f"{z:.4g}"


def allpass(xi: np.ndarray) -> control.TransferFunction:
    """``A(s) = prod (-s + xi)/(s + conj xi)`` (docs/method.md R1), ``A(0) = 1``.

    Parameters
    ----------
    xi : array_like
        The RHP zeros, conjugate-closed.

    Returns
    -------
    control.TransferFunction
        The allpass factor, ``|A(jw)| = 1``; 1 when ``xi`` is empty.

    References
    ----------
    The source paper, section 2; docs/method.md section 1.

    Examples
    --------
    The allpass factor of an RHP zero at 1: ``(1 - s)/(1 + s)``, of unit gain at every frequency:

    >>> import control, numpy as np, dobsyn
    >>> a = dobsyn.allpass(np.array([1.0]))
    >>> a.num[0][0].tolist(), a.den[0][0].tolist()
    ([-1.0, 1.0], [1.0, 1.0])
    >>> round(float(abs(control.evalfr(a, 3j))), 12)
    1.0
    """
    num = poly_from_roots(xi) * (-1.0) ** len(xi)
    den = poly_from_roots(-np.conj(xi))
    return control.tf(num, den)


@dataclass(frozen=True, eq=False)
class DelayPlant:
    """``P(s) e^{-delay s}`` with ``P = num/den`` rational (descending powers of s).

    Construct through :meth:`from_coefficients`, which validates: proper,
    stable, no zero on the imaginary axis, non-negative finite delay (its ``roots``,
    ``(zeros, poles)``, when the caller computed them for a whole family at once).

    Attributes
    ----------
    num : numpy.ndarray
        Numerator of P, descending powers of s.
    den : numpy.ndarray
        Denominator of P.
    delay : float
        The dead time, in the plant's time unit.
    cancelled : int
        Pole/zero pairs removed from the written model.
    field : str
        The configuration field named in its error messages.

    Examples
    --------
    An inverse-response plant with dead time, ``(1 - s) e^{-0.5 s}/((2 s + 1)(s + 1))``:

    >>> import control, dobsyn
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([-1.0, 1.0], [2.0, 3.0, 1.0]), 0.5)
    >>> p.rhp_zeros.real.tolist(), p.delay, p.relative_degree, p.dc_gain
    ([1.0], 0.5, 1, 1.0)
    """

    num: np.ndarray
    den: np.ndarray
    delay: float
    cancelled: int = 0
    field: str = field(default="plant", repr=False)

    @classmethod
    def from_coefficients(cls, num: ArrayLike, den: ArrayLike, delay: float, cancelled: int = 0,
                          field: str = "plant", require_stable: bool = True,
                          roots: tuple | None = None) -> DelayPlant:
        """From numerator and denominator coefficients (highest power first) and a delay, each
        checked (``field`` names them in errors); the denominator made monic; refused when
        improper, with a pole on the axis other than the origin or too many integrators (unless
        ``require_stable`` is False) or with a zero on the axis."""
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        for name, p in (("num", num), ("den", den)):
            if p.ndim != 1 or p.size == 0 or not np.all(np.isfinite(p)):
                raise InputError(f"{field}.{name}", "must be a non-empty list of finite numbers")
        num, den = np.trim_zeros(num, "f"), np.trim_zeros(den, "f")
        if num.size == 0:
            raise InputError(f"{field}.num", "numerator is zero")
        if den.size == 0:
            raise InputError(f"{field}.den", "denominator is zero")
        if not np.isfinite(delay) or delay < 0:
            raise InputError(f"{field}.delay", f"must be a finite number >= 0, got {delay}")
        if num.size > den.size:
            raise InputError(field, f"improper plant: numerator degree {num.size - 1} "
                             f"> denominator degree {den.size - 1}")
        lead = den[0]
        plant = cls(num / lead, den / lead, float(delay), cancelled, field)
        if roots is not None:   # (zeros, poles) computed for a whole family at once
            plant.__dict__["zeros"] = roots[0] if num.size > 1 else np.zeros(0, dtype=complex)
            plant.__dict__["poles"] = roots[1]
        poles = plant.stable_poles
        if require_stable and (plant.integrators > MAX_INTEGRATORS
                               or np.any(np.abs(poles.real) <= AXIS_TOL * (1 + np.abs(poles)))):
            raise UnstablePlantError(plant)
        z = plant.zeros
        on_axis = np.abs(z.real) <= AXIS_TOL * (1 + np.abs(z))
        if np.any(on_axis):
            raise InputError(field, f"zero on the imaginary axis at {z[on_axis][0]:.6g} "
                             "(Q cannot cancel it and Pn^{-1} is not proper-stable)")
        return plant

    @classmethod
    def from_tf(cls, sys: control.LTI, delay: float = 0.0) -> DelayPlant:
        """From a SISO python-control ``TransferFunction`` or ``StateSpace`` and a delay."""
        tf = control.ss2tf(sys) if isinstance(sys, control.StateSpace) else control.tf(sys)
        if tf.ninputs != 1 or tf.noutputs != 1:
            raise InputError("plant", "only SISO plants are supported")
        return cls.from_coefficients(tf.num[0][0], tf.den[0][0], delay)

    # ------------------------------------------------------------------ roots
    @cached_property
    def poles(self) -> np.ndarray:
        """The roots of the denominator."""
        return np.roots(self.den)

    @cached_property
    def zeros(self) -> np.ndarray:
        """The roots of the numerator (none for a constant numerator)."""
        return np.roots(self.num) if self.num.size > 1 else np.zeros(0, dtype=complex)

    @cached_property
    def rhp_zeros(self) -> np.ndarray:
        """The xi_i of docs/method.md section 1, conjugate-closed, with multiplicity."""
        z = self.zeros
        return conjugate_closed(z[z.real > 0])

    @cached_property
    def integrators(self) -> int:
        """Poles at the origin (the denominator's trailing zero coefficients): 1 for a level
        or a velocity-driven position, 2 for a position driven by a force."""
        return int(self.den.size - np.trim_zeros(self.den, "b").size)

    @cached_property
    def stable_den(self) -> np.ndarray:
        """The denominator without its poles at the origin, ``den = stable_den s^m``."""
        return self.den[:self.den.size - self.integrators]

    @cached_property
    def stable_poles(self) -> np.ndarray:
        """The poles other than those at the origin."""
        return np.roots(self.stable_den)

    @cached_property
    def unstable_poles(self) -> np.ndarray:
        """The poles in the open right half-plane, conjugate-closed, with multiplicity (the
        ``p_k`` of docs/method.md section 15 other than the origin)."""
        p = self.poles
        return conjugate_closed(p[p.real > AXIS_TOL * (1 + np.abs(p))])

    @cached_property
    def unstable_den(self) -> np.ndarray:
        """``Du(s) = s^m prod_k (s - p_k)``, monic: the poles in the closed right half-plane,
        the :attr:`integrators` and the :attr:`unstable_poles` (``[1.0]`` for a stable
        plant), which the stable realisation moves to the roots of :attr:`reflected_den`
        (docs/method.md Eq. 30)."""
        return np.polymul(poly_from_roots(self.unstable_poles),
                          np.r_[1.0, np.zeros(self.integrators)])

    @property
    def origin_rate(self) -> float:
        """``1/(ORIGIN_SLOWDOWN T)``, ``T`` the :attr:`rest_time` (1 when that is 0: a
        delay-free ``K/s^m``): the root that replaces each pole at the origin in
        :attr:`reflected_den`. A mode the loop cancels, so the rate at which an integrating
        loop returns to rest after a saturation; slower than the plant's own response
        because the sampled loop's loss of robust-stability margin grows with it (the level
        ``0.2 e^{-5s}/s`` at 20 ms: 0.7994 at ``1/(4T)``, 0.8006 at ``1/T``, 0.8063 at
        ``5/T``, against 0.799 continuous), while the roundoff of single precision does not
        fall below ``1/T``."""
        t = self.rest_time
        return 1.0 / (ORIGIN_SLOWDOWN * t) if t > 0 else 1.0

    @cached_property
    def reflected_den(self) -> np.ndarray:
        """``E(s) = (s + a)^m prod_k (s + |p_k|)``: the stable monic polynomial of the degree
        of :attr:`unstable_den` whose roots replace its poles in the stable realisation
        (docs/method.md Eq. 30), ``a`` the :attr:`origin_rate`."""
        roots = np.r_[-np.abs(self.unstable_poles), np.full(self.integrators, -self.origin_rate)]
        return poly_from_roots(roots.astype(complex))

    @cached_property
    def stabilised_den(self) -> np.ndarray:
        """``D E / Du``: the denominator with its poles in the closed right half-plane replaced
        by the roots of :attr:`reflected_den` (``Du`` deflated from ``D``; ``D`` itself for a
        stable plant)."""
        if self.unstable_den.size == 1:
            return self.den
        rest = np.polydiv(self.stable_den, poly_from_roots(self.unstable_poles))[0]
        return np.polymul(rest, self.reflected_den)

    @property
    def static_gain(self) -> float:
        """``lim_{s -> 0} s^m P(s)`` with ``m`` the :attr:`integrators`: the DC gain of a
        stable plant, the rate gain (output per unit time per unit input) of an integrator."""
        return float(self.num[-1] / self.stable_den[-1])

    @cached_property
    def without_integrators(self) -> DelayPlant:
        """``s^m P(s) e^{-tau s}``: the plant without its poles at the origin (itself when it
        has none)."""
        if not self.integrators:
            return self
        return DelayPlant.from_coefficients(self.num, self.stable_den, self.delay,
                                            field=self.field)

    @property
    def rest_time(self) -> float:
        """``tau + sum_k 1/|Re p_k|`` over the modes other than the integrators: the time the
        rest of the plant takes to respond (docs/method.md Eq. 23)."""
        return self.delay + float(np.sum(1.0 / np.abs(modes(self.stable_poles).real)))

    @property
    def gain_reference(self) -> float:
        """The gain the relative noise bound divides by: ``|P(0)|``, or for ``m`` integrators
        ``|lim s^m P(s)| T^m``, ``T`` the :attr:`rest_time` (``|P(j/T)|`` of ``K/s``), which
        scales with the gain unit and not with the time unit (docs/method.md section 15)."""
        return abs(self.static_gain) * self.rest_time ** self.integrators

    def rest_freqresp(self, w: np.ndarray) -> np.ndarray:
        """``s^m P(s) e^{-s tau}`` on ``s = jw``: the response without the integrators, finite
        at ``w = 0`` (members with the same integrators are compared by it, docs/method.md
        section 15)."""
        s = 1j * np.asarray(w, dtype=float)
        return polyval(self.num, s) / polyval(self.stable_den, s) * np.exp(-s * self.delay)

    @property
    def order(self) -> int:
        """Degree of the denominator."""
        return self.den.size - 1

    @property
    def relative_degree(self) -> int:
        """Denominator degree minus numerator degree."""
        return self.den.size - self.num.size

    @property
    def fastest_rate(self) -> float:
        """``max|p|`` over the poles other than the origin (rad/s); 1 for a static gain or
        pure integrators."""
        return float(np.max(np.abs(self.stable_poles))) if self.stable_den.size > 1 else 1.0

    @property
    def fastest_scale(self) -> float:
        """The fastest rate of the plant (rad/s): max over |poles|, |RHP zeros| and 1/delay
        (unless :attr:`delay_free`); the scale the fixed forms' knobs are searched around."""
        return max([abs(z) for z in self.rhp_zeros] + [abs(p) for p in self.poles]
                   + [0.0 if self.delay_free else 1.0 / self.delay, 1e-300])

    @property
    def delay_free(self) -> bool:
        """True when ``delay max|p| <= DELAY_FREE``: the delay is numerically none, and
        1/delay must not set a frequency scale."""
        return self.delay * self.fastest_rate <= DELAY_FREE

    @property
    def dc_gain(self) -> float:
        """``P(0)``, the steady-state gain (infinite, with the rate gain's sign, for an
        integrating plant: :attr:`static_gain`)."""
        if self.integrators:
            return float(np.copysign(np.inf, self.static_gain))
        return float(self.num[-1] / self.den[-1])

    # ---------------------------------------------------------- factorization
    @cached_property
    def stable_num(self) -> np.ndarray:
        """``N(s)`` of docs/method.md section 1: ``num = N * prod(-s + xi)``."""
        z = self.zeros
        lhp = conjugate_closed(z[z.real < 0])
        m = len(self.rhp_zeros)
        return self.num[0] * (-1.0) ** m * poly_from_roots(lhp)

    @cached_property
    def allpass(self) -> control.TransferFunction:
        """``A(s)``, docs/method.md R1."""
        return allpass(self.rhp_zeros)

    @cached_property
    def allpass_den(self) -> np.ndarray:
        """``prod_i (s + conj xi_i)``."""
        return poly_from_roots(-np.conj(self.rhp_zeros))

    @cached_property
    def minimum_phase(self) -> control.TransferFunction:
        """``PM = Pn/A = N prod(s + conj xi)/D`` from factors (docs/method.md section 4)."""
        return control.tf(np.polymul(self.stable_num, self.allpass_den), self.den)

    @cached_property
    def tf(self) -> control.TransferFunction:
        """Delay-free rational part as a python-control ``TransferFunction``."""
        return control.tf(self.num, self.den)

    # -------------------------------------------------------------- response
    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """``P(jw) e^{-j w tau}``, the delay evaluated exactly."""
        s = 1j * np.asarray(w, dtype=float)
        return polyval(self.num, s) / polyval(self.den, s) * np.exp(-s * self.delay)

    def response_radius(self, w: np.ndarray) -> np.ndarray:
        """How far the true response may be from :meth:`freqresp`: 0, the model is the
        plant (a measured member, :class:`dobsyn.measured.MeasuredPlant`, has a bound
        between its points)."""
        return np.zeros(np.shape(w))

    def summary(self, time_unit: str = "s") -> str:
        """One line: order, relative degree, DC gain, delay, RHP zeros (and unstable poles).

        Parameters
        ----------
        time_unit : str
            The model's time unit, which the delay is written in.

        Returns
        -------
        str
            The line.
        """
        z = ", ".join(f"{x.real:.4g}" + (f"{x.imag:+.4g}j" if x.imag else "")
                      for x in self.rhp_zeros) or "none"
        return (f"order {self.order} (relative degree {self.relative_degree}"
                + (f", {self.cancelled} common factors cancelled" if self.cancelled else "")
                + (f"), DC gain {self.dc_gain:.4g}" if not self.integrators else
                   f"), {self.integrators} integrator(s), rate gain {self.static_gain:.4g}")
                + f", delay {self.delay:.4g} {time_unit}, "
                f"RHP zeros: {z}"
                + (", unstable poles: " + ", ".join(map(_number, modes(self.unstable_poles)))
                   if self.unstable_poles.size else ""))
