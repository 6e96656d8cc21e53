"""The DOB loop of docs/method.md Fig. 1, evaluated in frequency with exact delays.

::

                 d                                   n
                 |                                   |
    r -> [F] -u_r->(+)- u ->(+)-> [P e^{-tau s}] --y-->(+)-- y_m
                    ^ -                                      |
                    |            +--[Q e^{-taun s}]<-- u     |
                    +-- dhat <--(-)                          |
                                 +--[Q Pn^{-1}] <------------+

With ``Q' = Q e^{-taun s}`` and ``P e^{-tau s} = Pn e^{-taun s}(1 + Delta)``:

    M    = 1 - Q' + Pn^{-1} P Q e^{-tau s} = 1 + Q' Delta         (docs/method.md Eq. 5)
    y/d  = P e^{-tau s} (1 - Q') / M                                 (Eq. 5)
    Pc   = P e^{-tau s} / M,   Pc/(Pn e^{-taun s}) - 1 = Delta (1 - Q') / M   (section 5)

Every function here multiplies factor responses; no Padé, no polynomial
cancellation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import control
import numpy as np

from .interpolation import conditions, interpolation_factor
from .lti import tf_freqresp
from .plant import DelayPlant
from .stable_form import StableForm, stable_form

__all__ = ["QFilter", "LoopFilters", "sensitivity", "return_difference",
           "recovery_error"]


def _product(factors: Sequence[control.TransferFunction]) -> control.TransferFunction:
    num, den = np.array([1.0]), np.array([1.0])
    for f in factors:
        num = np.polymul(num, f.num[0][0])
        den = np.polymul(den, f.den[0][0])
    return control.tf(num, den)


@dataclass(frozen=True, eq=False)
class QFilter:
    """Q and Q Pn^{-1}, each kept as a product of factors.

    ``q`` is delay-free; the loop uses ``Q e^{-delay s}`` with ``delay = taun``.

    Attributes
    ----------
    q_factors : tuple
        The factors of ``Q = A Gr R`` (allpass, roll-off, R): their product is Q.
    q_over_pn_factors : tuple
        The factors of ``Q Pn^-1``, built from those of Q and Pn (never by cancellation).
    delay : float
        The nominal delay ``taun``: the loop uses ``Q e^{-taun s}``.
    stable_form : StableForm or None
        On a plant with poles in the right half-plane, the blocks of the internally stable
        realisation (docs/method.md Eq. 30-32); None otherwise.

    Examples
    --------
    The fixed form ``1/(0.5 s + 1)`` for ``e^{-0.5 s}/(2 s + 1)``: Q(0) = 1, the loop's delay
    kept apart:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> qf.order, float(abs(qf.q_resp([0.0])[0])), qf.delay
    (1, 1.0, 0.5)
    """

    q_factors: tuple
    q_over_pn_factors: tuple
    delay: float
    stable_form: StableForm | None = None

    @classmethod
    def from_structure(cls, plant: DelayPlant, rolloff: control.TransferFunction,
                       r: control.TransferFunction, lag: float | None = None) -> QFilter:
        """``Q = A Gr R``, ``Q Pn^{-1} = Gr R D / (N prod(s + conj xi))`` (docs/method.md
        section 3); with ``lag``, R times the factor Phi of
        :func:`~dobsyn.interpolation.interpolation_factor` (poles at ``-1/lag``) that makes Q
        meet the interpolation at an integrating plant's origin and at an unstable plant's
        poles (docs/method.md Eq. 28, nothing for a stable plant); on an unstable plant also
        the blocks of its internally stable realisation (:mod:`dobsyn.stable_form`), with
        ``R_E`` built as ``Q Pn^{-1}`` is, ``E`` in place of ``Du``."""
        if lag is not None and conditions(plant):
            phi = interpolation_factor(plant, [plant.allpass, rolloff, r], lag)
            r = control.tf(np.polymul(r.num[0][0], phi.num[0][0]),
                           np.polymul(r.den[0][0], phi.den[0][0]))
        # Gr/PM as one biproper factor: every factor then has a state-space realization
        gr_over_pm = control.tf(np.polymul(rolloff.num[0][0], plant.den),
                                np.polymul(rolloff.den[0][0],
                                           np.polymul(plant.stable_num, plant.allpass_den)))
        q_factors = (plant.allpass, rolloff, r)
        gr_over_pm_e = control.tf(np.polymul(rolloff.num[0][0], plant.stabilised_den),
                                  gr_over_pm.den[0][0])
        return cls(q_factors, (gr_over_pm, r), plant.delay,
                   stable_form(plant, q_factors, (gr_over_pm_e, r)))

    @classmethod
    def from_q(cls, plant: DelayPlant, q: control.TransferFunction) -> QFilter:
        """Any Q with the plain inverse ``Q Pn^{-1} = Q D / num`` (e.g. a conventional DOB).

        ``Q Pn^{-1}`` is one factor: ``D/num`` alone is improper whenever Pn is strictly
        proper, and only the product has a realization (proper when reldeg Q >= reldeg Pn).
        """
        qp = control.tf(np.polymul(q.num[0][0], plant.den), np.polymul(q.den[0][0], plant.num))
        return cls((q,), (qp,), plant.delay)

    @cached_property
    def q(self) -> control.TransferFunction:
        """Delay-free ``Q``, the product of its exact factors ``A Gr R``."""
        return _product(self.q_factors)

    @cached_property
    def q_over_pn(self) -> control.TransferFunction:
        """``Q Pn^-1``, the product of its exact factors."""
        return _product(self.q_over_pn_factors)

    def q_resp(self, w: np.ndarray) -> np.ndarray:
        """``Q(jw)`` on ``w``, the product of the factors' responses."""
        return np.prod([tf_freqresp(f, w) for f in self.q_factors], axis=0)

    def q_over_pn_resp(self, w: np.ndarray) -> np.ndarray:
        """``Q Pn^-1(jw)`` on ``w``, the product of the factors' responses."""
        return np.prod([tf_freqresp(f, w) for f in self.q_over_pn_factors], axis=0)

    def q_prime(self, w: np.ndarray) -> np.ndarray:
        """``Q'(jw) = Q(jw) e^{-jw taun}``, exact."""
        w = np.asarray(w, dtype=float)
        return self.q_resp(w) * np.exp(-1j * w * self.delay)

    @property
    def order(self) -> int:
        """States of Q."""
        return self.q.den[0][0].size - 1


def sensitivity(qf: QFilter, w: np.ndarray) -> np.ndarray:
    """``1 - Q'(jw)``: the nominal disturbance-to-output shape of docs/method.md Eq. (6).

    Parameters
    ----------
    qf : QFilter
        The filter.
    w : numpy.ndarray
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray
        Complex ``1 - Q(jw) e^{-jw taun}``.
    """
    return 1.0 - qf.q_prime(w)


def return_difference(qf: QFilter, deltas: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The return difference ``M = 1 + Q' Delta_p`` for each row of ``deltas`` (docs/method.md
    Eq. 5): the member's loop is stable iff M does not encircle 0.

    Parameters
    ----------
    qf : QFilter
        The filter.
    deltas : numpy.ndarray
        Relative deviations ``Delta_p(jw)``, one row per member.
    w : numpy.ndarray
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray
        Complex ``M``, one row per member.
    """
    return 1.0 + qf.q_prime(w)[None, :] * np.atleast_2d(deltas)


def recovery_error(qf: QFilter, deltas: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``|Pc / (Pn e^{-taun s}) - 1| = |Delta (1 - Q')/M|`` per member (docs/method.md section 5):
    how far the DOB makes each member look like the nominal plant.

    Parameters
    ----------
    qf, deltas, w
        As :func:`return_difference`.

    Returns
    -------
    numpy.ndarray
        Real, one row per member.
    """
    deltas = np.atleast_2d(deltas)
    return np.abs(deltas * sensitivity(qf, w)[None, :] / return_difference(qf, deltas, w))


@dataclass(frozen=True)
class LoopFilters:
    """What the simulator needs of a design: Q and Q Pn^{-1} as factors, F, and taun.

    Attributes
    ----------
    q_factors : tuple
        The factors of Q.
    q_over_pn_factors : tuple
        The factors of ``Q Pn^-1``.
    prefilter : control.TransferFunction
        The reference prefilter F.
    delay : float
        The nominal delay ``taun``.
    fir : control.TransferFunction or None
        On a plant with integrators or unstable poles, ``(Du - E)/Du``: the loop is the stable
        realisation of :mod:`dobsyn.stable_form`, ``q_factors`` holding ``Q_s``,
        ``q_over_pn_factors`` ``R_E`` and the command fed back also through the FIR ``h`` on
        ``[0, delay)`` (docs/method.md Eq. 30-32); None for Fig. 1 as it stands.
    qfilter : QFilter or None
        The design's Q the filters realise (:meth:`from_qfilter`), for the exact-delay loop's
        stability verdict of each simulated member (:func:`dobsyn.simulation.run_simulation`);
        None for other loops (a baseline, a sampled DOB), judged by their trajectories.

    Examples
    --------
    The DOB loop of a Q without a reference prefilter, what the simulator runs:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> lf = dobsyn.LoopFilters.from_qfilter(qf)
    >>> lf.delay, len(lf.q_factors)
    (0.5, 3)
    """

    q_factors: tuple
    q_over_pn_factors: tuple
    prefilter: control.TransferFunction
    delay: float
    fir: control.TransferFunction | None = None
    qfilter: QFilter | None = None

    @classmethod
    def from_qfilter(cls, qf: QFilter,
                     prefilter: control.TransferFunction | None = None) -> LoopFilters:
        """The DOB loop of ``qf`` with the reference prefilter ``prefilter`` (default none:
        F = 0, no reference path), in its stable realisation on a plant with integrators or
        unstable poles."""
        f = control.tf([0.0], [1.0]) if prefilter is None else prefilter
        sf = qf.stable_form
        if sf is not None:
            return cls((sf.q_s,), sf.r_e_factors, f, qf.delay, sf.fir, qf)
        return cls(tuple(qf.q_factors), tuple(qf.q_over_pn_factors), f, qf.delay, qfilter=qf)

    @classmethod
    def from_design(cls, design: Any) -> LoopFilters:
        """The filters of a design's loop: the factors of Q and ``Q Pn^-1`` (or of the stable
        realisation), the prefilter and the delay."""
        return cls.from_qfilter(design.qfilter, design.prefilter.f)
