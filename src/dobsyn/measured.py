"""A family member known by a measured frequency response, and what it is between the points.

docs/method.md section 1 needs ``Delta_i(jw) = P_i(jw) / Pn(jw) - 1`` at every frequency the
certificates look at; a measurement gives ``P_i`` at its points only.  The member carries a
stable rational model with a dead time fitted to its own data, ``F_i e^{-tau_i s}``
(:mod:`dobsyn.identification.frequency`), used for time simulation, and its response at any
frequency is one of two stated rules (``between``):

* ``"model"`` (default): ``P_i(jw) = F_i(jw) e^{-jw tau_i} (1 + e_i(w))`` with ``e_i`` the
  relative residual ``h_k / F_i(j w_k) - 1`` of the points, interpolated linearly in
  ``log w`` (real and imaginary parts) and held beyond the first and last point: the data
  exactly at the points, the model's shape between them (a resonance that peaks between two
  points is the model's), the model beyond them.  The between-point bound is
  ``|P_i - that| <= rho_i(w) |F_i(jw)|`` with ``rho_i`` on ``[w_k, w_{k+1}]`` the larger of
  ``|e_k|`` and ``|e_{k+1}|`` (the model is taken to err between two points by no more than
  it does at them), ``|e|`` of the end point beyond the data; every certificate adds it
  (``|Delta_i| + rho_i |F_i| / |Pn|``).
* ``"linear"``: the data alone, magnitude and unwrapped phase interpolated linearly in
  ``log w``, no bound (the model beyond the points): right for dense data, and the rule that
  misses a resonance peaking between two points.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from .errors import InputError
from .plant import DelayPlant

__all__ = ["MeasuredPlant", "BETWEEN", "BETWEEN_RULES", "measured_plant", "measured_document"]

#: The rules for a measured member's response between its points (module docstring), and the
#: sentence design.json states for each.
BETWEEN_RULES = {
    "model": "the member's own fitted model times (1 + its relative residual at the points, "
             "interpolated in log w); between-point bound rho |F| with rho the larger residual "
             "of the two neighboring points; beyond the data: the fitted model with the end "
             "residual and its bound",
    "linear": "the data alone, magnitude and phase interpolated in log w; no between-point "
              "bound; beyond the data: the fitted model",
}
BETWEEN = tuple(BETWEEN_RULES)


@dataclass(frozen=True, eq=False)
class MeasuredPlant(DelayPlant):
    """A family member known by its measured frequency response (module docstring).

    Attributes
    ----------
    num, den, delay
        Its fitted model ``F e^{-delay s}`` (what time simulations use).
    w_data : numpy.ndarray
        The measured frequencies, rad per time unit, increasing.
    h_data : numpy.ndarray
        The measured complex response.
    between : str
        ``"model"`` or ``"linear"`` (:data:`BETWEEN`).
    name : str
        Where the measurement came from.
    coherence : numpy.ndarray or None
        The measured coherence per point, when given (it weighted the fit).
    """

    w_data: np.ndarray = field(default_factory=lambda: np.zeros(0))
    h_data: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    between: str = "model"
    name: str = ""
    coherence: np.ndarray | None = None

    @cached_property
    def residual(self) -> np.ndarray:
        """``e_k = h_k / F(j w_k) - 1`` at the measured points."""
        return self.h_data / DelayPlant.freqresp(self, self.w_data) - 1.0

    def _interp(self, w: np.ndarray, values: np.ndarray) -> np.ndarray:
        lw, lx = np.log(self.w_data), np.log(np.maximum(w, 1e-300))
        return np.interp(lx, lw, values.real) + 1j * np.interp(lx, lw, values.imag)

    def freqresp(self, w: np.ndarray) -> np.ndarray:
        """The member's response by its ``between`` rule (module docstring), exact delays.

        Parameters
        ----------
        w : numpy.ndarray
            Frequencies, rad per time unit.

        Returns
        -------
        numpy.ndarray
            Complex, the data at the measured points.
        """
        w = np.asarray(w, dtype=float)
        model = DelayPlant.freqresp(self, w)
        if self.between == "model":
            return model * (1.0 + self._interp(w, self.residual))
        inside = (w >= self.w_data[0]) & (w <= self.w_data[-1])
        lw, lx = np.log(self.w_data), np.log(np.maximum(w, 1e-300))
        phase = np.unwrap(np.angle(self.h_data))
        data = np.exp(np.interp(lx, lw, np.log(np.abs(self.h_data)))
                      + 1j * np.interp(lx, lw, phase))
        return np.where(inside, data, model * (1.0 + self._interp(w, self.residual)))

    def response_radius(self, w: np.ndarray) -> np.ndarray:
        """``rho(w) |F(jw)|``: how far the true response may be from :meth:`freqresp`
        between the points (``"model"``; 0 for ``"linear"``).

        Parameters
        ----------
        w : numpy.ndarray
            Frequencies, rad per time unit.

        Returns
        -------
        numpy.ndarray
            The radius at ``w``.
        """
        w = np.asarray(w, dtype=float)
        if self.between != "model":
            return np.zeros(w.shape)
        e = np.abs(self.residual)
        pair = np.maximum(e[:-1], e[1:])            # the bound on [w_k, w_{k+1}]
        k = np.clip(np.searchsorted(self.w_data, w, side="right") - 1, 0, pair.size - 1)
        rho = pair[k]
        at = np.searchsorted(self.w_data, w)       # a measured point: both sides' bound
        on = (at < self.w_data.size) & (self.w_data[np.minimum(at, self.w_data.size - 1)] == w)
        rho = np.where(on, np.maximum(rho, pair[np.clip(at - 1, 0, pair.size - 1)]), rho)
        rho = np.where(w < self.w_data[0], e[0], np.where(w > self.w_data[-1], e[-1], rho))
        return rho * np.abs(DelayPlant.freqresp(self, w))

    def summary(self, time_unit: str = "s") -> str:
        return (f"measured ({self.name}: {self.w_data.size} points, "
                f"{self.w_data[0]:.4g}-{self.w_data[-1]:.4g} rad/{time_unit}), fitted model "
                + super().summary(time_unit))


def measured_plant(num: ArrayLike, den: ArrayLike, delay: float, w: ArrayLike, h: ArrayLike, *,
                   between: str = "model", name: str = "", field: str = "plant.frd",
                   coherence: ArrayLike | None = None) -> MeasuredPlant:
    """A :class:`MeasuredPlant`, its fitted model validated as a plant.

    Parameters
    ----------
    num, den : array_like
        The fitted model's coefficients, descending powers of s.
    delay : float
        Its delay.
    w, h : array_like
        The measured frequencies (increasing) and complex response.
    between : {"model", "linear"}, optional
        The rule between points.
    name : str, optional
        Where the measurement came from.
    field : str, optional
        Named in errors.
    coherence : array_like, optional
        The coherence per point.

    Returns
    -------
    MeasuredPlant
        Validated.

    Raises
    ------
    InputError
        An invalid model (unstable, improper, ...) or an unknown rule.
    """
    if between not in BETWEEN:
        raise InputError("uncertainty.between", f"must be one of {', '.join(BETWEEN)}, got "
                         f"{between!r}")
    base = DelayPlant.from_coefficients(num, den, delay, field=field)
    return MeasuredPlant(base.num, base.den, base.delay, 0, field,
                         np.asarray(w, float), np.asarray(h, complex), between, name,
                         None if coherence is None else np.asarray(coherence, float))


def measured_document(members: Sequence[DelayPlant], plant: DelayPlant | None = None,
                      q_prime: Callable[[np.ndarray], np.ndarray] | None = None
                      ) -> dict | None:
    """The ``uncertainty.measured`` section of design.json: the rule between points and each
    measured member's data (so the file stands alone), or None when there is none.

    Parameters
    ----------
    members : sequence of DelayPlant
        The family's explicit members.
    plant : DelayPlant, optional
        The nominal, with ``q_prime``.
    q_prime : callable, optional
        ``w -> Q'(jw)`` of the design: each member then also states
        ``rs_beyond_data``, the largest ``|Q'| (|Delta| + r)`` below its first and above its
        last point (what of the RS figure rests on the fitted model alone).

    Returns
    -------
    dict or None
        ``between``, ``rule``, ``simulation`` (what time responses use) and per member
        ``name``, ``w``, ``re``, ``im``, ``coh``, ``max_residual`` (the largest ``|e_k|``),
        ``end_residuals`` (``|e|`` at the first and last point: the relative error the
        fitted model is assumed to keep beyond the data) and ``max_bound`` (the largest
        ``rho``).
    """
    measured = [m for m in members if isinstance(m, MeasuredPlant)]
    if not measured:
        return None
    between = measured[0].between

    def beyond(m: MeasuredPlant) -> dict[str, float] | None:
        if q_prime is None or plant is None:
            return None
        out = []
        for w in (np.geomspace(m.w_data[0] * 1e-3, m.w_data[0], 400),
                  np.geomspace(m.w_data[-1], m.w_data[-1] * 1e3, 400)):
            pn = plant.freqresp(w)
            rs = np.abs(q_prime(w)) * (np.abs(m.freqresp(w) / pn - 1)
                                       + m.response_radius(w) / np.abs(pn))
            out.append(float(np.max(rs)))
        return {"below": out[0], "above": out[1]}
    return {"between": between, "rule": BETWEEN_RULES[between],
            "simulation": "time simulations, the comparison and the report's time responses "
                          "use each member's fitted model (num, den, delay in members)",
            "members": [{"name": m.name, "w": m.w_data.tolist(), "re": m.h_data.real.tolist(),
                         "im": m.h_data.imag.tolist(),
                         "coh": None if m.coherence is None else m.coherence.tolist(),
                         "max_residual": float(np.max(np.abs(m.residual))),
                         "end_residuals": [float(abs(m.residual[0])),
                                           float(abs(m.residual[-1]))],
                         "rs_beyond_data": beyond(m),
                         "max_bound": float(np.max(m.response_radius(m.w_data)
                                                   / np.abs(DelayPlant.freqresp(m, m.w_data))))}
                        for m in measured]}
