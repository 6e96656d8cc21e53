"""The design options: one frozen type for the ``[design]`` table and both synthesis engines.

The configuration reader fills the fields a user sets (docs/method.md section 2: the limits;
section 3: the performance weight; sections 11 and 13: the engines); the engine-tuning fields at the
end keep their defaults unless set from Python.  Each engine reads what it needs from the same
object, so a field is declared and defaulted once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import control
import numpy as np

if TYPE_CHECKING:
    from .plant import DelayPlant

__all__ = ["DesignSpec", "LIMIT_TOL", "MS_TOL", "OPTIMIZER_MARGIN", "BANDWIDTH_LEVEL",
           "DEFAULT_NOISE_RELATIVE", "resolve_noise_bound"]

#: the default noise bound: ``max |Q Pn^-1| <= 20 / |Pn(0)|`` (docs/configuration.md)
DEFAULT_NOISE_RELATIVE = 20.0

#: relative excess of a computed norm (RS margin, noise gain) over its bound that still
#: counts as meeting it: the solvers and AB13DD agree to about this
LIMIT_TOL = 1e-6
#: the same for the sensitivity peak, a grid maximum (refined near its top)
MS_TOL = 1e-3
#: what an optimized form (lead-lag, FSP, the tuned baselines) keeps inside every limit, as
#: ``log(limit/figure) >= OPTIMIZER_MARGIN``: COBYLA ends on the active limit, which it
#: checks on a grid, and the certificates check it on a refined one
OPTIMIZER_MARGIN = 1e-3
#: ``|1 - Q'(jw)|`` at the disturbance bandwidth (docs/method.md section 5, certificate (c))
BANDWIDTH_LEVEL = 1 / np.sqrt(2)


@dataclass(frozen=True)
class DesignSpec:
    """``[design]``: what the synthesis aims at, and how the engines search for it.

    Attributes
    ----------
    rs_target : float
        Robust-stability target: ``|W_T Q| <= rs_target`` (H-infinity engine) and
        ``|Delta_p Q'| <= rs_target`` on every sampled member (docs/method.md Eq. 8).
    noise_gain : float
        Bound on ``|Q Pn^-1|`` at every frequency and at infinity (Eq. 9), the figure every
        engine holds: ``noise_relative / noise_reference`` once the plant is known
        (:func:`resolve_noise_bound`), or an absolute bound.
    noise_relative : float or None
        The noise bound relative to the plant's steady-state inverse gain (the default, 20:
        high-frequency noise reaches the input at most 20 times more than a steady offset of
        the same size); None when ``noise_gain`` was given as an absolute bound.
    noise_reference : float or None
        The plant gain ``noise_relative`` is relative to, ``|Pn(0)|`` (None until resolved,
        or absolute); for an integrating plant its
        :attr:`~dobsyn.plant.DelayPlant.gain_reference`.
    noise_reference_name : str
        How the summary writes it: ``"|Pn(0)|"``, or ``"|K T|"`` for one integrator.
    ms : float
        Bound on the nominal sensitivity peak ``max_w |1 - Q'(jw)|`` (Eq. 17).
    max_order : int or None
        Order limit of Q (A, Gr and R); None = "auto", raised up to ``AUTO_ORDER_CAP``.
    bandwidth : float or None
        Fixed W_S bandwidth wb in rad/s; None = "max": maximized under the limits.
    disturbance_frequencies, peak, es : tuple of float, float, float
        W_S: sines rejected exactly, its gain there, its low-frequency floor (section 3).
    rolloff_frequency : float or None
        ``1/eps`` of ``Gr = 1/(eps s + 1)^rho``; None = 10 x the bandwidth scale.
    performance_weight : control.TransferFunction or None
        A user W_S (fixes the bandwidth).
    engine : str
        "best", "hinf", "convex" or "fixed" (docs/method.md sections 3, 11, 13).
    objective : str
        Convex engine: "bandwidth", "ise" or "iae".
    basis_size, basis_pole : int or None, float or None
        Convex engine: Laguerre functions (None = "auto") and their pole in rad/s.
    grid_points : int
        Convex engine: frequency points of the program before refinement.
    reduce : bool
        Convex engine: reduce R by balanced truncation.
    reduction_tol : float
        ``max_w |Q_red - Q_full|`` accepted (H-infinity), relative objective loss (convex).
    pade_tol, pade_max : float, int
        H-infinity engine: allowed excess of the exact-delay weighted sensitivity over the
        designed level, and the highest Padé order tried (Eq. 13).

    Examples
    --------
    The defaults of ``[design]``: engine "best" under an RS target, a noise gain and a
    sensitivity peak:

    >>> import dobsyn
    >>> d = dobsyn.DesignSpec()
    >>> d.engine, d.rs_target, d.noise_gain, d.ms
    ('best', 0.8, 20.0, 2.0)
    """

    rs_target: float = 0.8
    noise_gain: float = 20.0
    noise_relative: float | None = DEFAULT_NOISE_RELATIVE
    noise_reference: float | None = None
    noise_reference_name: str = "|Pn(0)|"
    ms: float = 2.0
    max_order: int | None = None
    bandwidth: float | None = None
    disturbance_frequencies: tuple[float, ...] = ()
    peak: float = 20.0
    es: float = 1e-4
    rolloff_frequency: float | None = None
    performance_weight: control.TransferFunction | None = None
    engine: str = "best"
    objective: str = "bandwidth"
    basis_size: int | None = None
    basis_pole: float | None = None
    grid_points: int = 400
    reduce: bool = True
    reduction_tol: float = 0.02
    pade_tol: float = 0.05
    pade_max: int = 12

    @property
    def noise_statement(self) -> str:
        """The noise bound and its rule: ``"20/|Pn(0)| = 2e+05"`` (relative; the figure in
        front is ``noise_gain`` times the reference, so a bound changed later still reads
        right) or ``"20 (absolute)"``."""
        if self.noise_reference is None:
            return f"{self.noise_gain:.4g} (absolute)"
        return (f"{self.noise_gain * self.noise_reference:.4g}/{self.noise_reference_name} = "
                f"{self.noise_gain:.4g}")

    @property
    def fixed(self) -> bool:
        """True when the bandwidth is not searched (fixed wb or a user W_S)."""
        return self.bandwidth is not None or self.performance_weight is not None


def resolve_noise_bound(d: DesignSpec, plant: DelayPlant) -> DesignSpec:
    """``d`` with its relative noise bound made absolute for ``plant``:
    ``noise_gain = noise_relative / |Pn(0)|`` (docs/configuration.md; a stable plant has a
    finite DC gain, and one with a zero at the origin is refused), for an integrating plant
    the :attr:`~dobsyn.plant.DelayPlant.gain_reference`; an absolute bound unchanged.  The
    design problem is then invariant under a change of the plant's gain unit, as it is
    under a change of its time unit: ``k Pn`` gets the same Q, and ``Q Pn^-1 / k``.

    Parameters
    ----------
    d : DesignSpec
        The options.
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    DesignSpec
        The options with ``noise_gain`` the bound the engines hold.
    """
    import dataclasses

    if d.noise_relative is None:
        return dataclasses.replace(d, noise_reference=None)
    dc = plant.gain_reference
    name = {0: "|Pn(0)|", 1: "|K T|"}.get(plant.integrators, f"|K| T^{plant.integrators}")
    return dataclasses.replace(d, noise_gain=d.noise_relative / dc, noise_reference=dc,
                               noise_reference_name=name)
