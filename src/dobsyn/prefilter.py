"""H2 / IMC prefilter (docs/method.md section 4).

For step references the ISE-optimal IMC controller of ``Pn = A PM`` is ``PM^{-1}``
(Morari & Zafiriou 1989, Sec. 4.3); detuned by ``f = 1/(lam s + 1)^rho``:

    F = PM^{-1} f,        nominal  y/r = A f e^{-taun s}

and the equivalent one-degree-of-freedom controller on the delay-free plant

    C = F/(1 - F Pn) = D num_f / (N (den_A den_f - num_A num_f))

where ``den_A = prod(s + conj xi)`` cancels exactly between ``PM^{-1}`` and
``1 - A f`` (written out from factors, so no numerical cancellation).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .lti import rolloff_filter
from .plant import DelayPlant

__all__ = ["Prefilter", "imc_prefilter", "default_lambda"]


@dataclass(frozen=True)
class Prefilter:
    """The IMC reference prefilter of the DOB loop (:func:`imc_prefilter`, docs/method.md
    section 6).

    Attributes
    ----------
    f : control.TransferFunction
        ``F = PM^{-1} f``, the prefilter; on a plant with unstable poles ``F E/Du``, the
        command the stable realisation takes (docs/method.md 15.4: nominally ``y = A f
        e^{-taun s} r`` still).
    controller : control.TransferFunction
        ``C = F/(1 - F Pn)``, the equivalent feedback controller.
    lam : float
        The time constant of ``f = 1/(lam s + 1)^rho``.
    reference_response : control.TransferFunction
        ``A f``, the nominal reference response (times ``e^{-taun s}`` in the loop).

    Examples
    --------
    >>> import control, dobsyn
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> pf = dobsyn.imc_prefilter(p)
    >>> type(pf).__name__, pf.lam
    ('Prefilter', 0.5)
    """

    f: control.TransferFunction
    controller: control.TransferFunction
    lam: float
    reference_response: control.TransferFunction


def default_lambda(plant: DelayPlant, bandwidth: float | None = None) -> float:
    """``lam = max(taun, 1/min|xi|, 1/bandwidth)``: no faster than the RHP zero and the delay
    allow, nor than the DOB rejects disturbances (so that the reference step does not ask
    for a larger command than the disturbance does); the fastest pole's time constant for a
    plant with none of these.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    bandwidth : float, optional
        The DOB's disturbance bandwidth in rad/s.

    Returns
    -------
    float
        The prefilter time constant lam (docs/method.md section 4).
    """
    cands = [plant.delay] + [1.0 / abs(z) for z in plant.rhp_zeros]
    if bandwidth:
        cands.append(1.0 / bandwidth)
    lam = max(cands)
    return lam if lam > 0 else 1.0 / max(abs(p) for p in plant.poles)


def imc_prefilter(plant: DelayPlant, lam: float | None = None,
                  bandwidth: float | None = None) -> Prefilter:
    """``F = PM^{-1}/(lam s + 1)^rho`` and ``C = F/(1 - F Pn)`` (docs/method.md section 4);
    ``lam`` defaults to :func:`default_lambda` of the plant and the DOB ``bandwidth``.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    lam : float, optional
        Filter time constant (s).
    bandwidth : float, optional
        The DOB's disturbance bandwidth (rad/s), for the default lam.

    Returns
    -------
    Prefilter
        F, the equivalent controller C, lam and the nominal reference response.

    Raises
    ------
    ValueError
        When lam is not a positive number.

    References
    ----------
    Morari and Zafiriou (1989), IMC; docs/method.md section 4.

    Examples
    --------
    The reference prefilter of an inverse-response plant, unit gain at DC:

    >>> import control, dobsyn
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([-1.0, 1.0], [2.0, 3.0, 1.0]), 0.5)
    >>> pf = dobsyn.imc_prefilter(p)
    >>> round(float(control.dcgain(pf.f)), 12)
    1.0
    """
    lam = default_lambda(plant, bandwidth) if lam is None else float(lam)
    if not (np.isfinite(lam) and lam > 0):
        raise ValueError("prefilter lambda must be a positive number")
    rho = plant.relative_degree
    f = rolloff_filter(lam, rho)
    nf, df = f.num[0][0], f.den[0][0]
    pm_num = np.polymul(plant.stable_num, plant.allpass_den)
    # on an unstable plant F enters the stable realisation with E in place of Du (15.4)
    big_f = control.tf(np.polymul(plant.stabilised_den, nf), np.polymul(pm_num, df))
    a_num, a_den = plant.allpass.num[0][0], plant.allpass_den
    one_minus_af = np.polysub(np.polymul(a_den, df), np.polymul(a_num, nf))
    one_minus_af[-1] = 0.0  # A(0) f(0) = 1 exactly: C has an exact integrator
    c_den = np.polymul(plant.stable_num, one_minus_af)
    c = control.tf(np.polymul(plant.den, nf), np.trim_zeros(c_den, "f"))
    return Prefilter(big_f, c, lam, plant.allpass * f)
