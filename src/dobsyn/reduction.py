"""Model reduction for tuning rules: Skogestad's half rule.

The SIMC rules of the PID baselines and the filtered Smith predictor's PI are written for a
first- or second-order lag with a dead time; :func:`half_rule` reduces any stable plant of
dobsyn's (RHP zeros, LHP zeros, high order) to one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plant import DelayPlant

__all__ = ["unstable_first_order", "half_rule", "ReducedModel"]


@dataclass(frozen=True)
class ReducedModel:
    """``k e^{-theta s}/((tau1 s + 1)(tau2 s + 1))``, the result of :func:`half_rule`.

    Attributes
    ----------
    k : float
        Steady-state gain.
    theta : float
        Effective delay: the dead time plus what the reduction moved into it.
    tau1 : float
        The dominant time constant.
    tau2 : float
        The second time constant (0 for a first-order reduction).
    """

    k: float
    theta: float
    tau1: float
    tau2: float = 0.0


def half_rule(plant: DelayPlant, order: int = 2) -> ReducedModel:
    """Skogestad's model reduction to ``k e^{-theta s}/((tau1 s + 1)(tau2 s + 1))``
    (``order = 2``) or ``k e^{-theta s}/(tau1 s + 1)`` (``order = 1``).

    Skogestad (2003), J. Process Control 13, section 2: every RHP zero adds its inverse
    response time constant ``1/|xi|`` to theta; each LHP numerator term ``(T0 s + 1)`` is
    first cancelled against the closest larger denominator time constant tau0 (rules T2, T3:
    ``T0/tau0`` when ``T0 >= 5 theta``, else ``(tau0~/tau0)/((tau0~ - T0) s + 1)``,
    ``tau0~ = min(tau0, 5 theta)``), or, with no larger one, the closest smaller (T1, T1a,
    T1b: ``T0/tau0``, ``T0/theta``, 1); then the half rule: half of the first neglected time
    constant goes to the last kept one, the other half and every smaller one to theta.  theta
    is the final model's, so the rules are iterated to a fixed point.  On the paper's
    example ``(-0.3s+1)(0.08s+1)/((2s+1)(s+1)(0.4s+1)(0.2s+1)(0.05s+1)^3)`` this gives
    ``theta = 0.77``, ``tau1 = 2``, ``tau2 = 1.2`` (and 1.47, 2.5 for ``order = 1``).

    Parameters
    ----------
    plant : DelayPlant
        The plant (stable; its RHP zeros and LHP numerator terms are reduced as above).
    order : int, optional
        1 or 2 lags kept.

    Returns
    -------
    ReducedModel
        ``k``, ``theta``, ``tau1`` and ``tau2`` (0 for ``order = 1``).

    References
    ----------
    S. Skogestad, "Simple analytic rules for model reduction and PID controller tuning",
    J. Process Control 13, 2003.
    """
    poles = sorted((1.0 / abs(p) for p in plant.poles), reverse=True)
    z = plant.zeros
    lhp = sorted((1.0 / abs(x) for x in z[z.real < 0]), reverse=True)
    base = plant.delay + sum(1.0 / abs(x) for x in plant.rhp_zeros)
    theta, k, kept = base, plant.dc_gain, poles
    for _ in range(50):
        k, taus = plant.dc_gain, list(poles)
        for t_z in lhp:
            larger = [t for t in taus if t >= t_z]
            if larger:
                t_p = min(larger)
                taus.remove(t_p)
                if t_z >= 5 * theta:                       # T2
                    k *= t_z / t_p
                else:                                      # T3
                    t_eff = min(t_p, 5 * theta)
                    k *= t_eff / t_p
                    taus.append(t_eff - t_z)
            elif taus:
                t_p = max(taus)
                taus.remove(t_p)
                k *= t_z / t_p if t_p >= theta else (t_z / theta if t_z >= theta else 1.0)
        taus = sorted(taus, reverse=True) + [0.0, 0.0, 0.0]
        kept = taus[:order]
        kept[-1] += taus[order] / 2
        new = base + taus[order] / 2 + sum(taus[order + 1:])
        if abs(new - theta) <= 1e-12 * max(1.0, new):
            theta = new
            break
        theta = new
    return ReducedModel(k, theta, kept[0], kept[1] if order == 2 else 0.0)


def unstable_first_order(plant: DelayPlant) -> ReducedModel | None:
    """``k e^{-theta s}/(1 - T s)`` (``tau1 = -T``, ``k = P(0)``) for a plant with one real
    unstable pole ``1/T`` and no integrator: the pole kept, the stable rest reduced by
    :func:`half_rule` to one lag, and that lag moved into theta as well (the unstable pole
    sets the time scale of every rule for these plants: Normey-Rico and Camacho, J. Process
    Control 19, 2009); None for any other plant.

    Parameters
    ----------
    plant : DelayPlant
        The plant.

    Returns
    -------
    ReducedModel or None
        The model.
    """
    poles = plant.unstable_poles
    if poles.size != 1 or plant.integrators or poles[0].imag:
        return None
    p = float(poles[0].real)
    rest_den = np.polydiv(plant.den, plant.unstable_den)[0]
    rest = DelayPlant.from_coefficients(plant.num, -p * rest_den, plant.delay,
                                        field=plant.field)
    r = half_rule(rest, 1)
    return ReducedModel(r.k, r.theta + r.tau1, -1.0 / p)
